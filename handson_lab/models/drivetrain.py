"""Figure 3 of the handout: the two-inertia drive train (its first vibration mode) and the sensor.

The handout's Figure 3 is a linear analog of HandsOn-SEA: the rotor ``J1`` (damping ``b1``)
drives, through the spring-damper ``k2, bg`` that stands for the drive train's first vibration
mode, a second inertia ``J2`` (gearhead and reflected pulley, damping ``b2``); the pulley turns
``N = rg*rc`` times slower and carries the cross-flexure ``kf, bf`` to the handle. The handle's
inertia is neglected (Figure 3's caption).

Coordinates: ``theta_a`` and ``theta_2`` are *motor side* (radians of the motor shaft; the
pulley's physical angle is ``theta_p = theta_2 / N``); the handle's ``theta_h`` and the sensed
torque ``T_sens = kf*(theta_p - theta_h) + bf*(dtheta_p - dtheta_h)`` are *pulley side*. Torques
on the motor side are motor torques (N*m at the rotor).

Two things live here, for Modules 2 to 4 alike: the Laplace-domain equations of motion as SymPy
equations (the notebooks solve them where students see it), and the same physics as state-space
matrices (:meth:`TwoInertiaDrive.state_space`: the independent check, and the models the root
loci are drawn from).

>>> drive = TwoInertiaDrive.from_table1(TABLE1)      # Module 2 ex. 2's numbers
>>> round(drive.mode_frequency() / (2 * math.pi))     # Hz, the drive-train mode
500
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import lru_cache

import control
import numpy as np
import sympy as sp

from ..params import TABLE1, ParameterSet
from ..symbolic import solve_transfer_function, to_tf
from .motor import total_ratio

__all__ = ["s", "SYMBOLS", "HANDLES", "equations_of_motion", "symbolic_transfer_function",
           "TwoInertiaDrive", "K2_READINGS"]

s = sp.Symbol("s")

#: The symbols of Figure 3 (positive parameters) and its Laplace-domain signals.
SYMBOLS = dict(zip(
    ["J1", "b1", "J2", "b2", "k2", "bg", "kf", "bf", "N"],
    sp.symbols("J_1 b_1 J_2 b_2 k_2 b_g k_f b_f N", positive=True)))
SYMBOLS.update(dict(zip(["T_act", "Theta_a", "Theta_2", "Theta_h", "T_sens"],
                        sp.symbols("T_act Theta_a Theta_2 Theta_h T_sens"))))

#: Where the handle is: not attached (kf, bf neglected: Module 2 ex. 1–2), fixed to a rigid
#: wall (Module 2 ex. 3, Module 3), or moved by a given Theta_h (Module 4's output impedance).
HANDLES = ("free", "clamped", "moved")


def _check_handle(handle: str) -> None:
    if handle not in HANDLES:
        raise ValueError(f"handle must be one of {HANDLES}, got {handle!r}")


def equations_of_motion(handle: str = "free") -> list[sp.Eq]:
    """Newton's law for each inertia of Figure 3, Laplace domain, zero initial conditions.

    Returns ``[rotor, second inertia, sensor]``; the last defines ``T_sens`` (pulley side).
    With ``handle="free"`` the flexure carries no torque (kf, bf neglected) and ``T_sens = 0``;
    with ``"clamped"`` the handle is fixed (``Theta_h = 0``); with ``"moved"`` ``Theta_h`` is an
    input.
    """
    _check_handle(handle)
    S = SYMBOLS
    Ta, Tha, Th2, Thh, Ts = S["T_act"], S["Theta_a"], S["Theta_2"], S["Theta_h"], S["T_sens"]
    coupling = (S["k2"] + S["bg"] * s) * (Tha - Th2)
    if handle == "free":
        sensor = sp.Eq(Ts, 0)
    else:
        thh = 0 if handle == "clamped" else Thh
        sensor = sp.Eq(Ts, (S["kf"] + S["bf"] * s) * (Th2 / S["N"] - thh))
    rotor = sp.Eq(S["J1"] * s**2 * Tha + S["b1"] * s * Tha + coupling, Ta)
    # The flexure's torque T_sens acts on the pulley; through the reduction N it is T_sens/N
    # on the motor-side second inertia.
    second = sp.Eq(S["J2"] * s**2 * Th2 + S["b2"] * s * Th2 - coupling + Ts / S["N"], 0)
    return [rotor, second, sensor]


_OUTPUTS = {"theta_a": "Theta_a", "theta_2": "Theta_2", "T_sens": "T_sens"}


@lru_cache(maxsize=None)
def symbolic_transfer_function(handle: str, output: str) -> sp.Expr:
    """``output / T_act`` solved from :func:`equations_of_motion` (``output`` as in
    :meth:`TwoInertiaDrive.state_space`)."""
    if output not in _OUTPUTS:
        raise ValueError(f"output must be one of {tuple(_OUTPUTS)}, got {output!r}")
    unknowns = [SYMBOLS[v] for v in _OUTPUTS.values()]
    return solve_transfer_function(equations_of_motion(handle), unknowns, SYMBOLS[_OUTPUTS[output]],
                 SYMBOLS["T_act"])


#: The two readings of Module 2 ex. 2's "k2 = 4000/rq Nm/rad" (see
#: :meth:`TwoInertiaDrive.from_table1`).
K2_READINGS = {"N-mm/rad": 1e-3, "N-m/rad": 1.0}


@dataclass(frozen=True)
class TwoInertiaDrive:
    """Figure 3's two-inertia drive train and flexure, in numbers: SI, motor side except
    ``kf``, ``bf`` (pulley side).

    J1, J2 in kg*m^2; b1, b2, bg in N*m*s/rad; k2 in N*m/rad; kf in N*m/rad; bf in
    N*m*s/rad; N (= rg*rc) dimensionless.
    """

    J1: float
    b1: float
    J2: float
    b2: float
    k2: float
    N: float
    kf: float = 0.0
    bg: float = 0.0
    bf: float = 0.0

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"TwoInertiaDrive.{f.name} must be a finite number, got {v!r}")
            positive = f.name in ("J1", "J2", "k2", "N")
            if (positive and v <= 0) or v < 0:
                raise ValueError(f"TwoInertiaDrive.{f.name} must be "
                                 f"{'>' if positive else '>='} 0, got {v}")

    def replace(self, **changes) -> "TwoInertiaDrive":
        """A copy with some numbers changed (``drive.replace(kf=0.5)``)."""
        from dataclasses import replace

        return replace(self, **changes)

    def subs(self) -> dict:
        """SymPy substitutions for :data:`SYMBOLS`."""
        return {SYMBOLS[f.name]: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_table1(cls, p: ParameterSet = TABLE1, *, k2_reading: str = "N-mm/rad",
                    kf: float | None = None) -> "TwoInertiaDrive":
        """Module 2 ex. 2's crude approximation of Figure 3, from a Table 1 parameter set.

        The handout's line reads ``J1 = Ja, b1 = kb*km/R, J2 = Jq + Jp/(rq*rp)^2, b2 = bm,
        k2 = 4000/rq Nm/rad``. Read here as: ``Jq`` = Jg, ``rq`` = rg, ``rp`` = rc (typos);
        ``kb`` the back-EMF constant 1/Kb (the units of Table 1's Kb do not work in b1); ``k2`` =
        4000/rg in the unit ``k2_reading`` ("N-mm/rad", like the neighbouring table, or "N-m/rad"
        as printed). ``kf`` (pulley side, N*m/rad) defaults to Table 1's.
        """
        if k2_reading not in K2_READINGS:
            raise ValueError(f"k2_reading must be one of {tuple(K2_READINGS)}, "
                             f"got {k2_reading!r}")
        N = total_ratio(p)
        return cls(J1=p.Ja, b1=p.Km / (p.Kb * p.R), J2=p.Jg + p.Jp / N**2, b2=p.bm,
                   k2=4000.0 / p.rg * K2_READINGS[k2_reading], N=N, kf=p.kf if kf is None else kf)

    def mode_frequency(self) -> float:
        """Undamped frequency of the drive-train mode with the handle free, rad/s:
        sqrt(k2 (1/J1 + 1/J2))."""
        return math.sqrt(self.k2 * (1 / self.J1 + 1 / self.J2))

    def state_space(self, *, handle: str = "free", output: str = "theta_a"
                    ) -> control.StateSpace:
        """Figure 3 as matrices: motor torque T_act (N*m) in, one output out.

        States ``[theta_a, omega_a, theta_2, omega_2]`` (motor side). ``output`` is ``"theta_a"``,
        ``"theta_2"`` (both rad, motor side) or ``"T_sens"`` (N*m, pulley side; needs the handle
        ``"clamped"``). The handle ``"moved"`` is not a state-space case here (it has two inputs).
        """
        if handle not in ("free", "clamped"):
            raise ValueError(f"state_space takes handle 'free' or 'clamped', got {handle!r}")
        outputs = ("theta_a", "theta_2", "T_sens")
        if output not in outputs:
            raise ValueError(f"output must be one of {outputs}, got {output!r}")
        if output == "T_sens" and handle != "clamped":
            raise ValueError("T_sens needs the handle clamped (free, the flexure carries nothing)")
        f = self
        kf_m = f.kf / f.N**2 if handle == "clamped" else 0.0  # flexure seen from the motor side
        bf_m = f.bf / f.N**2 if handle == "clamped" else 0.0
        A = np.array([
            [0.0, 1.0, 0.0, 0.0],
            [-f.k2 / f.J1, -(f.b1 + f.bg) / f.J1, f.k2 / f.J1, f.bg / f.J1],
            [0.0, 0.0, 0.0, 1.0],
            [f.k2 / f.J2, f.bg / f.J2, -(f.k2 + kf_m) / f.J2, -(f.b2 + f.bg + bf_m) / f.J2],
        ])
        B = np.array([[0.0], [1.0 / f.J1], [0.0], [0.0]])
        C = {"theta_a": [[1.0, 0.0, 0.0, 0.0]], "theta_2": [[0.0, 0.0, 1.0, 0.0]],
             "T_sens": [[0.0, 0.0, f.kf / f.N, f.bf / f.N]]}[output]
        return control.ss(A, B, np.array(C), 0.0, inputs=["T_act"], outputs=[output],
                          states=["theta_a", "omega_a", "theta_2", "omega_2"])

    def transfer_function(self, *, handle: str = "free", output: str = "theta_a"
                          ) -> control.TransferFunction:
        """The transfer function ``output / T_act`` with these numbers: the symbolic solution of
        the equations of motion (:func:`symbolic_transfer_function`), substituted; compare
        :meth:`state_space`, the same physics as matrices."""
        return to_tf(symbolic_transfer_function(handle, output), s, self.subs())
