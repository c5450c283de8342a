"""The force loop on the clamped handle (Modules 2 and 3): where contact chatters, and why.

Three numbers for one loop, a PI on the flexure's reading driving the motor voltage with the
handle clamped, each computed independently of the others:

- the **chatter gain**, by experiment on the virtual robot (:func:`force_chatter_gain`, and the
  lab's protocol :func:`lab_force_chatter_gain`): the gain from which the verdict says "not
  stable";
- the **critical gain** of the loop's linear part (:func:`force_loop_critical_gain`): where an
  eigenvalue of the sampled-data loop reaches the unit circle;
- the **noise estimate** of the chatter gain (:func:`noise_chatter_gain`): where the reading's
  noise alone, passed through the gain, makes the criterion's ripple.

:func:`ripple_scan` measures the ripple along a list of gains: the curve behind the chatter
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
from .step import GainSearch, gain_search

__all__ = ["ChatterGain", "force_chatter_gain", "LAB_FORCE_STEP", "LAB_FORCE_KI_RATIO",
           "LAB_CHATTER_GAINS", "LAB_CHATTER_DURATION", "staggered_set_points",
           "lab_force_chatter_gain", "force_loop_critical_gain", "noise_chatter_gain",
           "RippleScan", "ripple_scan"]


def _check_clamped(robot) -> None:
    if not isinstance(robot, Robot):
        raise ValueError(f"robot must be a Robot, got {type(robot).__name__}")
    if not isinstance(robot.environment, Clamped):
        raise ValueError("the force-loop chatter search runs with the handle clamped "
                         f"(Robot(environment=Clamped())), got {robot.environment!r}")


def _ki_ratio(ki_ratio) -> float:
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
        The step each repeat's trials took (in the reading's unit), one per seed.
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

        One volt gives at most Km/R of motor torque (the stall torque; the back-EMF is part of
        the plant), and a force error of 1 N at the handle is a torque error of Lh at the
        pivot: K [N*m/(N*m)] = K [V/N] * (Km/R) / Lh, the unit of the pre-lab's limits.
        """
        if self.measure != "force":
            raise ValueError("torque_gain converts a force-loop gain (measure='force')")
        g = self.gain if gain is None else float(gain)
        return g * self.Km / (self.R * self.Lh)


def force_chatter_gain(robot: Robot, kp_grid, ki_ratio: float = 10.0, *,
                       measure: str = "force", reference: float | Sequence[float] = 1.0,
                       duration: float = 0.4,
                       refine: int = 12, seeds: Sequence[int] = (0,),
                       **classify_kw) -> ChatterGain:
    """Find, by experiment, the force-loop gain at which contact chatters (handle clamped).

    The lab's explicit force controller is a PI on the flexure's force estimate driving the
    motor voltage, ``V = kp*(F_ref - F) + ki*integral(F_ref - F)`` with ``ki = ki_ratio*kp``.
    For each repeat (one seed of the sensor noise each), :func:`~.step.gain_search` runs every
    gain of ``kp_grid`` as one trial of a batch (a step of the reference to ``reference`` at
    t = 0, ``duration`` seconds, judged by :func:`~handson_lab.measure.classify_run`: diverged,
    saturated, or a voltage ripple above ``chatter_rms`` = 1 V RMS), then refines between the
    last stable gain and the first that was not. The chatter gain is the median over the
    repeats.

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
        clamped the flexure's deflection is the pulley's angle, so this is a position loop on
        the link angle, gain in V/rad of pulley angle).
    reference : float or sequence of float
        The step, in the reading's unit: one for all repeats, or one per seed (to spread the
        set-point over the sensor's resolution steps, where the noise-driven limit depends on
        it).
    duration : float
        Seconds per trial.
    refine : int
        Gains added, per repeat, between the last stable gain and the limit.
    seeds : sequence of int
        Sensor-noise seeds, one per repeat.
    **classify_kw :
        Passed to :func:`~handson_lab.measure.classify_run` (``chatter_rms``, ``window``, ...).

    Returns
    -------
    ChatterGain

    Raises
    ------
    ValueError
        If the robot's handle is not clamped, or if, for some seed, the smallest gain already
        chatters or no gain of the grid does (the grid does not bracket the limit).

    See Also
    --------
    force_loop_critical_gain : the limit of the same loop's linear part.
    noise_chatter_gain : the chatter gain the reading's noise predicts.
    handson_lab.experiments.pd_chatter_gain : Module 1's search on a PD position loop.
    """
    _check_clamped(robot)
    ki_ratio = _ki_ratio(ki_ratio)
    flexure_scale(robot.params, measure)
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

    searches = []
    for s, ref in zip(seeds, refs):
        gl = gain_search(robot, make, kp_grid, reference=ref, duration=duration,
                         refine=refine, seed=int(s), **classify_kw)
        if not math.isfinite(gl.limit):
            raise ValueError(f"no gain up to {gl.gains[-1]:.4g} chattered (seed {s}); "
                             "extend kp_grid upwards")
        if not math.isfinite(gl.last_stable):
            raise ValueError(f"the smallest gain {gl.gains[0]:.4g} already chatters "
                             f"(seed {s}: {gl.verdicts[0].detail}); extend kp_grid downwards")
        searches.append(gl)
    per_seed = np.array([gl.limit for gl in searches])
    last = np.array([gl.last_stable for gl in searches])
    p = robot.params
    return ChatterGain(float(np.median(per_seed)), float(np.median(last)), per_seed, searches,
                       seeds, ki_ratio, measure, refs, float(p.kf), float(p.Lh),
                       float(p.Km), float(p.R))


