"""MATLAB's ``fit(t, y, 'sin1')`` and the original lab's ``Bode_fit.m``, reimplemented.

The original lab's Bode protocol (``MatlabSimulink/module1/Bode Test/LAUNCH.m``, ``v_bode.m``,
``Bode_fit.m`` and ``MatlabSimulink/module6/LAUNCH.m``, ``force_bode.m``, ``Bode_fit.m`` in
github.com/HMILab/HandsOnSEA) logs the measured signal every 0.02 s, 200 samples a trial of 4 s,
and fits per trial ``a*sin(b*t + c)`` to samples 50-199 of the trial after subtracting the
nominal bias; the gain is ``a/A``. The fit's frequency ``b`` is free, as in MATLAB's
``fit(..., 'sin1')``, and it has no offset term, so a steady-state error in the mean shows up in
the fitted amplitude (kept here, because it is what the original computed; ``with_offset=True``
fits an offset too). The same functions read a log of the real robot and a simulated one.

>>> import numpy as np
>>> t = np.arange(200) * 0.02
>>> fit = fit_sine(t, 0.7 * np.sin(2 * np.pi * 3.0 * t + 0.4))
>>> round(fit.amplitude, 6), round(fit.frequency, 6), round(fit.phase, 6)
(0.7, 3.0, 0.4)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .._args import finite_array, positive

__all__ = ["SineFit", "fit_sine", "bode_gains"]


@dataclass(frozen=True)
class SineFit:
    """A fitted sinusoid ``amplitude*sin(omega*t + phase) (+ offset)``.

    Attributes
    ----------
    amplitude : float
        >= 0, in the signal's unit.
    omega : float
        Fitted angular frequency (rad/s); free in the fit, so it may differ a little from the
        drive frequency.
    phase : float
        rad, in (-pi, pi], for the time axis as given.
    offset : float
        0 unless fitted (``with_offset=True``).
    rms_residual : float
        Root-mean-square of the fit's residual.
    """

    amplitude: float
    omega: float
    phase: float
    offset: float
    rms_residual: float

    @property
    def frequency(self) -> float:
        """Fitted frequency in Hz."""
        return self.omega / (2.0 * math.pi)

    def __call__(self, t):
        """The fitted curve at times ``t``."""
        return self.amplitude * np.sin(self.omega * np.asarray(t) + self.phase) + self.offset


def _fft_frequency(t: np.ndarray, y: np.ndarray) -> float:
    """Start frequency (rad/s) from the peak of a zero-padded FFT, as MATLAB's start point."""
    dt = float(np.median(np.diff(t)))
    n = 8 * max(64, int(2 ** math.ceil(math.log2(len(y)))))
    spec = np.abs(np.fft.rfft(y - y.mean(), n))
    k = int(np.argmax(spec[1:])) + 1
    if 1 <= k < len(spec) - 1:                # parabolic interpolation of the peak
        a, b, c = spec[k - 1], spec[k], spec[k + 1]
        den = a - 2 * b + c
        k = k + (0.5 * (a - c) / den if den != 0 else 0.0)
    return 2.0 * math.pi * k / (n * dt)


