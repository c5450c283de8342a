"""Step tests of the virtual robot, and the searches for the gain where a loop stops being stable.

A step test (:func:`step_test`) runs one trial per gain of a batch and reads each response with
:func:`handson_lab.measure.response_metrics` and a verdict: by default the voltage-ripple
criterion :func:`handson_lab.measure.classify_run`, with ``criterion="oscillation"`` the
oscillation of a physical output (:func:`handson_lab.measure.oscillation_verdict`). A gain
search (:func:`gain_search`) runs a list of gains and reports where the verdict first says "not
stable"; Module 1's lab 2 uses it on a PD position loop (:func:`pd_chatter_gain`), Modules 2
and 3 on a force loop (:mod:`handson_lab.experiments.force`). The oscillation criterion on the
virtual robot is here too, for all of them: the step of the sensor a signal is judged against
(:func:`sensor_quantum`), how long a trial must be (:func:`oscillation_duration`), and a
trace's verdicts (:func:`oscillation_verdicts`).

Module 1's protocol lives here once, for notebook 01 and for what Module 6 compares with
(:func:`handson_lab.experiments.module1_bandwidths`): lab 1's gain grid
(:data:`LAB_PD_KP_GRID` x :data:`LAB_PD_KD_GRID`) and its tuning rule
(:meth:`StepResult.fastest_settling`), lab 2's ladder (:data:`LAB_PD_GAINS`), and the verdict
both judge by (:data:`LAB_PD_VERDICT`: the motor angle oscillating, against one encoder count).

>>> from handson_lab.controllers import PD
>>> from handson_lab.robot import Free, Robot
>>> result = step_test(Robot(environment=Free()), PD(0.5, 0.03), 6.283, duration=0.5)
>>> result.verdicts[0].status, round(result.metrics[0].overshoot, 1)
('stable', 0.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Callable, Sequence

import numpy as np

from .._args import finite_array, positive
from ..measure.step import StepMetrics, response_metrics
from ..measure.verdict import (OSCILLATION_CRITERION, OscillationVerdict, RunVerdict,
                               classify_trials, trace_oscillations)
from ..robot.chain import HALL_COUNT
from ..robot.engine import simulate
from ..robot.signals import Trace
from ..robot.virtual import Robot

__all__ = ["StepResult", "step_test", "GainSearch", "gain_search", "pd_chatter_gain",
           "LAB_PD_GAINS", "LAB_PD_STEP", "LAB_PD_DURATION", "LAB_PD_KP_GRID", "LAB_PD_KD_GRID",
           "LAB_PD_VERDICT", "CRITERIA", "sensor_quantum", "oscillation_duration",
           "oscillation_verdicts"]


@dataclass
class StepResult:
    """A step test on the virtual robot: the trace, and per trial the metrics and verdict.

    Attributes
    ----------
    trace : Trace
        What the run logged (one row per trial).
    signal : str
        The logged signal read as the response.
    metrics : list of StepMetrics
        Per trial (:func:`handson_lab.measure.response_metrics`).
    verdicts : list of RunVerdict
        Per trial (:func:`handson_lab.measure.classify_run`, or with ``criterion="oscillation"``
        an :class:`~handson_lab.measure.OscillationVerdict`).
    v_max : float
        The robot's supply limit (V), for the plot.
    """

    trace: Trace
    signal: str
    metrics: list[StepMetrics]
    verdicts: list[RunVerdict]
    v_max: float = 24.0

    @property
    def t(self) -> np.ndarray:
        """Time (s)."""
        return self.trace.t

    @property
    def y(self) -> np.ndarray:
        """The response, shape (trials, samples)."""
        return self.trace.signal(self.signal)

    @property
    def target(self) -> float:
        """The step's size (the reference after the step)."""
        return float(self.trace.reference[0, -1])

    def fastest_settling(self, overshoot: float) -> int:
        """Module 1's tuning rule: the trial with the fastest settling time (into the band of
        :func:`~handson_lab.measure.response_metrics`) among those whose verdict is stable and
        whose peak passes the target by at most ``overshoot`` (the response's unit; lab 1 allows
        one encoder count, the least overshoot the encoder can show).

        Raises
        ------
        ValueError
            If ``overshoot`` is negative, or no trial passes.
        """
        if not (math.isfinite(overshoot) and overshoot >= 0):
            raise ValueError(f"overshoot must be a number >= 0, got {overshoot!r}")
        target = self.target
        ok = [k for k, (m, v) in enumerate(zip(self.metrics, self.verdicts))
              if not v.unstable and math.copysign(1.0, target) * (m.peak - target) <= overshoot
              and math.isfinite(m.settling_time)]
        if not ok:
            raise ValueError(f"no trial is stable, overshoots by at most {overshoot:.4g} and "
                             "settles")
        return min(ok, key=lambda k: self.metrics[k].settling_time)

    def trial(self, k: int) -> "StepResult":
        """Trial ``k`` alone (for plotting one response of a batch)."""
        return StepResult(self.trace.trial(k), self.signal, [self.metrics[k]], [self.verdicts[k]],
                          self.v_max)

    def plot(self, label: str = "", *, trial: int = 0, ylabel: str | None = None):
        """One trial's response over its target and settling band, beside the voltage against
        the supply limit: a :class:`handson_lab.views.TraceView`, drawn once. Returns the
        figure."""
        from ..views import TraceView

        ylabel = ylabel or _YLABELS.get(self.signal, self.signal)
        return TraceView(ylabel=ylabel, v_max=self.v_max).update(self.trial(trial), label)


