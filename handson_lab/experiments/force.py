"""The force loop on the clamped handle (Modules 2 and 3): where contact chatters, and why.

Three numbers for one loop, a PI on the flexure's reading driving the motor voltage with the
handle clamped, each computed independently of the others:

- the **chatter gain**, by experiment on the virtual robot (:func:`force_chatter_gain`, and the
  lab's protocol :func:`lab_force_chatter_gain`): the gain from which the verdict says "not
  stable": the voltage ripple's (:func:`~handson_lab.measure.classify_run`), or, in the lab's
  protocol, ``criterion="oscillation"``: a sustained tone of the physical output above its
  sensor's step (:func:`~.step.oscillation_verdicts`, :func:`~.step.sensor_quantum`);
- the **critical gain** of the loop's linear part (:func:`force_loop_critical_gain`): where an
  eigenvalue of the sampled-data loop, the signal chain's filter and hold included, reaches the
  unit circle;
- the **noise estimate** of the ripple criterion's chatter gain (:func:`noise_chatter_gain`):
  where the reading's noise alone, passed through the gain, makes the criterion's ripple.

:func:`ripple_scan` runs the loop once per gain: the ripple and the verdicts behind a chatter
gain (:meth:`RippleScan.plot`).

>>> from handson_lab.robot import Clamped, Robot
>>> round(force_loop_critical_gain(Robot(environment=Clamped()), LAB_FORCE_KI_RATIO).gain)  # V/N
755
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .._args import defaults, finite_array, positive
from ..analysis import CriticalGain
from ..controllers import LAB_FORCE_GAINS, PI
from ..measure.verdict import RunVerdict, classify_trials, voltage_ripple
from ..models.environments import Clamped
from ..robot.engine import simulate
from ..robot.signals import flexure_scale
from ..robot.virtual import Robot
# The oscillation criterion is step's (its step tests and gain searches judge by it too);
# CRITERIA and the others stay importable from here.
from .step import CRITERIA  # noqa: F401
from .step import (GainSearch, _chain_of, _check_duration, _criterion, _limit_of, gain_search,
                   oscillation_duration, oscillation_verdicts, sensor_quantum)

__all__ = ["ChatterGain", "force_chatter_gain", "LAB_FORCE_STEP", "LAB_FORCE_KI_RATIO",
           "LAB_CHATTER_GAINS", "LAB_CHATTER_DURATION", "staggered_set_points",
           "lab_force_chatter_gain", "force_loop_critical_gain", "noise_chatter_gain",
           "RippleScan", "ripple_scan"]


def _checked(robot, ki_ratio, measure: str) -> float:
    """``ki_ratio`` as a float, once the robot (its handle clamped), it and ``measure`` pass."""
    if not isinstance(robot, Robot):
        raise ValueError(f"robot must be a Robot, got {type(robot).__name__}")
    if not isinstance(robot.environment, Clamped):
        raise ValueError("the force-loop chatter search runs with the handle clamped "
                         f"(Robot(environment=Clamped())), got {robot.environment!r}")
    flexure_scale(robot.params, measure)
    if not (isinstance(ki_ratio, (int, float, np.integer, np.floating))
            and math.isfinite(ki_ratio) and ki_ratio >= 0):
        raise ValueError(f"ki_ratio must be a number >= 0 (1/s), got {ki_ratio!r}")
    return float(ki_ratio)


@dataclass
class ChatterGain:
    """Where a PI loop on the flexure's reading starts to chatter, the handle clamped.

    Attributes
    ----------
    gain : float
        The chatter gain: the smallest proportional gain that was not stable (median over the
        repeats), in V per unit of the reading (V/N for ``measure="force"``).
    last_stable : float
        The largest stable gain below it (median over the repeats): the highest usable gain.
    per_seed : ndarray
        Each repeat's chatter gain.
    searches : list of GainSearch
        The search of each repeat (seed): gains tried and their verdicts.
    seeds : tuple of int
    ki_ratio : float
        ki/kp (1/s) of the PI; 0 for a plain P loop.
    measure : str
        The reading fed back (``"force"``, ``"torque"`` or ``"deflection"``).
    references : tuple of float
        The step of each repeat's trials (the reading's unit).
    kf, Lh, Km, R : float
        The pivot's stiffness (N*m/rad) and the lever (m), motor constant (N*m/A) and
        resistance (Ohm) of the robot searched: what the unit conversions need.
    """

    gain: float
    last_stable: float
    per_seed: np.ndarray
    searches: list[GainSearch]
    seeds: tuple[int, ...]
    ki_ratio: float
    measure: str
    references: tuple[float, ...]
    kf: float
    Lh: float
    Km: float
    R: float

    @property
    def gains(self) -> np.ndarray:
        """The gains tried in the first seed's search (ascending)."""
        return self.searches[0].gains

    @property
    def verdicts(self) -> list[RunVerdict]:
        """The first seed's verdicts, one per gain in :attr:`gains`."""
        return self.searches[0].verdicts

    @property
    def resolution(self) -> float:
        """How finely the searches bracket the limit: the largest limit/last_stable - 1."""
        return float(max(s.limit / s.last_stable for s in self.searches) - 1.0)

    @property
    def spread(self) -> float:
        """Spread of the repeats' chatter gains: max/min - 1 (0 for one repeat)."""
        return float(self.per_seed.max() / self.per_seed.min() - 1.0)

    def torque_gain(self, gain: float | None = None) -> float:
        """A force-loop gain (V/N; default :attr:`gain`) as motor torque per sensed torque.

        One volt gives at most Km/R of motor torque (the back-EMF is the plant's), and 1 N at
        the handle is Lh of torque at the pivot: K [N*m/(N*m)] = K [V/N] * (Km/R) / Lh.
        """
        if self.measure != "force":
            raise ValueError("torque_gain converts a force-loop gain (measure='force')")
        g = self.gain if gain is None else float(gain)
        return g * self.Km / (self.R * self.Lh)