#: Modules 2 and 3's chatter experiment on the clamped handle, shared so that both notebooks run
#: exactly the same one: the force step (N; Module 6's smallest amplitude, device-facts.md), the
#: PI's Ki/Kp (1/s, the lab force gains') and the ladder of proportional gains tried (V/N).
LAB_FORCE_STEP = 1.0
LAB_FORCE_KI_RATIO = LAB_FORCE_GAINS["ki"] / LAB_FORCE_GAINS["kp"]
LAB_CHATTER_GAINS = tuple(np.geomspace(1.0, 3000.0, 25))


def staggered_set_points(robot: Robot, step: float = LAB_FORCE_STEP, repeats: int = 5
                         ) -> np.ndarray:
    """``repeats`` force set-points (N) from ``step`` upwards, 1/``repeats`` of one step of the
    robot's force reading apart.

    The virtual sensor's zero sits exactly on a quantization step, so a round force lands on one
    and the noise-driven chatter gain depends on where between two steps the reading sits; a
    real sensor's offset puts it anywhere. Spreading the repeats over one step averages that out.
    """
    if not (isinstance(repeats, (int, np.integer)) and repeats >= 1):
        raise ValueError(f"repeats must be a positive integer, got {repeats!r}")
    return positive(step, "step") + robot.force_step * np.arange(repeats) / repeats


def lab_force_chatter_gain(robot: Robot, set_points, *, kp_grid=LAB_CHATTER_GAINS,
                           **kwargs) -> ChatterGain:
    """The lab's chatter experiment: :func:`force_chatter_gain` with the lab's PI ratio, one
    repeat per set-point (from :func:`staggered_set_points`), each with its own noise seed."""
    set_points = finite_array(set_points, "set_points")
    return force_chatter_gain(robot, np.asarray(kp_grid, dtype=float), LAB_FORCE_KI_RATIO,
                              reference=set_points, seeds=range(set_points.size), **kwargs)


def _flexure_loop_matrix(robot: Robot, kp: float, ki_ratio: float, measure: str) -> np.ndarray:
    """Closed-loop transition matrix of the linear sampled-data PI loop on the flexure reading.

    State ``[x, I, u_prev]``: the plant's state (ZOH-exact discretization), the integrator of
    the error (only if ``ki_ratio > 0``) and, with the computation delay on, the voltage
    computed one sample earlier.
    """
    plant = robot.plant
    Ad, Bd = robot.discrete
    ts = robot.sample_time
    c = flexure_scale(robot.params, measure) * plant.c_deflection   # reading = c @ x
    b = Bd[:, 0]                                                        # volts in
    nx = Ad.shape[0]
    ni = 1 if ki_ratio > 0 else 0
    delay = robot.nonideal.computation_delay
    n = nx + ni + (1 if delay else 0)
    u = np.zeros(n)                       # u = kp*(0 - c x) + ki*I
    u[:nx] = -kp * c
    if ni:
        u[nx] = ki_ratio * kp
    M = np.zeros((n, n))
    M[:nx, :nx] = Ad
    if delay:
        M[:nx, n - 1] = b
        M[n - 1, :] = u
    else:
        M[:nx, :] += np.outer(b, u)
    if ni:
        M[nx, :nx] -= ts * c              # I[k+1] = I[k] + ts*(0 - c x)
        M[nx, nx] += 1.0
    return M


