"""The virtual HandsOn-SEA as one object: its parameters, what the handle meets, its switches.

A :class:`Robot` is a frozen description; :func:`handson_lab.robot.simulate` runs it. Its linear
plant (:mod:`handson_lab.models.plant`) and the plant's zero-order-hold discretization are
computed once per robot and cached.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..device import DEVICE
from ..models.environments import Clamped, Environment
from ..models.motor import total_ratio
from ..models.plant import PlantModel, discretize_zoh, plant_model
from ..params import ParameterSet
from .chain import SignalChain
from .nonideal import Nonidealities
from .signals import flexure_step

__all__ = ["Robot"]


@dataclass(frozen=True)
class Robot:
    """The virtual HandsOn-SEA: parameters, what the handle meets, and which non-idealities.

    Parameters
    ----------
    params : ParameterSet
        Physical parameters (SI), by default :data:`handson_lab.device.DEVICE`.
    environment : Environment
        By default the handle is clamped (:class:`Clamped`).
    nonideal : Nonidealities
        By default all on.
    ts : float, optional
        Controller sample time (s); by default ``params.ts`` (0.1 ms).
    chain : SignalChain
        The firmware between sensors and controller; by default none of it (Modules 1 to 3),
        ``SignalChain.as_built()`` for the original force models.

    Examples
    --------
    >>> r = Robot().replace(kf=0.5, friction=False)   # compliant pivot, no Coulomb friction
    >>> r.params.kf, r.nonideal.friction
    (0.5, False)
    """

    params: ParameterSet = DEVICE
    environment: Environment = field(default_factory=Clamped)
    nonideal: Nonidealities = field(default_factory=Nonidealities)
    ts: float | None = None
    chain: SignalChain = field(default_factory=SignalChain)

    def __post_init__(self):
        if not isinstance(self.params, ParameterSet):
            raise ValueError(f"params must be a ParameterSet, got {type(self.params).__name__}")
        if not isinstance(self.environment, Environment):
            raise ValueError("environment must be Free(), Clamped(), Detached(), Hand(...), "
                             f"PositionProfile(...) or TorqueProfile(...), "
                             f"got {self.environment!r}")
        if not isinstance(self.nonideal, Nonidealities):
            raise ValueError(f"nonideal must be a Nonidealities, got {self.nonideal!r}")
        if not isinstance(self.chain, SignalChain):
            raise ValueError(f"chain must be a SignalChain, got {self.chain!r}")
        if self.ts is not None and not (math.isfinite(self.ts) and 0 < self.ts <= 0.01):
            raise ValueError(f"ts must be a sample time in (0, 0.01] s, got {self.ts!r}")

    @property
    def sample_time(self) -> float:
        """Controller sample time in s."""
        return float(self.params.ts if self.ts is None else self.ts)

    @property
    def N(self) -> float:
        """Total reduction motor shaft -> pulley, rg*rc."""
        return total_ratio(self.params)

    def replace(self, **changes) -> "Robot":
        """A copy with parameters, non-idealities, ``environment`` or ``ts`` changed.

        Keywords that name a parameter of ``params`` change it (SI units); keywords that name a
        switch of :class:`Nonidealities` change that; ``params=``, ``nonideal=``,
        ``environment=``, ``ts=`` and ``chain=`` replace those wholesale (applied first).
        """
        env = changes.pop("environment", self.environment)
        chain = changes.pop("chain", self.chain)
        ts = changes.pop("ts", self.ts)
        base_params = changes.pop("params", self.params)
        base_nonideal = changes.pop("nonideal", self.nonideal)
        if not isinstance(base_params, ParameterSet):
            raise ValueError(f"params must be a ParameterSet, got {base_params!r}")
        if not isinstance(base_nonideal, Nonidealities):
            raise ValueError(f"nonideal must be a Nonidealities, got {base_nonideal!r}")
        switches = {k: changes.pop(k) for k in list(changes) if k in Nonidealities.names()}
        unknown = [k for k in changes if k not in base_params]
        if unknown:
            raise ValueError(f"{', '.join(map(repr, unknown))} is neither a parameter of "
                             f"{base_params.name!r} nor a non-ideality "
                             f"({', '.join(Nonidealities.names())})")
        params = base_params.replace(**changes) if changes else base_params
        nonideal = base_nonideal.replace(**switches) if switches else base_nonideal
        return Robot(params, env, nonideal, ts, chain)

    @cached_property
    def plant(self) -> PlantModel:
        """The continuous-time linear plant for this configuration."""
        return plant_model(self.params, self.environment,
                           drive_compliance=self.nonideal.drive_compliance,
                           inductance=self.nonideal.inductance)

    @cached_property
    def discrete(self) -> tuple[np.ndarray, np.ndarray]:
        """``(Ad, Bd)``: the plant discretized exactly at the sample time (ZOH)."""
        return discretize_zoh(self.plant.A, self.plant.B, self.sample_time)

    @property
    def encoder_step(self) -> float:
        """One encoder count in rad of the motor shaft."""
        return 2.0 * math.pi / self.params.counts_per_rev

    @property
    def force_step(self) -> float:
        """One step of the force reading, N at the handle (:func:`~.signals.flexure_step`)."""
        return flexure_step(self.params, "force")

    def velocity_filter(self) -> tuple[float, float]:
        """``(a, b)`` of the velocity filter b/(z - a) at this sample time.

        At the device's 0.1 ms these are the published 0.995 and 0.004988; at another sample
        time the pole is moved to keep the same corner frequency and DC gain.
        """
        a0, b0, ts0 = self.params.filter_pole, self.params.filter_gain, self.params.ts
        ts = self.sample_time
        if math.isclose(ts, ts0, rel_tol=1e-12):
            return a0, b0
        a = a0 ** (ts / ts0)
        return a, b0 / (1.0 - a0) * (1.0 - a)

    def divergence_bounds(self) -> dict[str, float]:
        """Bounds beyond which a state counts as diverged: far beyond anything physical
        (1000x the stall current and the no-load speed at ``v_max``, which also holds when the
        voltage saturation is switched off), or the handle off its +-40 deg workspace."""
        p = self.params
        N = self.N
        ws = p.workspace
        w0 = p.v_max * p.Kb
        # a detached motor may turn for ever; with the pulley on, 1.5x the workspace is off it
        th = 1.5 * ws * N if self.environment.pulley else math.inf
        return {"i": 1e3 * p.v_max / p.R, "theta_a": th, "omega_a": 1e3 * w0,
                "theta_g": th, "omega_g": 1e3 * w0, "theta_h": ws, "omega_h": 1e3 * w0 / N}