def force_chatter_gain(robot: Robot, kp_grid, ki_ratio: float = 10.0, *,
                       measure: str = "force", reference: float | Sequence[float] = 1.0,
                       duration: float = 0.4,
                       refine: int = 12, seeds: Sequence[int] = (0,),
                       criterion: str = "ripple", **classify_kw) -> ChatterGain:
    """Find, by experiment, the force-loop gain at which contact chatters (handle clamped).

    The lab's explicit force controller is a PI on the flexure's force estimate driving the
    motor voltage, ``V = kp*(F_ref - F) + ki*integral(F_ref - F)`` with ``ki = ki_ratio*kp``.
    Each repeat runs every gain of ``kp_grid`` as one trial of a batch (a step of the reference
    to ``reference`` at t = 0, ``duration`` seconds), then refines between the last stable gain
    and the first that was not. With the ripple criterion a repeat is a
    :func:`~.step.gain_search` with its own noise seed (:func:`~handson_lab.measure.classify_run`:
    diverged, saturated, or a voltage ripple above ``chatter_rms`` = 1 V RMS); with the
    oscillation criterion the repeats run side by side, one batch for all their ladders and one
    for all their refinements, each trial with its own noise. The chatter gain is the median
    over the repeats.

    Parameters
    ----------
    robot : Robot
        With the handle clamped (:class:`~handson_lab.robot.Clamped`); its ``params.kf`` is the
        pivot, and the robot's force estimate uses that stiffness.
    kp_grid : array_like
        Proportional gains to try (> 0), in V per unit of the reading (V/N for force).
    ki_ratio : float
        ki/kp in 1/s (>= 0; 0 is a P loop).
    measure : str
        ``"force"`` (N, default), ``"torque"`` (N*m) or ``"deflection"`` (rad: with the handle
        clamped, a position loop on the pulley's angle, gain in V/rad of that angle).
    reference : float or sequence of float
        The step, in the reading's unit: one for all repeats, or one per seed (set-points
        spread over the sensor's steps, where the noise-driven limit depends on them).
    duration : float
        Seconds per trial.
    refine : int
        Gains added, per repeat, between the last stable gain and the limit.
    seeds : sequence of int
        Sensor-noise seeds, one per repeat (with the oscillation criterion, the one batch's
        noise is seeded by all of them together).
    criterion : {"ripple", "oscillation"}
        ``"ripple"`` (default): :func:`~handson_lab.measure.classify_run` on the voltage.
        ``"oscillation"`` (the lab's protocol): :func:`oscillation_verdicts` on the flexure's
        true force, judged against one step of its sensor (:func:`sensor_quantum`) and logged
        at the force loop's rate (1 kHz with the chain's hold); the trials must then be at
        least :func:`oscillation_duration` long.
    **classify_kw :
        Passed to :func:`~handson_lab.measure.classify_run` (``chatter_rms``, ``window``, ...),
        or with ``criterion="oscillation"`` to :func:`oscillation_verdicts` (``signals``,
        ``quanta``, ``window``, ...).

    Returns
    -------
    ChatterGain

    Raises
    ------
    ValueError
        If the handle is not clamped, or if for some repeat the grid does not bracket the limit.

    See Also
    --------
    force_loop_critical_gain : the limit of the same loop's linear part.
    noise_chatter_gain : the chatter gain the reading's noise predicts.
    handson_lab.experiments.pd_chatter_gain : Module 1's search on a PD position loop.
    """
    ki_ratio = _checked(robot, ki_ratio, measure)
    seeds = tuple(seeds)
    if not seeds or not all(isinstance(s, (int, np.integer)) for s in seeds):
        raise ValueError(f"seeds must be a non-empty sequence of integers, got {seeds!r}")
    refs = np.atleast_1d(np.asarray(reference, dtype=float))
    if refs.ndim != 1 or refs.size not in (1, len(seeds)):
        raise ValueError(f"reference must be a number or one per seed ({len(seeds)}), "
                         f"got {reference!r}")
    if not np.all(np.isfinite(refs) & (refs != 0)):
        raise ValueError(f"reference must be nonzero and finite, got {reference!r}")
    refs = tuple(float(x) for x in np.broadcast_to(refs, (len(seeds),)))


    def make(k):
        return PI(k, ki_ratio * k, measure)

    if _criterion(criterion) == "oscillation":
        _check_duration(robot, duration, classify_kw)
        seed = int(np.random.SeedSequence([int(s) for s in seeds]).generate_state(1)[0])
        found = _oscillation_searches(robot, make, kp_grid, refs, duration=duration,
                                      refine=refine, seed=seed, **classify_kw)
    else:
        found = [gain_search(robot, make, kp_grid, reference=ref, duration=duration,
                             refine=refine, seed=int(s), **classify_kw)
                 for s, ref in zip(seeds, refs)]
    for s, gl in zip(seeds, found):
        if not math.isfinite(gl.limit):
            raise ValueError(f"no gain up to {gl.gains[-1]:.4g} chattered (seed {s}); "
                             "extend kp_grid upwards")
        if not math.isfinite(gl.last_stable):
            raise ValueError(f"the smallest gain {gl.gains[0]:.4g} already chatters "
                             f"(seed {s}: {gl.verdicts[0].detail}); extend kp_grid downwards")
    per_seed, p = np.array([gl.limit for gl in found]), robot.params
    return ChatterGain(float(np.median(per_seed)),
                       float(np.median([gl.last_stable for gl in found])), per_seed, found,
                       seeds, ki_ratio, measure, refs, float(p.kf), float(p.Lh),
                       float(p.Km), float(p.R))