def force_loop_critical_gain(robot: Robot, ki_ratio: float = 10.0, *, measure: str = "force",
                             gain_range: tuple[float, float] = (1e-3, 1e9)) -> CriticalGain:
    """The linear sampled-data prediction of the force loop's stability limit, handle clamped.

    The loop of :func:`force_chatter_gain` with its nonlinear parts left out (saturation,
    quantization, noise, friction): the robot's linear plant discretized exactly for the
    amplifier's zero-order hold, the PI's forward-Euler integrator and, if the robot has it,
    the one-sample computation delay. Whether the drive train's mode and the inductance are
    modelled follows ``robot.nonideal`` (as in the simulation). The limit is the smallest
    proportional gain at which an eigenvalue of the closed loop's transition matrix reaches
    the unit circle (scanned on a log grid over ``gain_range``, then solved to 1e-9).

    Returns
    -------
    handson_lab.analysis.CriticalGain
        ``gain`` in V per unit of the reading (V/N for force; ``inf`` if stable over the whole
        range); ``omega`` the frequency (rad/s) of the oscillation that then grows (the angle
        of the critical eigenvalue over the sample time).

    See Also
    --------
    handson_lab.analysis.critical_gain : the same for a python-control loop (a z-plane root
        locus); Module 2 checks the two agree.
    """
    import scipy.optimize

    _check_clamped(robot)
    ki_ratio = _ki_ratio(ki_ratio)
    flexure_scale(robot.params, measure)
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
                                      float(abs(np.angle(z)) / robot.sample_time))


def noise_chatter_gain(robot: Robot, *, measure: str = "force", chatter_rms: float = 1.0
                       ) -> float:
    """The gain at which the flexure reading's noise alone makes ``chatter_rms`` of ripple.

    Far below its dynamic limit the loop hardly reacts at the noise's frequencies, so the
    proportional gain passes the reading's sample-to-sample noise straight to the amplifier:
    ripple ~ kp * sigma: an estimate of the chatter gain from the noise alone. The reading's
    noise is the Hall sensor's (``sigma_defl``, rad) plus
    its resolution ``q_defl``, whose rounding error the noise dithers into a nearly uniform
    error of variance q^2/12: sigma = scale * sqrt(sigma_defl^2 + q_defl^2/12), scale = kf/Lh
    for a force reading. Each term counts only if its non-ideality is switched on.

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
    var = 0.0
    if robot.nonideal.sensor_noise:
        var += p.sigma_defl ** 2
    if robot.nonideal.force_quantization:
        var += p.q_defl ** 2 / 12.0
    if var == 0.0:
        return math.inf
    return positive(chatter_rms, "chatter_rms") / (scale * math.sqrt(var))


@dataclass
class RippleScan:
    """The chatter criterion's number along a list of gains (see :func:`ripple_scan`).

    Attributes
    ----------
    gains : ndarray
        The gains, ascending (V per unit of the reading).
    ripple : ndarray
        Voltage ripple over the final window, V RMS
        (:func:`~handson_lab.measure.voltage_ripple`); ``nan`` for a
        trial that diverged (its log holds still after it stopped).
    verdicts : list of RunVerdict
        :func:`~handson_lab.measure.classify_run`'s verdict per gain.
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
        """The ripple against the gain, against the chatter criterion:
        :func:`handson_lab.plots.ripple_plot` of this scan alone (``kwargs`` go to it)."""
        from ..plots import ripple_plot

        return ripple_plot({label: self}, **kwargs)


def ripple_scan(robot: Robot, gains, ki_ratio: float = 10.0, *, measure: str = "force",
                reference: float = 1.0, duration: float = 0.4, seed: int | None = 0,
                window: float = 0.1, block: float = 0.005, **classify_kw) -> RippleScan:
    """Run the loop of :func:`force_chatter_gain` once per gain (one batch) and measure the
    voltage ripple that its chatter verdict judges: the curve behind the chatter gain.

    Parameters are those of :func:`force_chatter_gain` (one ``seed``), plus
    :func:`~handson_lab.measure.classify_run`'s ``window`` and ``block``.
    """
    _check_clamped(robot)
    ki_ratio = _ki_ratio(ki_ratio)
    flexure_scale(robot.params, measure)
    g = np.sort(finite_array(gains, "gains"))
    if g.size == 0 or np.any(g <= 0):
        raise ValueError("gains must be positive numbers")
    tr = simulate(robot, PI(g, ki_ratio * g, measure), float(reference), duration, seed=seed)
    ripple = voltage_ripple(tr.t, tr.voltage, window=window, block=block)
    ripple = np.where(tr.diverged, np.nan, ripple)
    verdicts = classify_trials(tr.t, tr.command, tr.voltage, tr.diverged_at,
                               v_max=robot.params.v_max, window=window, block=block,
                               **classify_kw)
    return RippleScan(g, ripple, verdicts, flexure_scale(robot.params, measure))


#: Seconds per trial of :func:`force_chatter_gain` and so of :func:`lab_force_chatter_gain`.
LAB_CHATTER_DURATION = defaults(force_chatter_gain, "duration")["duration"]
