"""Module 5's cascade (Figure 4) as linear systems: velocity inside force inside impedance.

The handout's Figure 4 and its "Simulink template" as python-control blocks with named
signals on the virtual robot's linear plant (:func:`~handson_lab.models.plant.plant_model`),
joined by ``control.interconnect``: continuous for the pre-labs, or sampled at the controller's
rate (zero-order hold, forward-Euler integrators, the one-sample delay, the differenced encoder
velocity, the 1 kHz hold of the force reading) for the lab's stability limits.

Blocks (:func:`cascade_blocks`), inputs -> output: ``plant`` V (and the environment's) -> x_p,
w_p, defl, F, tau, theta_h; ``velocity_sensor`` w_p (x_p when sampled) -> v;
``position_sensor`` x_p, defl -> x; ``damper_filter`` v -> v_d (if on); ``impedance`` x, v (or
v_d) -> F_ref; ``force_sensor`` F -> F_meas (the filter, if on); ``force_hold`` F_meas -> F_fb;
``force_error`` F_ref + F_cmd - F_fb -> e_F;
``force_controller`` e_F -> w_ref (PI, (rad/s)/N); ``velocity_error`` w_ref + w_cmd - v -> e_v;
``velocity_controller`` e_v -> V (PI, V/(rad/s); sampled, V_cmd, then ``delay`` -> V).

Signals (SI, pulley side): ``x_p`` the pulley angle read by the encoder (theta_a/N, rad),
``w_p`` its rate (rad/s), ``defl`` the flexure's deflection theta_p - theta_h (rad), ``F`` the
force reading kf*defl/Lh (N), ``tau`` the flexure's true torque on the handle (N*m, its damping
included), ``v`` the measured pulley velocity (rad/s), ``x`` the angle the impedance acts on.
Sign convention: ``F`` and ``tau`` push the handle towards +theta; a wall at x <= 0 asks for
``F_ref = -(K x + B v)``.

The original lab's impedance acts on the *pulley* angle (``original-lab.md``: "x the pulley
angle"); ``position="handle"`` uses the handle's estimate x_p - defl instead (the library's
:class:`~handson_lab.controllers.Impedance`).

>>> gains = CascadeGains(velocity_kp=15.0, velocity_ki=20.0, force_kp=5.0)
>>> T = force_loop(DEVICE, gains)                     # handle clamped: F / F_cmd
>>> round(float(T.dcgain()), 6)
1.0
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..device import DEVICE
from ..params import ParameterSet
from .environments import Clamped, Environment, PositionProfile
from .impedance_laws import _finite, wall_law
# The other impedance blocks and what they ask for are impedance_laws'; importable from here.
from .impedance_laws import desired_impedance, mass_spring_frequency, mass_spring_law  # noqa: F401
from .motor import total_ratio
from .plant import plant_model

__all__ = ["CascadeGains", "POSITIONS", "cascade_blocks", "cascade_system", "velocity_loop",
           "force_loop", "force_open_loop", "rendered_impedance", "velocity_filter_corner",
           "loop_phases", "force_gain_limit", "wall_stiffness_limit"]

#: The angles the impedance block can act on: the encoder's pulley angle (the original lab) or
#: the handle's estimate, pulley angle minus the flexure's deflection.
POSITIONS = ("pulley", "handle")


@dataclass(frozen=True)
class CascadeGains:
    """Gains of Figure 4's two inner loops, in the original lab's units (pulley side).

    Attributes
    ----------
    velocity_kp : float
        V per rad/s of pulley velocity.
    velocity_ki : float
        V per rad of pulley angle (V/(rad/s) per s).
    force_kp : float
        (rad/s of pulley velocity reference) per N of force error.
    force_ki : float
        (rad/s)/(N*s); 0 for the original's P force loop.
    """

    velocity_kp: float
    velocity_ki: float
    force_kp: float
    force_ki: float = 0.0

    def __post_init__(self):
        for name in ("velocity_kp", "velocity_ki", "force_kp", "force_ki"):
            _finite(getattr(self, name), name)


def _pi(kp: float, ki: float, inp: str, out: str, name: str, dt):
    """PI ``kp + ki/s`` (or forward Euler ``kp + ki*dt/(z - 1)``) as a named system."""
    import control

    if ki == 0:
        return control.ss([], [], [], [[kp]], inputs=[inp], outputs=[out], name=name,
                          dt=dt or 0)
    if dt:
        return control.ss([[1.0]], [[dt]], [[ki]], [[kp]], inputs=[inp], outputs=[out],
                          name=name, dt=dt)
    return control.ss([[0.0]], [[1.0]], [[ki]], [[kp]], inputs=[inp], outputs=[out], name=name)


def velocity_filter_corner(p: ParameterSet = DEVICE) -> float:
    """Corner (rad/s) of the encoder velocity's filter b/(z - a) at ``p.ts``: -ln(a)/ts."""
    return -math.log(p.filter_pole) / p.ts