#: Modules 2 and 3's chatter experiment on the clamped handle, shared so that both notebooks run
#: exactly the same one: the force step (N; Module 6's smallest amplitude, device-facts.md), the
#: PI's Ki/Kp (1/s, the lab force gains') and the ladder of proportional gains tried (V/N, 0.15
#: decades apart, past the compliant pivot's limit on the robot as built and the plain robot's
#: noise-driven one).
LAB_FORCE_STEP = 1.0
LAB_FORCE_KI_RATIO = LAB_FORCE_GAINS["ki"] / LAB_FORCE_GAINS["kp"]
LAB_CHATTER_GAINS = tuple(np.geomspace(1.0, 300.0, 18))


def staggered_set_points(robot: Robot, step: float = LAB_FORCE_STEP, repeats: int = 5
                         ) -> np.ndarray:
    """``repeats`` force set-points (N) from ``step`` upwards, 1/``repeats`` of one step of the
    robot's force sensor apart (:func:`sensor_quantum`: a Hall count as built).

    The virtual sensor's zero sits on a step, so a round force lands on one, and the ripple
    criterion's noise-driven chatter gain depends on where between two steps the reading sits
    (a real sensor's offset puts it anywhere): spreading the repeats over a step averages that.
    """
    if not (isinstance(repeats, (int, np.integer)) and repeats >= 1):
        raise ValueError(f"repeats must be a positive integer, got {repeats!r}")
    return positive(step, "step") + sensor_quantum(robot) * np.arange(repeats) / repeats