_SIGNAL_RESOLUTION = {"theta_a_meas": "encoder", "force_meas": "force"}
_YLABELS = {"theta_a_meas": "θa (rad, motor)", "force_meas": "force reading (N)",
            "velocity_meas": "velocity (rad/s, gear output)"}


def _resolution(robot: Robot, signal: str) -> float:
    kind = _SIGNAL_RESOLUTION.get(signal)
    if kind == "encoder" and robot.nonideal.encoder_quantization:
        return robot.encoder_step
    if kind == "force" and robot.nonideal.force_quantization:
        return robot.force_step
    return 0.0


def step_test(robot: Robot, controller, step: float, *, duration: float = 1.0,
              signal: str = "theta_a_meas", t_step: float = 0.0, n: int | None = None,
              seed: int | None = 0, band: float = 0.02, criterion: str = "ripple",
              **classify_kw) -> StepResult:
    """Step the reference from 0 to ``step`` at ``t_step`` and read the response.

    Parameters
    ----------
    robot : Robot
    controller :
        A controller piece or function (see :func:`handson_lab.robot.simulate`). Array gains run
        one trial per gain.
    step : float
        Step size in the reference's unit (rad of the motor for a PD on ``theta_a``, N for a
        force loop, ...).
    duration : float
        Seconds simulated.
    signal : str
        Logged signal read as the response (default: the encoder angle the PD controls).
    t_step : float
        When the step happens (s).
    n : int, optional
        Number of trials if not implied by the gains.
    seed : int or None
        Sensor-noise seed.
    band : float
        Settling band (fraction of the step).
    criterion : {"ripple", "oscillation"}
        The verdict: ``"ripple"``, :func:`~handson_lab.measure.classify_run` on the voltage;
        ``"oscillation"``, :func:`~handson_lab.measure.oscillation_verdict` on a physical
        output against one step of its sensor (see :func:`_verdicts`).
    **classify_kw :
        Passed to that verdict: :func:`~handson_lab.measure.classify_run`'s (``window``,
        ``chatter_rms``, ...), or :func:`~handson_lab.experiments.oscillation_verdicts`'
        (``signals``, ``window``, ...).

    Returns
    -------
    StepResult

    See Also
    --------
    control.step_response : the step response of a linear model, which this measures on the
        robot instead (saturation, friction, quantization and all).
    """
    if not math.isfinite(step) or step == 0:
        raise ValueError(f"step must be a nonzero finite number, got {step!r}")
    duration = positive(duration, "duration")
    _criterion(criterion)
    if not 0 <= t_step < duration:
        raise ValueError(f"t_step must be in [0, duration), got {t_step!r}")
    step_value = float(step)
    tr = simulate(robot, controller, lambda t: np.where(t >= t_step, step_value, 0.0),
                  duration, n=n, seed=seed)
    y = tr.signal(signal)
    res = _resolution(robot, signal)
    metrics = [response_metrics(tr.t, y[b], step_value, initial=0.0, t_step=t_step, band=band,
                                resolution=res) for b in range(tr.n_trials)]
    verdicts = _verdicts(robot, tr, criterion, signal, classify_kw)
    return StepResult(tr, signal, metrics, verdicts, robot.params.v_max)


