"""The virtual HandsOn-SEA: its physics, its non-idealities and a fast sampled-data simulation.

The plant is the linear analog of the handout's Figure 3 with the handle attached:

- the motor's electrical circuit ``L di/dt = V - R i - ke*omega_a`` (``ke = 1/Kb``);
- the rotor ``Ja`` with viscous damping ``bm`` and the drive's Coulomb friction ``tau_c``;
- the drive train's first vibration mode: a spring ``kg`` and damper ``bg`` between the rotor and
  the gear node, whose inertia ``J2 = Jg + Jp/(rg*rc)^2`` carries the gearhead and the pulley;
- the cross-flexure pivot ``kf``, ``bf`` between the pulley and the handle (``Jh``);
- an environment on the handle (:class:`Free`, :class:`Clamped`, :class:`Hand`,
  :class:`PositionProfile`, :class:`TorqueProfile`), or the pinion lifted off the pulley
  (:class:`Detached`).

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

The controller runs every ``ts`` = 0.1 ms. Between samples the voltage is held (the amplifier's
zero-order hold), so the linear plant is discretized exactly with the matrix exponential; the
nonlinear pieces (voltage saturation, encoder and deflection quantization, friction) act once per
sample. With the computation delay on, the voltage computed from the samples at ``t_k`` is applied
from ``t_(k+1)``, as on the C2000 board.

Friction is the one nonlinearity that acts *between* samples. It is evaluated from the rotor speed
at each sample and held for the sample, like the voltage. Near zero speed a Coulomb law would flip
sign every sample, so the model uses a creep band (``omega_s``: the friction torque grows linearly
up to ``tau_c``), wide enough that this explicit update is stable without sub-steps (the band must
exceed ``2*tau_c*ts/Ja``). ``tests/test_robot.py`` checks the whole sampled-data loop, friction
and saturation included, against a stiff integration (Radau, friction continuous in time).

The simulation runs many trials at once (a batch: one column per trial), which is what makes a
whole 24-trial Bode sweep take well under a second: the per-sample work is a dozen numpy calls on
arrays of a few dozen numbers, independent of how many trials run side by side.

>>> from handson_lab.robot import Robot, Clamped, simulate
>>> from handson_lab.controllers import lab_force_cascade
>>> tr = simulate(Robot(environment=Clamped()), lab_force_cascade(), reference=2.0,
...               duration=0.3)
>>> round(float(tr.force_meas[0, -1]), 1)
2.0
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .device import DEVICE
from .models.environments import (Clamped, Detached, Environment, Free, Hand,  # noqa: F401
                                  PositionProfile, TorqueProfile)
from .models.plant import PlantModel, discretize_zoh, plant_model  # noqa: F401
from .params import ParameterSet

__all__ = [
    "Nonidealities", "Environment", "Free", "Clamped", "Detached", "Hand", "PositionProfile",
    "TorqueProfile", "PlantModel", "plant_model", "Robot", "Measurements", "MEASUREMENTS",
    "Trace", "simulate", "discretize_zoh",
]

#: Names of the signals a controller can use, all computed from the sensors only (SI units):
#: ``theta_a`` encoder angle (rad, motor side); ``omega_a`` velocity estimate (rad/s, motor
#: side); ``velocity`` the same at the gear output (rad/s, /rg); ``theta_out`` encoder angle at
#: the gear output (rad, /rg); ``deflection`` flexure deflection reading (rad); ``torque``
#: flexure torque estimate kf*deflection (N*m); ``force`` handle force estimate torque/Lh (N);
#: ``handle_angle`` theta_a/N - deflection (rad, pulley side); ``handle_velocity``
#: omega_a/N (rad/s, pulley side; neglects the deflection's rate).
MEASUREMENTS: tuple[str, ...] = (
    "theta_a", "omega_a", "velocity", "theta_out", "deflection", "torque", "force",
    "handle_angle", "handle_velocity",
)


# ---------------------------------------------------------------------------------------------
# Non-idealities
# ---------------------------------------------------------------------------------------------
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

    def but(self, **changes: bool) -> "Nonidealities":
        """A copy with some switches changed: ``Nonidealities().but(friction=False)``."""
        unknown = [k for k in changes if k not in self.names()]
        if unknown:
            raise ValueError(f"unknown non-ideality {', '.join(map(repr, unknown))}; "
                             f"known: {', '.join(self.names())}")
        return dataclasses.replace(self, **changes)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The switches' names, in order."""
        return tuple(f.name for f in dataclasses.fields(cls))