def lab_force_chatter_gain(robot: Robot, set_points, *, kp_grid=LAB_CHATTER_GAINS,
                           **kwargs) -> ChatterGain:
    """The lab's chatter experiment (Modules 2 and 3): :func:`force_chatter_gain` with the lab's
    PI ratio, one repeat per set-point (from :func:`staggered_set_points`), judged by the
    oscillation criterion on trials of :func:`oscillation_duration`. ``kwargs`` change any of
    it (``criterion="ripple", duration=LAB_CHATTER_DURATION``: the ripple criterion's protocol).
    """
    set_points = finite_array(set_points, "set_points")
    kwargs.setdefault("criterion", "oscillation")
    if kwargs["criterion"] == "oscillation" and "duration" not in kwargs:
        kwargs["duration"] = oscillation_duration(
            robot, **{k: kwargs[k] for k in ("window", "windows") if k in kwargs})
    return force_chatter_gain(robot, np.asarray(kp_grid, dtype=float), LAB_FORCE_KI_RATIO,
                              reference=set_points, seeds=range(set_points.size), **kwargs)


def _hold_samples(robot: Robot) -> int:
    """Samples per hold of the force reading (1 without the signal chain's 1 kHz hold)."""
    hold = getattr(_chain_of(robot), "hold", 0.0)
    return max(1, int(round(hold / robot.sample_time))) if hold else 1