#: The physical output behind a measured signal: what the oscillation verdict judges when a step
#: test or a search reads ``signal``.
_PHYSICAL = {"theta_a_meas": "theta_a", "force_meas": "force"}


def _verdicts(robot: Robot, trace: Trace, criterion: str, signal: str, kw: dict) -> list:
    """One verdict per trial: the voltage ripple (``"ripple"``) or the oscillation of a physical
    output (``"oscillation"``; by default the output behind ``signal``, the true motor angle for
    the encoder's ``theta_a_meas``, judged against its sensor's step)."""
    if _criterion(criterion) == "ripple":
        return classify_trials(trace.t, trace.command, trace.voltage, trace.diverged_at,
                               v_max=robot.params.v_max, **kw)
    kw = dict(kw)
    kw.setdefault("signals", (_PHYSICAL.get(signal, signal),))
    return oscillation_verdicts(robot, trace, **kw)


def _chain_of(robot: Robot):
    """The robot's signal chain, or None for a robot without one (or with none of it on)."""
    return robot.chain if getattr(getattr(robot, "chain", None), "active", False) else None


# -- the oscillation criterion on the virtual robot ------------------------------------------
#: The verdicts a step test or a gain search can run on: the voltage ripple
#: (:func:`~handson_lab.measure.classify_run`) or an oscillation of the physical output.
CRITERIA = ("ripple", "oscillation")

_ANGLES = {"theta_a": 1, "theta_a_meas": 1, "theta_p": 0, "theta_h": 0}


def _criterion(criterion) -> str:
    if criterion not in CRITERIA:
        raise ValueError(f"criterion must be one of {CRITERIA}, got {criterion!r}")
    return criterion


def sensor_quantum(robot: Robot, signal: str = "force") -> float:
    """One step of the sensor that reads ``signal``, in the signal's unit: the noise scale
    :func:`~handson_lab.measure.oscillation_verdict` judges a tone against.

    - ``"force"``, ``"force_meas"`` (N): one Hall ADC count, 85/4096 N, if the signal chain
      reads counts (``robot.chain.hall_counts``, as built: original-lab.md, "hall2Force"),
      times ``kf/count_stiffness`` on a pivot the count was not calibrated on;
      else the plain robot's step, the paper's 0.05 N (device-facts.md; ``Robot.force_step``);
    - ``"theta_a"``, ``"theta_a_meas"`` (rad, motor): one encoder count, 2*pi/64;
    - ``"theta_p"``, ``"theta_h"`` (rad, pulley side): that count over the total ratio N.

    Whether the quantization is switched on does not matter: this is the sensor's figure.
    """
    if not isinstance(robot, Robot):
        raise ValueError(f"robot must be a Robot, got {type(robot).__name__}")
    if signal in ("force", "force_meas"):
        chain = _chain_of(robot)
        if not getattr(chain, "hall_counts", False):
            return float(robot.force_step)
        # a count is a deflection: 85/4096 N on the pivot it was calibrated on
        return float(HALL_COUNT * robot.params.kf / (chain.count_stiffness or robot.params.kf))
    if signal in _ANGLES:
        return float(robot.encoder_step / (1.0 if _ANGLES[signal] else robot.N))
    raise ValueError(f"signal must be 'force', 'force_meas' or one of {tuple(_ANGLES)} (a "
                     f"physical output with a sensor step), got {signal!r}")