def _plant_block(p: ParameterSet, environment: Environment, dt, drive_compliance: bool,
                 inductance: bool):
    """Figure 3 with the handle as a named system (inputs V and the environment's, no friction).

    A prescribed handle (:class:`PositionProfile`) takes its speed ``omega_h`` as the input and
    integrates it: the angle becomes a state, so the block stays proper.
    """
    import control

    pm = plant_model(p, environment, drive_compliance=drive_compliance, inductance=inductance)
    N = total_ratio(p)
    A, B = pm.A, np.delete(pm.B, 1, axis=1)           # drop the friction input
    inputs = ["V"] + list(pm.inputs[2:])
    states = list(pm.states)
    c_defl, d_defl = pm.c_deflection, pm.d_deflection[2:]
    c_tau, d_tau = pm.c_torque, pm.d_torque[2:]
    if isinstance(environment, PositionProfile):       # inputs theta_h, omega_h -> omega_h
        n = A.shape[0]
        A2 = np.zeros((n + 1, n + 1))
        A2[:n, :n] = A
        A2[:n, n] = B[:, 1]                              # theta_h enters through the state
        B2 = np.zeros((n + 1, 2))
        B2[:n, 0] = B[:, 0]
        B2[:n, 1] = B[:, 2]
        B2[n, 1] = 1.0                                   # theta_h' = omega_h
        A, B = A2, B2
        c_defl = np.append(c_defl, d_defl[0])
        c_tau = np.append(c_tau, d_tau[0])
        d_defl, d_tau = np.array([d_defl[1]]), np.array([d_tau[1]])
        inputs, states = ["V", "omega_h"], states + ["theta_h"]
    n = A.shape[0]
    C = np.zeros((6, n))
    D = np.zeros((6, B.shape[1]))
    ix = {s: k for k, s in enumerate(states)}
    C[0, ix["theta_a"]] = 1.0 / N
    C[1, ix["omega_a"]] = 1.0 / N
    C[2], D[2, 1:] = c_defl, d_defl
    C[3], D[3, 1:] = c_defl * p.kf / p.Lh, d_defl * p.kf / p.Lh
    C[4], D[4, 1:] = c_tau, d_tau
    if "theta_h" in ix:
        C[5, ix["theta_h"]] = 1.0
    sys = control.ss(A, B, C, D, inputs=inputs, outputs=["x_p", "w_p", "defl", "F", "tau",
                                                         "theta_h"],
                     states=states, name="plant")
    return control.c2d(sys, dt, "zoh", name="plant") if dt else sys


