"""Numbers read off linear systems: stability, bandwidth, step metrics and gain limits.

Every function takes a python-control system (or measured arrays) and returns plain values, so
plots, widgets, experiments and notebooks all read a system the same way.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import control
import numpy as np
from scipy.optimize import brentq
from scipy.signal import BadCoefficients

__all__ = [
    "HALF_POWER_DB",
    "tf_coefficients",
    "poles",
    "is_stable",
    "classify",
    "response",
    "dc_gain",
    "bandwidth",
    "bandwidth_from_gains",
    "StepMetrics",
    "step_metrics",
    "simulate_step",
    "response_metrics",
    "default_step_time",
    "RootLocusCrossing",
    "p_gain_limit",
]

#: The "-3 dB" level: exactly half power, |G| = |G(0)|/sqrt(2), which is -3.0103 dB.
HALF_POWER_DB = -10.0 * math.log10(2.0)


def _siso(sys):
    if not isinstance(sys, control.LTI):
        raise TypeError(f"a python-control system is needed, got {type(sys).__name__}")
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise ValueError(f"a SISO system is needed; this one has {sys.ninputs} inputs and "
                         f"{sys.noutputs} outputs")
    return sys


def tf_coefficients(sys) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator coefficients (highest power first) of a SISO system.

    A state-space model is converted, and leading numerator terms that the conversion leaves
    from round-off (negligible at every frequency up to the fastest pole) are dropped.
    """
    sys = _siso(sys)
    if isinstance(sys, control.TransferFunction):
        tf = sys
    else:
        with warnings.catch_warnings():
            # scipy flags the round-off terms this function trims below.
            warnings.simplefilter("ignore", BadCoefficients)
            tf = control.tf(sys)
    num = np.atleast_1d(np.asarray(tf.num_array[0, 0], dtype=float))
    den = np.atleast_1d(np.asarray(tf.den_array[0, 0], dtype=float))
    den = np.trim_zeros(den, "f")
    if not isinstance(sys, control.TransferFunction) and num.size > 1 and np.any(num):
        rho = max(1.0, float(np.max(np.abs(np.roots(den))))) if den.size > 1 else 1.0
        size = np.abs(num) * rho ** np.arange(num.size - 1, -1, -1)
        keep = np.nonzero(size > 1e-9 * size.max())[0][0]
        num = num[keep:]
    num = np.trim_zeros(num, "f")
    return (num if num.size else np.array([0.0])), den


def poles(sys) -> np.ndarray:
    """Poles of a SISO system (rad/s)."""
    return np.asarray(_siso(sys).poles(), dtype=complex)


def _tolerance(sys, p) -> float:
    """Round-off scale of pole positions: relative to the fastest pole (continuous), or to
    the unit circle (sampled)."""
    if sys.isdtime(strict=True):
        return 1e-12
    return 1e-12 * (max(1.0, float(np.max(np.abs(p)))) if p.size else 1.0)


def _at_integrator(sys, p) -> np.ndarray:
    """Which poles are integrators: at s = 0, or at z = 1 for a sampled system."""
    if sys.isdtime(strict=True):
        return np.abs(p - 1.0) < 1e-9
    return np.abs(p) < _tolerance(sys, p)


def _inside(sys, p, margin: float = 0.0) -> np.ndarray:
    """Which poles lie inside the stable region (left half plane, or the unit disc) by more
    than ``margin`` (rad/s for -Re(s); 1 - |z| for sampled systems)."""
    depth = 1.0 - np.abs(p) if sys.isdtime(strict=True) else -p.real
    return depth > margin + _tolerance(sys, p)


def is_stable(sys, *, margin: float = 0.0) -> bool:
    """True if every pole is strictly inside the stable region (left half plane, or the unit
    disc for a sampled system) by more than ``margin``; an integrator is not stable."""
    return bool(np.all(_inside(sys, poles(sys), margin)))


def classify(sys) -> str:
    """``"stable"``, ``"integrating"`` (one integrator, the rest stable: a position driven by a
    velocity) or ``"unstable"``. Works for continuous and sampled systems."""
    p = poles(sys)
    integrators = _at_integrator(sys, p)
    if not np.all(_inside(sys, p[~integrators])):
        return "unstable"
    n = int(np.count_nonzero(integrators))
    return "stable" if n == 0 else "integrating" if n == 1 else "unstable"


def response(sys, w) -> np.ndarray:
    """Complex frequency response at frequencies ``w`` (rad/s): G(jw), or G(exp(jw*dt)) for a
    sampled system."""
    w = np.atleast_1d(np.asarray(w, dtype=float))
    sys = _siso(sys)
    x = np.exp(1j * w * sys.dt) if sys.isdtime(strict=True) else 1j * w
    return np.asarray(sys(x), dtype=complex).reshape(-1)