def _flexure_loop_matrix(robot: Robot, kp: float, ki_ratio: float, measure: str) -> np.ndarray:
    """Transition matrix of the linear sampled-data PI loop on the flexure reading, over one
    hold period of the reading (one sample without the signal chain's hold).

    State ``[x, I, u_prev, f, h]``: the plant's (ZOH-exact), the error's integrator (if
    ``ki_ratio > 0``), the voltage computed a sample earlier (with the computation delay), the
    force filter's output ``f`` (b/(z - a) on the reading) and the reading ``h`` the hold keeps.
    With the hold, the product over one period: the sample that takes a new reading, then those
    that reuse it.
    """
    plant = robot.plant
    Ad, Bd = robot.discrete
    ts = robot.sample_time
    c = flexure_scale(robot.params, measure) * plant.c_deflection   # reading = c @ x
    b = Bd[:, 0]                                                        # volts in
    chain = _chain_of(robot)
    filt = chain is not None and bool(chain.force_filter)
    n_hold = _hold_samples(robot)
    nx = Ad.shape[0]
    ni = 1 if ki_ratio > 0 else 0
    delay = robot.nonideal.computation_delay
    iI, iu = nx, nx + ni
    i_f = iu + (1 if delay else 0)
    i_h = i_f + (1 if filt else 0)
    n = i_h + (1 if n_hold > 1 else 0)
    src = np.zeros(n)                     # the reading a new sample takes: f, or c @ x
    src[i_f if filt else slice(nx)] = 1.0 if filt else c

    def step(v: np.ndarray) -> np.ndarray:
        """One sample with the loop reading ``v @ z``."""
        u = -kp * v                       # u = kp*(0 - reading) + ki*I
        if ni:
            u[iI] += ki_ratio * kp
        M = np.zeros((n, n))
        M[:nx, :nx] = Ad
        if delay:
            M[:nx, iu] += b
            M[iu, :] = u
        else:
            M[:nx, :] += np.outer(b, u)
        if ni:
            M[iI, :] -= ts * v            # I[k+1] = I[k] + ts*(0 - reading)
            M[iI, iI] += 1.0
        if filt:
            fa, fb = robot.velocity_filter()          # the same b/(z - a) at this sample time
            M[i_f, i_f] = fa
            M[i_f, :nx] += fb * c
        if n_hold > 1:
            M[i_h, :] = v                 # the reading held for the next sample
        return M

    if n_hold == 1:
        return step(src)
    keep = np.zeros(n)
    keep[i_h] = 1.0
    return np.linalg.matrix_power(step(keep), n_hold - 1) @ step(src)


def force_loop_critical_gain(robot: Robot, ki_ratio: float = 10.0, *, measure: str = "force",
                             gain_range: tuple[float, float] = (1e-3, 1e9)) -> CriticalGain:
    """The linear sampled-data prediction of the force loop's stability limit, handle clamped.

    The loop of :func:`force_chatter_gain` without its nonlinear parts (saturation,
    quantization, noise, friction): the linear plant discretized exactly for the amplifier's
    zero-order hold, the PI's forward-Euler integrator, the one-sample computation delay if the
    robot has it; the drive's mode and the inductance as ``robot.nonideal`` says. With the
    signal chain (:class:`~handson_lab.robot.SignalChain`) its linear parts are in the loop too:
    the force filter 0.004988/(z - 0.995) on the reading and the 1 kHz hold (the loop is then
    periodic: its transition matrix is taken over one hold period); dead zone, counts and
    auto-zero are not linear and left out. The limit is the smallest gain at which an
    eigenvalue of that matrix reaches the unit circle (a log grid over ``gain_range``, then
    solved to 1e-9).

    Returns
    -------
    handson_lab.analysis.CriticalGain
        ``gain`` in V per unit of the reading (V/N for force; ``inf`` if stable over the range);
        ``omega`` (rad/s) of the oscillation that then grows: the critical eigenvalue's angle
        over the sample time, or over the hold period (then up to multiples of 2*pi/hold).

    See Also
    --------
    handson_lab.analysis.critical_gain : the same for a python-control loop (a z-plane root
        locus); Module 2 checks the two agree.
    """
    import scipy.optimize

    ki_ratio = _checked(robot, ki_ratio, measure)
    lo, hi = (positive(g, "gain_range") for g in gain_range)
    if not lo < hi:
        raise ValueError(f"gain_range must be (low, high) with low < high, got {gain_range!r}")

    def excess(k):
        return float(np.max(np.abs(np.linalg.eigvals(
            _flexure_loop_matrix(robot, k, ki_ratio, measure))))) - 1.0

    grid = np.geomspace(lo, hi, 241)
    ex = np.array([excess(k) for k in grid])
    if ex[0] >= 0:
        raise ValueError(f"the loop is already unstable at the lowest gain {lo:g}; "
                         "lower gain_range")
    bad = np.flatnonzero(ex >= 0)
    if bad.size == 0:
        return CriticalGain(math.inf, math.nan)
    k = int(bad[0])
    gain = scipy.optimize.brentq(excess, grid[k - 1], grid[k], xtol=1e-12, rtol=1e-9)
    ev = np.linalg.eigvals(_flexure_loop_matrix(robot, gain * (1 + 1e-9), ki_ratio, measure))
    z = ev[np.argmax(np.abs(ev))]
    return CriticalGain(float(gain),
                        float(abs(np.angle(z)) / (robot.sample_time * _hold_samples(robot))))