def _velocity_sensor(p: ParameterSet, filtered: bool, dt):
    """Measured pulley velocity: continuous, a first-order lag on ``w_p`` at the filter's corner
    (its DC gain b/(1 - a)); sampled, the engine's b(z - 1)/(ts z (z - a)) on ``x_p``."""
    import control

    g = p.filter_gain / (1.0 - p.filter_pole)
    if dt:
        if filtered:
            a = p.filter_pole ** (dt / p.ts)
            b = g * (1.0 - a)
            tf = control.tf([b, -b], [dt, -dt * a, 0.0], dt)
        else:
            tf = control.tf([1.0, -1.0], [dt, 0.0], dt)
        return control.ss(tf, inputs=["x_p"], outputs=["v"], name="velocity_sensor")
    if filtered:
        wc = velocity_filter_corner(p)
        return control.ss(control.tf([g * wc], [1.0, wc]), inputs=["w_p"], outputs=["v"],
                          name="velocity_sensor")
    return control.ss([], [], [], [[1.0]], inputs=["w_p"], outputs=["v"],
                      name="velocity_sensor")


def _unit(inp: str, out: str, name: str, dt):
    """A unit gain from ``inp`` to ``out`` (a block a switch leaves out)."""
    import control

    return control.ss([], [], [], [[1.0]], inputs=[inp], outputs=[out], name=name, dt=dt)


def _lowpass(p: ParameterSet, inp: str, out: str, name: str, dt):
    """The original filter b/(z - a) on a signal (continuous: its first-order equivalent)."""
    import control

    g = p.filter_gain / (1.0 - p.filter_pole)
    if dt:
        a = p.filter_pole ** (dt / p.ts)
        tf = control.tf([g * (1.0 - a)], [1.0, -a], dt)
    else:
        wc = velocity_filter_corner(p)
        tf = control.tf([g * wc], [1.0, wc])
    return control.ss(tf, inputs=[inp], outputs=[out], name=name)


