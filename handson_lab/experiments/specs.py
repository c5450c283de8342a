"""Two figures of the data sheet measured on the virtual robot: top speed, continuous force.

:mod:`handson_lab.calibration` compares them with the paper's published specifications.

>>> from handson_lab.robot import Robot
>>> round(speed_test(Robot()).rpm)          # rpm at the gear output, 24 V, handle free
131
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .._args import finite_array, positive
from ..controllers import lab_force_cascade
from ..models.environments import Clamped, Detached, Free, TorqueProfile
from ..robot.engine import simulate
from ..robot.virtual import Robot

__all__ = ["SpeedResult", "speed_test", "ContinuousForce", "continuous_force"]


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
    tr = simulate(r, lambda t, m, ref: volts, duration=positive(duration, "duration"), n=1)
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
    p = robot.params
    current = p.i_cont if current is None else positive(current, "current")
    sp = np.sort(finite_array(list(setpoints), "setpoints"))
    if sp.size < 2 or np.any(sp <= 0):
        raise ValueError("setpoints must be at least two positive forces (N)")
    ramp, hold = positive(ramp, "ramp"), positive(hold, "hold")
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
