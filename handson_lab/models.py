"""Linear state-space models of HandsOn-SEA, built from matrices rather than from SymPy.

These are the independent computations the notebooks check their symbolic derivations against:
the same physics written as first-order equations (x' = A x + B u) instead of Laplace-domain
algebra. All quantities are SI; angles of the motor shaft are in radians of the motor shaft.
"""

from __future__ import annotations

import control
import numpy as np

from .params import ParameterSet

__all__ = ["reflected_inertia", "back_emf_constant", "rigid_motor_ss", "sea_plant_ss"]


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

    ``p.bm`` is mechanical damping *on top of* the back-EMF term, the handout's model (reading
    (A) in Module 1). Table 1's bm is within 2 % of Km*ke/R, the back-EMF damping itself, so with
    :data:`~handson_lab.params.TABLE1` this counts that damping twice; the virtual robot's
    :data:`~handson_lab.device.DEVICE` replaces bm by a small mechanical term (reading (B)).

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


def sea_plant_ss(p: ParameterSet | None = None, environment=None, *,
                 drive_compliance: bool = True, inductance: bool = True) -> control.StateSpace:
    """The virtual robot's linear plant (Figure 3 with the handle) as a python-control system.

    The same matrices the simulation in :mod:`handson_lab.robot` discretizes, for linear
    analysis (poles, Bode plots, root loci) of the full model.

    Parameters
    ----------
    p : ParameterSet, optional
        By default :data:`handson_lab.device.DEVICE`.
    environment : handson_lab.robot.Environment, optional
        What the handle meets; by default clamped.
    drive_compliance, inductance : bool
        Keep the drive train's vibration mode and the motor inductance.

    Returns
    -------
    control.StateSpace
        Inputs ``V`` (V), ``tau_fric`` (N*m at the rotor) and the environment's inputs; outputs
        ``theta_a`` (rad, motor side), ``theta_p`` (rad, pulley side) and ``force`` (N at the
        handle, flexure torque / Lh including its damping); states as in
        :func:`handson_lab.robot.plant_model`.
    """
    from .device import DEVICE
    from .robot import Clamped, plant_model

    p = DEVICE if p is None else p
    env = Clamped() if environment is None else environment
    pm = plant_model(p, env, drive_compliance=drive_compliance, inductance=inductance)
    n = len(pm.states)
    C = np.zeros((3, n))
    D = np.zeros((3, len(pm.inputs)))
    C[0, pm.index("theta_a")] = 1.0
    gear = "theta_g" if "theta_g" in pm.states else "theta_a"
    C[1, pm.index(gear)] = 1.0 / (p.rg * p.rc)
    C[2] = pm.c_torque / p.Lh
    D[2] = pm.d_torque / p.Lh
    return control.ss(pm.A, pm.B, C, D, inputs=list(pm.inputs),
                      outputs=["theta_a", "theta_p", "force"], states=list(pm.states))