def oscillation_duration(robot: Robot, *, settle: float = 0.5, **criterion) -> float:
    """Seconds a trial needs for the oscillation criterion: the loop's enable time (0.2 s as
    built, ``robot.chain.enable_at``), ``settle`` s for the transient, then the
    ``windows * window`` seconds :func:`~handson_lab.measure.oscillation_verdict` judges
    (``criterion`` as its keywords; its defaults otherwise)."""
    c = {**OSCILLATION_CRITERION, **criterion}
    chain = _chain_of(robot)
    enable = float(chain.enable_at) if chain is not None else 0.0
    return enable + positive(settle, "settle") + positive(c["window"], "window") * c["windows"]


def _check_duration(robot: Robot, duration: float, criterion: dict) -> None:
    if not positive(duration, "duration") >= oscillation_duration(robot, settle=0.1, **criterion):
        raise ValueError(f"duration ({duration:g} s) is too short for the oscillation criterion; "
                         f"give at least oscillation_duration(robot) = "
                         f"{oscillation_duration(robot, **criterion):.3g} s")


def oscillation_verdicts(robot: Robot, trace, *, signals: Sequence[str] = ("force",),
                         **criterion) -> list[OscillationVerdict]:
    """:func:`~handson_lab.measure.oscillation_verdict` on a trace of ``robot``, one verdict
    per trial, each signal judged against its sensor's step (:func:`sensor_quantum`).

    With several ``signals`` (e.g. ``("force", "theta_a")``: the flexure's force and the motor's
    angle) a trial oscillates if one does; its verdict is the first unstable signal's, else the
    first signal's.
    """
    if not tuple(signals):
        raise ValueError("signals must name at least one physical output")
    per = [trace_oscillations(trace, sig, quantum=sensor_quantum(robot, sig), **criterion)
           for sig in signals]
    return [next((v for v in trial if v.unstable), trial[0]) for trial in zip(*per)]


@dataclass
class GainSearch:
    """Where, along a list of gains, the loop stops being stable (see :func:`gain_search`).

    Attributes
    ----------
    gains : ndarray
        The gains tried, ascending.
    verdicts : list of RunVerdict
        One per gain.
    limit : float
        The smallest gain that was not stable (``inf`` if all were stable).
    last_stable : float
        The largest gain below ``limit`` that was stable (``nan``-free: ``-inf`` if none).
    """

    gains: np.ndarray
    verdicts: list[RunVerdict]
    limit: float
    last_stable: float

    @property
    def statuses(self) -> list[str]:
        """The verdicts' status words, one per gain."""
        return [v.status for v in self.verdicts]

    def ties(self, other: "GainSearch") -> bool:
        """Whether the two searches cannot tell their limits apart: their brackets
        ``(last_stable, limit]`` overlap or touch."""
        return self.last_stable <= other.limit and other.last_stable <= self.limit