def noise_chatter_gain(robot: Robot, *, measure: str = "force", chatter_rms: float = 1.0
                       ) -> float:
    """The gain at which the flexure reading's noise alone makes ``chatter_rms`` of ripple.

    Far below its dynamic limit the loop passes the reading's noise through kp to the
    amplifier: ripple ~ kp * sigma, an estimate of the ripple criterion's chatter gain. The
    noise is the Hall sensor's (``sigma_defl``, rad) plus its step q (``q_defl``, or an ADC count
    as built: :func:`sensor_quantum`), whose rounding the noise dithers into an error of
    variance q^2/12: sigma = scale * sqrt(sigma_defl^2 + q^2/12), scale = kf/Lh for force (each
    term if its non-ideality is on). With the chain's force filter b/(z - a) in the loop, white
    noise keeps b/sqrt(1 - a^2) of its RMS, and what is left is slow: kp*sigma then bounds the
    5 ms blocks' ripple from above.

    Returns
    -------
    float
        ``chatter_rms / sigma`` in V per unit of the reading (V/N for force); ``inf`` with
        neither noise nor quantization.
    """
    if not isinstance(robot, Robot):
        raise ValueError(f"robot must be a Robot, got {type(robot).__name__}")
    p = robot.params
    scale = flexure_scale(p, measure)
    q = sensor_quantum(robot) * p.Lh / p.kf                # rad of deflection per step
    var = (p.sigma_defl ** 2 if robot.nonideal.sensor_noise else 0.0) \
        + (q ** 2 / 12.0 if robot.nonideal.force_quantization else 0.0)
    if var == 0.0:
        return math.inf
    if getattr(_chain_of(robot), "force_filter", False):   # the same b/(z - a), this ts
        var *= robot.velocity_filter()[1] ** 2 / (1.0 - robot.velocity_filter()[0] ** 2)
    return positive(chatter_rms, "chatter_rms") / (scale * math.sqrt(var))


@dataclass
class RippleScan:
    """The chatter criterion's number along a list of gains (see :func:`ripple_scan`).

    Attributes
    ----------
    gains : ndarray
        The gains, ascending (V per unit of the reading).
    ripple : ndarray
        Voltage ripple over the final window, V RMS (:func:`~handson_lab.measure.voltage_ripple`);
        ``nan`` for a trial that diverged (its log holds still after it stopped).
    verdicts : list of RunVerdict
        The verdict per gain (:func:`~handson_lab.measure.classify_run`'s or an oscillation's).
    reading_scale : float
        The reading per radian of the flexure's deflection (:func:`~handson_lab.robot.
        flexure_scale`: kf/Lh for force), so that ``deflection_gains`` compares pivots.
    """

    gains: np.ndarray
    ripple: np.ndarray
    verdicts: list[RunVerdict]
    reading_scale: float = 1.0

    @property
    def statuses(self) -> list[str]:
        """The verdicts' status words."""
        return [v.status for v in self.verdicts]

    @property
    def deflection_gains(self) -> np.ndarray:
        """The gains as volts per radian of the flexure's deflection (gain * reading_scale)."""
        return self.gains * self.reading_scale

    def plot(self, label: str = "ripple", **kwargs):
        """:func:`handson_lab.plots.ripple_plot` of this scan alone (``kwargs`` go to it)."""
        from ..plots import ripple_plot

        return ripple_plot({label: self}, **kwargs)