def _fit_sines(t: np.ndarray, y: np.ndarray, w0: np.ndarray, with_offset: bool) -> list[SineFit]:
    """The least-squares fits of ``a*sin(w*t + c) (+ d)`` to each row of ``t``, ``y`` (trials,
    samples), from the start frequencies ``w0`` (rad/s, one a trial): every trial at once.

    Each trial starts from the amplitude and phase (and offset) of the linear fit at its
    ``w0`` and runs Levenberg-Marquardt (Marquardt's scaling, exact derivatives) until its step
    is at the rounding of its parameters: the minimum that MINPACK's ``lmder``
    (``scipy.optimize.least_squares(method="lm")``) finds one trial at a time
    (``tests/test_experiments.py`` holds them together). Batched, a sweep's 24 fits are one
    array operation per iteration: about a fifth of the time of 24 calls of ``least_squares``.
    """
    T, n = y.shape
    m = 4 if with_offset else 3
    t0 = t.mean(axis=1)
    tc = t - t0[:, None]                     # centred: better conditioned, the same minimizer
    phase = w0[:, None] * tc
    cols = [np.sin(phase), np.cos(phase)] + ([np.ones_like(tc)] if with_offset else [])
    X = np.stack(cols, axis=2)                                      # (T, n, 2 or 3)
    coef = np.linalg.solve(np.einsum("tni,tnj->tij", X, X),
                           np.einsum("tni,tn->ti", X, y)[:, :, None])[:, :, 0]
    p = np.empty((T, m))
    p[:, 0] = np.hypot(coef[:, 0], coef[:, 1])
    p[:, 1] = w0
    p[:, 2] = np.arctan2(coef[:, 1], coef[:, 0])
    if with_offset:
        p[:, 3] = coef[:, 2]

    def residual(pv, tcv, yv):
        r = pv[:, 0:1] * np.sin(pv[:, 1:2] * tcv + pv[:, 2:3]) - yv
        return r + pv[:, 3:4] if with_offset else r

    r = residual(p, tc, y)
    cost = np.einsum("tn,tn->t", r, r)
    damping = np.full(T, 1e-3)
    active = p[:, 0] > 0.0                   # no sine at all in the data: nothing to fit
    J = np.empty((T, n, m))
    if with_offset:
        J[:, :, 3] = 1.0
    for _ in range(100):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        pa, tca = p[idx], tc[idx]
        ph = pa[:, 1:2] * tca + pa[:, 2:3]
        Ja = J[:idx.size]
        np.sin(ph, out=Ja[:, :, 0])
        np.multiply(pa[:, 0:1], np.cos(ph), out=Ja[:, :, 2])
        np.multiply(tca, Ja[:, :, 2], out=Ja[:, :, 1])
        JT = Ja.transpose(0, 2, 1)
        H = JT @ Ja                                                 # (trials, m, m)
        g = JT @ r[idx][:, :, None]
        diag = np.einsum("tii->ti", H)
        scaled = H.copy()
        np.einsum("tii->ti", scaled)[:] += damping[idx, None] * diag
        step = -np.linalg.solve(scaled, g)[:, :, 0]
        pn = pa + step
        rn = residual(pn, tca, y[idx])
        cn = np.einsum("tn,tn->t", rn, rn)
        better = cn < cost[idx]
        ok = idx[better]
        p[ok], r[ok], cost[ok] = pn[better], rn[better], cn[better]
        damping[ok] *= 0.1
        damping[idx[~better]] *= 10.0
        # done: a step at the rounding of the parameters; or a small step that no longer
        # lowers the cost, which is then at its rounding (the valley is flat along w and c)
        scale = np.abs(pa)                   # relative in a, w (and d on a's scale), rad in c
        scale[:, 2] = 1.0
        if with_offset:
            scale[:, 3] = np.maximum(scale[:, 3], scale[:, 0])
        rel = (np.abs(step) / scale).max(axis=1)
        active[idx[(rel <= 1e-14) | (~better & (rel <= 1e-9)) | (damping[idx] > 1e12)]] = False
    fits = []
    for i in range(T):
        a, w, c = (float(x) for x in p[i, :3])
        off = float(p[i, 3]) if with_offset else 0.0
        rms = float(np.sqrt(cost[i] / n))
        if a == 0.0:
            fits.append(SineFit(0.0, w, 0.0, off, rms))
            continue
        if a < 0:                                  # same curve, positive amplitude
            a, c = -a, c + math.pi
        if w < 0:
            w, c = -w, math.pi - c
        fits.append(SineFit(a, w, float((c - w * t0[i] + math.pi) % (2.0 * math.pi) - math.pi),
                            off, rms))
    return fits


def _samples(t, y, name: str = "y") -> tuple[np.ndarray, np.ndarray]:
    """``t`` (s) and the signal ``name`` as float arrays, checked for a fit: finite, of one
    length, at least 5 samples, ``t`` strictly increasing (ValueError naming the culprit)."""
    t = finite_array(t, "t")
    y = finite_array(y, name)
    if t.shape != y.shape:
        raise ValueError(f"t and {name} must have the same length, got {t.size} and {y.size}")
    if t.size < 5:
        raise ValueError(f"need at least 5 samples to fit a sine, got {t.size}")
    if np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing")
    return t, y