def cascade_blocks(p: ParameterSet = DEVICE, gains: CascadeGains | None = None, law=None, *,
                   environment: Environment | None = None, position: str = "pulley",
                   velocity_filter: bool = True, force_filter: bool = False,
                   damper_filter: bool = False, dt: float | None = None, delay: bool = True,
                   hold: int = 1, hold_phase: str = "sample", drive_compliance: bool = True,
                   inductance: bool = True) -> dict:
    """The blocks of Figure 4, each a python-control system with named signals.

    Parameters
    ----------
    p : ParameterSet
        The device (SI), by default :data:`~handson_lab.device.DEVICE`.
    gains : CascadeGains
        The velocity and force loops' gains (required).
    law : control.StateSpace, optional
        The impedance block, inputs ``x``, ``v``, output ``F_ref``: :func:`wall_law`,
        :func:`mass_spring_law`; by default zero (the backdrivable mode, F_ref = 0).
    environment : Environment, optional
        What the handle meets (default clamped).
    position : {"pulley", "handle"}
        The angle the impedance acts on (see :data:`POSITIONS`).
    velocity_filter : bool
        Measure the velocity through the original filter (True) or without it.
    force_filter : bool
        Pass the force reading through the same filter inside the loop, as the original lab's
        models do (``original-lab.md``: "the filter sits inside the loop"); the block
        ``force_sensor`` turns the plant's ``F`` into ``F_meas`` (a unit gain without it).
    damper_filter : bool
        Feed the impedance the measured velocity through the same filter, the block
        ``damper_filter`` from ``v`` to ``v_d`` (the law's input ``v`` is then wired to
        ``v_d``): the original wall's damper ("v the filtered pulley velocity",
        ``original-lab.md``; :class:`~handson_lab.controllers.OneSidedWall`), while the velocity
        loop keeps ``v``.
    dt : float, optional
        Sample time (s): sampled-data blocks (plant by ZOH, integrators by forward Euler).
    delay : bool
        Sampled only: the one-sample computation delay between ``V_cmd`` and ``V``.
    hold : int
        Sampled only: the force reading is held for this many samples (10: the original's
        1 kHz rate transition in a 10 kHz loop); ``force_hold`` turns ``F_meas`` into the
        ``F_fb`` the loop feeds back. Held, the loop is periodic: ``hold_phase`` says which of
        its two updates the blocks make, ``"sample"`` (the hold takes the reading) or
        ``"hold"`` (it keeps the last one); :func:`loop_phases` builds both.
    drive_compliance, inductance : bool
        Keep the drive train's mode and the motor's inductance in the plant.

    Returns
    -------
    dict of str -> control.StateSpace
        In the order of the module's table.
    """
    import control

    if not isinstance(gains, CascadeGains):
        raise ValueError(f"gains must be a CascadeGains, got {gains!r}")
    if position not in POSITIONS:
        raise ValueError(f"position must be one of {POSITIONS}, got {position!r}")
    if dt is not None:
        _finite(dt, "dt", strict=True)
    env = Clamped() if environment is None else environment
    if not isinstance(env, Environment):
        raise ValueError(f"environment must be an Environment, got {env!r}")
    law = wall_law(0.0, 0.0, dt=dt) if law is None else law
    if not isinstance(law, control.StateSpace) or set(law.input_labels) != {"x", "v"} \
            or law.output_labels != ["F_ref"]:
        raise ValueError("law must be a control.StateSpace with inputs 'x', 'v' and output "
                         "'F_ref' (wall_law, mass_spring_law)")
    if bool(dt) != law.isdtime(strict=True) or (dt and not math.isclose(law.dt, dt)):
        raise ValueError(f"law must be sampled at dt={dt} like the other blocks (law.dt = "
                         f"{law.dt})")
    sampled = dt or 0
    blocks = {"plant": _plant_block(p, env, dt, drive_compliance, inductance),
              "velocity_sensor": _velocity_sensor(p, velocity_filter, dt)}
    lam = 0.0 if position == "pulley" else 1.0
    blocks["position_sensor"] = control.ss([], [], [], [[1.0, -lam]], inputs=["x_p", "defl"],
                                           outputs=["x"], name="position_sensor", dt=sampled)
    if damper_filter:
        blocks["damper_filter"] = _lowpass(p, "v", "v_d", "damper_filter", dt)
        law = control.ss(law.A, law.B, law.C, law.D, outputs=["F_ref"], name="impedance",
                         inputs=["v_d" if u == "v" else u for u in law.input_labels],
                         states=law.state_labels or None, dt=sampled)
    blocks["impedance"] = law.copy(name="impedance")
    if not (isinstance(hold, (int, np.integer)) and hold >= 1) or (hold > 1 and not dt):
        raise ValueError(f"hold must be a whole number of samples >= 1 (sampled blocks only), "
                         f"got {hold!r}")
    if hold_phase not in ("sample", "hold"):
        raise ValueError(f"hold_phase must be 'sample' or 'hold', got {hold_phase!r}")
    blocks["force_sensor"] = (_lowpass(p, "F", "F_meas", "force_sensor", dt) if force_filter
                              else _unit("F", "F_meas", "force_sensor", sampled))
    if hold > 1:
        keep = hold_phase == "hold"
        blocks["force_hold"] = control.ss([[1.0 if keep else 0.0]], [[0.0 if keep else 1.0]],
                                          [[1.0 if keep else 0.0]], [[0.0 if keep else 1.0]],
                                          inputs=["F_meas"], outputs=["F_fb"],
                                          name="force_hold", dt=dt)
    else:
        blocks["force_hold"] = _unit("F_meas", "F_fb", "force_hold", sampled)
    blocks["force_error"] = control.summing_junction(["F_ref", "F_cmd", "-F_fb"], "e_F",
                                                     name="force_error", dt=sampled)
    blocks["force_controller"] = _pi(gains.force_kp, gains.force_ki, "e_F", "w_ref",
                                     "force_controller", dt)
    blocks["velocity_error"] = control.summing_junction(["w_ref", "w_cmd", "-v"], "e_v",
                                                        name="velocity_error", dt=sampled)
    v_out = "V_cmd" if dt and delay else "V"
    blocks["velocity_controller"] = _pi(gains.velocity_kp, gains.velocity_ki, "e_v", v_out,
                                        "velocity_controller", dt)
    if dt and delay:
        blocks["delay"] = control.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]], inputs=["V_cmd"],
                                     outputs=["V"], name="delay", dt=dt)
    return blocks


