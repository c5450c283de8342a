"""Verdicts on a run from its logged voltage: stable, chattering, saturated or diverged.

The criterion (:func:`classify_run`) is the course pack's stated one: a practical limit, as the
original lab's "raise the gain until chatter is observed". :func:`voltage_ripple` is the number
it judges; :data:`CHATTER_CRITERION` its thresholds, for prose that quotes them.

>>> import numpy as np
>>> t = np.arange(4000) * 1e-4
>>> classify_run(t, 2.0 * np.sign(np.sin(2 * np.pi * 500 * t))).status    # a 2 V buzz
'chattering'
>>> classify_run(t, np.full(t.size, 3.0)).status
'stable'
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from .._args import defaults, finite_array, positive

__all__ = ["RunVerdict", "classify_run", "classify_trials", "voltage_ripple", "CHATTER_CRITERION"]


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
