"""Verdicts on a run: from its voltage (chatter) or from its physical output (oscillation).

Two criteria, for two questions:

- :func:`classify_run` (stable, chattering, saturated or diverged) judges the logged *voltage*:
  the course pack's practical limit of Modules 1 to 3, as the original lab's "raise the gain
  until chatter is observed". :func:`voltage_ripple` is the number it judges;
  :data:`CHATTER_CRITERION` its thresholds, for prose that quotes them. Amplified sensor noise
  sets it off far below a loop's dynamic limit, and it hardly sees an oscillation slower than
  about 50 Hz.
- :func:`oscillation_verdict` (stable, oscillating or diverged) judges the *physical output*
  (the flexure's force, a motor or handle angle): a run oscillates when its output holds a
  tone that stands above the sensor's resolution, above the broadband floor around it, and in
  every one of the last few windows, at one frequency, without dying away.
  :func:`trace_oscillations` applies it to each trial of a
  :class:`~handson_lab.robot.Trace`; :data:`OSCILLATION_CRITERION` holds its thresholds.

>>> import numpy as np
>>> t = np.arange(4000) * 1e-4
>>> classify_run(t, 2.0 * np.sign(np.sin(2 * np.pi * 500 * t))).status    # a 2 V buzz
'chattering'
>>> classify_run(t, np.full(t.size, 3.0)).status
'stable'

A 20 Hz tone of 0.1 N, and white noise of three Hall counts (85/4096 N each), judged against
that count:

>>> t = np.arange(20000) * 1e-4                 # 2 s at 10 kHz
>>> count = 85 / 4096
>>> v = oscillation_verdict(t, -1.5 + 0.1 * np.sin(2 * np.pi * 20 * t), quantum=count)
>>> v.status, round(v.frequency, 1), round(v.amplitude, 3)
('oscillating', 20.0, 0.1)
>>> noise = np.random.default_rng(0).normal(0.0, 3 * count, t.size)
>>> oscillation_verdict(t, noise, quantum=count).status
'stable'
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from .._args import defaults, finite_array, positive

__all__ = ["RunVerdict", "classify_run", "classify_trials", "voltage_ripple", "CHATTER_CRITERION",
           "OscillationVerdict", "oscillation_verdict", "trace_oscillations",
           "OSCILLATION_CRITERION"]


@dataclass(frozen=True)
class RunVerdict:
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


def _block_ripple(u: np.ndarray, block: int) -> np.ndarray:
    """RMS of u about each block's own mean (the fast ripple), one value per whole block of the
    last axis."""
    nb = u.shape[-1] // block
    ub = u[..., : nb * block].reshape(u.shape[:-1] + (nb, block))
    return ub.std(axis=-1)


def classify_run(t, command, voltage=None, *, v_max: float = 24.0,
                 diverged_at: float = math.inf, window: float = 0.1, block: float = 0.005,
                 chatter_rms: float = 1.0, saturated_fraction: float = 0.5) -> RunVerdict:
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
        From :attr:`handson_lab.robot.Trace.diverged_at` (``inf`` if not diverged).
    window, block : float
        Seconds.
    chatter_rms : float
        Volts RMS.
    saturated_fraction : float
        In (0, 1].

    Returns
    -------
    RunVerdict

    See Also
    --------
    voltage_ripple : the number behind "chattering".
    classify_trials : this for every trial of a batch.
    handson_lab.analysis.stability : the verdict on a linear system, from its poles.
    """
    t = finite_array(t, "t")
    u = finite_array(command, "command")
    if u.shape != t.shape:
        raise ValueError(f"command must be shaped like t {t.shape}, got {u.shape}")
    v = np.clip(u, -v_max, v_max) if voltage is None else finite_array(voltage, "voltage")
    if v.shape != t.shape:
        raise ValueError(f"voltage must be shaped like t {t.shape}, got {v.shape}")
    positive(v_max, "v_max")
    positive(window, "window")
    positive(block, "block")
    positive(chatter_rms, "chatter_rms")
    if not 0 < saturated_fraction <= 1:
        raise ValueError(f"saturated_fraction must be in (0, 1], got {saturated_fraction!r}")
    if math.isfinite(diverged_at):
        return RunVerdict("diverged", float(diverged_at),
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
        return RunVerdict("saturated", onset(flags),
                       f"command beyond +-{v_max:g} V in {100 * frac:.0f} % of the final "
                       f"{window:g} s")
    level = voltage_ripple(t, v, window=window, block=block)
    if level > chatter_rms:
        flags = _block_ripple(v, nblk) > chatter_rms
        return RunVerdict("chattering", onset(flags),
                       f"voltage ripple {level:.2f} V RMS (> {chatter_rms:g} V) over the final "
                       f"{window:g} s")
    return RunVerdict("stable", math.inf,
                   f"voltage ripple {level:.3f} V RMS, saturated {100 * frac:.0f} % of the "
                   f"final {window:g} s")


def voltage_ripple(t, voltage, *, window: float = 0.1, block: float = 0.005):
    """The number behind :func:`classify_run`'s chatter verdict: the voltage's fast ripple, V RMS.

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
        Seconds, as in :func:`classify_run`.

    Returns
    -------
    float or ndarray
        One value per trial (a float for a 1-D ``voltage``).
    """
    t = finite_array(t, "t")
    v = np.asarray(voltage, dtype=float)
    if v.ndim not in (1, 2) or v.shape[-1] != t.size:
        raise ValueError(f"voltage must be shaped ({t.size},) or (trials, {t.size}), "
                         f"got {v.shape}")
    if t.size < 4:
        raise ValueError("need at least 4 samples")
    dt = float(t[1] - t[0])
    nblk = max(2, int(round(positive(block, "block") / dt)))
    nwin = max(nblk, int(round(positive(window, "window") / dt)))
    if nwin > t.size:
        raise ValueError(f"the run is shorter than the final window ({window} s)")
    level = np.sqrt(np.mean(_block_ripple(v[..., -nwin:], nblk) ** 2, axis=-1))
    return float(level) if v.ndim == 1 else level


def classify_trials(t, command, voltage, diverged_at, *, v_max: float = 24.0,
                    **criterion) -> list[RunVerdict]:
    """:func:`classify_run` for every trial of a batch: ``command`` and ``voltage`` shaped
    ``(trials, samples)``, ``diverged_at`` one time per trial (as a
    :class:`~handson_lab.robot.Trace` holds them); ``criterion`` as for :func:`classify_run`."""
    command = np.atleast_2d(command)
    voltage = np.atleast_2d(voltage)
    diverged_at = np.atleast_1d(diverged_at)
    return [classify_run(t, command[b], voltage[b], v_max=v_max, diverged_at=float(diverged_at[b]),
                         **criterion) for b in range(command.shape[0])]


#: :func:`classify_run`'s chatter criterion, read from its defaults so that a notebook quoting
#: the criterion quotes what runs: ``window`` (s, the final stretch judged), ``block`` (s, the
#: ripple is measured about each block's mean, so only ripple faster than 1/block counts),
#: ``chatter_rms`` (V RMS, the threshold) and ``saturated_fraction``. These are the course
#: pack's choices (see :func:`classify_run`), not measured facts of the device.
CHATTER_CRITERION = MappingProxyType(defaults(classify_run, "window", "block", "chatter_rms",
                                              "saturated_fraction"))


# -------------------------------------------------------------------------------------------
# The oscillation verdict: on the physical output, a sustained tone against broadband noise
# -------------------------------------------------------------------------------------------
_PAD = 8          # zero-padding of each window's FFT: the peak's frequency to 1/8 of a bin
_LOBE = 2.5       # bins each side of a peak left out of its floor (Hann's main lobe is +-2)
_REACH = 16       # bins each side of a peak, at least, over which its floor is taken
_CANDIDATES = 20  # the brightest local maxima of a window examined for a tone


@dataclass(frozen=True)
class OscillationVerdict(RunVerdict):
    """Whether a run's physical output oscillates: :func:`oscillation_verdict`'s answer.

    A :class:`RunVerdict` (``status``, ``time``, ``detail``, ``unstable``), with the numbers
    behind it.

    Attributes
    ----------
    status : str
        ``"stable"``, ``"oscillating"`` or ``"diverged"`` (also as :attr:`verdict`).
    time : float
        s: for an oscillation, the start of the first window of the run of windows, counted
        back from the end, in which the tone held (its onset, to one window); for a diverged
        run, when it diverged; ``inf`` for a stable run.
    detail : str
        The reason, in words (also as :attr:`reason`).
    frequency : float
        Hz: the dominant tone of the last window (``nan`` if diverged).
    amplitude : float
        Its peak amplitude in the signal's unit (N for a force).
    tonality : float
        The tone's power over the median power of the spectrum around it (its broadband
        floor), in the last window: a ratio of powers (10*log10 of it in dB).
    persistence : int
        Windows, counted back from the end, in which the tone held: above the amplitude
        threshold, tonal, and at the last window's frequency.
    trend : float
        The tone's amplitude at the last judged window over that at the first, from a fit of
        the log-amplitude over the judged windows (below 1: dying away; ``nan`` unless the tone
        persisted).
    threshold : float
        The amplitude a tone needed (signal unit): ``quanta * quantum``.
    per_window : tuple of tuple
        Per window, oldest first: ``(start s, frequency Hz, amplitude, tonality)``.
    """

    frequency: float = math.nan
    amplitude: float = 0.0
    tonality: float = 0.0
    persistence: int = 0
    trend: float = math.nan
    threshold: float = 0.0
    per_window: tuple = ()

    @property
    def verdict(self) -> str:
        """The status word: ``"stable"``, ``"oscillating"`` or ``"diverged"``."""
        return self.status

    @property
    def reason(self) -> str:
        """The reason, in words (:attr:`detail`)."""
        return self.detail


def _tonality(power: np.ndarray, j0: float, peak: float) -> float:
    """A peak's power over its floor: the larger of the median powers of the bins below and
    above it (an octave or at least _REACH bins each way, its main lobe left out), so that
    neither a sloping floor nor the leakage of a slow motion passes for a tone."""
    nb = power.size
    lo = np.arange(max(1, int(min(j0 / 2, j0 - _REACH))), int(math.ceil(j0 - _LOBE)))
    hi = np.arange(int(j0 + _LOBE) + 1, min(nb, int(math.ceil(max(2 * j0, j0 + _REACH))) + 1))
    floor = max(float(np.median(power[side])) for side in (lo, hi) if side.size)
    p = peak ** 2
    return p / floor if floor > 0 else (math.inf if p > 0 else 0.0)


def _window_tones(y: np.ndarray, n: int, j_lo: int, dt: float, threshold: float,
                  tonality: float):
    """The tone of each row of ``y`` (windows of ``n`` samples), from native bin ``j_lo`` up:
    frequency (Hz), peak amplitude and tonality. The tone is the brightest local maximum that
    is both above ``threshold`` and tonal; failing that, the brightest one."""
    x = np.arange(n) - (n - 1) / 2.0
    yc = y - y.mean(axis=1, keepdims=True)
    yc = yc - np.outer(yc @ x / (x @ x), x)                 # remove each window's linear trend
    w = np.hanning(n)
    amp = 2.0 * np.abs(np.fft.rfft(yc * w, _PAD * n, axis=1)) / w.sum()   # a sine's amplitude
    power = amp[:, ::_PAD] ** 2                            # the native DFT bins
    top = amp.shape[1] - 2
    out = np.zeros((y.shape[0], 3))
    for i, a in enumerate(amp):
        band = a[j_lo * _PAD: top + 1]
        k = j_lo * _PAD + np.flatnonzero((band >= a[j_lo * _PAD - 1: top])
                                         & (band > a[j_lo * _PAD + 1: top + 2]))
        if k.size == 0:                                    # nothing moves: no peak at all
            out[i] = (j_lo / (n * dt), 0.0, 0.0)
            continue
        k = k[np.argsort(a[k])[::-1][:_CANDIDATES]]

        def tone(kk):
            return (float(kk) / (_PAD * n * dt), float(a[kk]),
                    _tonality(power[i], kk / _PAD, float(a[kk])))

        # brightest first: the first tonal one above the threshold, else the brightest (a
        # tonality is worth computing only above the threshold, where the candidates begin)
        out[i] = next((c for c in map(tone, k[a[k] >= threshold]) if c[2] >= tonality),
                      None) or tone(k[0])
    return out[:, 0], out[:, 1], out[:, 2]


def oscillation_verdict(t, y, *, quantum: float, quanta: float = 2.0, window: float = 0.5,
                        windows: int = 3, tonality: float = 100.0, drift: float = 0.1,
                        decay: float = 0.5, min_cycles: float = 5.0,
                        diverged_at: float = math.inf) -> OscillationVerdict:
    """Whether a run's physical output oscillates, as opposed to carrying broadband noise.

    The end of the record is cut into windows of ``window`` seconds. In each, the linear trend
    is removed and the spectrum taken (Hann window, zero-padded eightfold) between
    ``min_cycles`` cycles per window and Nyquist; each peak has an amplitude (that of the sine
    it would be) and a **tonality**: its power over its broadband floor, the larger of the
    median powers of the bins below and of the bins above it (an octave, or at least 16 bins,
    each way; its main lobe left out), so that neither a sloping floor nor the leakage of a
    slow motion passes for a tone. The window's tone is the brightest peak that passes 1. and
    2. below (else the brightest peak). The run **oscillates** when, in each of the last
    ``windows`` windows:

    1. the tone's amplitude is at least ``quanta`` steps of the sensor (``quantum``): a motion
       the sensor resolves, not a flicker of its last count. The step is a sourced figure of
       the signal's sensor: for the handle force, one Hall ADC count, 85/4096 N = 0.021 N as
       built (original-lab.md, "hall2Force"), or the paper's 0.05 N force resolution
       (device-facts.md) on the plain robot; for the motor angle, one encoder count
       (2*pi/64 rad);
    2. it is **tonal**: ``tonality`` or more (100 = 20 dB). For white noise the native bins'
       powers are exponentially distributed with median ln 2 times their mean, so a bin
       passes 100 times the median (69 times the mean) with probability e^-69; even with the
       floor's estimate from a few tens of bins at half its value, that stays below 1e-12
       per window of thousands of bins: noise, however large, is not a tone;
    3. it **persists**: the same frequency in every window (within ``drift`` of the last
       window's, or two bins), and it is **not dying away**: the fitted amplitude at the last
       judged window is at least ``decay`` times that at the first (a ring-down is not an
       oscillation).

    Otherwise the run is **stable**, and the reason says which condition failed. A trial
    stopped by the simulation (``diverged_at`` finite) is **diverged**.

    Judge a run that holds a constant (or slowly moving) reference, after its transient: a
    driven sine is a tone too.

    Parameters
    ----------
    t : array_like
        Sample times (s), uniformly spaced, 1-D.
    y : array_like
        The physical output, like ``t`` (the flexure force in N, an angle in rad, ...).
    quantum : float
        One step of that signal's sensor, in its unit (see 1. above).
    quanta : float
        The amplitude threshold in steps (peak amplitude; 2 steps is a swing of 4 counts).
    window : float
        Seconds per window: the frequency resolution is 1/window, the slowest tone judged
        ``min_cycles / window`` (10 Hz at the defaults; 1 s windows judge tones from 5 Hz).
    windows : int
        Windows, at the end of the record, the tone must hold in (>= 2).
    tonality : float
        Power ratio over the floor (> 1).
    drift : float
        Relative frequency change allowed between windows, in (0, 1).
    decay : float
        Smallest ratio of last to first amplitude that is not dying away, in (0, 1].
    min_cycles : float
        Cycles per window of the slowest tone judged (>= 4.5: a tone needs floor below it).
    diverged_at : float
        From :attr:`handson_lab.robot.Trace.diverged_at` (``inf`` if not diverged).

    Returns
    -------
    OscillationVerdict

    Raises
    ------
    ValueError
        If an argument is malformed, or the record is shorter than ``windows * window``.

    See Also
    --------
    trace_oscillations : this for every trial of a trace.
    classify_run : the voltage-ripple (chatter) criterion of Modules 1 to 3.
    handson_lab.experiments.force_loop_critical_gain : the limit a linear model predicts.
    """
    t = finite_array(t, "t")
    try:
        y = np.asarray(y, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("y must be an array of numbers") from None
    if y.shape != t.shape:
        raise ValueError(f"y must be shaped like t {t.shape}, got {y.shape}")
    quantum = positive(quantum, "quantum")
    quanta = positive(quanta, "quanta")
    window = positive(window, "window")
    if not (isinstance(windows, (int, np.integer)) and windows >= 2):
        raise ValueError(f"windows must be an integer >= 2, got {windows!r}")
    if not (isinstance(tonality, (int, float, np.integer, np.floating)) and tonality > 1
            and math.isfinite(tonality)):
        raise ValueError(f"tonality must be a power ratio > 1, got {tonality!r}")
    if not (isinstance(drift, (int, float, np.integer, np.floating)) and 0 < drift < 1):
        raise ValueError(f"drift must be in (0, 1), got {drift!r}")
    if not (isinstance(decay, (int, float, np.integer, np.floating)) and 0 < decay <= 1):
        raise ValueError(f"decay must be in (0, 1], got {decay!r}")
    if not (isinstance(min_cycles, (int, float, np.integer, np.floating))
            and math.isfinite(min_cycles) and min_cycles >= _LOBE + 2):
        raise ValueError(f"min_cycles must be a number >= {_LOBE + 2:g} (a tone needs bins of "
                         f"floor below it), got {min_cycles!r}")
    threshold = quanta * quantum
    if not isinstance(diverged_at, (int, float, np.integer, np.floating)) or diverged_at != \
            diverged_at:
        raise ValueError(f"diverged_at must be a time in s or inf, got {diverged_at!r}")
    if math.isfinite(diverged_at):
        return OscillationVerdict("diverged", float(diverged_at),
                                  f"a state left its physical bounds at t = {diverged_at:.4f} s",
                                  threshold=threshold)
    if not np.all(np.isfinite(y)):
        raise ValueError("y has non-finite values")
    if t.size < 2:
        raise ValueError("t must hold at least 2 samples")
    dt = float(t[1] - t[0])
    if not (dt > 0 and np.allclose(np.diff(t), dt, rtol=1e-6, atol=0.0)):
        raise ValueError("t must be uniformly spaced and increasing")
    n = int(round(window / dt))
    j_lo = int(math.ceil(min_cycles))
    if n // 2 - j_lo < 4 * _REACH:
        raise ValueError(f"window ({window:g} s) must hold at least "
                         f"{2 * (j_lo + 4 * _REACH)} samples of {dt:g} s")
    count = t.size // n
    if count < windows:
        raise ValueError(f"the record ({t.size * dt:.4g} s) is shorter than the {windows} "
                         f"windows of {window:g} s judged; simulate longer or shorten window")
    start = t.size - count * n
    freq, amp, ton = _window_tones(y[start:].reshape(count, n), n, j_lo, dt, threshold,
                                   tonality)
    starts = t[start::n][:count]
    per_window = tuple((float(s), float(f), float(a), float(g))
                       for s, f, a, g in zip(starts, freq, amp, ton))
    f_last, a_last, g_last = float(freq[-1]), float(amp[-1]), float(ton[-1])
    tol = max(drift * f_last, 2.0 / (n * dt))
    holds = (amp >= threshold) & (ton >= tonality) & (np.abs(freq - f_last) <= tol)
    persistence = int(np.argmin(holds[::-1])) if not holds.all() else count
    span = (windows - 1) * n * dt
    unit = f"{quanta:g} steps of {quantum:.4g}"
    db = 10 * math.log10(g_last) if 0 < g_last < math.inf else (math.inf if g_last else -math.inf)
    tone = f"{a_last:.3g} at {f_last:.1f} Hz"
    figures = dict(frequency=f_last, amplitude=a_last, tonality=g_last,
                   persistence=persistence, threshold=threshold, per_window=per_window)
    if a_last < threshold:
        return OscillationVerdict(
            "stable", math.inf, f"no tone of {threshold:.3g} ({unit}) or more: " + (
                f"the strongest peak is {tone}" if a_last > 0 else "the output holds still"),
            **figures)
    if g_last < tonality:
        return OscillationVerdict(
            "stable", math.inf, f"broadband, not a tone: the strongest peak ({tone}) stands "
            f"{db:.1f} dB over the floor around it (< {10 * math.log10(tonality):.0f} dB)",
            **figures)
    if persistence < windows:
        return OscillationVerdict(
            "stable", math.inf, f"not persistent: a tone of {tone} held in the last "
            f"{persistence} of the {windows} windows of {window:g} s judged", **figures)
    k = np.arange(windows, dtype=float)
    slope = np.polyfit(k, np.log(amp[-windows:]), 1)[0]
    trend = float(np.exp(slope * (windows - 1)))
    figures["trend"] = trend
    if trend < decay:
        return OscillationVerdict(
            "stable", math.inf, f"dying away: a tone of {tone} fell to {trend:.2f} of its "
            f"amplitude over {span:.3g} s (< {decay:g})", **figures)
    return OscillationVerdict(
        "oscillating", float(starts[count - persistence]),
        f"a sustained tone of {tone} ({a_last / quantum:.1f} steps of {quantum:.4g}), "
        f"{db:.1f} dB over its floor, in each of the last {persistence} windows of "
        f"{window:g} s; amplitude ratio {trend:.2f} over {span:.3g} s", **figures)


def trace_oscillations(trace, signal: str = "force", *, quantum: float,
                       **criterion) -> list[OscillationVerdict]:
    """:func:`oscillation_verdict` for every trial of a trace.

    Parameters
    ----------
    trace : handson_lab.robot.Trace
        What a run logged (anything with ``t``, ``signal(name)`` and ``diverged_at``).
    signal : str
        The physical output judged: ``"force"`` (the flexure's true force, N; default),
        ``"theta_a"`` (rad, motor), ``"theta_p"`` (rad, pulley), or a measured signal.
    quantum : float
        One step of that signal's sensor, in its unit
        (:func:`handson_lab.experiments.sensor_quantum` reads it off a robot).
    **criterion :
        The other keywords of :func:`oscillation_verdict`.

    Returns
    -------
    list of OscillationVerdict
        One per trial.
    """
    y = np.atleast_2d(np.asarray(trace.signal(signal), dtype=float))
    diverged_at = np.broadcast_to(np.atleast_1d(trace.diverged_at), (y.shape[0],))
    return [oscillation_verdict(trace.t, y[b], quantum=quantum, diverged_at=float(diverged_at[b]),
                                **criterion) for b in range(y.shape[0])]


#: :func:`oscillation_verdict`'s thresholds, read from its defaults: ``quanta`` (the tone's
#: amplitude in sensor steps), ``window`` (s) and ``windows`` (how many, at the end, it must
#: hold in), ``tonality`` (power over the floor around the peak), ``drift`` (relative frequency
#: change allowed), ``decay`` (smallest last/first amplitude ratio) and ``min_cycles`` (cycles
#: per window of the slowest tone). The step itself is the sensor's sourced figure, an
#: argument.
OSCILLATION_CRITERION = MappingProxyType(defaults(
    oscillation_verdict, "quanta", "window", "windows", "tonality", "drift", "decay",
    "min_cycles"))
