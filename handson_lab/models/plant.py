"""The virtual robot's linear plant: Figure 3 with the handle and what it meets, as matrices.

This is the one linear model the simulation (:mod:`handson_lab.robot`) discretizes and the
notebooks' checks build on (:func:`sea_plant_ss` gives it as a python-control system). The plant
is the linear analog of the handout's Figure 3 with the handle attached:

- the motor's electrical circuit ``L di/dt = V - R i - ke*omega_a`` (``ke = 1/Kb``);
- the rotor ``Ja`` with viscous damping ``bm`` and the drive's Coulomb friction ``tau_c``;
- the drive train's first vibration mode: a spring ``kg`` and damper ``bg`` between the rotor and
  the gear node, whose inertia ``J2 = Jg + Jp/(rg*rc)^2`` carries the gearhead and the pulley;
- the cross-flexure pivot ``kf``, ``bf`` between the pulley and the handle (``Jh``);
- an environment on the handle (:mod:`handson_lab.models.environments`).

State coordinates (all SI):

======== ============ ===========================================================
state    side         meaning
======== ============ ===========================================================
i        --           motor current (A); absent when ``inductance=False``
theta_a  motor side   rotor angle (rad of the motor shaft)
omega_a  motor side   rotor speed (rad/s)
theta_g  motor side   gear node (gearhead output and pulley) angle, expressed in rad of the
                      motor shaft: the pulley's angle is ``theta_g/N``, ``N = rg*rc``;
                      absent when ``drive_compliance=False`` (then ``theta_g = theta_a``)
omega_g  motor side   gear node speed (rad/s of the motor shaft)
theta_h  pulley side  handle angle (rad), the physical angle; absent when the handle is
                      clamped or its motion is prescribed
omega_h  pulley side  handle speed (rad/s)
======== ============ ===========================================================

>>> from handson_lab.device import DEVICE
>>> plant_model(DEVICE).states      # handle clamped: no handle states
('i', 'theta_a', 'omega_a', 'theta_g', 'omega_g')
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..device import DEVICE
from ..params import ParameterSet
from .environments import Clamped, Environment
from .motor import total_ratio

__all__ = ["PlantModel", "plant_model", "discretize_zoh", "sea_plant_ss"]


@dataclass(frozen=True)
class PlantModel:
    """Continuous-time linear plant ``x' = A x + B w`` of the robot and its environment.

    Attributes
    ----------
    A, B : ndarray
        System matrices; ``w = [V, tau_fric, *environment inputs]`` (V in volts, tau_fric in
        N*m at the rotor).
    states, inputs : tuple of str
        Names, in order (see the module docstring for coordinates).
    c_deflection : ndarray
        Row giving the state part of the flexure deflection theta_p - theta_h (rad).
    d_deflection : ndarray
        Its environment-input part (nonzero only for :class:`PositionProfile`).
    c_torque, d_torque : ndarray
        Row (state part, input part) of the flexure torque kf*defl + bf*defl_rate (N*m).
    """

    A: np.ndarray
    B: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    c_deflection: np.ndarray
    d_deflection: np.ndarray
    c_torque: np.ndarray
    d_torque: np.ndarray

    def index(self, state: str) -> int:
        """Position of ``state`` in the state vector."""
        try:
            return self.states.index(state)
        except ValueError:
            raise ValueError(f"this plant has no state {state!r}; it has "
                             f"{', '.join(self.states)}") from None


def plant_model(p: ParameterSet, environment: Environment = Clamped(), *,
                drive_compliance: bool = True, inductance: bool = True) -> PlantModel:
    """Build the linear plant of Figure 3 with the handle and its environment.

    Parameters
    ----------
    p : ParameterSet
        Needs Ja, Jg, Jp, Jh, rg, rc, kf, L, R, bm, Km, Kb, kg, bg, bf, Lh (e.g.
        :data:`handson_lab.device.DEVICE`).
    environment : Environment
        What the handle meets.
    drive_compliance : bool
        Keep the drive train's vibration mode (kg, bg); False merges the rotor and gear node.
    inductance : bool
        Keep the motor inductance; False makes the current algebraic, i = (V - ke*omega_a)/R.

    Returns
    -------
    PlantModel
    """
    N = total_ratio(p)
    ke = 1.0 / p.Kb
    J2 = p.Jg + p.Jp / N ** 2 if environment.pulley else p.Jg
    kf, bf = (p.kf, p.bf) if environment.pulley else (0.0, 0.0)
    states = []
    if inductance:
        states.append("i")
    states += ["theta_a", "omega_a"]
    if drive_compliance:
        states += ["theta_g", "omega_g"]
    if environment.handle_states:
        states += ["theta_h", "omega_h"]
    inputs = ("V", "tau_fric", *environment.inputs)
    n, m = len(states), len(inputs)
    ix = {s: k for k, s in enumerate(states)}
    iu = {s: k for k, s in enumerate(inputs)}
    A = np.zeros((n, n))
    B = np.zeros((n, m))

    # Generalized forces are assembled as rows over [x, w]; each body's row is divided by its
    # inertia at the end. `tg`/`wg` name the gear node (the rotor itself if the drive is rigid).
    tg, wg = ("theta_g", "omega_g") if drive_compliance else ("theta_a", "omega_a")
    rotor = np.zeros(n + m)
    gear = np.zeros(n + m) if drive_compliance else rotor
    handle = np.zeros(n + m)

    def col(name):
        return ix[name] if name in ix else n + iu[name]

    # motor torque
    if inductance:
        rotor[col("i")] += p.Km
        A[ix["i"], ix["i"]] = -p.R / p.L
        A[ix["i"], ix["omega_a"]] = -ke / p.L
        B[ix["i"], iu["V"]] = 1.0 / p.L
    else:
        rotor[col("V")] += p.Km / p.R
        rotor[col("omega_a")] -= p.Km * ke / p.R
    rotor[col("omega_a")] -= p.bm
    rotor[col("tau_fric")] += 1.0
    # drive-train spring and damper between rotor and gear node
    if drive_compliance:
        for row, sgn in ((rotor, -1.0), (gear, 1.0)):
            row[col("theta_a")] += sgn * p.kg
            row[col("theta_g")] -= sgn * p.kg
            row[col("omega_a")] += sgn * p.bg
            row[col("omega_g")] -= sgn * p.bg
    # flexure torque tau_flex = kf*(theta_g/N - theta_h) + bf*(omega_g/N - omega_h)
    flex = np.zeros(n + m)
    defl = np.zeros(n + m)
    if environment.pulley:
        flex[col(tg)] += kf / N
        flex[col(wg)] += bf / N
        defl[col(tg)] += 1.0 / N
    if environment.handle_states or environment.prescribed:
        flex[col("theta_h")] -= kf
        flex[col("omega_h")] -= bf
        defl[col("theta_h")] -= 1.0
    gear -= flex / N        # the flexure pulls back on the pulley, reflected through N
    # handle
    if environment.handle_states:
        Jx, kx, bx = environment.handle_terms(p)
        handle += flex
        handle[col("theta_h")] -= kx
        handle[col("omega_h")] -= bx
        if "theta_anchor" in iu:
            handle[col("theta_anchor")] += kx
        if "tau_ext" in iu:
            handle[col("tau_ext")] += 1.0
        Jhand = p.Jh + Jx

    def put(vel_state, pos_state, row, inertia):
        A[ix[pos_state], ix[vel_state]] = 1.0
        A[ix[vel_state], :] += row[:n] / inertia
        B[ix[vel_state], :] += row[n:] / inertia

    if drive_compliance:
        put("omega_a", "theta_a", rotor, p.Ja)
        put("omega_g", "theta_g", gear, J2)
    else:
        put("omega_a", "theta_a", rotor, p.Ja + J2)
    if environment.handle_states:
        put("omega_h", "theta_h", handle, Jhand)
    return PlantModel(A, B, tuple(states), inputs, defl[:n].copy(), defl[n:].copy(),
                      flex[:n].copy(), flex[n:].copy())


def discretize_zoh(A: np.ndarray, B: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization: ``x[k+1] = Ad x[k] + Bd w[k]``.

    Uses one matrix exponential of the block matrix ``[[A, B], [0, 0]] * ts`` (Van Loan), which
    is exact for inputs held constant over the sample, however stiff ``A`` is. This is what
    ``control.c2d(sys, ts, "zoh")`` computes too; the simulation calls this instead because it
    needs the bare matrices of a plant with extra inputs (friction, environment), many times,
    without building a ``StateSpace`` each time; ``tests/test_robot.py`` checks it against
    ``scipy.signal.cont2discrete``.

    See Also
    --------
    control.sample_system, scipy.signal.cont2discrete : the same for a system object.
    """
    import scipy.linalg          # imported here to keep `import handson_lab.models.plant` light

    n, m = B.shape
    blk = np.zeros((n + m, n + m))
    blk[:n, :n] = A * ts
    blk[:n, n:] = B * ts
    E = scipy.linalg.expm(blk)
    return E[:n, :n].copy(), E[:n, n:].copy()


