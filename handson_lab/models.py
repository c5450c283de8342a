"""Linear state-space models of HandsOn-SEA, built from matrices rather than from SymPy.

These are the independent computations the notebooks check their symbolic derivations against:
the same physics written as first-order equations (x' = A x + B u) instead of Laplace-domain
algebra. All quantities are SI; angles of the motor shaft are in radians of the motor shaft.
"""

from __future__ import annotations

import control
import numpy as np

from .params import ParameterSet

__all__ = ["reflected_inertia", "back_emf_constant", "rigid_motor_ss"]


def back_emf_constant(p: ParameterSet) -> float:
    """Back-EMF constant ke in V*s/rad: the inverse of the handout's speed constant Kb."""
    return 1.0 / p.Kb


def reflected_inertia(p: ParameterSet) -> float:
    """Inertia felt at the motor shaft with a rigid drive train, kg*m^2.

    J = Ja + Jg + Jp / (rg*rc)^2: the gearhead inertia is taken as already referred to the motor
    shaft (see ``TABLE1['Jg'].reading``); the pulley turns rg*rc times slower than the motor; the
    handle is left out, as Figure 3's caption says.
    """
    return p.Ja + p.Jg + p.Jp / (p.rg * p.rc) ** 2


def rigid_motor_ss(p: ParameterSet, *, inductance: bool = True) -> control.StateSpace:
    """DC motor with a rigid drive train: voltage V (V) in, motor angle theta_a (rad) out.

    States are ``[theta_a, omega_a, i]`` (rad, rad/s, A); with ``inductance=False`` the current
    follows the voltage at once (L = 0) and the states are ``[theta_a, omega_a]``.
    """
    J, b, R, L, Km = reflected_inertia(p), p.bm, p.R, p.L, p.Km
    ke = back_emf_constant(p)
    if inductance:
        A = np.array([[0.0, 1.0, 0.0],
                      [0.0, -b / J, Km / J],
                      [0.0, -ke / L, -R / L]])
        B = np.array([[0.0], [0.0], [1.0 / L]])
        C = np.array([[1.0, 0.0, 0.0]])
        names = ["theta_a", "omega_a", "i"]
    else:
        A = np.array([[0.0, 1.0],
                      [0.0, -(b + Km * ke / R) / J]])
        B = np.array([[0.0], [Km / (R * J)]])
        C = np.array([[1.0, 0.0]])
        names = ["theta_a", "omega_a"]
    return control.ss(A, B, C, 0.0, inputs=["V"], outputs=["theta_a"], states=names)
