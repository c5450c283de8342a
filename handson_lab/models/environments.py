"""What the handle meets: the boundary conditions of the robot's linear plant.

An environment says which handle states the plant has (a free handle has its own inertia; a
clamped or prescribed one has none), which inputs enter besides the voltage (an anchor angle, a
prescribed motion, an external torque), and what it adds to the handle (a hand's mass, stiffness
and damping). :func:`handson_lab.models.plant.plant_model` builds the matrices from that;
:mod:`handson_lab.robot` re-exports these classes, since they are how a robot is set up.

=================== ===============================================================
environment         the handle
=================== ===============================================================
:class:`Free`        moves with the flexure, inertia ``Jh`` only (Module 1)
:class:`Clamped`     fixed to a rigid wall (Modules 2, 3 and 6)
:class:`Detached`    no pulley: the pinion lifted off, the motor and gearhead alone
:class:`Hand`        held by a hand: a mass-spring-damper along its path
:class:`PositionProfile` moved along a prescribed angle (an ideal position source)
:class:`TorqueProfile`   pushed by an external torque
=================== ===============================================================

>>> from handson_lab.device import DEVICE
>>> [round(x, 6) for x in Hand().handle_terms(DEVICE)]   # kg*m^2, N*m/rad, N*m*s/rad
[0.000769, 0.7688, 0.015376]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ..params import TABLE2, ParameterSet

__all__ = ["Environment", "Free", "Clamped", "Detached", "Hand", "PositionProfile",
           "TorqueProfile", "hand_parameters"]

Profile = Callable[[np.ndarray], np.ndarray] | float


def _sample_profile(profile: Profile, t: np.ndarray, name: str) -> np.ndarray:
    if callable(profile):
        y = np.asarray(profile(t), dtype=float)
        if y.shape == ():
            y = np.full(t.shape, float(y))
        if y.shape != t.shape:
            raise ValueError(f"{name}(t) must return an array shaped like t {t.shape}, "
                             f"got {y.shape}")
    else:
        try:
            y = np.full(t.shape, float(profile))
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a number or a function of time, "
                             f"got {profile!r}") from None
    if not np.all(np.isfinite(y)):
        raise ValueError(f"{name} has non-finite values")
    return y


class Environment:
    """What the handle meets. Subclasses say which handle states exist and which inputs enter."""

    #: names of the environment's input signals (columns after V and the friction torque)
    inputs: tuple[str, ...] = ()
    #: whether the handle has its own states (theta_h, omega_h)
    handle_states: bool = True
    #: whether the pinion drives the pulley (False: the friction drive is disengaged)
    pulley: bool = True
    #: whether the handle's angle is an input (an ideal position source moves it)
    prescribed: bool = False

    def handle_terms(self, p: ParameterSet) -> tuple[float, float, float]:
        """Extra (inertia, stiffness to ground, damping to ground) on the handle, pulley side."""
        return 0.0, 0.0, 0.0

    def signals(self, t: np.ndarray) -> np.ndarray:
        """Input values at the sample times ``t``: shape (len(t), len(inputs))."""
        return np.zeros((t.size, 0))


@dataclass(frozen=True)
class Free(Environment):
    """Nothing touches the handle: it moves with the flexure (inertia Jh only)."""


@dataclass(frozen=True)
class Clamped(Environment):
    """The handle is clamped to a rigid wall (theta_h = 0): Modules 2, 3 and 6."""

    handle_states = False


@dataclass(frozen=True)
class Detached(Environment):
    """The pinion lifted off the pulley: the motor and gearhead turn alone (Module 1).

    No pulley, flexure or handle: the gear node carries only the gearhead's inertia ``Jg``, the
    force reading carries only the sensor's noise and quantization (no force), and there is no
    workspace limit. The original lab's Module 1
    velocity test (15 rad/s at the gear output, from 0.5 Hz) would swing the pulley +-34 deg at
    0.5 Hz, close to the +-40 deg workspace, so the virtual lab runs it detached.
    """

    handle_states = False
    pulley = False


@dataclass(frozen=True)
class Hand(Environment):
    """A hand holding the handle: mass-spring-damper along the handle's path.

    Parameters
    ----------
    mass : float
        kg (effective hand and forearm mass at the handle).
    stiffness : float
        N/m; the spring pulls the handle towards ``anchor``.
    damping : float
        N*s/m.
    anchor : float or callable
        Where the hand wants the handle (rad, pulley side), constant or a function of time.

    See :func:`hand_parameters` for the default values' source.
    """

    mass: float = 0.2
    stiffness: float = 200.0
    damping: float = 4.0
    anchor: Any = 0.0
    inputs = ("theta_anchor",)

    def __post_init__(self):
        hand_parameters(self.mass, self.stiffness, self.damping)   # validates

    def handle_terms(self, p):
        return hand_parameters(self.mass, self.stiffness, self.damping, p.Lh)

    def signals(self, t):
        return _sample_profile(self.anchor, t, "Hand.anchor")[:, None]


@dataclass(frozen=True)
class PositionProfile(Environment):
    """The handle's angle is prescribed (an ideal position source, e.g. a hand shaking it).

    Parameters
    ----------
    angle : callable or float
        theta_h(t) in rad (pulley side); vectorized over a numpy array of times.
    velocity : callable, optional
        omega_h(t) in rad/s; by default the numerical derivative of ``angle`` at the samples.
    """

    angle: Any = 0.0
    velocity: Any = None
    inputs = ("theta_h", "omega_h")
    handle_states = False
    prescribed = True

    def signals(self, t):
        th = _sample_profile(self.angle, t, "PositionProfile.angle")
        if self.velocity is None:
            om = np.gradient(th, t) if t.size > 1 else np.zeros_like(th)
        else:
            om = _sample_profile(self.velocity, t, "PositionProfile.velocity")
        return np.column_stack([th, om])


@dataclass(frozen=True)
class TorqueProfile(Environment):
    """An external torque on the handle (N*m, positive along +theta), constant or tau(t).

    A force F (N) pushing at the handle's lever ``Lh`` is the torque ``F*Lh``.
    """

    torque: Any = 0.0
    inputs = ("tau_ext",)

    def signals(self, t):
        return _sample_profile(self.torque, t, "TorqueProfile.torque")[:, None]


def hand_parameters(mass: float = 0.2, stiffness: float = 200.0, damping: float = 4.0,
                    lever: float = TABLE2.Lh) -> tuple[float, float, float]:
    """A hand holding the handle, as rotational (inertia, stiffness, damping) about the pivot.

    Parameters
    ----------
    mass : float
        Effective mass of the hand and forearm at the handle (kg).
    stiffness : float
        Grip and arm stiffness along the handle's path (N/m).
    damping : float
        Damping along the handle's path (N*s/m).
    lever : float
        Distance from the pivot to the hand (m).

    Returns
    -------
    (J, k, b) : tuple of float
        kg*m^2, N*m/rad, N*m*s/rad, each the translational value times ``lever**2``.

    Notes
    -----
    The defaults are order-of-magnitude values for a relaxed grip from the haptics literature
    (effective mass 0.1-0.5 kg, stiffness 100-1000 N/m, damping 2-10 N*s/m); a student is
    expected to vary them.
    """
    for name, v in (("mass", mass), ("stiffness", stiffness), ("damping", damping),
                    ("lever", lever)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
    if lever <= 0:
        raise ValueError(f"lever must be > 0, got {lever!r}")
    L2 = lever * lever
    return mass * L2, stiffness * L2, damping * L2
