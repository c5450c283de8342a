"""The original lab's Bode protocol run on the virtual robot: the sine sweep.

The reference is ``bias + A*sin(2*pi*f*tau)`` with ``tau`` the time since the trial began (the
original restarts the phase at every trial), f = 0.5, 1.0, ... 12 Hz, 4 s per trial, the
measured signal logged every 0.02 s (200 samples a trial); each trial is then fitted as
``Bode_fit.m`` does (:mod:`handson_lab.measure.sine`). The result is a
:class:`~handson_lab.measure.SweepResult`, the type a real robot's log gives too.

Two things in the original files a student should know: their Bode plots use ``20*log(vgain)``,
which in MATLAB is the *natural* logarithm, so their "dB" axis is 2.3 times too small
(:func:`~handson_lab.measure.measured_bandwidth` uses ``20*log10``; ``scale="matlab_ln"``
reproduces their axis); and the fit has no offset term (see :mod:`handson_lab.measure.sine`).

>>> from handson_lab.controllers import lab_force_cascade
>>> from handson_lab.robot import Robot
>>> sweep = sine_sweep(Robot(), lab_force_cascade(), 1.0, -1.5, frequencies=(1.0, 4.0))
>>> [round(float(g), 2) for g in sweep.gains]
[1.03, 0.99]
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .._args import finite_array, positive
from ..measure.sweep import LAB_FREQUENCIES, SweepResult
from ..robot.engine import simulate
from ..robot.virtual import Robot

__all__ = ["sine_sweep", "sweep_reference"]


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
        The same type as :meth:`SweepResult.from_log` gives for a log of the real robot, with
        ``diverged_at`` and ``saturated_fraction`` filled in.

    See Also
    --------
    handson_lab.measure.SweepResult.from_log : the same analysis of a real robot's log.
    """
    amplitude = positive(amplitude, "amplitude")
    if not math.isfinite(bias):
        raise ValueError(f"bias must be finite, got {bias!r}")
    freqs = finite_array(list(frequencies), "frequencies")
    if freqs.size == 0 or np.any(freqs <= 0):
        raise ValueError("frequencies must be positive numbers")
    trial_time = positive(trial_time, "trial_time")
    log_period = positive(log_period, "log_period")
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
    return SweepResult.from_samples(
        t_all, y_all, amplitude, bias, frequencies=freqs, trial_time=trial_time,
        samples_per_trial=spt, fit_start=fit_start, fit_stop=fit_stop, with_offset=with_offset,
        signal=signal, source="virtual robot", diverged_at=np.asarray(diverged_at, dtype=float),
        saturated_fraction=np.asarray(sat, dtype=float))
