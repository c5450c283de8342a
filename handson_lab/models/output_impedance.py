"""Module 4's linear models as matrices: the locked handle, the output impedance, the ripple path.

Each function writes the physics of one of Module 4's derivations as first-order matrix
equations, so that the notebook's SymPy derivation (Laplace algebra on the equations of motion)
is checked against an independent computation: the two must have the same frequency response,
and a wrong derivation fails.

The drive train is rigid (Module 1: ``J = Ja + Jg + Jp/(rg*rc)^2`` at the motor shaft; the
handout's Module 4 neglects ``kg``, "designed to be orders of magnitude stiffer"), the motor
has its winding (``L``, ``R``, ``Km``, ``ke = 1/Kb``) and the mechanical damping ``bm``, and the
cross-flexure pivot of stiffness ``k`` and damping ``bf`` sits between the pulley and the handle
``Jh``. Angles of the handle and the pulley are *pulley side* (physical angles); the rotor's
are *motor side*; ``N = rg*rc``.

Sign convention (the handout's, Module 2 ex. 3): the sensor reads the flexure's torque
``T_sens = k*(theta_p - theta_h) + bf*(omega_p - omega_h)``, positive when the pulley leads the
handle. The output impedance is the torque the handle's side of the flexure must be given per
unit of handle velocity,

    Z_out(s) = -T_sens(s) / (s*Theta_h(s)),

so that a passive actuator has ``Re Z_out(jw) >= 0`` and a locked one ``Z_out = k/s + bf``; the
handout's ratio ``T_sens/(s*Theta_h)`` is ``-Z_out``, the same magnitude. The handle's inertia
``Jh`` lies *outside* ``Z_out`` (it is on the hand's side of the sensor): the hand feels
``Jh*s + Z_out(s)``.

=========================== ============================================= ===============
function                    input -> outputs                              exercise
=========================== ============================================= ===============
:func:`locked_handle_ss`    tau_ext (N*m on the handle) -> theta_h, T_sens pre-lab 1
:func:`output_impedance_ss` omega_h (rad/s) -> tau_out = -T_sens (N*m)     pre-lab 2, lab 1
:func:`ripple_ss`           T_cmd (N*m, pulley side) -> T_sens (N*m)       lab 2
=========================== ============================================= ===============

>>> from handson_lab.device import DEVICE
>>> Z = output_impedance_ss(DEVICE, "locked", stiffness=2.0)
>>> abs(complex(Z(10j)))            # N*m*s/rad: k/w at 10 rad/s, plus the flexure's bf
0.2...
"""

from __future__ import annotations

import math

import numpy as np

from ..params import TABLE2, ParameterSet
from .motor import back_emf_constant, reflected_inertia, total_ratio

__all__ = ["IMPEDANCE_CASES", "locked_handle_ss", "output_impedance_ss", "ripple_ss"]

#: The actuator's three states of pre-lab 2: the amplifier a voltage source at 0 V (the winding
#: closed through R and L), the pulley held still, and the backdrivable force loop of lab 1.
IMPEDANCE_CASES = ("unpowered", "locked", "force_control")


def _number(x, name: str, *, positive: bool = False) -> float:
    ok = isinstance(x, (int, float, np.integer, np.floating)) and math.isfinite(x) and \
        (x > 0 if positive else x >= 0)
    if not ok:
        raise ValueError(f"{name} must be a finite number {'> 0' if positive else '>= 0'}, "
                         f"got {x!r}")
    return float(x)


def _flexure(p: ParameterSet, stiffness, damping) -> tuple[float, float]:
    k = p.kf if stiffness is None else stiffness
    return _number(k, "stiffness", positive=True), _number(damping, "damping")


def _lever(p: ParameterSet, lever) -> float:
    if lever is None:
        lever = p.Lh if "Lh" in p else TABLE2.Lh
    return _number(lever, "lever", positive=True)


def _motor_rows(A, B, ix, p, volts, tsens, N, J, ke, inductance) -> None:
    """Fill the rotor's (and the winding's) rows of ``A``, ``B`` in place.

    ``volts`` and ``tsens`` are rows over ``[states, input]``: the terminal voltage and the
    sensor torque as linear functions of the state and the input. The rotor obeys
    ``J omega_a' = Km i - bm omega_a - T_sens/N``; the winding ``L i' = V - R i - ke omega_a``
    (without inductance, ``i = (V - ke omega_a)/R``).
    """
    n = A.shape[0]
    rotor = -tsens / N
    rotor[ix["omega_a"]] -= p.bm
    if inductance:
        rotor[ix["i"]] += p.Km
        circuit = volts.copy()
        circuit[ix["i"]] -= p.R
        circuit[ix["omega_a"]] -= ke
        A[ix["i"], :] = circuit[:n] / p.L
        B[ix["i"], 0] = circuit[n] / p.L
    else:
        rotor += p.Km / p.R * volts
        rotor[ix["omega_a"]] -= p.Km * ke / p.R
    A[ix["omega_a"], :] = rotor[:n] / J
    B[ix["omega_a"], 0] = rotor[n] / J