def gain_search(robot: Robot, make_controller: Callable[[np.ndarray], object], gains,
                *, reference: float = 1.0, duration: float = 0.5, refine: int = 0,
                seed: int | None = 0, criterion: str = "ripple", signal: str = "theta_a_meas",
                **classify_kw) -> GainSearch:
    """Find the gain where chatter or instability begins, by experiment.

    Every gain is run as one trial of a single batch: a step of the reference to ``reference``
    at t = 0, ``duration`` seconds long, judged by the ``criterion``: by default
    :func:`~handson_lab.measure.classify_run` (diverged, saturated over the final window, or
    voltage ripple above ``chatter_rms``); with ``"oscillation"``,
    :func:`~handson_lab.measure.oscillation_verdict` on the physical output behind ``signal``
    (diverged, or a sustained tone of it above its sensor's step).

    Parameters
    ----------
    robot : Robot
    make_controller : callable
        ``gains_array -> controller``; e.g. ``lambda k: PI(k, 10*k, "force")``.
    gains : array_like
        Gains to try (> 0); they are sorted.
    reference : float
        Step size.
    duration : float
        Seconds per trial.
    refine : int
        If > 0, run a second batch of ``refine`` gains spaced geometrically between the last
        stable gain and the limit, and report the refined pair.
    seed : int or None
        Sensor-noise seed.
    criterion : {"ripple", "oscillation"}
        As for :func:`step_test`.
    signal : str
        The measured signal whose physical output the oscillation criterion judges (the
        encoder's ``"theta_a_meas"``: the true motor angle; ``"force_meas"``: the flexure's
        force); unused by the ripple criterion.
    **classify_kw :
        Passed to the verdict, as for :func:`step_test`.

    Returns
    -------
    GainSearch

    See Also
    --------
    pd_chatter_gain : Module 1's search, on a PD position loop.
    handson_lab.experiments.force_chatter_gain : Modules 2 and 3's, on a force loop.
    handson_lab.analysis.critical_gain : the limit a linear model predicts.
    """
    g = np.sort(finite_array(gains, "gains"))
    if g.size == 0 or np.any(g <= 0):
        raise ValueError("gains must be positive numbers")
    if not (isinstance(refine, (int, np.integer)) and refine >= 0):
        raise ValueError(f"refine must be a non-negative integer, got {refine!r}")

    def run(gs):
        tr = simulate(robot, make_controller(gs), reference, duration, n=gs.size, seed=seed)
        if tr.n_trials != gs.size:
            raise ValueError("make_controller(gains) must use the gains array as its gain "
                             "(one trial per gain)")
        return _verdicts(robot, tr, criterion, signal, classify_kw)

    _criterion(criterion)
    verdicts = run(g)
    limit, last = _limit_of(g, verdicts)
    if refine and math.isfinite(limit) and math.isfinite(last):
        gr = np.geomspace(last, limit, refine + 2)[1:-1]
        vr = run(gr)
        g = np.concatenate([g, gr])
        verdicts = verdicts + vr
        order = np.argsort(g, kind="stable")
        g = g[order]
        verdicts = [verdicts[k] for k in order]
        limit, last = _limit_of(g, verdicts)
    return GainSearch(g, verdicts, limit, last)


def _limit_of(g: np.ndarray, verdicts: list[RunVerdict]) -> tuple[float, float]:
    bad = [k for k, v in enumerate(verdicts) if v.unstable]
    if not bad:
        return math.inf, float(g[-1])
    k = bad[0]
    return float(g[k]), (float(g[k - 1]) if k > 0 else -math.inf)


#: Module 1's lab 2 search: the proportional gains tried (V/rad, motor side; 0.12 decades
#: apart, wide enough to bracket every limit of the notebook's non-ideality table), the step
#: (one motor revolution, rad) and the seconds per trial (lab 1's grid runs as long).
LAB_PD_GAINS = tuple(np.geomspace(10.0, 3000.0, 21))
LAB_PD_STEP = 2.0 * math.pi
LAB_PD_DURATION = 0.4

#: Module 1's lab 1 grid: proportional gains (V/rad) 0.2 decades apart and derivative gains
#: (V*s/rad, on the filtered speed estimate) 4/15 of a decade apart, 16 x 16 pairs, each pair
#: one trial of one batch (trial ``i * 16 + j`` for ``LAB_PD_KP_GRID[i]``,
#: ``LAB_PD_KD_GRID[j]``).
LAB_PD_KP_GRID = tuple(np.geomspace(0.3, 300.0, 16))
LAB_PD_KD_GRID = tuple(np.geomspace(1e-5, 1e-1, 16))

_LAB_PD_WINDOW = 0.1