# ---------------------------------------------------------------------------------------------
# The robot
# ---------------------------------------------------------------------------------------------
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

    def __post_init__(self):
        if not isinstance(self.params, ParameterSet):
            raise ValueError(f"params must be a ParameterSet, got {type(self.params).__name__}")
        if not isinstance(self.environment, Environment):
            raise ValueError("environment must be Free(), Clamped(), Detached(), Hand(...), "
                             f"PositionProfile(...) or TorqueProfile(...), "
                             f"got {self.environment!r}")
        if not isinstance(self.nonideal, Nonidealities):
            raise ValueError(f"nonideal must be a Nonidealities, got {self.nonideal!r}")
        if self.ts is not None and not (math.isfinite(self.ts) and 0 < self.ts <= 0.01):
            raise ValueError(f"ts must be a sample time in (0, 0.01] s, got {self.ts!r}")

    @property
    def sample_time(self) -> float:
        """Controller sample time in s."""
        return float(self.params.ts if self.ts is None else self.ts)

    @property
    def N(self) -> float:
        """Total reduction motor shaft -> pulley, rg*rc."""
        return self.params.rg * self.params.rc

    def replace(self, **changes) -> "Robot":
        """A copy with parameters, non-idealities, ``environment`` or ``ts`` changed.

        Keywords that name a parameter of ``params`` change it (SI units); keywords that name a
        switch of :class:`Nonidealities` change that; ``params=``, ``nonideal=``,
        ``environment=`` and ``ts=`` replace those wholesale (applied first).
        """
        env = changes.pop("environment", self.environment)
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
        nonideal = base_nonideal.but(**switches) if switches else base_nonideal
        return Robot(params, env, nonideal, ts)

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


# ---------------------------------------------------------------------------------------------
# Measurements seen by a controller
# ---------------------------------------------------------------------------------------------
class Measurements:
    """The sensor signals at one sample, one entry per trial (arrays of shape ``(n,)``).

    Attribute names are those of :data:`MEASUREMENTS`. The arrays are views that the simulation
    overwrites at the next sample: copy them if you want to keep them.
    """

    __slots__ = MEASUREMENTS + ("_buf",)

    def __init__(self, buf: np.ndarray):
        self._buf = buf
        for k, name in enumerate(MEASUREMENTS):
            object.__setattr__(self, name, buf[k])

    def __repr__(self):
        return "Measurements(" + ", ".join(
            f"{n}={np.array2string(getattr(self, n), precision=4)}" for n in MEASUREMENTS) + ")"