def cascade_system(p: ParameterSet = DEVICE, gains: CascadeGains | None = None, law=None, *,
                   inputs=("F_cmd",), outputs=("F",), **kwargs):
    """Figure 4 joined by ``control.interconnect``: the closed loop from ``inputs`` to
    ``outputs`` (signal names of :func:`cascade_blocks`; also the environment's inputs such as
    ``omega_h``, ``theta_anchor``). ``kwargs`` go to :func:`cascade_blocks`.

    See Also
    --------
    control.interconnect : what joins the blocks (signals of one name are connected).
    """
    import control

    blocks = cascade_blocks(p, gains, law, **kwargs)
    return control.interconnect(list(blocks.values()), inplist=list(inputs),
                                outlist=list(outputs), check_unused=False,
                                name="cascade")


def velocity_loop(p: ParameterSet = DEVICE, gains: CascadeGains | None = None, *,
                  output: str = "w_p", **kwargs):
    """The inner loop closed, the force loop open: pulley velocity ``w_p`` (or ``output``) per
    velocity command ``w_cmd`` (handle clamped unless ``environment`` says otherwise)."""
    if not isinstance(gains, CascadeGains):
        raise ValueError(f"gains must be a CascadeGains, got {gains!r}")
    return cascade_system(p, replace(gains, force_kp=0.0, force_ki=0.0), inputs=("w_cmd",),
                          outputs=(output,), **kwargs)


def force_open_loop(p: ParameterSet = DEVICE, gains: CascadeGains | None = None, **kwargs):
    """The force loop's plant: force reading ``F`` per velocity command ``w_cmd``, the velocity
    loop closed and the force controller out, so that the force loop is ``1 + C_F G = 0``
    (``C_F`` the force controller, (rad/s)/N). The output is ``F_fb``, what the loop feeds back
    (the reading after the filter and the hold, if they are on)."""
    return velocity_loop(p, gains, output="F_fb", **kwargs)


def force_loop(p: ParameterSet = DEVICE, gains: CascadeGains | None = None, **kwargs):
    """The two inner loops closed, the impedance out (F_ref = 0): force reading ``F`` per
    force command ``F_cmd`` (handle clamped unless ``environment`` says otherwise)."""
    return cascade_system(p, gains, None, inputs=("F_cmd",), outputs=("F",), **kwargs)


def loop_phases(p: ParameterSet = DEVICE, gains: CascadeGains | None = None, law=None, *,
                inputs=("F_cmd",), outputs=("F",), hold: int = 1, **kwargs) -> list:
    """The sampled cascade's updates over one period of the force reading's hold.

    Returns ``[G_sample]`` without a hold, else ``[G_sample, G_hold]``: the closed loop of
    :func:`cascade_system` with the hold taking the reading and keeping it; one period of the
    loop is ``G_sample`` once, then ``G_hold`` ``hold - 1`` times (the states are ordered alike).
    ``kwargs`` go to :func:`cascade_blocks` (``dt`` is required).
    """
    if not kwargs.get("dt"):
        raise ValueError("loop_phases needs a sample time dt")
    phases = ["sample", "hold"] if hold > 1 else ["sample"]
    return [cascade_system(p, gains, law, inputs=inputs, outputs=outputs, hold=hold,
                           hold_phase=ph, **kwargs) for ph in phases]


def rendered_impedance(p: ParameterSet = DEVICE, gains: CascadeGains | None = None, law=None, *,
                       handle_inertia: bool = True, **kwargs):
    """The impedance a hand feels at the handle under the whole cascade: torque per handle speed.

    The handle's motion is prescribed (an ideal position source moves it); the hand's torque is
    ``tau_h = Jh s omega_h - tau``, the handle's own inertia (after the sensor) plus what the
    flexure pulls back with. ``handle_inertia=False`` leaves ``Jh s`` out: the impedance at the
    sensor, which is what the controller renders.

    Returns
    -------
    control.TransferFunction
        ``Z(s) = tau_h / omega_h`` in N*m*s/rad (continuous), improper with the handle's inertia.
    """
    import control

    kwargs.pop("environment", None)
    G = cascade_system(p, gains, law, inputs=("omega_h",), outputs=("tau",),
                       environment=PositionProfile(), **kwargs)
    Z = -control.tf(control.ss2tf(G) if isinstance(G, control.StateSpace) else G)
    if handle_inertia:
        Z = Z + control.tf([p.Jh, 0.0], [1.0], G.dt)
    return control.minreal(Z, tol=1e-9, verbose=False) if not G.isdtime(strict=True) else Z


