"""Step figures read off a recorded response: overshoot, rise and settling time, the peak.

The same numbers for a step test of the virtual robot, a logged step of the real one, or a
simulated response of a linear model (:func:`handson_lab.analysis.step_metrics`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["StepMetrics", "response_metrics"]


@dataclass(frozen=True)
class StepMetrics:
    """Numbers read off a step response (the response's own units and seconds).

    Attributes
    ----------
    stable : bool
        False for an unstable system or a record with non-finite samples (all else NaN).
    final_value : float
        Mean of the last 10 % of the record.
    steady_state_error : float
        ``target - final_value``.
    overshoot : float
        Peak beyond the target, in percent of the step (0 if none).
    undershoot : float
        Largest excursion the wrong way before the response moves, in percent of the step.
    rise_time : float
        10 % to 90 % of the step (s); ``inf`` if never reached.
    settling_time : float
        Time after the step from which the response stays within ``band`` of the target (s);
        ``inf`` if it never settles within the record.
    peak, peak_time : float
        The largest value in the step's direction and when it occurs.
    band : float
        The settling band used (the response's unit).
    """

    stable: bool
    final_value: float = math.nan
    steady_state_error: float = math.nan
    overshoot: float = math.nan
    undershoot: float = math.nan
    rise_time: float = math.nan
    settling_time: float = math.nan
    peak: float = math.nan
    peak_time: float = math.nan
    band: float = math.nan


def response_metrics(t, y, target: float | None = None, *, initial: float | None = None,
                     t_step: float = 0.0, band: float = 0.02, resolution: float = 0.0
                     ) -> StepMetrics:
    """Step figures of a recorded response ``y(t)``, simulated or logged.

    What ``control.step_info`` reads off a system's response, read off samples instead, with
    a settling band that respects the sensor's resolution: a reading quantized to whole encoder
    counts cannot settle within 2 % of a step of a few counts, so the band is never narrower
    than 1.5 resolutions (``control.step_info`` has no such floor, and needs the system).
    Overshoot and undershoot are in percent of the step.

    Parameters
    ----------
    t, y : array_like
        Time (s) and response, 1-D.
    target : float, optional
        The commanded final value; default: the record's final value (its last 10 %).
    initial : float, optional
        Value before the step; by default ``y`` at ``t_step``.
    t_step : float
        When the step was applied (s).
    band : float
        Settling band as a fraction of the step size (2 % by default).
    resolution : float
        Sensor resolution (e.g. one encoder count); the band is never narrower than 1.5
        resolutions, because a quantized reading cannot settle closer than that.

    Returns
    -------
    StepMetrics

    See Also
    --------
    control.step_info : the same figures for a python-control system.
    handson_lab.analysis.step_metrics : these figures for a system's unit step.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 1.0, 1001)
    >>> m = response_metrics(t, 1 - np.exp(-t / 0.05), 1.0)
    >>> round(m.rise_time, 3), round(m.settling_time, 3), m.overshoot
    (0.11, 0.196, 0.0)
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or t.shape != y.shape or t.size < 3:
        raise ValueError(f"t and y must be 1-D of one length >= 3, got {t.shape}, {y.shape}")
    if not 0 < band < 1:
        raise ValueError(f"band must be a fraction in (0, 1), got {band!r}")
    if not (math.isfinite(resolution) and resolution >= 0):
        raise ValueError(f"resolution must be >= 0, got {resolution!r}")
    if not np.all(np.isfinite(y)):
        return StepMetrics(stable=False)
    after = t >= t_step
    if after.sum() < 3:
        raise ValueError("fewer than 3 samples after t_step")
    ta, ya = t[after], y[after]
    n_tail = max(1, ya.size // 10)
    final = float(ya[-n_tail:].mean())
    target = final if target is None else float(target)
    if not math.isfinite(target):
        raise ValueError(f"target must be finite, got {target!r}")
    y0 = float(ya[0]) if initial is None else float(initial)
    step = target - y0
    if step == 0:
        raise ValueError("target equals the initial value: there is no step")
    sign = math.copysign(1.0, step)
    progress = sign * (ya - y0) / abs(step)  # 0 -> 1 along the step
    k_peak = int(np.argmax(progress))
    overshoot = max(0.0, 100.0 * (progress[k_peak] - 1.0))
    undershoot = max(0.0, -100.0 * float(np.min(progress)))

    def first_time(level):
        k = np.flatnonzero(progress >= level)
        return float(ta[k[0]]) if k.size else math.inf

    rise = first_time(0.9) - first_time(0.1)
    width = max(band * abs(step), 1.5 * resolution)
    outside = np.flatnonzero(np.abs(ya - target) > width)
    if outside.size == 0:
        settle = 0.0
    elif outside[-1] == ya.size - 1:
        settle = math.inf
    else:
        settle = float(ta[outside[-1] + 1] - t_step)
    return StepMetrics(True, final, target - final, overshoot, undershoot, rise, settle,
                       float(ya[k_peak]), float(ta[k_peak] - t_step), width)