# ---------------------------------------------------------------------------------------------
# Trace
# ---------------------------------------------------------------------------------------------
@dataclass
class Trace:
    """What a simulation logged. Signal arrays have shape ``(trials, samples)``; SI units.

    Attributes
    ----------
    t : ndarray
        Sample times (s), shape ``(samples,)``.
    reference : ndarray
        The reference the controller was given.
    command : ndarray
        The controller's output before saturation (V).
    voltage : ndarray
        The terminal voltage applied from this sample to the next (V).
    current : ndarray
        Motor current (A).
    theta_a, omega_a : ndarray
        True rotor angle (rad) and speed (rad/s), motor side.
    theta_p : ndarray
        True pulley angle (rad, pulley side).
    theta_h, omega_h : ndarray
        Handle angle (rad) and speed (rad/s), pulley side (prescribed or zero if not free).
    force : ndarray
        True force at the handle, flexure torque / Lh (N), damping included.
    theta_a_meas, omega_a_meas, velocity_meas, force_meas : ndarray
        What the controller saw: encoder angle, velocity estimate (motor side and gear output)
        and the force reading.
    diverged_at : ndarray
        Time (s) at which each trial diverged, ``inf`` if it did not.
    ts : float
        Controller sample time (s).
    samples_run : int
        Samples actually simulated (fewer than requested if every trial diverged and the run
        stopped early; the log then holds its last values).
    final_state : ndarray
        Internal simulation state at the end, for :func:`simulate` ``initial=`` (continuation).
    """

    t: np.ndarray
    reference: np.ndarray
    command: np.ndarray
    voltage: np.ndarray
    current: np.ndarray
    theta_a: np.ndarray
    omega_a: np.ndarray
    theta_p: np.ndarray
    theta_h: np.ndarray
    omega_h: np.ndarray
    force: np.ndarray
    theta_a_meas: np.ndarray
    omega_a_meas: np.ndarray
    velocity_meas: np.ndarray
    force_meas: np.ndarray
    diverged_at: np.ndarray
    ts: float
    samples_run: int = 0
    final_state: np.ndarray = field(repr=False, default=None)

    @property
    def n_trials(self) -> int:
        """Number of trials (rows)."""
        return self.theta_a.shape[0]

    @property
    def diverged(self) -> np.ndarray:
        """Boolean per trial: did it diverge?"""
        return np.isfinite(self.diverged_at)

    def trial(self, k: int) -> "Trace":
        """The trace of trial ``k`` alone (signal arrays keep their 2-D shape, one row)."""
        if not -self.n_trials <= k < self.n_trials:
            raise IndexError(f"trial {k} of {self.n_trials}")
        rows = slice(k, k + 1) if k >= 0 else slice(k, k + 1 or None)
        return dataclasses.replace(self, **{
            f.name: getattr(self, f.name)[rows] for f in dataclasses.fields(self)
            if f.name in TRACE_SIGNALS or f.name == "diverged_at"})

    def signal(self, name: str) -> np.ndarray:
        """A logged signal by name (``"force_meas"``, ``"velocity_meas"``, ...)."""
        aliases = {"velocity": "velocity_meas", "measured_force": "force_meas"}
        name = aliases.get(name, name)
        if name in ("t", "ts", "final_state", "diverged_at", "samples_run") or \
                name not in {f.name for f in dataclasses.fields(self)}:
            raise ValueError(f"no logged signal {name!r}; signals: "
                             f"{', '.join(TRACE_SIGNALS)}")
        return getattr(self, name)


TRACE_SIGNALS = tuple(f.name for f in dataclasses.fields(Trace)
                      if f.name not in ("t", "diverged_at", "ts", "final_state", "samples_run"))


# ---------------------------------------------------------------------------------------------
# Simulation
# ---------------------------------------------------------------------------------------------
def _as_batch_array(x, K: int, name: str) -> np.ndarray:
    """Reference-like input -> array (K, n) with n >= 1."""
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        a = np.full((K, 1), float(a))
    elif a.ndim == 1:
        if a.shape[0] != K:
            raise ValueError(f"{name} has {a.shape[0]} samples, the run has {K}")
        a = a[:, None]
    elif a.ndim == 2:
        if a.shape[0] != K:
            raise ValueError(f"{name} must be shaped (samples={K}, trials), got {a.shape}")
    else:
        raise ValueError(f"{name} must be a number, a function of time, or an array shaped "
                         f"(samples,) or (samples, trials); got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} has non-finite values")
    return a


@dataclass
class _Layout:
    """Row indices of the simulation's working vector v = [z | w | r | e]."""

    n: int            # plant states
    nc: int           # controller states
    delay: bool
    ne: int

    def __post_init__(self):
        k = self.n
        self.cnt_prev, self.vf = k, k + 1
        k += 2
        self.xc = slice(k, k + self.nc)
        k += self.nc
        self.uprev = k if self.delay else None
        k += 1 if self.delay else 0
        self.defl = k
        k += 1
        self.nz = k
        self.cnt, self.fq, self.ucmd, self.usat, self.fric, self.ref = range(k, k + 6)
        k += 6
        self.env = slice(k, k + self.ne)
        self.nv = k + self.ne