def sea_plant_ss(p: ParameterSet | None = None, environment=None, *,
                 drive_compliance: bool = True, inductance: bool = True) -> control.StateSpace:
    """The virtual robot's linear plant (Figure 3 with the handle) as a python-control system.

    The matrices of :func:`plant_model`, which the simulation in :mod:`handson_lab.robot`
    discretizes, for linear analysis (poles, Bode plots, root loci) of the full model.

    Parameters
    ----------
    p : ParameterSet, optional
        By default :data:`handson_lab.device.DEVICE`.
    environment : Environment, optional
        What the handle meets; by default clamped.
    drive_compliance, inductance : bool
        Keep the drive train's vibration mode and the motor inductance.

    Returns
    -------
    control.StateSpace
        Inputs ``V`` (V), ``tau_fric`` (N*m at the rotor) and the environment's inputs; outputs
        ``theta_a`` (rad, motor side), ``theta_p`` (rad, pulley side) and ``force`` (N at the
        handle, flexure torque / Lh including its damping); states as in
        :func:`plant_model`.
    """
    import control      # here: the simulation uses this module and no python-control

    p = DEVICE if p is None else p
    env = Clamped() if environment is None else environment
    pm = plant_model(p, env, drive_compliance=drive_compliance, inductance=inductance)
    n = len(pm.states)
    C = np.zeros((3, n))
    D = np.zeros((3, len(pm.inputs)))
    C[0, pm.index("theta_a")] = 1.0
    gear = "theta_g" if "theta_g" in pm.states else "theta_a"
    C[1, pm.index(gear)] = 1.0 / total_ratio(p)
    C[2] = pm.c_torque / p.Lh
    D[2] = pm.d_torque / p.Lh
    return control.ss(pm.A, pm.B, C, D, inputs=list(pm.inputs),
                      outputs=["theta_a", "theta_p", "force"], states=list(pm.states))
