"""The robot's signals: what a controller can read, and what a simulation logs.

:data:`MEASUREMENTS` names the sensor signals a controller sees at each sample
(:class:`Measurements`); a :class:`Trace` holds what a run logged. Controllers
(:mod:`handson_lab.controllers`) depend on these names only, not on the simulator.

The flexure's Hall sensor reads a deflection in steps of ``q_defl``; the torque and force
readings are that deflection times the pivot's stiffness (over the handle's lever for the
force). :func:`flexure_scale` and :func:`flexure_step` are the one place that conversion is
written.

>>> from handson_lab.device import DEVICE
>>> round(flexure_step(DEVICE, "force"), 4)       # N: one step of the force reading
0.05
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

__all__ = ["MEASUREMENTS", "FLEXURE_READINGS", "flexure_scale", "flexure_step", "Measurements",
           "Trace", "TRACE_SIGNALS"]

#: Names of the signals a controller can use, all computed from the sensors only (SI units):
#: ``theta_a`` encoder angle (rad, motor side); ``omega_a`` velocity estimate (rad/s, motor
#: side); ``velocity`` the same at the gear output (rad/s, /rg); ``theta_out`` encoder angle at
#: the gear output (rad, /rg); ``deflection`` flexure deflection reading (rad); ``torque``
#: flexure torque estimate kf*deflection (N*m); ``force`` handle force estimate torque/Lh (N);
#: ``handle_angle`` theta_a/N - deflection (rad, pulley side); ``handle_velocity``
#: omega_a/N (rad/s, pulley side; neglects the deflection's rate); ``pulley_angle``
#: theta_a/N (rad); ``pulley_velocity`` the pulley's speed as the signal chain measures it (rad/s:
#: the capture unit as built, else omega_a/N; :class:`~handson_lab.robot.chain.SignalChain`).
MEASUREMENTS: tuple[str, ...] = (
    "theta_a", "omega_a", "velocity", "theta_out", "deflection", "torque", "force",
    "handle_angle", "handle_velocity", "pulley_angle", "pulley_velocity",
)


#: The flexure readings among :data:`MEASUREMENTS`: the Hall sensor's deflection (rad), the
#: torque it means (N*m) and the force at the handle (N).
FLEXURE_READINGS: tuple[str, ...] = ("deflection", "torque", "force")


def _check_reading(measure: str) -> None:
    if measure not in FLEXURE_READINGS:
        raise ValueError(f"measure must be one of {', '.join(map(repr, FLEXURE_READINGS))} "
                         f"(the flexure's reading), got {measure!r}")


def flexure_scale(p, measure: str = "force") -> float:
    """A flexure reading per radian of deflection: 1, ``kf`` (N*m/rad) or ``kf/Lh`` (N/rad).

    A gain on that reading then has the unit of volts per unit of the reading (V/rad, V/(N*m),
    V/N). ``p`` is a parameter set with ``kf`` and ``Lh`` (a robot's ``params``).
    """
    _check_reading(measure)
    return {"deflection": 1.0, "torque": p.kf, "force": p.kf / p.Lh}[measure]


def flexure_step(p, measure: str = "force") -> float:
    """One step of a flexure reading, its resolution: ``q_defl`` (rad), ``kf*q_defl`` (N*m) or
    ``kf*q_defl/Lh`` (N, the paper's 0.05 N force resolution on the handout's flexure)."""
    _check_reading(measure)
    return {"deflection": p.q_defl, "torque": p.kf * p.q_defl,
            "force": p.kf * p.q_defl / p.Lh}[measure]


class Measurements:
    """The sensor signals at one sample, one entry per trial (arrays of shape ``(n,)``).

    Attribute names are those of :data:`MEASUREMENTS`. The arrays are views that the simulation
    overwrites at the next sample: copy them if you want to keep them.
    """

    __slots__ = MEASUREMENTS + ("_buf",)

    def __init__(self, buf: np.ndarray):
        self._buf = buf
        for k, name in enumerate(MEASUREMENTS):
            object.__setattr__(self, name, buf[k])

    def __repr__(self):
        return "Measurements(" + ", ".join(
            f"{n}={np.array2string(getattr(self, n), precision=4)}" for n in MEASUREMENTS) + ")"


@dataclass
class Trace:
    """What a simulation logged. Signal arrays have shape ``(trials, samples)``; SI units.

    Attributes
    ----------
    t : ndarray
        Sample times (s), shape ``(samples,)``.
    reference : ndarray
        The reference the controller was given.
    command : ndarray
        The controller's output before saturation (V).
    voltage : ndarray
        The terminal voltage applied from this sample to the next (V).
    current : ndarray
        Motor current (A).
    theta_a, omega_a : ndarray
        True rotor angle (rad) and speed (rad/s), motor side.
    theta_p : ndarray
        True pulley angle (rad, pulley side).
    theta_h, omega_h : ndarray
        Handle angle (rad) and speed (rad/s), pulley side (prescribed or zero if not free).
    force : ndarray
        True force at the handle, flexure torque / Lh (N), damping included.
    theta_a_meas, omega_a_meas, velocity_meas, force_meas : ndarray
        What the controller saw: encoder angle, velocity estimate (motor side and gear output)
        and the force reading (with the signal chain as built: filtered, held, dead zone).
    pulley_velocity_meas : ndarray
        The pulley's measured speed (rad/s; the capture unit's with the chain as built).
    diverged_at : ndarray
        Time (s) at which each trial diverged, ``inf`` if it did not.
    ts : float
        Controller sample time (s).
    samples_run : int
        Samples actually simulated (fewer than requested if every trial diverged and the run
        stopped early; the log then holds its last values).
    final_state : ndarray
        Internal simulation state at the end, for :func:`simulate` ``initial=`` (continuation).
    """

    t: np.ndarray
    reference: np.ndarray
    command: np.ndarray
    voltage: np.ndarray
    current: np.ndarray
    theta_a: np.ndarray
    omega_a: np.ndarray
    theta_p: np.ndarray
    theta_h: np.ndarray
    omega_h: np.ndarray
    force: np.ndarray
    theta_a_meas: np.ndarray
    omega_a_meas: np.ndarray
    velocity_meas: np.ndarray
    force_meas: np.ndarray
    pulley_velocity_meas: np.ndarray
    diverged_at: np.ndarray
    ts: float
    samples_run: int = 0
    final_state: np.ndarray = field(repr=False, default=None)

    @property
    def n_trials(self) -> int:
        """Number of trials (rows)."""
        return self.theta_a.shape[0]

    @property
    def diverged(self) -> np.ndarray:
        """Boolean per trial: did it diverge?"""
        return np.isfinite(self.diverged_at)

    def trial(self, k: int) -> "Trace":
        """The trace of trial ``k`` alone (signal arrays keep their 2-D shape, one row)."""
        if not -self.n_trials <= k < self.n_trials:
            raise IndexError(f"trial {k} of {self.n_trials}")
        rows = slice(k, k + 1) if k >= 0 else slice(k, k + 1 or None)
        return dataclasses.replace(self, **{
            f.name: getattr(self, f.name)[rows] for f in dataclasses.fields(self)
            if f.name in TRACE_SIGNALS or f.name == "diverged_at"})

    def signal(self, name: str) -> np.ndarray:
        """A logged signal by name (``"force_meas"``, ``"velocity_meas"``, ...)."""
        aliases = {"velocity": "velocity_meas", "measured_force": "force_meas"}
        name = aliases.get(name, name)
        if name in ("t", "ts", "final_state", "diverged_at", "samples_run") or \
                name not in {f.name for f in dataclasses.fields(self)}:
            raise ValueError(f"no logged signal {name!r}; signals: "
                             f"{', '.join(TRACE_SIGNALS)}")
        return getattr(self, name)


TRACE_SIGNALS = tuple(f.name for f in dataclasses.fields(Trace)
                      if f.name not in ("t", "diverged_at", "ts", "final_state", "samples_run"))