def _measurement_matrix(robot: Robot, lay: _Layout) -> np.ndarray:
    """Cm (len(MEASUREMENTS), nv): measurements as linear functions of v."""
    p = robot.params
    q, ts, N = robot.encoder_step, robot.sample_time, robot.N
    Cm = np.zeros((len(MEASUREMENTS), lay.nv))
    row = {n: k for k, n in enumerate(MEASUREMENTS)}
    Cm[row["theta_a"], lay.cnt] = q
    if robot.nonideal.velocity_filter:
        Cm[row["omega_a"], lay.vf] = 1.0
    else:
        Cm[row["omega_a"], lay.cnt] = q / ts
        Cm[row["omega_a"], lay.cnt_prev] = -q / ts
    Cm[row["velocity"]] = Cm[row["omega_a"]] / p.rg
    Cm[row["theta_out"]] = Cm[row["theta_a"]] / p.rg
    Cm[row["deflection"], lay.fq] = p.q_defl
    Cm[row["torque"], lay.fq] = p.kf * p.q_defl
    Cm[row["force"], lay.fq] = p.kf * p.q_defl / p.Lh
    Cm[row["handle_angle"]] = Cm[row["theta_a"]] / N - Cm[row["deflection"]]
    Cm[row["handle_velocity"]] = Cm[row["omega_a"]] / N
    return Cm


def _controller_lti(controller, ts: float):
    """Fused (state-space) form of a linear controller, or None for a plain callable."""
    lti = getattr(controller, "lti", None)
    if lti is None:
        return None
    return lti(ts)


def _batch_size(ref: np.ndarray, ctrl_b: int, n: int | None) -> int:
    if n is not None and not (isinstance(n, (int, np.integer)) and n >= 1):
        raise ValueError(f"n must be a positive integer number of trials, got {n!r}")
    sizes = {s for s in (ref.shape[1], ctrl_b, n or 1) if s != 1}
    if len(sizes) > 1:
        raise ValueError(f"the number of trials does not agree: reference has {ref.shape[1]}, "
                         f"controller gains have {ctrl_b}, n={n}")
    return sizes.pop() if sizes else 1


