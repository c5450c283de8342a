"""Experiments that work the same on the virtual robot and on logs of the real one.

Each experiment has two halves: a function that *runs* it on the virtual robot (``step_test``,
``sine_sweep``, ``gain_limit``, ``speed_test``, ``continuous_force``) and a function that
*analyses* measured data (``fit_sine``, ``bode_gains``, ``bandwidth``, ``classify``, and
:func:`handson_lab.analysis.response_metrics` for steps), which takes plain arrays, so a log of the real device goes through the same
analysis (see :mod:`handson_lab.matlog`).

The Bode protocol is the original lab's (``MatlabSimulink/module1/Bode Test/LAUNCH.m``,
``v_bode.m``, ``Bode_fit.m`` and ``MatlabSimulink/module6/LAUNCH.m``, ``force_bode.m``,
``Bode_fit.m`` in github.com/HMILab/HandsOnSEA): reference ``bias + A*sin(2*pi*f*tau)`` with
``tau`` the time since the trial began, f = 0.5, 1.0, ... 12 Hz, 4 s per trial, the measured signal
logged every 0.02 s (200 samples a trial), and per trial a least-squares fit of
``a*sin(b*t + c)`` to samples 50-199 of the trial after subtracting the nominal bias; the gain is
``a/A``. The fit's frequency ``b`` is free, as in MATLAB's ``fit(..., 'sin1')``.

Two things in the original files a student should know: their Bode plots use ``20*log(vgain)``,
which in MATLAB is the *natural* logarithm, so their "dB" axis is 2.3 times too small
(:func:`bandwidth` uses ``20*log10``; ``scale="matlab_ln"`` reproduces their axis); and the fit has
no offset term, so a steady-state error in the mean shows up in the fitted amplitude (kept here,
because it is what the original computed; ``with_offset=True`` fits an offset too).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Callable, Sequence

import numpy as np

from . import analysis
from .analysis import StepMetrics, response_metrics
from .controllers import LAB_FORCE_GAINS
from .robot import Clamped, Detached, Free, Robot, TorqueProfile, Trace, simulate

__all__ = [
    "SineFit", "fit_sine", "bode_gains", "Bandwidth", "bandwidth", "SweepResult",
    "sine_sweep", "sweep_reference", "StepResult", "step_test",
    "Verdict", "classify", "GainLimit", "gain_limit", "SpeedResult", "speed_test",
    "ContinuousForce", "continuous_force", "LAB_FREQUENCIES",
]

#: The original protocol's frequencies: 0.5, 1.0, ... 12 Hz (24 trials).
LAB_FREQUENCIES = tuple(0.5 * k for k in range(1, 25))


def _finite_array(x, name: str, ndim: int | None = 1) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers") from None
    if ndim is not None and a.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-D, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} has non-finite values")
    return a


def _positive(x, name: str) -> float:
    if not (isinstance(x, (int, float, np.integer, np.floating)) and math.isfinite(x) and x > 0):
        raise ValueError(f"{name} must be a positive number, got {x!r}")
    return float(x)


# ---------------------------------------------------------------------------------------------
# Sine fit (MATLAB's fit(t, y, 'sin1'), reimplemented)
# ---------------------------------------------------------------------------------------------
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


def _linear_fit(tc, y, omega, with_offset):
    cols = [np.sin(omega * tc), np.cos(omega * tc)]
    if with_offset:
        cols.append(np.ones_like(tc))
    X = np.column_stack(cols)
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    return coef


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
    t = _finite_array(t, "t")
    y = _finite_array(y, "y")
    if t.shape != y.shape:
        raise ValueError(f"t and y must have the same length, got {t.size} and {y.size}")
    if t.size < 5:
        raise ValueError(f"need at least 5 samples to fit a sine, got {t.size}")
    if np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing")
    if frequency_hint is not None:
        w0 = 2.0 * math.pi * _positive(frequency_hint, "frequency_hint")
    else:
        w0 = _fft_frequency(t, y)
    t0 = float(t.mean())
    tc = t - t0
    coef = _linear_fit(tc, y, w0, with_offset)
    a0 = math.hypot(coef[0], coef[1])
    if a0 == 0.0:
        return SineFit(0.0, w0, 0.0, float(coef[2]) if with_offset else 0.0,
                       float(np.sqrt(np.mean(y ** 2))))
    c0 = math.atan2(coef[1], coef[0])
    p0 = [a0, w0, c0] + ([coef[2]] if with_offset else [])

    def resid(pv):
        r = pv[0] * np.sin(pv[1] * tc + pv[2]) - y
        return r + pv[3] if with_offset else r

    import scipy.optimize        # imported here to keep `import handson_lab.experiments` light

    sol = scipy.optimize.least_squares(resid, p0, method="lm", xtol=1e-12, ftol=1e-12,
                                       gtol=1e-12, max_nfev=2000)
    a, w, c = sol.x[:3]
    off = float(sol.x[3]) if with_offset else 0.0
    if a < 0:                                  # same curve, positive amplitude
        a, c = -a, c + math.pi
    if w < 0:
        w, c = -w, math.pi - c
    phase = (c - w * t0 + math.pi) % (2.0 * math.pi) - math.pi
    rms = float(np.sqrt(np.mean(resid(sol.x) ** 2)))
    return SineFit(float(a), float(w), float(phase), off, rms)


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
    t_all = _finite_array(np.ravel(np.asarray(t_all, dtype=float)), "t_all")
    y_all = _finite_array(np.ravel(np.asarray(y_all, dtype=float)), "y_all")
    amplitude = _positive(amplitude, "amplitude")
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
    gains = np.empty(n_trials)
    fits = []
    for i in range(n_trials):
        beg = samples_per_trial * i
        sl = slice(beg + fit_start, beg + fit_stop)
        hint = None if frequencies is None else frequencies[i]
        fit = fit_sine(t_all[sl], y_all[sl] - bias, frequency_hint=hint, with_offset=with_offset)
        gains[i] = fit.amplitude / amplitude
        fits.append(fit)
    return gains, fits


# ---------------------------------------------------------------------------------------------
# Bandwidth
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Bandwidth:
    """Where a measured gain curve first falls through a level.

    Attributes
    ----------
    hz : float
        The crossing frequency (Hz), interpolated linearly in (log f, dB) between the two
        measured points around it; ``inf`` if the curve never falls through within the data.
    found : bool
        Whether a crossing was found.
    level_db : float
        The level used, relative to ``reference`` (usually -3 dB).
    reference : float
        The gain the level is relative to (1.0 for a closed loop that should track).
    """

    hz: float
    found: bool
    level_db: float
    reference: float

    def __float__(self):
        return float(self.hz)

    def __str__(self):
        if self.found:
            return f"{self.hz:.2f} Hz"
        return f"above the highest frequency measured (no {self.level_db:g} dB crossing)"


def bandwidth(frequencies, gains, *, level_db: float = analysis.HALF_POWER_DB,
              reference: float | str = 1.0,
              scale: str = "log10") -> Bandwidth:
    """Bandwidth from measured gains: the first downward crossing of ``level_db``.

    Parameters
    ----------
    frequencies : array_like
        Hz, increasing.
    gains : array_like
        Linear gains (``vgain``), > 0.
    level_db : float
        The level, default -3.01 dB (half power).
    reference : float or "first"
        Gain the level is relative to: 1.0 (default, a tracking loop), or ``"first"`` for the
        lowest-frequency gain.
    scale : "log10" or "matlab_ln"
        ``"log10"``: decibels, 20*log10(g). ``"matlab_ln"``: the original plots' axis
        20*ln(g) (MATLAB's ``log``), for comparing with figures made by ``graphall.m``.

    Returns
    -------
    Bandwidth
    """
    if scale not in ("log10", "matlab_ln"):
        raise ValueError(f"scale must be 'log10' or 'matlab_ln', got {scale!r}")
    g = _finite_array(gains, "gains")
    if np.any(g <= 0):
        raise ValueError("gains must be > 0")
    ref = float(g[0]) if reference == "first" else _positive(reference, "reference")
    # 20*ln(g) < L  is  20*log10(g) < L/ln(10): the same crossing, read on the other axis.
    level = level_db if scale == "log10" else level_db / math.log(10.0)
    hz = analysis.bandwidth_from_gains(_finite_array(frequencies, "frequencies"), g,
                                       level_db=level, reference=ref)
    return Bandwidth(hz, math.isfinite(hz), level_db, ref)


# ---------------------------------------------------------------------------------------------
# Classification: stable, chattering, saturated, diverged
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Verdict:
    """How a run ended.

    Attributes
    ----------
    status : str
        ``"stable"``, ``"chattering"``, ``"saturated"`` or ``"diverged"``.
    time : float
        When the trouble began (s); ``inf`` for a stable run.
    detail : str
        The numbers behind the verdict, in words.
    """

    status: str
    time: float
    detail: str

    @property
    def unstable(self) -> bool:
        """True unless the run was stable."""
        return self.status != "stable"


def _block_rms_ripple(u: np.ndarray, block: int) -> np.ndarray:
    """RMS of u about each block's own mean (the fast ripple), one value per whole block of the
    last axis."""
    nb = u.shape[-1] // block
    ub = u[..., : nb * block].reshape(u.shape[:-1] + (nb, block))
    return ub.std(axis=-1)


def classify(t, command, voltage=None, *, v_max: float = 24.0, diverged_at: float = math.inf,
             window: float = 0.1, block: float = 0.005, chatter_rms: float = 1.0,
             saturated_fraction: float = 0.5) -> Verdict:
    """Classify one run from its motor command: the stated detection criterion.

    Criterion, in order:

    1. **diverged** if the simulation stopped the trial (a state left physical bounds or the
       workspace; ``diverged_at`` finite);
    2. **saturated** if, over the final ``window`` seconds, the unsaturated command ``|u|``
       exceeds ``v_max`` in more than ``saturated_fraction`` of the samples (the loop has lost
       authority: it is pinned against, or banging between, the rails);
    3. **chattering** if, over the final ``window``, the voltage's fast ripple exceeds
       ``chatter_rms`` volts RMS on average. The ripple is measured in blocks of ``block`` seconds
       (5 ms: anything faster than 200 Hz) as the RMS about each block's mean, so a slow, legitimate
       change of the voltage is not counted. 1 V RMS is a buzz you hear on the real device;
       the voltage step of one encoder count at the pre-lab gains is 0.05 V;
    4. otherwise **stable**.

    The onset time of chattering or saturation is the start of the first block in which the
    condition holds and from which it holds in at least half of the remaining blocks.

    Sensor noise and quantization make the voltage ripple grow with the gain, so this criterion
    finds the *practical* limit the original lab meant ("chatter is observed"), which the paper
    attributes partly to sensor noise. Know what that means: for a force loop on the flexure's
    noisy reading the ripple is mostly amplified noise, so the "chatter" gain there is close to
    ``chatter_rms`` over the noise the gain amplifies, far below where the loop's dynamics go
    unstable; and a slow oscillation (below about 50 Hz) shows little ripple within 5 ms blocks.
    To find the limit of the dynamics alone, switch ``sensor_noise``, the quantizations *and*
    ``friction`` off (:class:`~handson_lab.robot.Nonidealities`; the friction model's creep
    band adds damping).

    Parameters
    ----------
    t : array_like
        Sample times (s), uniformly spaced, 1-D.
    command : array_like
        Controller output before saturation (V).
    voltage : array_like, optional
        Applied voltage (V); by default ``command`` clipped to +-``v_max``.
    v_max : float
        Saturation level (V).
    diverged_at : float
        From :attr:`Trace.diverged_at` (``inf`` if not diverged).
    window, block : float
        Seconds.
    chatter_rms : float
        Volts RMS.
    saturated_fraction : float
        In (0, 1].

    Returns
    -------
    Verdict
    """
    t = _finite_array(t, "t")
    u = _finite_array(command, "command")
    if u.shape != t.shape:
        raise ValueError(f"command must be shaped like t {t.shape}, got {u.shape}")
    v = np.clip(u, -v_max, v_max) if voltage is None else _finite_array(voltage, "voltage")
    if v.shape != t.shape:
        raise ValueError(f"voltage must be shaped like t {t.shape}, got {v.shape}")
    _positive(v_max, "v_max")
    _positive(window, "window")
    _positive(block, "block")
    _positive(chatter_rms, "chatter_rms")
    if not 0 < saturated_fraction <= 1:
        raise ValueError(f"saturated_fraction must be in (0, 1], got {saturated_fraction!r}")
    if math.isfinite(diverged_at):
        return Verdict("diverged", float(diverged_at),
                       f"a state left its physical bounds at t = {diverged_at:.4f} s")
    if t.size < 4:
        raise ValueError("need at least 4 samples to classify a run")
    dt = float(t[1] - t[0])
    nblk = max(2, int(round(block / dt)))
    nwin = max(nblk, int(round(window / dt)))
    if nwin > t.size:
        raise ValueError(f"the run ({t[-1] - t[0] + dt:.3g} s) is shorter than the final "
                         f"window ({window} s)")
    tail_u = u[-nwin:]
    sat = np.abs(u) > v_max * (1.0 + 1e-12)

    def onset(flags: np.ndarray) -> float:
        nb = flags.size
        # the first flagged block from which the flag holds in >= half of the remaining blocks
        rest = np.cumsum(flags[::-1])[::-1] / np.arange(nb, 0, -1)
        ok = np.flatnonzero(flags & (rest >= 0.5))
        k = int(ok[0]) if ok.size else nb - 1
        return float(t[0] + k * nblk * dt)

    frac = float(np.mean(np.abs(tail_u) > v_max * (1.0 + 1e-12)))
    if frac > saturated_fraction:
        nb = sat.size // nblk
        flags = sat[: nb * nblk].reshape(nb, nblk).mean(axis=1) > saturated_fraction
        return Verdict("saturated", onset(flags),
                       f"command beyond +-{v_max:g} V in {100 * frac:.0f} % of the final "
                       f"{window:g} s")
    level = voltage_ripple(t, v, window=window, block=block)
    if level > chatter_rms:
        flags = _block_rms_ripple(v, nblk) > chatter_rms
        return Verdict("chattering", onset(flags),
                       f"voltage ripple {level:.2f} V RMS (> {chatter_rms:g} V) over the final "
                       f"{window:g} s")
    return Verdict("stable", math.inf,
                   f"voltage ripple {level:.3f} V RMS, saturated {100 * frac:.0f} % of the "
                   f"final {window:g} s")


def _classify_trace(tr: Trace, v_max: float, **kw) -> list[Verdict]:
    return [classify(tr.t, tr.command[b], tr.voltage[b], v_max=v_max,
                     diverged_at=float(tr.diverged_at[b]), **kw) for b in range(tr.n_trials)]


# ---------------------------------------------------------------------------------------------
# Step test
# ---------------------------------------------------------------------------------------------
@dataclass
class StepResult:
    """A step test on the virtual robot: the trace, and per trial the metrics and verdict."""

    trace: Trace
    signal: str
    metrics: list[StepMetrics]
    verdicts: list[Verdict]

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

    def trial(self, k: int) -> "StepResult":
        """Trial ``k`` alone (for plotting one response of a batch)."""
        return StepResult(self.trace.trial(k), self.signal, [self.metrics[k]], [self.verdicts[k]])


_SIGNAL_RESOLUTION = {"theta_a_meas": "encoder", "force_meas": "force"}


def _resolution(robot: Robot, signal: str) -> float:
    kind = _SIGNAL_RESOLUTION.get(signal)
    if kind == "encoder" and robot.nonideal.encoder_quantization:
        return robot.encoder_step
    if kind == "force" and robot.nonideal.force_quantization:
        p = robot.params
        return p.kf * p.q_defl / p.Lh
    return 0.0


def step_test(robot: Robot, controller, step: float, *, duration: float = 1.0,
              signal: str = "theta_a_meas", t_step: float = 0.0, n: int | None = None,
              seed: int | None = 0, band: float = 0.02, **classify_kw) -> StepResult:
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
    **classify_kw :
        Passed to :func:`classify` (``window``, ``chatter_rms``, ...).

    Returns
    -------
    StepResult
    """
    if not math.isfinite(step) or step == 0:
        raise ValueError(f"step must be a nonzero finite number, got {step!r}")
    duration = _positive(duration, "duration")
    if not 0 <= t_step < duration:
        raise ValueError(f"t_step must be in [0, duration), got {t_step!r}")
    step_value = float(step)
    tr = simulate(robot, controller, lambda t: np.where(t >= t_step, step_value, 0.0),
                  duration, n=n, seed=seed)
    y = tr.signal(signal)
    res = _resolution(robot, signal)
    metrics = [response_metrics(tr.t, y[b], step_value, initial=0.0, t_step=t_step, band=band,
                            resolution=res) for b in range(tr.n_trials)]
    verdicts = _classify_trace(tr, robot.params.v_max, **classify_kw)
    return StepResult(tr, signal, metrics, verdicts)


# ---------------------------------------------------------------------------------------------
# Sine sweep (the Bode protocol)
# ---------------------------------------------------------------------------------------------
@dataclass
class SweepResult:
    """A sine sweep: the log in the original's layout and the fitted gains.

    Attributes
    ----------
    frequencies : ndarray
        Drive frequency of each trial (Hz).
    gains : ndarray
        Fitted amplitude / A per trial (the original's ``vgain``).
    fits : list of SineFit
        The fits behind the gains.
    t_all, y_all : ndarray
        The log: time (s) and the measured signal, ``samples_per_trial`` samples per trial.
    amplitude, bias : float
        The reference's A and bias.
    signal : str
        Which logged signal was measured (``"force_meas"``, ``"velocity_meas"``, ...).
    diverged_at : ndarray
        Per trial, seconds after the trial began at which the simulation stopped it (``inf``
        if it ran through; negative if it had already diverged before the trial began, while
        settling or, in sequential mode, in an earlier trial).
    saturated_fraction : ndarray
        Per trial, the fraction of the logged (50 Hz) samples at which the command exceeded the
        voltage limit: how hard the amplifier's saturation worked (information, not a failure).
    """

    frequencies: np.ndarray
    gains: np.ndarray
    fits: list[SineFit]
    t_all: np.ndarray
    y_all: np.ndarray
    amplitude: float
    bias: float
    signal: str
    diverged_at: np.ndarray = field(default_factory=lambda: np.zeros(0))
    saturated_fraction: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def gains_db(self) -> np.ndarray:
        """20*log10(gains)."""
        return 20.0 * np.log10(self.gains)

    def bandwidth(self, **kw) -> Bandwidth:
        """:func:`bandwidth` of this sweep's gains."""
        return bandwidth(self.frequencies, self.gains, **kw)

    @property
    def unstable(self) -> bool:
        """Whether any trial diverged (its gain is then not meaningful)."""
        return bool(np.any(np.isfinite(self.diverged_at)))


def sweep_reference(t_local: np.ndarray, frequencies: np.ndarray, amplitude: float,
                    bias: float) -> np.ndarray:
    """``bias + A*sin(2*pi*f*tau)`` for each trial: shape (len(t_local), len(frequencies))."""
    return bias + amplitude * np.sin(2.0 * math.pi * np.outer(t_local, frequencies))


def sine_sweep(robot: Robot, controller, amplitude: float, bias: float = 0.0, *,
               frequencies: Sequence[float] = LAB_FREQUENCIES, trial_time: float = 4.0,
               log_period: float = 0.02, fit_start: int = 50, fit_stop: int = 200,
               signal: str = "force_meas", settle: float = 0.5, mode: str = "batch",
               seed: int | None = 0, with_offset: bool = False) -> SweepResult:
    """Run the original lab's Bode protocol on the virtual robot and fit the gains.

    Parameters
    ----------
    robot : Robot
    controller :
        A controller piece or function; its reference is ``bias + A*sin(2*pi*f*tau)``.
    amplitude, bias : float
        A (> 0) and bias, in the reference's unit (N for a force loop, rad/s at the gear output
        for the velocity loop, rad for a position loop).
    frequencies : sequence of float
        Hz; the original's 0.5, 1, ... 12 Hz by default.
    trial_time, log_period : float
        4 s and 0.02 s in the original.
    fit_start, fit_stop : int
        Samples of each trial fitted (50 to 199 in the original).
    signal : str
        The logged signal measured.
    settle : float
        In ``"batch"`` mode every trial starts from rest with the reference held at ``bias``
        for ``settle`` seconds, then runs its sine; in ``"sequential"`` mode the trials run back
        to back as in the original (one continuous run), after one settling period.
    mode : "batch" or "sequential"
        Batch runs all trials side by side (fast); sequential is the original's timing.
    seed : int or None
        Sensor-noise seed.
    with_offset : bool
        Fit an offset (not the original's method).

    Returns
    -------
    SweepResult
    """
    amplitude = _positive(amplitude, "amplitude")
    if not math.isfinite(bias):
        raise ValueError(f"bias must be finite, got {bias!r}")
    freqs = _finite_array(list(frequencies), "frequencies")
    if freqs.size == 0 or np.any(freqs <= 0):
        raise ValueError("frequencies must be positive numbers")
    trial_time = _positive(trial_time, "trial_time")
    log_period = _positive(log_period, "log_period")
    if not (math.isfinite(settle) and settle >= 0):
        raise ValueError(f"settle must be >= 0 s, got {settle!r}")
    if mode not in ("batch", "sequential"):
        raise ValueError(f"mode must be 'batch' or 'sequential', got {mode!r}")
    ts = robot.sample_time
    every = int(round(log_period / ts))
    if every < 1 or not math.isclose(every * ts, log_period, rel_tol=1e-9):
        raise ValueError(f"log_period {log_period} s must be a whole number of samples "
                         f"({ts} s)")
    spt = int(round(trial_time / log_period))
    if not math.isclose(spt * log_period, trial_time, rel_tol=1e-9):
        raise ValueError(f"trial_time {trial_time} s must be a whole number of log periods")
    if not (0 <= fit_start < fit_stop <= spt):
        raise ValueError(f"need 0 <= fit_start < fit_stop <= {spt} samples per trial, got "
                         f"{fit_start}, {fit_stop}")
    n_settle = int(round(settle / log_period)) * every
    K_trial = spt * every
    nT = freqs.size
    if mode == "batch":
        t_loc = np.arange(K_trial) * ts
        ref = np.empty((n_settle + K_trial, nT))
        ref[:n_settle] = bias
        ref[n_settle:] = sweep_reference(t_loc, freqs, amplitude, bias)
        tr = simulate(robot, controller, ref, log_every=every, seed=seed)
        j0 = n_settle // every
        y = tr.signal(signal)[:, j0:]                       # (nT, spt)
        y_all = y.reshape(-1)
        diverged_at = tr.diverged_at - settle
        sat = np.mean(np.abs(tr.command[:, j0:]) > robot.params.v_max, axis=1)
    else:
        t_loc = np.arange(K_trial) * ts
        ref = np.full(n_settle + nT * K_trial, float(bias))
        for i, f in enumerate(freqs):
            s0 = n_settle + i * K_trial
            ref[s0:s0 + K_trial] = bias + amplitude * np.sin(2.0 * math.pi * f * t_loc)
        tr = simulate(robot, controller, ref, log_every=every, seed=seed)
        j0 = n_settle // every
        y_all = tr.signal(signal)[0, j0:]
        dv = float(tr.diverged_at[0]) - settle
        trial_of = np.clip(np.floor(dv / trial_time), -1, nT - 1) if math.isfinite(dv) else nT
        diverged_at = np.array([dv - i * trial_time if i >= trial_of else math.inf
                                for i in range(nT)])
        over = np.abs(tr.command[0, j0:]) > robot.params.v_max
        sat = over[: nT * spt].reshape(nT, spt).mean(axis=1)
    t_all = (np.arange(nT * spt) * log_period)
    gains, fits = bode_gains(t_all, y_all, amplitude, bias, n_trials=nT, samples_per_trial=spt,
                             fit_start=fit_start, fit_stop=fit_stop, frequencies=freqs,
                             with_offset=with_offset)
    return SweepResult(freqs, gains, fits, t_all, y_all, amplitude, bias, signal,
                       np.asarray(diverged_at, dtype=float), np.asarray(sat, dtype=float))


# ---------------------------------------------------------------------------------------------
# Gain search
# ---------------------------------------------------------------------------------------------
@dataclass
class GainLimit:
    """Where, along a list of gains, the loop stops being stable.

    Attributes
    ----------
    gains : ndarray
        The gains tried, ascending.
    verdicts : list of Verdict
        One per gain.
    limit : float
        The smallest gain that was not stable (``inf`` if all were stable).
    last_stable : float
        The largest gain below ``limit`` that was stable (``nan``-free: ``-inf`` if none).
    """

    gains: np.ndarray
    verdicts: list[Verdict]
    limit: float
    last_stable: float

    @property
    def statuses(self) -> list[str]:
        """The verdicts' status words, one per gain."""
        return [v.status for v in self.verdicts]


def gain_limit(robot: Robot, make_controller: Callable[[np.ndarray], object], gains,
               *, reference: float = 1.0, duration: float = 0.5, refine: int = 0,
               seed: int | None = 0, **classify_kw) -> GainLimit:
    """Find the gain where chatter or instability begins, by experiment.

    Every gain is run as one trial of a single batch: a step of the reference to ``reference``
    at t = 0, ``duration`` seconds long, classified by :func:`classify` (the stated criterion:
    diverged, saturated over the final window, or voltage ripple above ``chatter_rms``).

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
    **classify_kw :
        Passed to :func:`classify`.

    Returns
    -------
    GainLimit
    """
    g = np.sort(_finite_array(gains, "gains"))
    if g.size == 0 or np.any(g <= 0):
        raise ValueError("gains must be positive numbers")
    if not (isinstance(refine, (int, np.integer)) and refine >= 0):
        raise ValueError(f"refine must be a non-negative integer, got {refine!r}")

    def run(gs):
        tr = simulate(robot, make_controller(gs), reference, duration, n=gs.size, seed=seed)
        if tr.n_trials != gs.size:
            raise ValueError("make_controller(gains) must use the gains array as its gain "
                             "(one trial per gain)")
        return _classify_trace(tr, robot.params.v_max, **classify_kw)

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
    return GainLimit(g, verdicts, limit, last)


def _limit_of(g: np.ndarray, verdicts: list[Verdict]) -> tuple[float, float]:
    bad = [k for k, v in enumerate(verdicts) if v.unstable]
    if not bad:
        return math.inf, float(g[-1])
    k = bad[0]
    return float(g[k]), (float(g[k - 1]) if k > 0 else -math.inf)


# ---------------------------------------------------------------------------------------------
# Speed and continuous force
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SpeedResult:
    """Steady speed at a constant voltage.

    Attributes
    ----------
    rad_s : float
        Gear-output speed (rad/s).
    rpm : float
        The same in rpm.
    volts : float
        Applied voltage.
    load_force : float
        Force opposing the handle (N).
    """

    rad_s: float
    rpm: float
    volts: float
    load_force: float


def speed_test(robot: Robot, volts: float | None = None, *, load_force: float = 0.0,
               duration: float = 0.25) -> SpeedResult:
    """Apply a constant voltage and read the gear output's steady speed.

    The handle is free (or, with ``load_force``, pushed against the motion by a constant force
    at the handle) unless ``robot``'s environment is :class:`Detached`. The speed is averaged
    over the last 20 % of the run, from the true rotor speed.

    Parameters
    ----------
    robot : Robot
    volts : float, optional
        Default: the amplifier limit ``v_max`` (24 V).
    load_force : float
        N at the handle, >= 0; opposes positive motion.
    duration : float
        Seconds (the handle must not leave its workspace: 0.25 s at 145 rpm turns the pulley
        about 27 deg).
    """
    p = robot.params
    volts = p.v_max if volts is None else float(volts)
    if not math.isfinite(volts):
        raise ValueError(f"volts must be finite, got {volts!r}")
    if not (math.isfinite(load_force) and load_force >= 0):
        raise ValueError(f"load_force must be >= 0 N, got {load_force!r}")
    if isinstance(robot.environment, Detached):
        env = robot.environment
    else:
        env = TorqueProfile(-load_force * p.Lh) if load_force else Free()
    r = robot.replace(environment=env)
    tr = simulate(r, lambda t, m, ref: volts, duration=_positive(duration, "duration"), n=1)
    if tr.diverged[0]:
        raise ValueError(f"the handle left its workspace at t = {tr.diverged_at[0]:.3f} s; "
                         "shorten duration")
    n = max(1, tr.t.size // 5)
    w = float(tr.omega_a[0, -n:].mean()) / p.rg
    return SpeedResult(w, w * 60.0 / (2.0 * math.pi), volts, float(load_force))


@dataclass(frozen=True)
class ContinuousForce:
    """The handle force the motor holds at its continuous (thermal) current.

    Attributes
    ----------
    force : float
        N at the handle where the held current reaches ``current`` (linear interpolation).
    current : float
        The continuous current used (A).
    setpoints, forces, currents : ndarray
        The holds: force set-point (N), measured force (N) and mean motor current (A).
    """

    force: float
    current: float
    setpoints: np.ndarray
    forces: np.ndarray
    currents: np.ndarray


def continuous_force(robot: Robot, controller=None, *, current: float | None = None,
                     setpoints: Sequence[float] = (2.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0),
                     ramp: float = 0.5, hold: float = 1.0) -> ContinuousForce:
    """Hold force set-points on the clamped handle and find the force at the continuous current.

    Each set-point is one trial of a batch: the force controller (by default the lab's
    cascade) ramps to it in ``ramp`` seconds and holds it for ``hold`` seconds; the motor
    current is averaged over the second half of the hold. The continuous force is where that
    held current reaches ``current`` (default the device's ``i_cont``), interpolated linearly.

    Returns
    -------
    ContinuousForce
    """
    from .controllers import lab_force_cascade

    p = robot.params
    current = p.i_cont if current is None else _positive(current, "current")
    sp = np.sort(_finite_array(list(setpoints), "setpoints"))
    if sp.size < 2 or np.any(sp <= 0):
        raise ValueError("setpoints must be at least two positive forces (N)")
    ramp, hold = _positive(ramp, "ramp"), _positive(hold, "hold")
    controller = lab_force_cascade() if controller is None else controller
    r = robot.replace(environment=Clamped())
    ts = r.sample_time
    K = int(round((ramp + hold) / ts))
    t = np.arange(K) * ts
    ref = np.minimum(t / ramp, 1.0)[:, None] * sp[None, :]
    tr = simulate(r, controller, ref, n=sp.size, log_every=10)
    tail = tr.t >= ramp + hold / 2
    i_hold = tr.current[:, tail].mean(axis=1)
    f_hold = tr.force_meas[:, tail].mean(axis=1)
    if np.any(tr.diverged):
        raise ValueError("the force controller diverged while holding; use a stable controller")
    if i_hold[-1] < current:
        raise ValueError(f"the current stayed below {current} A up to {sp[-1]} N; "
                         "add higher setpoints")
    if i_hold[0] >= current:
        raise ValueError(f"the current already exceeds {current} A at {sp[0]} N; "
                         "add lower setpoints")
    f = float(np.interp(current, i_hold, f_hold))
    return ContinuousForce(f, current, sp, f_hold, i_hold)


# ---------------------------------------------------------------------------------------------
# Force-loop chatter search on the clamped handle (Modules 2 and 3)
# ---------------------------------------------------------------------------------------------
#: The flexure readings a force-loop controller can use (measurements of the robot).
_FLEXURE_READINGS = ("force", "torque", "deflection")


def _reading_scale(p, measure: str) -> float:
    """Reading per radian of deflection: kf/Lh (N/rad), kf (N*m/rad) or 1; the gain's unit
    follows (V/N, V/(N*m), V per rad of pulley angle)."""
    if measure not in _FLEXURE_READINGS:
        raise ValueError(f"measure must be one of {', '.join(map(repr, _FLEXURE_READINGS))} "
                         f"(the flexure's reading), got {measure!r}")
    return {"force": p.kf / p.Lh, "torque": p.kf, "deflection": 1.0}[measure]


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


def voltage_ripple(t, voltage, *, window: float = 0.1, block: float = 0.005):
    """The number behind :func:`classify`'s chatter verdict: the voltage's fast ripple, V RMS.

    Over the final ``window`` seconds, the RMS of each ``block``'s deviation about its own mean
    (anything faster than 1/``block``), averaged as an RMS over the blocks. A run is
    "chattering" when this exceeds ``chatter_rms`` (and it is neither diverged nor saturated).

    Parameters
    ----------
    t : array_like
        Sample times (s), uniform, 1-D.
    voltage : array_like
        Applied voltage (V): 1-D like ``t``, or 2-D ``(trials, samples)`` as in a
        :class:`~handson_lab.robot.Trace`.
    window, block : float
        Seconds, as in :func:`classify`.

    Returns
    -------
    float or ndarray
        One value per trial (a float for a 1-D ``voltage``).
    """
    t = _finite_array(t, "t")
    v = np.asarray(voltage, dtype=float)
    if v.ndim not in (1, 2) or v.shape[-1] != t.size:
        raise ValueError(f"voltage must be shaped ({t.size},) or (trials, {t.size}), "
                         f"got {v.shape}")
    if t.size < 4:
        raise ValueError("need at least 4 samples")
    dt = float(t[1] - t[0])
    nblk = max(2, int(round(_positive(block, "block") / dt)))
    nwin = max(nblk, int(round(_positive(window, "window") / dt)))
    if nwin > t.size:
        raise ValueError(f"the run is shorter than the final window ({window} s)")
    level = np.sqrt(np.mean(_block_rms_ripple(v[..., -nwin:], nblk) ** 2, axis=-1))
    return float(level) if v.ndim == 1 else level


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
    searches : list of GainLimit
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
    searches: list[GainLimit]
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
    def verdicts(self) -> list[Verdict]:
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
    For each repeat (one seed of the sensor noise each), :func:`gain_limit` runs every gain of
    ``kp_grid`` as one trial of a batch (a step of the reference to ``reference`` at t = 0,
    ``duration`` seconds, judged by :func:`classify`: diverged, saturated, or a voltage ripple
    above ``chatter_rms`` = 1 V RMS), then refines between the last stable gain and the first
    that was not. The chatter gain is the median over the repeats.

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
        Passed to :func:`classify` (``chatter_rms``, ``window``, ...).

    Returns
    -------
    ChatterGain

    Raises
    ------
    ValueError
        If the robot's handle is not clamped, or if, for some seed, the smallest gain already
        chatters or no gain of the grid does (the grid does not bracket the limit).
    """
    from .controllers import PI

    _check_clamped(robot)
    ki_ratio = _ki_ratio(ki_ratio)
    _reading_scale(robot.params, measure)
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
        gl = gain_limit(robot, make, kp_grid, reference=ref, duration=duration,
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
    p = robot.params
    return _positive(step, "step") + p.kf * p.q_defl / p.Lh * np.arange(repeats) / repeats


def lab_force_chatter_gain(robot: Robot, set_points, *, kp_grid=LAB_CHATTER_GAINS,
                           **kwargs) -> ChatterGain:
    """The lab's chatter experiment: :func:`force_chatter_gain` with the lab's PI ratio, one
    repeat per set-point (from :func:`staggered_set_points`), each with its own noise seed."""
    set_points = _finite_array(set_points, "set_points")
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
    c = _reading_scale(robot.params, measure) * plant.c_deflection   # reading = c @ x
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


def sampled_data_limit(robot: Robot, ki_ratio: float = 10.0, *, measure: str = "force",
                       gain_range: tuple[float, float] = (1e-3, 1e9)
                       ) -> analysis.RootLocusCrossing:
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
    handson_lab.analysis.RootLocusCrossing
        ``gain`` in V per unit of the reading (V/N for force; ``inf`` if stable over the whole
        range); ``omega`` the frequency (rad/s) of the oscillation that then grows (the angle
        of the critical eigenvalue over the sample time).
    """
    import scipy.optimize

    _check_clamped(robot)
    ki_ratio = _ki_ratio(ki_ratio)
    _reading_scale(robot.params, measure)
    lo, hi = (_positive(g, "gain_range") for g in gain_range)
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
        return analysis.RootLocusCrossing(math.inf, math.nan)
    k = int(bad[0])
    gain = scipy.optimize.brentq(excess, grid[k - 1], grid[k], xtol=1e-12, rtol=1e-9)
    ev = np.linalg.eigvals(_flexure_loop_matrix(robot, gain * (1 + 1e-9), ki_ratio, measure))
    z = ev[np.argmax(np.abs(ev))]
    return analysis.RootLocusCrossing(float(gain),
                                      float(abs(np.angle(z)) / robot.sample_time))


def noise_limited_gain(robot: Robot, *, measure: str = "force", chatter_rms: float = 1.0
                       ) -> float:
    """The gain at which the flexure reading's noise alone makes ``chatter_rms`` of ripple.

    Far below its dynamic limit the loop hardly reacts at the noise's frequencies, so the
    proportional gain passes the reading's sample-to-sample noise straight to the amplifier:
    ripple ~ kp * sigma. The reading's noise is the Hall sensor's (``sigma_defl``, rad) plus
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
    scale = _reading_scale(p, measure)
    var = 0.0
    if robot.nonideal.sensor_noise:
        var += p.sigma_defl ** 2
    if robot.nonideal.force_quantization:
        var += p.q_defl ** 2 / 12.0
    if var == 0.0:
        return math.inf
    return _positive(chatter_rms, "chatter_rms") / (scale * math.sqrt(var))


@dataclass
class RippleScan:
    """The chatter criterion's number along a list of gains (see :func:`ripple_scan`).

    Attributes
    ----------
    gains : ndarray
        The gains, ascending (V per unit of the reading).
    ripple : ndarray
        Voltage ripple over the final window, V RMS (:func:`voltage_ripple`); ``nan`` for a
        trial that diverged (its log holds still after it stopped).
    verdicts : list of Verdict
        :func:`classify`'s verdict per gain.
    """

    gains: np.ndarray
    ripple: np.ndarray
    verdicts: list[Verdict]

    @property
    def statuses(self) -> list[str]:
        """The verdicts' status words."""
        return [v.status for v in self.verdicts]


def ripple_scan(robot: Robot, gains, ki_ratio: float = 10.0, *, measure: str = "force",
                reference: float = 1.0, duration: float = 0.4, seed: int | None = 0,
                window: float = 0.1, block: float = 0.005, **classify_kw) -> RippleScan:
    """Run the loop of :func:`force_chatter_gain` once per gain (one batch) and measure the
    voltage ripple that its chatter verdict judges: the curve behind the chatter gain.

    Parameters are those of :func:`force_chatter_gain` (one ``seed``), plus :func:`classify`'s
    ``window`` and ``block``.
    """
    from .controllers import PI

    _check_clamped(robot)
    ki_ratio = _ki_ratio(ki_ratio)
    _reading_scale(robot.params, measure)
    g = np.sort(_finite_array(gains, "gains"))
    if g.size == 0 or np.any(g <= 0):
        raise ValueError("gains must be positive numbers")
    tr = simulate(robot, PI(g, ki_ratio * g, measure), float(reference), duration, seed=seed)
    ripple = voltage_ripple(tr.t, tr.voltage, window=window, block=block)
    ripple = np.where(tr.diverged, np.nan, ripple)
    verdicts = _classify_trace(tr, robot.params.v_max, window=window, block=block,
                               **classify_kw)
    return RippleScan(g, ripple, verdicts)


__all__ += ["voltage_ripple", "ChatterGain", "force_chatter_gain", "sampled_data_limit",
            "noise_limited_gain", "RippleScan", "ripple_scan", "LAB_FORCE_STEP",
            "LAB_FORCE_KI_RATIO", "LAB_CHATTER_GAINS", "staggered_set_points",
            "lab_force_chatter_gain"]


# ---------------------------------------------------------------------------------------------
# The stated choices behind the chatter verdict, for prose that quotes them
# ---------------------------------------------------------------------------------------------
def _defaults(fn, *names) -> dict:
    import inspect

    params = inspect.signature(fn).parameters
    return {name: params[name].default for name in names}


#: :func:`classify`'s chatter criterion, read from its defaults so that a notebook quoting the
#: criterion quotes what runs: ``window`` (s, the final stretch judged), ``block`` (s, the ripple
#: is measured about each block's mean, so only ripple faster than 1/block counts),
#: ``chatter_rms`` (V RMS, the threshold) and ``saturated_fraction``. These are the course
#: pack's choices (see :func:`classify`), not measured facts of the device.
CHATTER_CRITERION = MappingProxyType(_defaults(classify, "window", "block", "chatter_rms",
                                               "saturated_fraction"))
#: Seconds per trial of :func:`force_chatter_gain` and so of :func:`lab_force_chatter_gain`.
LAB_CHATTER_DURATION = _defaults(force_chatter_gain, "duration")["duration"]

__all__ += ["CHATTER_CRITERION", "LAB_CHATTER_DURATION"]