def dc_gain(sys) -> float:
    """Gain at zero frequency (``inf`` for a system with an integrator)."""
    if np.any(_at_integrator(sys, poles(sys))):
        return math.inf
    return float(np.real(response(sys, [0.0])[0]))


def _magnitude(sys, w):
    return np.abs(response(sys, w))


def bandwidth(sys, *, level_db: float = HALF_POWER_DB, w_max: float = 1e7) -> float:
    """Bandwidth in rad/s: the lowest frequency where |G(jw)| falls ``level_db`` below |G(0)|.

    The reference is the DC gain, as for a closed loop. Returns ``inf`` if the gain never falls
    that far below ``w_max``. Raises ``ValueError`` for an unstable system (its frequency
    response is not what an experiment would measure) or one with an integrator (no DC gain).
    """
    kind = classify(sys)
    if kind == "integrating":
        raise ValueError("bandwidth needs a finite DC gain; this system has an integrator "
                         "(close the loop first)")
    if kind == "unstable":
        raise ValueError("bandwidth of an unstable system: it has no steady sinusoidal response")
    g0 = abs(dc_gain(sys))
    if not math.isfinite(g0) or g0 == 0:
        raise ValueError("bandwidth needs a finite, non-zero DC gain")
    target = g0 * 10 ** (level_db / 20.0)
    if sys.isdtime(strict=True):
        w_max = min(w_max, math.pi / sys.dt)  # up to the Nyquist frequency
    w = np.logspace(-3, math.log10(w_max), 2000)
    below = np.nonzero(_magnitude(sys, w) < target)[0]
    if below.size == 0:
        return math.inf
    i = below[0]
    if i == 0:
        return float(w[0])
    return float(brentq(lambda x: float(_magnitude(sys, x)[0]) - target, w[i - 1], w[i], xtol=1e-12,
                        rtol=1e-12))


def bandwidth_from_gains(freq, gain, *, level_db: float = HALF_POWER_DB,
                         reference: float | None = None) -> float:
    """Bandwidth from measured gains: the interpolated crossing of the ``level_db`` line.

    Parameters
    ----------
    freq : array
        Frequencies in ascending order (any unit; the result is in the same unit).
    gain : array
        Measured gain (output amplitude over input amplitude), linear, not dB.
    reference : float, optional
        The gain the level is measured from; default: the gain at the lowest frequency.

    Returns
    -------
    float
        The first frequency at which the gain crosses ``reference * 10**(level_db/20)``,
        interpolated linearly in dB against log frequency; ``inf`` if it does not cross
        within the data (the bandwidth lies above the highest frequency measured).
    """
    f = np.asarray(freq, dtype=float)
    g = np.asarray(gain, dtype=float)
    if f.ndim != 1 or f.shape != g.shape or f.size < 2:
        raise ValueError("freq and gain must be 1-D arrays of the same length (at least 2)")
    if np.any(np.diff(f) <= 0) or np.any(f <= 0):
        raise ValueError("freq must be positive and strictly ascending")
    if np.any(~np.isfinite(g)) or np.any(g <= 0):
        raise ValueError("gain must be finite and positive")
    ref = g[0] if reference is None else float(reference)
    db = 20 * np.log10(g / ref)
    below = np.nonzero(db < level_db)[0]
    if below.size == 0:
        return math.inf
    i = below[0]
    if i == 0:
        return float(f[0])
    x0, x1 = np.log10(f[i - 1]), np.log10(f[i])
    y0, y1 = db[i - 1], db[i]
    return float(10 ** (x0 + (level_db - y0) * (x1 - x0) / (y1 - y0)))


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


def step_metrics(sys, T: float | None = None, *, band: float = 0.02, n: int = 2000
                 ) -> StepMetrics:
    """Overshoot (%), 10–90 % rise time, 2 % settling time and peak of a unit step response.

    An unstable system returns ``StepMetrics(stable=False)`` (all figures NaN) rather than a
    diverging simulation.
    """
    if not is_stable(sys):
        return StepMetrics(stable=False)
    t, y = simulate_step(sys, T, n=n)
    return response_metrics(t, y, dc_gain(sys), initial=0.0, band=band)


def default_step_time(sys, *, settle_factor: float = 8.0) -> float:
    """A simulation horizon that shows the whole transient: ``settle_factor`` times the slowest
    pole's time constant (s)."""
    p = poles(sys)
    p = p[np.abs(p) > 1e-9]
    if p.size == 0:
        return 1.0
    slowest = float(np.min(np.abs(p.real[p.real < 0]))) if np.any(p.real < 0) else 1.0
    return settle_factor / slowest