def _closed_loop_matrix(G, F: np.ndarray) -> np.ndarray:
    """State matrix of ``G`` under the static output feedback ``u = -F y``."""
    A, B, C, D = (np.asarray(M, dtype=float) for M in (G.A, G.B, G.C, G.D))
    F = np.atleast_2d(np.asarray(F, dtype=float))
    return A - B @ np.linalg.solve(np.eye(F.shape[0]) + F @ D, F @ C)


def _growth(phases, F, hold: int, neutral: float) -> tuple[float, complex]:
    """Largest growth of the (periodic) loop under ``u = -F y``: max |eig| per sample minus 1
    (max Re(eig) for a continuous loop), integrators (within ``neutral``) left out, and the
    eigenvalue behind it."""
    mats = [_closed_loop_matrix(G, F) for G in phases]
    sampled = phases[0].isdtime(strict=True)
    if not sampled:
        ev = np.linalg.eigvals(mats[0])
        ev = ev[np.abs(ev) > neutral]
        top = ev[np.argmax(ev.real)] if ev.size else -1.0
        return float(np.real(top)), complex(top)
    period = mats[0]
    if len(mats) > 1:
        period = np.linalg.matrix_power(mats[1], hold - 1) @ period
    ev = np.linalg.eigvals(period)
    ev = ev[np.abs(ev - 1.0) > neutral * len(mats) * hold]
    if not ev.size:
        return -1.0, 0.0
    top = ev[np.argmax(np.abs(ev))]
    return float(abs(top) ** (1.0 / (hold if len(mats) > 1 else 1)) - 1.0), complex(top)


def _first_crossing(excess, lo: float, hi: float, what: str, unit: str) -> float:
    import scipy.optimize

    lo, hi = (_finite(g, f"{what} range", strict=True) for g in (lo, hi))
    if not lo < hi:
        raise ValueError(f"the {what} range must be (low, high) with low < high")
    grid = np.geomspace(lo, hi, 121)
    ex = np.array([excess(k) for k in grid])
    if ex[0] >= 0:
        raise ValueError(f"the cascade is already unstable at the lowest {what} {lo:g} {unit}")
    bad = np.flatnonzero(ex >= 0)
    if bad.size == 0:
        return math.inf
    k = int(bad[0])
    return float(scipy.optimize.brentq(excess, grid[k - 1], grid[k], xtol=1e-14, rtol=1e-10))


def _critical(phases, F_of, value: float, hold: int, neutral: float):
    from ..analysis import CriticalGain

    if not math.isfinite(value):
        return CriticalGain(math.inf, math.nan)
    _, top = _growth(phases, F_of(value * (1 + 1e-9)), hold, neutral)
    if phases[0].isdtime(strict=True):
        period = phases[0].dt * (hold if len(phases) > 1 else 1)
        return CriticalGain(value, float(abs(np.angle(top)) / period))
    return CriticalGain(value, float(abs(np.imag(top))))


