"""The DC motor with a rigid drive train (Module 1): the handout's model as matrices.

What Module 1 derives with SymPy, written as first-order equations ``x' = A x + B u`` instead, so
that each derivation is checked against an independent computation; and the two numbers the
motor's equations give directly (its inertia as the motor feels it, its steady speed). All
quantities are SI; angles of the motor shaft are in radians of the motor shaft.
"""

from __future__ import annotations

import numpy as np

from ..params import ParameterSet

__all__ = ["total_ratio", "reflected_inertia", "back_emf_constant", "rigid_motor_ss",
           "no_load_speed"]


def total_ratio(p: ParameterSet) -> float:
    """Reduction from the motor shaft to the pulley, ``N = rg*rc`` (-)."""
    return p.rg * p.rc


def back_emf_constant(p: ParameterSet) -> float:
    """Back-EMF constant ke in V*s/rad: the inverse of the handout's speed constant Kb."""
    return 1.0 / p.Kb


def reflected_inertia(p: ParameterSet) -> float:
    """Inertia felt at the motor shaft with a rigid drive train, kg*m^2.

    J = Ja + Jg + Jp / (rg*rc)^2: the gearhead inertia is taken as already referred to the motor
    shaft (see ``TABLE1['Jg'].reading``); the pulley turns rg*rc times slower than the motor; the
    handle is left out, as Figure 3's caption says.
    """
    return p.Ja + p.Jg + p.Jp / total_ratio(p) ** 2


def rigid_motor_ss(p: ParameterSet, *, inductance: bool = True) -> "control.StateSpace":
    """DC motor with a rigid drive train: voltage V (V) in, motor angle theta_a (rad) out.

    ``p.bm`` is mechanical damping *on top of* the back-EMF term, the handout's model (reading
    (A) in Module 1). Table 1's bm is within 2 % of Km*ke/R, the back-EMF damping itself, so with
    :data:`~handson_lab.params.TABLE1` this counts that damping twice; the virtual robot's
    :data:`~handson_lab.device.DEVICE` replaces bm by a small mechanical term (reading (B)).

    States are ``[theta_a, omega_a, i]`` (rad, rad/s, A); with ``inductance=False`` the current
    follows the voltage at once (L = 0) and the states are ``[theta_a, omega_a]``.
    """
    import control      # here: the simulation uses this module and no python-control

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


def no_load_speed(p: ParameterSet, volts: float | None = None, load_torque: float = 0.0) -> float:
    """Steady speed of the gear output (rad/s) at a constant voltage, from the motor's equations.

    Parameters
    ----------
    p : ParameterSet
        Needs R, Km, Kb, bm, rg; ``v_max`` unless ``volts`` is given; ``tau_c`` is used if
        present.
    volts : float, optional
        Terminal voltage (V); defaults to ``p.v_max``.
    load_torque : float
        Load torque at the motor shaft (N*m), opposing the motion.

    Returns
    -------
    float
        Gear-output speed in rad/s (multiply by 60/(2*pi) for rpm).

    Examples
    --------
    >>> from handson_lab.device import DEVICE
    >>> round(no_load_speed(DEVICE) * 60 / (2 * 3.141592653589793))   # rpm at 24 V
    131
    """
    volts = p.v_max if volts is None else volts
    ke = back_emf_constant(p)
    tau_c = p.tau_c if "tau_c" in p else 0.0
    omega = (volts * p.Km / p.R - tau_c - load_torque) / (p.Km * ke / p.R + p.bm)
    return omega / p.rg