def ripple_scan(robot: Robot, gains, ki_ratio: float = 10.0, *, measure: str = "force",
                reference: float = 1.0, duration: float = 0.4, seed: int | None = 0,
                window: float = 0.1, block: float = 0.005, criterion: str = "ripple",
                **classify_kw) -> RippleScan:
    """Run the loop of :func:`force_chatter_gain` once per gain (one batch) and measure the
    voltage ripple that its chatter verdict judges: the curve behind the chatter gain.

    Parameters are :func:`force_chatter_gain`'s (one ``seed``), and the ripple's ``window`` and
    ``block``. With ``criterion="oscillation"`` the verdicts are :func:`oscillation_verdicts`'
    (``classify_kw`` go to it); the ripple is still measured.
    """
    ki_ratio = _checked(robot, ki_ratio, measure)
    g = np.sort(finite_array(gains, "gains"))
    if g.size == 0 or np.any(g <= 0):
        raise ValueError("gains must be positive numbers")
    if _criterion(criterion) == "oscillation":
        _check_duration(robot, duration, classify_kw)
    tr = simulate(robot, PI(g, ki_ratio * g, measure), float(reference), duration, seed=seed)
    ripple = voltage_ripple(tr.t, tr.voltage, window=window, block=block)
    ripple = np.where(tr.diverged, np.nan, ripple)
    if criterion == "oscillation":
        verdicts = oscillation_verdicts(robot, tr, **classify_kw)
    else:
        verdicts = classify_trials(tr.t, tr.command, tr.voltage, tr.diverged_at,
                                   v_max=robot.params.v_max, window=window, block=block,
                                   **classify_kw)
    return RippleScan(g, ripple, verdicts, flexure_scale(robot.params, measure))


#: Seconds per trial of :func:`force_chatter_gain` (the ripple criterion's; the lab's protocol
#: judges oscillation on trials of :func:`oscillation_duration`).
LAB_CHATTER_DURATION = defaults(force_chatter_gain, "duration")["duration"]


def _oscillation_searches(robot: Robot, make_controller, gains, refs, *, duration: float,
                          refine: int, seed: int, **criterion) -> list[GainSearch]:
    """One :class:`~.step.GainSearch` per set-point of ``refs``, judged by
    :func:`oscillation_verdicts`: one batch runs every repeat's ladder, one every repeat's
    refinement, each trial at its repeat's set-point, logged at the force loop's rate."""
    g = np.sort(finite_array(gains, "gains"))
    if g.size == 0 or np.any(g <= 0) or not (isinstance(refine, (int, np.integer))
                                             and refine >= 0):
        raise ValueError(f"gains must be positive numbers and refine an integer >= 0, got "
                         f"{gains!r} and {refine!r}")
    samples = int(round(duration / robot.sample_time))

    def run(ladders):                     # each ladder's verdicts, all in one batch
        sizes = [x.size for x in ladders]
        if not sum(sizes):
            return [[] for _ in ladders]
        kp = np.concatenate(ladders)
        ref = np.broadcast_to(np.repeat(refs, sizes), (samples, kp.size))
        v = oscillation_verdicts(robot, simulate(robot, make_controller(kp), ref, duration,
                                                 seed=seed, log_every=_hold_samples(robot)),
                                 **criterion)
        return [v[e - n:e] for n, e in zip(sizes, np.cumsum(sizes))]

    first = run([g] * len(refs))
    extra = []
    for v in first:
        limit, last = _limit_of(g, v)
        ok = refine and math.isfinite(limit) and math.isfinite(last)
        extra.append(np.geomspace(last, limit, refine + 2)[1:-1] if ok else np.empty(0))
    out = []
    for v, gr, vr in zip(first, extra, run(extra)):
        gs, vs = np.concatenate([g, gr]), v + vr
        order = np.argsort(gs, kind="stable")
        gs, vs = gs[order], [vs[k] for k in order]
        out.append(GainSearch(gs, vs, *_limit_of(gs, vs)))
    return out