def locked_handle_ss(p: ParameterSet, *, stiffness: float | None = None,
                     damping: float = 0.0) -> "control.StateSpace":
    """The handle ``Jh`` on the flexure with the actuator locked (pulley still): pre-lab 1.

    Parameters
    ----------
    p : ParameterSet
        Needs ``Jh`` (and ``kf`` unless ``stiffness`` is given).
    stiffness : float, optional
        Torsional stiffness of the pivot, N*m/rad (pulley side); ``p.kf`` by default.
    damping : float
        The pivot's damping ``bf``, N*m*s/rad (the handout's mass-spring has none).

    Returns
    -------
    control.StateSpace
        Input ``tau_ext``, a torque on the handle (N*m); outputs ``theta_h`` (rad) and
        ``T_sens`` (N*m, the sensor's reading, ``-k*theta_h - bf*omega_h`` here); states
        ``[theta_h, omega_h]``. ``-T_sens/tau_ext = (bf s + k)/(Jh s^2 + bf s + k)``.

    See Also
    --------
    output_impedance_ss : the flexure seen from the handle, without ``Jh``.
    """
    import control      # here: the simulation loads this package and no python-control

    k, bf = _flexure(p, stiffness, damping)
    Jh = _number(p.Jh, "Jh", positive=True)
    A = np.array([[0.0, 1.0], [-k / Jh, -bf / Jh]])
    B = np.array([[0.0], [1.0 / Jh]])
    C = np.array([[1.0, 0.0], [-k, -bf]])
    return control.ss(A, B, C, np.zeros((2, 1)), inputs=["tau_ext"],
                      outputs=["theta_h", "T_sens"], states=["theta_h", "omega_h"])


def output_impedance_ss(p: ParameterSet, case: str = "unpowered", *,
                        stiffness: float | None = None, damping: float = 0.0,
                        inductance: bool = True, force_gain: float | None = None,
                        velocity_kp: float | None = None, velocity_ki: float = 0.0,
                        lever: float | None = None) -> "control.StateSpace":
    """``Z_out(s) = -T_sens/(s Theta_h)``: the actuator seen through the flexure (pre-lab 2).

    The handle's velocity ``omega_h`` is the input (its angle a state, its integral); the
    output is ``tau_out = -T_sens``. The actuator is one of :data:`IMPEDANCE_CASES`:

    - ``"unpowered"``: the amplifier is a voltage source at 0 V, so the winding is closed
      through ``R`` (and ``L``): the back-EMF drives a current that brakes the rotor;
    - ``"locked"``: the pulley does not move (``Z_out = k/s + bf``);
    - ``"force_control"``: the backdrivable mode of lab 1, velocity-sourced: a P force loop
      on the force reading ``F = T_sens/lever`` with the desired force 0 sets the pulley's
      velocity reference ``omega_ref = -force_gain*F``, and a PI velocity loop on the pulley's
      velocity ``omega_p = omega_a/N`` sets the voltage
      ``V = velocity_kp*(omega_ref - omega_p) + velocity_ki*integral(omega_ref - omega_p)``.
      The loop is continuous and its sensors ideal (no filter, sampling or quantization).

    Parameters
    ----------
    p : ParameterSet
        Needs Ja, Jg, Jp, rg, rc, L, R, bm, Km, Kb (and kf unless ``stiffness`` is given);
        ``Lh`` if present (otherwise Table 2's) for the force reading.
    case : str
        One of :data:`IMPEDANCE_CASES`.
    stiffness, damping : float
        The pivot's torsional stiffness (N*m/rad, ``p.kf`` by default) and damping
        (N*m*s/rad), pulley side.
    inductance : bool
        Keep the winding's inductance (False: the current follows the voltage at once).
    force_gain : float
        ``"force_control"`` only: (rad/s)/N, pulley velocity per newton of force error.
    velocity_kp, velocity_ki : float
        ``"force_control"`` only: V/(rad/s) and V/rad, on the pulley's velocity.
    lever : float, optional
        m, force = torque / lever; ``p.Lh`` by default.

    Returns
    -------
    control.StateSpace
        Input ``omega_h`` (rad/s), output ``tau_out`` (N*m), so its transfer function is
        ``Z_out`` in N*m*s/rad. States: ``theta_h`` (rad, pulley side), then ``i`` (A),
        ``theta_a``, ``omega_a`` (motor side) and the velocity loop's integral ``x_v``
        (rad, pulley side), as the case has them.

    Examples
    --------
    >>> from handson_lab.device import DEVICE
    >>> Z = output_impedance_ss(DEVICE, "force_control", stiffness=2.0, force_gain=5.0,
    ...                         velocity_kp=15.0, velocity_ki=20.0)
    >>> round(abs(complex(Z(1e-3j))), 4)     # N*m*s/rad: lever/force_gain at low frequency
    0.0124
    """
    import control

    if case not in IMPEDANCE_CASES:
        raise ValueError(f"case must be one of {IMPEDANCE_CASES}, got {case!r}")
    k, bf = _flexure(p, stiffness, damping)
    controlled = case == "force_control"
    if controlled:
        if force_gain is None or velocity_kp is None:
            raise ValueError("case 'force_control' needs force_gain and velocity_kp "
                             "(and velocity_ki)")
        kf_gain = _number(force_gain, "force_gain")
        kp = _number(velocity_kp, "velocity_kp")
        ki = _number(velocity_ki, "velocity_ki")
        Lh = _lever(p, lever)
    elif force_gain is not None or velocity_kp is not None or velocity_ki:
        raise ValueError(f"controller gains are for case 'force_control', not {case!r}")
    if case == "locked":
        # theta_h' = omega_h; tau_out = k*theta_h + bf*omega_h
        return control.ss([[0.0]], [[1.0]], [[k]], [[bf]], inputs=["omega_h"],
                          outputs=["tau_out"], states=["theta_h"])

    N = total_ratio(p)
    J = reflected_inertia(p)
    ke = back_emf_constant(p)
    states = ["theta_h"] + (["i"] if inductance else []) + ["theta_a", "omega_a"] + \
        (["x_v"] if controlled else [])
    ix = {name: j for j, name in enumerate(states)}
    n = len(states)
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    # T_sens as a row over [states | omega_h]
    tsens = np.zeros(n + 1)
    tsens[ix["theta_a"]] += k / N
    tsens[ix["omega_a"]] += bf / N
    tsens[ix["theta_h"]] -= k
    tsens[n] -= bf
    # the voltage as a row over [states | omega_h]: 0 V, or the cascade
    volts = np.zeros(n + 1)
    if controlled:
        err = -kf_gain / Lh * tsens            # omega_ref - omega_p ...
        err[ix["omega_a"]] -= 1.0 / N          # ... minus the pulley's velocity
        volts = kp * err
        volts[ix["x_v"]] += ki
        A[ix["x_v"], :] = err[:n]
        B[ix["x_v"], 0] = err[n]
    A[ix["theta_h"], :] = 0.0
    B[ix["theta_h"], 0] = 1.0
    A[ix["theta_a"], ix["omega_a"]] = 1.0
    _motor_rows(A, B, ix, p, volts, tsens, N, J, ke, inductance)
    C = -tsens[:n][None, :]
    D = np.array([[-tsens[n]]])
    return control.ss(A, B, C, D, inputs=["omega_h"], outputs=["tau_out"], states=states)