def simulate_step(sys, T: float | None = None, *, n: int = 2000
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Unit step response ``(t, y)`` over ``T`` seconds (default: long enough for the slowest
    pole to settle) of a stable or integrating system; ``ValueError`` for an unstable one."""
    if classify(sys) == "unstable":
        raise ValueError("the system is unstable: its step response diverges")
    T = default_step_time(sys) if T is None else float(T)
    if not (T > 0 and math.isfinite(T)):
        raise ValueError(f"T must be a positive time in s, got {T}")
    t = np.linspace(0.0, T, n)
    return t, np.asarray(control.step_response(sys, t).outputs, dtype=float).reshape(-1)


@dataclass(frozen=True)
class RootLocusCrossing:
    """Where a P-control root locus meets the imaginary axis.

    ``gain`` is the loop gain K at which 1 + K G(s) = 0 first gets a pole with zero real part
    (``inf`` if it never does); ``omega`` the crossing frequency (rad/s).
    """

    gain: float
    omega: float

    @property
    def bounded(self) -> bool:
        return math.isfinite(self.gain)


def p_gain_limit(G) -> RootLocusCrossing:
    """The gain at which the loop 1 + K G(s) = 0 goes unstable as K rises from 0.

    Computed from the frequency where the locus meets the imaginary axis: at s = jw the
    characteristic polynomial D + K N vanishes only if D(jw) / N(jw) is real and negative, which
    is a polynomial equation in w. This is independent of the Routh array in
    :func:`handson_lab.symbolic.routh_gain_limit`, so each can check the other.

    A discrete-time ``G`` (``G.dt > 0``) is handled through the bilinear map: the limit is where
    a closed-loop pole leaves the unit circle, and ``omega`` is the frequency (rad/s) of the
    oscillation that then grows.
    """
    num, den = tf_coefficients(G)
    if G.isdtime(strict=True):
        # Sampled data: the bilinear map z = (1 + w)/(1 - w) takes the unit circle onto the
        # imaginary axis, so the same crossing test applies in w; the crossing's w-plane
        # frequency v corresponds to z = exp(j*2*atan(v)), i.e. 2*atan(v)/dt rad/s.
        num, den = _bilinear(num, den)
        crossing = _crossing(num, den)
        omega = 2 * math.atan(crossing.omega) / G.dt if crossing.bounded else math.nan
        return RootLocusCrossing(crossing.gain, omega)
    return _crossing(num, den)


def _bilinear(num, den):
    """Coefficients in w of N((1+w)/(1-w)) and D((1+w)/(1-w)), both times (1-w)^n."""
    n = max(len(num), len(den)) - 1
    plus, minus = np.poly1d([1.0, 1.0]), np.poly1d([-1.0, 1.0])

    def mapped(c):
        out = np.poly1d([0.0])
        for k, ck in enumerate(c[::-1]):  # ck multiplies z^k
            # poly1d on the left: numpy scalar * poly1d would multiply coefficient arrays.
            out = out + (plus**k * minus ** (n - k)) * float(ck)
        return out.coeffs

    return mapped(np.asarray(num, float)), mapped(np.asarray(den, float))


def _crossing(num, den) -> RootLocusCrossing:
    N, D = np.poly1d(num), np.poly1d(den)
    # Im{D(jw) * conj(N(jw))} as a real polynomial in w.
    j = np.poly1d([1j, 0])
    Dj, Nj = D(j), N(j)
    Nj_conj = np.poly1d(np.conj(Nj.coeffs))
    imag = np.poly1d(np.imag((Dj * Nj_conj).coeffs))
    real = np.poly1d(np.real((Dj * Nj_conj).coeffs))
    nn = np.poly1d(np.real((Nj * Nj_conj).coeffs))
    cands = []
    roots = imag.roots if imag.order > 0 else np.array([])
    scale = max(1.0, np.max(np.abs(np.roots(den)))) if len(den) > 1 else 1.0
    for w in list(roots) + [0.0]:
        if abs(np.imag(w)) > 1e-6 * max(1.0, abs(w)) or np.real(w) < 0:
            continue
        w = float(np.real(w))
        if nn(w) == 0:
            continue
        k = -real(w) / nn(w)
        if k > 0 and math.isfinite(k):
            cands.append((float(k), w))
    cands.sort()

    def stable_at(k):
        r = np.roots(np.polyadd(D.coeffs, k * N.coeffs))
        return bool(np.all(r.real < -1e-9 * scale))

    # The first candidate at which stability is lost; a crossing that restores stability (or
    # touches the axis without crossing) is not a limit.
    for k, w in cands:
        if stable_at(k * (1 - 1e-6)) and not stable_at(k * (1 + 1e-6)):
            return RootLocusCrossing(k, w)
    return RootLocusCrossing(math.inf, math.nan)