#: Module 1's verdict on a PD position loop, for :func:`step_test` and :func:`gain_search`
#: (``**LAB_PD_VERDICT``): the *true* motor angle oscillates (a sustained tone of at least two
#: encoder counts, :func:`~handson_lab.measure.oscillation_verdict`) in each of the last three
#: windows of 0.1 s, the last 0.3 s of a :data:`LAB_PD_DURATION` run. 0.1 s windows judge tones
#: from 50 Hz (five cycles a window); the loop's oscillation at its limit is faster (the linear
#: sampled-data loop's crossing, about 160 Hz at lab 1's gains; notebook 01 prints it). What is
#: left of the step's transient in the judged windows is a ring dying away, which ``decay``
#: tells from an oscillation, or a slow creep, which is no tone. Windows five times shorter than
#: the verdict's default span a fifth of its time, so ``decay`` is the default's rate over that
#: span, ``0.5**(1/5)`` = 0.87: a tone that would halve within a second is dying away.
LAB_PD_VERDICT = MappingProxyType({
    "criterion": "oscillation", "signals": ("theta_a",), "window": _LAB_PD_WINDOW,
    "decay": OSCILLATION_CRITERION["decay"] ** (_LAB_PD_WINDOW / OSCILLATION_CRITERION["window"])})


def pd_chatter_gain(robot: Robot, kd: float, *, kp_grid=LAB_PD_GAINS, step: float = LAB_PD_STEP,
                    duration: float = LAB_PD_DURATION, refine: int = 5, seed: int | None = 0,
                    **classify_kw) -> GainSearch:
    """Module 1's lab 2: where the PD position loop, its ``kd`` fixed, starts to oscillate.

    :func:`gain_search` over ``kp_grid`` with ``PD(kp, kd)`` on the encoder angle: each gain
    steps the reference by ``step`` (rad of the motor) for ``duration`` seconds, judged by
    Module 1's verdict :data:`LAB_PD_VERDICT` (the true motor angle oscillating by two encoder
    counts or more; ``criterion="ripple"`` judges the voltage ripple instead, as the course
    pack did before the oscillation verdict); then ``refine`` gains between the last stable
    gain and the first that was not. The loop's practical limit is the result's ``limit``,
    bracketed from below by its ``last_stable``.

    Parameters
    ----------
    robot : Robot
        Usually with the handle free (``Robot(environment=Free())``).
    kd : float
        Derivative gain (V*s/rad, on the filtered encoder velocity).
    kp_grid : array_like
        Proportional gains to try (V/rad).
    step, duration : float
        The step (rad, motor side) and seconds per trial.
    refine, seed, **classify_kw :
        As for :func:`gain_search` (the lab refines with 5 gains); ``classify_kw`` changes
        :data:`LAB_PD_VERDICT`'s keywords (``window=``, ...), or with ``criterion="ripple"``
        replaces them by :func:`~handson_lab.measure.classify_run`'s.

    Returns
    -------
    GainSearch

    Raises
    ------
    ValueError
        If the smallest gain is already not stable: the grid does not bracket the limit. If
        no gain is flagged, the result's ``limit`` is ``inf`` (with the voltage limit on and the
        delay off, a loop past its linear limit can buzz against the supply and yet swing the
        motor by less than two counts: the oscillation verdict does not call that oscillating).

    See Also
    --------
    handson_lab.experiments.force_chatter_gain : the same search on Modules 2 and 3's force loop.
    """
    from ..controllers import PD

    if classify_kw.get("criterion", LAB_PD_VERDICT["criterion"]) == LAB_PD_VERDICT["criterion"]:
        classify_kw = {**LAB_PD_VERDICT, **classify_kw}
    found = gain_search(robot, lambda k: PD(k, kd), kp_grid, reference=step, duration=duration,
                        refine=refine, seed=seed, **classify_kw)
    if not found.gains[0] < found.limit:
        raise ValueError(f"the smallest gain tried ({found.gains[0]:.4g} V/rad) is already not "
                         "stable: the limit is not inside the gains tried; widen kp_grid")
    return found