def simulate(robot: Robot, controller, reference=0.0, duration: float | None = None, *,
             n: int | None = None, seed: int | None = 0, log_every: int = 1,
             initial: np.ndarray | None = None, check_every: int = 20) -> Trace:
    """Run the virtual robot under a controller, many trials at once.

    Parameters
    ----------
    robot : Robot
        Device, environment and non-idealities.
    controller :
        A controller from :mod:`handson_lab.controllers` (fast: fused into the simulation's
        matrices), or any function ``f(t, meas, ref) -> volts`` where ``t`` is the sample time
        (s, float), ``meas`` a :class:`Measurements` (arrays of shape ``(n,)``), ``ref`` the
        reference (array ``(n,)``) and the result is the commanded voltage (array ``(n,)`` or a
        number). If the function (or object) has a method ``reset(n, ts)``, it is called first.
    reference : float, callable or ndarray
        The controller's reference: a number, a function of time (vectorized over an array of
        sample times) or an array shaped ``(samples,)`` or ``(samples, trials)`` at the
        controller rate.
    duration : float, optional
        Simulated time (s); needed unless ``reference`` is an array.
    n : int, optional
        Number of trials; otherwise taken from ``reference`` or the controller's gains.
    seed : int or None
        Seed of the sensor noise (``None``: fresh randomness).
    log_every : int
        Log every this many samples (200 gives the original lab's 50 Hz logging).
    initial : ndarray, optional
        ``final_state`` of an earlier trace to continue from (same robot and controller).
    check_every : int
        Samples between divergence checks.

    Returns
    -------
    Trace
        Diverged trials are stopped and hold their last valid values; ``diverged_at`` says when.
    """
    if not isinstance(robot, Robot):
        raise ValueError(f"robot must be a Robot, got {type(robot).__name__}")
    if not (isinstance(log_every, (int, np.integer)) and log_every >= 1):
        raise ValueError(f"log_every must be an integer >= 1, got {log_every!r}")
    if not (isinstance(check_every, (int, np.integer)) and check_every >= 1):
        raise ValueError(f"check_every must be an integer >= 1, got {check_every!r}")
    ts = robot.sample_time
    p = robot.params
    ni = robot.nonideal

    # -- time grid and reference --------------------------------------------------------------
    if isinstance(reference, np.ndarray) and reference.ndim >= 1:
        K = reference.shape[0]
        if duration is not None and int(round(duration / ts)) != K:
            raise ValueError(f"duration {duration} s does not match the reference's {K} samples")
    else:
        if duration is None:
            raise ValueError("duration is needed unless reference is an array of samples")
        if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
            raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
        K = int(round(duration / ts))
        if K < 1:
            raise ValueError(f"duration {duration} s is shorter than one sample ({ts} s)")
    t = np.arange(K) * ts
    if callable(reference):
        ref = _as_batch_array(reference(t), K, "reference(t)")
    else:
        ref = _as_batch_array(reference, K, "reference")
    if not callable(controller):
        raise ValueError("controller must be a controller from handson_lab.controllers or a "
                         "function f(t, meas, ref) -> volts")

    fused = _controller_lti(controller, ts)
    ctrl_b = 1 if fused is None else fused.batch
    B = _batch_size(ref, ctrl_b, n)
    plant = robot.plant
    Ad, Bd = robot.discrete
    nx = len(plant.states)
    ne = len(plant.inputs) - 2
    lay = _Layout(nx, 0 if fused is None else fused.nx, ni.computation_delay, ne)
    Cm = _measurement_matrix(robot, lay)

    # -- the linear update z[k+1] = M v[k] and the command row u = Cu v[k] --------------------
    q = robot.encoder_step
    fa, fb = robot.velocity_filter()
    M = np.zeros((lay.nz, lay.nv))
    xs = slice(0, nx)
    M[xs, xs] = Ad
    M[xs, lay.uprev if ni.computation_delay else lay.usat] = Bd[:, 0]
    if ni.friction:
        M[xs, lay.fric] = -p.tau_c * Bd[:, 1]
    if ne:
        M[xs, lay.env] = Bd[:, 2:]
    M[lay.cnt_prev, lay.cnt] = 1.0
    M[lay.vf, lay.vf] = fa
    M[lay.vf, lay.cnt] = fb * q / ts
    M[lay.vf, lay.cnt_prev] = -fb * q / ts
    if ni.computation_delay:
        M[lay.uprev, lay.usat] = 1.0
    M[lay.defl, :] = plant.c_deflection @ M[xs, :]
    Cu = np.zeros((1, lay.nv))
    if fused is not None:
        Mb = np.broadcast_to(M, (fused.batch, lay.nz, lay.nv)).copy()
        Cub = np.broadcast_to(Cu, (fused.batch, 1, lay.nv)).copy()
        # controller state update and output over v: measurements are Cm @ v, reference is v[ref]
        Mb[:, lay.xc, lay.xc] = fused.A
        Mb[:, lay.xc, :] += fused.Bm @ Cm
        Mb[:, lay.xc, lay.ref] += fused.Br[:, :, 0]
        Cub[:, :, lay.xc] = fused.C
        Cub += fused.Dm @ Cm
        Cub[:, :, lay.ref] += fused.Dr[:, :, 0]
        if fused.batch == 1:
            M, Cu = Mb[0], Cub[0]
            per_trial = False
        else:
            M, Cu = Mb, Cub
            per_trial = True
    else:
        per_trial = False
        if hasattr(controller, "reset"):
            controller.reset(B, ts)

    # -- inputs over time ---------------------------------------------------------------------
    env_sig = robot.environment.signals(t)                      # (K, ne)
    offset = None
    if ni.sensor_noise and p.sigma_defl > 0:
        rng = np.random.default_rng(seed)
        offset = rng.normal(0.0, p.sigma_defl, size=(K, B))
    if ne and np.any(plant.d_deflection):
        prof = env_sig @ plant.d_deflection[2:]                 # (K,)
        offset = prof[:, None] if offset is None else offset + prof[:, None]
    if offset is not None:
        offset = np.ascontiguousarray(np.broadcast_to(offset, (K, B)))
    ref = np.ascontiguousarray(np.broadcast_to(ref, (K, B)))
    env = np.ascontiguousarray(np.broadcast_to(env_sig[:, :, None], (K, ne, B))) if ne else None

    # -- working buffers ------------------------------------------------------------------------
    va = np.zeros((lay.nv, B))
    vb = np.zeros((lay.nv, B))
    if initial is not None:
        init = np.asarray(initial, dtype=float)
        if init.shape != (lay.nz, B):
            if init.ndim == 2 and init.shape == (lay.nz, 1):
                init = np.broadcast_to(init, (lay.nz, B))
            else:
                raise ValueError(f"initial must be a final_state of shape ({lay.nz}, {B}) "
                                 f"(or ({lay.nz}, 1)), got {init.shape}")
        va[:lay.nz] = init
    else:
        va[lay.defl] = plant.c_deflection @ va[:nx]
        # counts_prev = first count, so the first velocity difference is zero
        va[lay.cnt_prev] = np.floor(va[plant.index("theta_a")] / q) \
            if ni.encoder_quantization else va[plant.index("theta_a")] / q
    bounds_map = robot.divergence_bounds()
    bounds = np.full((lay.nz, 1), np.inf)
    for s, b in bounds_map.items():
        if s in plant.states:
            bounds[plant.index(s), 0] = b
    bounds[lay.xc, 0] = 1e12
    bounds[lay.vf, 0] = bounds_map["omega_a"] * 10
    alive = np.ones(B, dtype=bool)
    diverged_step = np.full(B, -1, dtype=np.int64)

    n_log = (K + log_every - 1) // log_every
    log = np.empty((n_log, lay.nv, B))
    ia = plant.index("theta_a")
    iw = plant.index("omega_a")
    inv_q = 1.0 / q
    inv_qd = 1.0 / p.q_defl
    inv_ws = 1.0 / p.omega_s
    vmax = p.v_max
    quant_e = ni.encoder_quantization
    quant_f = ni.force_quantization
    sat = ni.voltage_saturation
    fric = ni.friction
    Mz = M[..., :lay.nz, :] if per_trial else M
    tmpB = np.empty((B, lay.nz, 1)) if per_trial else None
    ucol = np.empty((B, 1, 1)) if per_trial else np.empty((1, B))
    meas_buf = np.empty((len(MEASUREMENTS), B))
    meas = Measurements(meas_buf)

    def rows(v):
        return (v[ia], v[iw], v[lay.cnt], v[lay.fq], v[lay.defl], v[lay.ucmd], v[lay.usat],
                v[lay.fric], v[lay.ref], v[lay.env] if ne else None, v.T[:, :, None], v[:lay.nz])

    rows_a, rows_b = rows(va), rows(vb)
    cur, nxt = va, vb
    rc, rn = rows_a, rows_b
    log_j = 0
    samples_run = K
    with np.errstate(all="ignore"):
        for k in range(K):
            th, om, cnt, fq, dfl, ucmd, usat, frc, rr, ee, vT3, zpart = rc
            # sensors: encoder counts and the deflection reading
            np.multiply(th, inv_q, out=cnt)
            if quant_e:
                np.floor(cnt, out=cnt)
            if offset is not None:
                np.add(dfl, offset[k], out=fq)
                np.multiply(fq, inv_qd, out=fq)
            else:
                np.multiply(dfl, inv_qd, out=fq)
            if quant_f:
                np.rint(fq, out=fq)
            np.copyto(rr, ref[k])
            if ne:
                np.copyto(ee, env[k])
            # controller
            if fused is None:
                np.dot(Cm, cur, out=meas_buf)
                u = controller(k * ts, meas, rr)
                np.copyto(ucmd, u)
            elif per_trial:
                np.matmul(Cu, vT3, out=ucol)
                np.copyto(ucmd, ucol[:, 0, 0])
            else:
                np.dot(Cu, cur, out=ucol)
                np.copyto(ucmd, ucol[0])
            if sat:
                np.minimum(ucmd, vmax, out=usat)
                np.maximum(usat, -vmax, out=usat)
            else:
                np.copyto(usat, ucmd)
            if fric:
                np.multiply(om, inv_ws, out=frc)
                np.minimum(frc, 1.0, out=frc)
                np.maximum(frc, -1.0, out=frc)
            if k % log_every == 0:
                np.copyto(log[log_j], cur)
                log_j += 1
            # plant, sensor filter, controller and delay states
            if per_trial:
                np.matmul(Mz, vT3, out=tmpB)
                np.copyto(rn[11], tmpB[:, :, 0].T)
            else:
                np.dot(Mz, cur, out=rn[11])
            cur, nxt = nxt, cur
            rc, rn = rn, rc
            if (k + 1) % check_every == 0 or k == K - 1:
                bad = ~np.all(np.abs(cur[:lay.nz]) <= bounds, axis=0) & alive
                if bad.any():
                    diverged_step[bad] = k + 1
                    alive &= ~bad
                    if not alive.any():
                        samples_run = k + 1
                        break          # every trial has diverged: stop early
                if not alive.all():
                    cur[:, ~alive] = 0.0   # park diverged trials so they cannot overflow
    final_state = cur[:lay.nz].copy()
    if log_j < n_log:                  # stopped early: hold the last logged sample
        log[log_j:] = log[log_j - 1]
    for b in np.flatnonzero(diverged_step >= 0):
        jb = _first_bad_sample(log[:, :lay.nz, b], bounds[:, 0])
        if jb is None:                 # went out of bounds between two logged samples
            jb = min(int(diverged_step[b]) // log_every, n_log - 1)
        jb = max(jb, 1)
        log[jb:, :, b] = log[jb - 1, :, b]   # a diverged trial holds its last valid values
        diverged_step[b] = min(int(diverged_step[b]), jb * log_every)
    return _make_trace(robot, lay, log, t[::log_every], Cm, diverged_step, final_state, ts,
                       samples_run)


def _first_bad_sample(z: np.ndarray, bounds: np.ndarray) -> int | None:
    """First logged sample at which a state is out of bounds (or not finite), or None."""
    with np.errstate(all="ignore"):
        ok = np.all(np.abs(z) <= bounds, axis=1)
    bad = np.flatnonzero(~ok)
    return int(bad[0]) if bad.size else None


def _make_trace(robot, lay, log, t, Cm, diverged_step, final_state, ts, samples_run) -> Trace:
    p = robot.params
    plant = robot.plant
    nx = len(plant.states)
    x = log[:, :nx, :]                                      # (K, nx, B)
    meas = np.einsum("mv,kvb->mbk", Cm, log)                 # (nm, B, K)
    mrow = {name: k for k, name in enumerate(MEASUREMENTS)}

    def st(name, default=None):
        if name in plant.states:
            return x[:, plant.index(name), :].T
        return default

    volt = (log[:, lay.uprev, :] if lay.delay else log[:, lay.usat, :]).T
    omega_a = st("omega_a")
    current = st("i")
    if current is None:
        current = (volt - omega_a / p.Kb) / p.R
    theta_g = st("theta_g", st("theta_a"))
    env = log[:, lay.env, :] if lay.ne else np.zeros((log.shape[0], 0, log.shape[2]))
    zeros = np.zeros_like(theta_g)
    theta_h = st("theta_h")
    omega_h = st("omega_h")
    if theta_h is None:
        if "theta_h" in plant.inputs:
            k = plant.inputs.index("theta_h") - 2
            theta_h = env[:, k, :].T
            omega_h = env[:, k + 1, :].T
        else:
            theta_h, omega_h = zeros, zeros
    torque = np.einsum("s,ksb->bk", plant.c_torque, x)
    if lay.ne:
        torque = torque + np.einsum("s,ksb->bk", plant.d_torque[2:], env)
    ds = diverged_step.astype(float)
    diverged_at = np.where(ds >= 0, ds * ts, np.inf)
    return Trace(
        t=t, reference=log[:, lay.ref, :].T.copy(), command=log[:, lay.ucmd, :].T.copy(),
        voltage=volt.copy(), current=current.copy(), theta_a=st("theta_a").copy(),
        omega_a=omega_a.copy(), theta_p=theta_g / robot.N, theta_h=theta_h.copy(),
        omega_h=omega_h.copy(), force=torque / p.Lh,
        theta_a_meas=meas[mrow["theta_a"]].copy(), omega_a_meas=meas[mrow["omega_a"]].copy(),
        velocity_meas=meas[mrow["velocity"]].copy(), force_meas=meas[mrow["force"]].copy(),
        diverged_at=diverged_at, ts=ts, samples_run=int(samples_run), final_state=final_state)
