"""Which imperfections of the real device a simulation includes: one switch each.

>>> Nonidealities().replace(friction=False).friction
False
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

__all__ = ["Nonidealities", "NONLINEAR"]

#: The switches that make the robot nonlinear (or random); the others are linear dynamics.
NONLINEAR: tuple[str, ...] = ("voltage_saturation", "encoder_quantization", "force_quantization",
                              "friction", "sensor_noise")


@dataclass(frozen=True)
class Nonidealities:
    """Which imperfections of the real device the simulation includes (each a plain switch).

    Attributes
    ----------
    voltage_saturation : bool
        Clip the command to +-``v_max`` (24 V; DRV8801 on a 24 V supply, device-facts.md).
    computation_delay : bool
        Apply the voltage computed at ``t_k`` from ``t_(k+1)`` (one sample, 0.1 ms).
    encoder_quantization : bool
        Read the rotor angle in whole encoder counts (64 per motor revolution, device-facts.md).
    force_quantization : bool
        Read the flexure deflection in steps of ``q_defl`` (the paper's 0.05 N resolution).
    velocity_filter : bool
        Estimate velocity with the original filter 0.004988/(z - 0.995) on the differenced
        encoder angle; off: the raw backward difference.
    friction : bool
        Coulomb friction ``tau_c`` of the drive (the viscous ``bm`` is always on; it is linear).
    sensor_noise : bool
        Gaussian noise of standard deviation ``sigma_defl`` on the deflection reading (seeded).
    drive_compliance : bool
        The drive train's first vibration mode (``kg``, ``bg``); off: a rigid gear train.
    inductance : bool
        The motor inductance ``L``; off: the current follows the voltage at once.

    The sample-and-hold itself cannot be switched off, but its period can be changed
    (``Robot(ts=...)``); at other sample times the velocity filter keeps its corner frequency.
    """

    voltage_saturation: bool = True
    computation_delay: bool = True
    encoder_quantization: bool = True
    force_quantization: bool = True
    velocity_filter: bool = True
    friction: bool = True
    sensor_noise: bool = True
    drive_compliance: bool = True
    inductance: bool = True

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (bool, np.bool_)):
                raise ValueError(f"Nonidealities.{f.name} must be True or False, got {v!r}")

    @classmethod
    def ideal(cls) -> "Nonidealities":
        """Everything off: a linear, noise-free, unsaturated, delay-free plant (ZOH remains)."""
        return cls(**{f.name: False for f in dataclasses.fields(cls)})

    @classmethod
    def linear(cls) -> "Nonidealities":
        """The linear robot: every nonlinearity off (:data:`NONLINEAR`: saturation, both
        quantizations, friction, noise), every linear part of the device kept (drive-train
        mode, inductance, one-sample delay, velocity filter). The robot that a linear
        sampled-data model (a z-plane root locus, an eigenvalue) describes exactly.

        >>> Nonidealities.linear().friction, Nonidealities.linear().computation_delay
        (False, True)
        """
        return cls(**{name: False for name in NONLINEAR})

    def replace(self, **changes: bool) -> "Nonidealities":
        """A copy with some switches changed: ``Nonidealities().replace(friction=False)``."""
        unknown = [k for k in changes if k not in self.names()]
        if unknown:
            raise ValueError(f"unknown non-ideality {', '.join(map(repr, unknown))}; "
                             f"known: {', '.join(self.names())}")
        return dataclasses.replace(self, **changes)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The switches' names, in order."""
        return tuple(f.name for f in dataclasses.fields(cls))