def fit_sine(t, y, *, frequency_hint: float | None = None,
             with_offset: bool = False) -> SineFit:
    """Least-squares fit of ``a*sin(b*t + c)`` to samples, with the frequency ``b`` free.

    This reimplements what the original lab's ``Bode_fit.m`` does with MATLAB's
    ``fit(t, y, 'sin1')``: nonlinear least squares over amplitude, frequency and phase, no offset
    term. The start point is the FFT peak (or ``frequency_hint``) with amplitude and phase from
    a linear fit at that frequency; Levenberg-Marquardt then finds the least-squares minimum.
    Time is centred during the fit for conditioning, which leaves the minimizer unchanged.

    Parameters
    ----------
    t, y : array_like
        Sample times (s) and values (1-D, same length, at least 5 samples).
    frequency_hint : float, optional
        Start frequency in Hz (e.g. the drive frequency); by default the FFT peak.
    with_offset : bool
        Also fit a constant offset (the original does not).

    Returns
    -------
    SineFit
    """
    t, y = _samples(t, y, "y")
    if frequency_hint is not None:
        w0 = 2.0 * math.pi * positive(frequency_hint, "frequency_hint")
    else:
        w0 = _fft_frequency(t, y)
    return _fit_sines(t[None, :], y[None, :], np.array([w0]), with_offset)[0]


def bode_gains(t_all, y_all, amplitude: float, bias: float = 0.0, *, n_trials: int = 24,
               samples_per_trial: int = 200, fit_start: int = 50, fit_stop: int = 200,
               frequencies: Sequence[float] | None = None, with_offset: bool = False
               ) -> tuple[np.ndarray, list[SineFit]]:
    """The original lab's gains from a log: one sine fit per trial.

    Mirrors ``Bode_fit.m``: trial ``i`` (0-based) occupies samples ``samples_per_trial*i`` to
    ``samples_per_trial*(i+1) - 1``; samples ``fit_start`` to ``fit_stop - 1`` of it are fitted
    (MATLAB's ``beg+50:beg+200-1``), after subtracting the nominal ``bias``; the gain is the
    fitted amplitude over ``amplitude``.

    Parameters
    ----------
    t_all, y_all : array_like
        Logged time (s) and signal, 1-D (a MATLAB column vector is fine); may be longer than
        ``n_trials*samples_per_trial`` (the original preallocates one extra sample).
    amplitude, bias : float
        The reference's amplitude ``A`` (> 0) and bias, in the signal's unit.
    n_trials, samples_per_trial, fit_start, fit_stop : int
        The protocol's numbers.
    frequencies : sequence of float, optional
        Drive frequency of each trial (Hz), used as the fit's start frequency; by default the
        FFT peak of each window, as MATLAB does.
    with_offset : bool
        Fit an offset too (not the original's method).

    Returns
    -------
    gains : ndarray
        ``vgain``, shape ``(n_trials,)``.
    fits : list of SineFit
    """
    t_all = finite_array(np.ravel(np.asarray(t_all, dtype=float)), "t_all")
    y_all = finite_array(np.ravel(np.asarray(y_all, dtype=float)), "y_all")
    amplitude = positive(amplitude, "amplitude")
    if not math.isfinite(bias):
        raise ValueError(f"bias must be finite, got {bias!r}")
    for name, v in (("n_trials", n_trials), ("samples_per_trial", samples_per_trial)):
        if not (isinstance(v, (int, np.integer)) and v >= 1):
            raise ValueError(f"{name} must be a positive integer, got {v!r}")
    if not (isinstance(fit_start, (int, np.integer)) and isinstance(fit_stop, (int, np.integer))
            and 0 <= fit_start < fit_stop <= samples_per_trial and fit_stop - fit_start >= 5):
        raise ValueError(f"need 0 <= fit_start < fit_stop <= samples_per_trial with at least "
                         f"5 samples, got fit_start={fit_start!r}, fit_stop={fit_stop!r}")
    need = n_trials * samples_per_trial
    if t_all.size != y_all.size:
        raise ValueError(f"t_all and y_all differ in length ({t_all.size} vs {y_all.size})")
    if t_all.size < need:
        raise ValueError(f"the log has {t_all.size} samples; {n_trials} trials of "
                         f"{samples_per_trial} need {need}")
    if frequencies is not None:
        frequencies = list(frequencies)
        if len(frequencies) != n_trials:
            raise ValueError(f"frequencies has {len(frequencies)} entries for {n_trials} trials")
    beg = samples_per_trial * np.arange(n_trials)[:, None] + np.arange(fit_start, fit_stop)
    t, y = t_all[beg], y_all[beg] - bias                    # (n_trials, samples fitted)
    if np.any(np.diff(t, axis=1) <= 0):
        raise ValueError("t_all must be strictly increasing")
    if frequencies is None:
        w0 = np.array([_fft_frequency(t[i], y[i]) for i in range(n_trials)])
    else:
        w0 = 2.0 * math.pi * np.array([positive(f, "frequencies") for f in frequencies])
    fits = _fit_sines(t, y, w0, with_offset)
    gains = np.array([fit.amplitude for fit in fits]) / amplitude
    return gains, fits
