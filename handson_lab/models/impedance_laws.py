"""Module 5's impedance blocks: the force reference a law asks for, and what the hand would feel.

The block at the top of Figure 4's cascade (:mod:`handson_lab.models.impedance_control`), as a
python-control system with the inputs ``x`` (the angle fed back, rad), ``v`` (its measured
velocity, rad/s) and the output ``F_ref`` (N): a virtual wall (:func:`wall_law`) or the original
virtual mass-spring (:func:`mass_spring_law`, its block's :func:`mass_spring_frequency`);
continuous for the pre-labs, sampled by forward Euler for the lab. :func:`desired_impedance` is
what a continuous law asks the hand to feel, torque per speed, to hold the cascade's
:func:`~handson_lab.models.impedance_control.rendered_impedance` against.

>>> law = wall_law(50.0, 0.5)                 # N/rad and N*s/rad of pulley angle
>>> law.D.tolist()
[[-50.0, -0.5]]
>>> [round(v, 3) for v in mass_spring_frequency(0.01, 1.0, 0.02)]   # wn (rad/s), zeta
[10.0, 0.1]
"""

from __future__ import annotations

import math

import numpy as np

from ..device import DEVICE

__all__ = ["wall_law", "mass_spring_law", "mass_spring_frequency", "desired_impedance"]


def _finite(x, name: str, *, minimum: float = 0.0, strict: bool = False) -> float:
    if not (isinstance(x, (int, float, np.integer, np.floating)) and math.isfinite(x)
            and (x > minimum if strict else x >= minimum)):
        raise ValueError(f"{name} must be a finite number {'>' if strict else '>='} "
                         f"{minimum:g}, got {x!r}")
    return float(x)


def wall_law(stiffness: float, damping: float = 0.0, *, dt: float | None = None):
    """The impedance block of a (two-sided, linear) virtual wall: ``F_ref = -(K x + B v)``.

    ``stiffness`` K in N per rad of the angle fed back (the original: 50 N/rad of pulley
    angle), ``damping`` B in N per rad/s of the measured velocity, ``dt`` a sample time (s) for a
    sampled block. Returns a ``control.StateSpace``, inputs ``x``, ``v``, output ``F_ref`` (N);
    ``wall_law(0, 0)`` is the backdrivable mode.
    """
    import control

    K, B = _finite(stiffness, "stiffness"), _finite(damping, "damping")
    return control.ss([], [], [], [[-K, -B]], inputs=["x", "v"], outputs=["F_ref"],
                      name="impedance", dt=dt or 0)


def mass_spring_law(mass: float, stiffness: float, damping: float, *,
                    dt: float | None = None):
    """The impedance block of Module 5's virtual mass-spring, as the original model writes it.

    A virtual block ``m`` hangs on a spring ``k`` from the fed-back angle ``x`` and rubs on a
    viscous ``b``: ``m x_b'' = k (x - x_b) - b x_b'``; the force reference is the original's
    ``F_ref = -(k (x - x_b) - b x_b')`` (original-lab.md, ``mass_spring.slx``), which is
    ``-m x_b''``: the handle is asked to feel the block's inertial force. (A handle that held
    the spring itself would feel ``-k (x - x_b)``; the two differ by ``b x_b'``.) Sampled
    (``dt``), the block is integrated by forward Euler, Simulink's discrete default and what
    :class:`handson_lab.controllers.MassSpring` runs.

    ``mass`` m in N per rad/s^2, ``stiffness`` k in N/rad, ``damping`` b in N per rad/s (the
    original model's units: N and rad of pulley angle); ``dt`` a sample time (s). Returns a
    ``control.StateSpace``: inputs ``x``, ``v`` (unused), output ``F_ref`` (N), states ``x_b``,
    ``v_b``.
    """
    import control

    m = _finite(mass, "mass", strict=True)
    k = _finite(stiffness, "stiffness", strict=True)
    b = _finite(damping, "damping")
    A = np.array([[0.0, 1.0], [-k / m, -b / m]])
    B = np.array([[0.0, 0.0], [k / m, 0.0]])
    C = np.array([[k, b]])                  # F_ref = -k x + k x_b + b v_b
    D = np.array([[-k, 0.0]])
    if dt:
        A, B = np.eye(2) + dt * A, dt * B
    return control.ss(A, B, C, D, inputs=["x", "v"], outputs=["F_ref"], states=["x_b", "v_b"],
                      name="impedance", dt=dt or 0)


def mass_spring_frequency(mass: float, stiffness: float, damping: float) -> tuple[float, float]:
    """Natural frequency (rad/s) and damping ratio of the virtual block on its spring, the
    handle held still: ``wn = sqrt(k/m)``, ``zeta = b / (2 sqrt(k m))``."""
    m = _finite(mass, "mass", strict=True)
    k = _finite(stiffness, "stiffness", strict=True)
    b = _finite(damping, "damping")
    return math.sqrt(k / m), b / (2.0 * math.sqrt(k * m))


def desired_impedance(law, lever: float = DEVICE.Lh):
    """What the impedance block asks the hand to feel, as torque per speed (N*m*s/rad).

    With ``x`` the handle's angle and ``v = s x`` its speed, ``F_ref = Dx(s) x + Dv(s) v`` asks
    for ``tau_h = -lever*F_ref``: ``Z_d(s) = -lever*(Dx(s)/s + Dv(s))``. For a wall,
    ``lever*(K/s + B)``: a spring K*lever (N*m/rad) and a damper B*lever.
    """
    import control

    if not isinstance(law, control.StateSpace) or law.isdtime(strict=True):
        raise ValueError("law must be a continuous impedance block (wall_law, mass_spring_law)")
    lever = _finite(lever, "lever", strict=True)

    def part(name):
        G = control.tf(control.ss2tf(law[0, law.input_labels.index(name)]))
        return np.atleast_1d(G.num_array[0, 0]), np.atleast_1d(G.den_array[0, 0])

    nx, dx = part("x")
    nv, dv = part("v")
    # Dx/s: a numerator zero at s = 0 (a law that asks for no static force) cancels the 1/s
    if nx.size > 1 and abs(nx[-1]) <= 1e-12 * np.max(np.abs(nx)):
        Zx = control.tf(-lever * nx[:-1], dx)
    else:
        Zx = control.tf(-lever * nx, np.append(dx, 0.0))
    Z = Zx + control.tf(-lever * nv, dv)
    return control.minreal(Z, tol=1e-9, verbose=False)