def ripple_ss(p: ParameterSet, *, stiffness: float | None = None, damping: float = 0.0,
              inductance: bool = True, force_kp: float = 0.0,
              lever: float | None = None) -> "control.StateSpace":
    """Torque ripple through the motor to the sensor, the handle clamped (lab 2).

    A ripple voltage ``V_r`` is added to the amplifier's command; ``T_cmd = N*Km*V_r/R`` is the
    ripple torque it asks of the motor, at the pulley: what the motor would give at stall with
    no inductance. The sensor reads ``T_sens = k*theta_p + bf*omega_p`` (``theta_h = 0``).
    With ``force_kp`` > 0 an explicit P force loop (V/N, desired force 0) runs too, as in the
    original lab's pulse set-up: ``V = V_r - force_kp*T_sens/lever``.

    Parameters
    ----------
    p : ParameterSet
        As for :func:`output_impedance_ss`.
    stiffness, damping : float
        The pivot's, N*m/rad and N*m*s/rad (pulley side).
    inductance : bool
        Keep the winding's inductance.
    force_kp : float
        V/N of the explicit force loop (0: none, the amplifier only adds the ripple).
    lever : float, optional
        m; ``p.Lh`` by default.

    Returns
    -------
    control.StateSpace
        Input ``T_cmd`` (N*m), output ``T_sens`` (N*m): the ratio of sensor ripple to commanded
        ripple, 1 at zero frequency without the force loop. States ``[i, theta_a, omega_a]``
        (``i`` only with the inductance).
    """
    import control

    k, bf = _flexure(p, stiffness, damping)
    kpf = _number(force_kp, "force_kp")
    Lh = _lever(p, lever)
    N = total_ratio(p)
    J = reflected_inertia(p)
    ke = back_emf_constant(p)
    states = (["i"] if inductance else []) + ["theta_a", "omega_a"]
    ix = {name: j for j, name in enumerate(states)}
    n = len(states)
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    tsens = np.zeros(n + 1)                     # over [states | T_cmd]
    tsens[ix["theta_a"]] = k / N
    tsens[ix["omega_a"]] = bf / N
    volts = np.zeros(n + 1)
    volts[n] = p.R / (N * p.Km)                 # V_r from T_cmd
    volts -= kpf / Lh * tsens
    A[ix["theta_a"], ix["omega_a"]] = 1.0
    _motor_rows(A, B, ix, p, volts, tsens, N, J, ke, inductance)
    return control.ss(A, B, tsens[:n][None, :], [[tsens[n]]], inputs=["T_cmd"],
                      outputs=["T_sens"], states=states)