def force_gain_limit(p: ParameterSet = DEVICE, gains: CascadeGains | None = None, *,
                     gain_range: tuple[float, float] = (1e-2, 1e4), hold: int = 1,
                     neutral: float = 1e-7, **kwargs):
    """The force gain ((rad/s)/N) at which the cascade, F_ref = 0, goes unstable as it rises.

    The force loop of :func:`force_open_loop` closed by a P force controller ``w = -K F_fb``
    (the original's; ``gains.force_kp`` and ``force_ki`` are not used), for each ``K`` of a
    log grid over ``gain_range``; the limit is where the largest eigenvalue of the closed loop
    first reaches the stability boundary (the unit circle when sampled, ``dt=``; with a
    ``hold``, the eigenvalues of one period of the loop, :func:`loop_phases`), refined to
    1e-10. Eigenvalues within ``neutral`` of an integrator (z = 1 or s = 0: the free handle's
    drifting position) count as neutral. ``kwargs`` go to :func:`cascade_blocks`
    (``environment``, ``dt``, ``velocity_filter``, ``force_filter``, ...).

    Returns
    -------
    handson_lab.analysis.CriticalGain
        ``gain`` ((rad/s)/N; ``inf`` if stable over the range) and ``omega``, the frequency of
        the oscillation that then grows (rad/s; with a hold, folded into the hold's Nyquist
        band).

    See Also
    --------
    handson_lab.analysis.critical_gain : the z-plane (or s-plane) crossing of the loop's
        transfer function; an independent computation of the same number (without a hold).
    handson_lab.experiments.force_loop_critical_gain : Module 2's voltage-driven force loop.
    """
    if not isinstance(gains, CascadeGains):
        raise ValueError(f"gains must be a CascadeGains, got {gains!r}")
    kwargs.pop("law", None)
    g0 = replace(gains, force_kp=0.0, force_ki=0.0)
    if kwargs.get("dt"):
        phases = loop_phases(p, g0, inputs=("w_cmd",), outputs=("F_fb",), hold=hold, **kwargs)
    else:
        phases = [force_open_loop(p, g0, **kwargs)]

    def excess(k):
        return _growth(phases, [[k]], hold, neutral)[0]

    limit = _first_crossing(excess, *gain_range, "force gain", "(rad/s)/N")
    return _critical(phases, lambda k: [[k]], limit, hold, neutral)


def wall_stiffness_limit(p: ParameterSet = DEVICE, gains: CascadeGains | None = None, *,
                         damping: float = 0.0, stiffness_range: tuple[float, float] = (0.1, 1e5),
                         hold: int = 1, neutral: float = 1e-7, **kwargs):
    """The wall stiffness (N/rad of the fed-back angle) at which the cascade goes unstable.

    The wall in contact, linearized (the one-sided spring is a two-sided one while the handle
    stays in it): ``F_ref = -(K x + B v)`` closed around the two inner loops (``gains``), for
    each ``K`` of a log grid over ``stiffness_range`` at the damping ``B`` (N*s/rad); the limit
    as in :func:`force_gain_limit`. ``kwargs`` go to :func:`cascade_blocks` (``environment``:
    what pushes the handle into the wall; ``position``; ``dt``; the sensors' switches;
    ``damper_filter=True``: ``v`` is the filtered ``v_d``, as the original wall's damper reads
    it; its phase lag turns damping into a spring near the wall's oscillation).

    Returns
    -------
    handson_lab.analysis.CriticalGain
        ``gain`` the stiffness limit (N/rad; ``inf`` if stable over the range) and ``omega``
        (rad/s).
    """
    if not isinstance(gains, CascadeGains):
        raise ValueError(f"gains must be a CascadeGains, got {gains!r}")
    B = _finite(damping, "damping")
    kwargs.pop("law", None)
    out = ("x", "v_d" if kwargs.get("damper_filter") else "v")
    if kwargs.get("dt"):
        phases = loop_phases(p, gains, inputs=("F_cmd",), outputs=out, hold=hold, **kwargs)
    else:
        phases = [cascade_system(p, gains, inputs=("F_cmd",), outputs=out, **kwargs)]

    def F_of(k):
        return [[k, B]]

    def excess(k):
        return _growth(phases, F_of(k), hold, neutral)[0]

    limit = _first_crossing(excess, *stiffness_range, "wall stiffness", "N/rad")
    return _critical(phases, F_of, limit, hold, neutral)
