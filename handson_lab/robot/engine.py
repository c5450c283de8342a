"""The simulation engine: the virtual robot run under a controller, many trials at once.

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

:func:`simulate` prepares a run here (the time grid, the reference, noise and environment at
every sample, the plant's matrices, the controller's) and :mod:`.kernel` steps it, compiled: a
24-trial Module 6 sweep (a million samples) takes about a fifth of a second. The
controllers of :mod:`handson_lab.controllers` (and the one-sided wall's law in front of
them) run inside the compiled loop; a controller written as a Python function is called once a
sample between the compiled sensor and plant steps, which is slower (about 60 us a sample) but
runs the same robot.

>>> from handson_lab.robot import Robot, Clamped, simulate
>>> from handson_lab.controllers import lab_force_cascade
>>> tr = simulate(Robot(environment=Clamped()), lab_force_cascade(), reference=2.0,
...               duration=0.3)
>>> round(float(tr.force_meas[0, -1]), 1)
2.0
"""

from __future__ import annotations

import math

import numpy as np

from .kernel import Loop, advance_all, cache_folder, cached, run, sense_all
from .layout import _Layout, _measurement_matrix, _plain_reading, _reading_step
from .signals import MEASUREMENTS, Measurements, Trace
from .virtual import Robot

__all__ = ["simulate"]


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
             initial: np.ndarray | None = None, check_every: int = 20,
             disturbance=None) -> Trace:
    """Run the virtual robot under a controller, many trials at once.

    Parameters
    ----------
    robot : Robot
        Device, environment and non-idealities.
    controller :
        A controller from :mod:`handson_lab.controllers` (fast: it runs inside the compiled
        loop), or any function ``f(t, meas, ref) -> volts`` where ``t`` is the sample time
        (s, float), ``meas`` a :class:`Measurements` (arrays of shape ``(n,)``), ``ref`` the
        reference (array ``(n,)``) and the result is the commanded voltage (array ``(n,)`` or a
        number). If the function (or object) has a method ``reset(n, ts)``, it is called first.
        While the chain holds the whole controller off (before ``enable_at``, ``gated=
        "controller"``) the function is not called, so its states stay as reset; one whose
        attribute ``every_sample`` is true is called all the same, its output replaced by 0
        (the virtual board's controller, which serves the board's frames and receive steps).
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
    disturbance : float, callable or ndarray, optional
        Volts added to the controller's command before the saturation (Module 4's torque
        pulse), given like ``reference``.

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
    dist = None if disturbance is None else (
        _as_batch_array(disturbance(t), K, "disturbance(t)") if callable(disturbance)
        else _as_batch_array(disturbance, K, "disturbance"))
    if not callable(controller):
        raise ValueError("controller must be a controller from handson_lab.controllers or a "
                         "function f(t, meas, ref) -> volts")

    fused, wall = _controller_form(controller, ts)
    ctrl_b = 1 if fused is None else max(fused.batch, wall["stiffness"].size if wall else 1)
    B = _batch_size(ref, ctrl_b, n)
    plant = robot.plant
    Ad, Bd = robot.discrete
    nx = len(plant.states)
    ne = len(plant.inputs) - 2
    lay = _Layout(nx, 0 if fused is None else fused.nx, ni.computation_delay, ne)
    Cm = _measurement_matrix(robot, lay)
    Cm_ctrl = _measurement_matrix(robot, lay, controller=True)
    if fused is None and hasattr(controller, "reset"):
        controller.reset(B, ts)

    # -- inputs over time ---------------------------------------------------------------------
    chain = robot.chain
    env_sig = robot.environment.signals(t)                      # (K, ne)
    offset = None
    if ni.sensor_noise and p.sigma_defl > 0:
        rng = np.random.default_rng(seed)
        offset = rng.normal(0.0, p.sigma_defl, size=(K, B))
    if ne and np.any(plant.d_deflection):
        prof = env_sig @ plant.d_deflection[2:]                 # (K,)
        if offset is None:
            offset = prof[:, None]
        else:
            offset += prof[:, None]
    n_hold = max(chain.samples(chain.hold, ts), 1)
    n_en = chain.samples(chain.enable_at, ts)
    gate_force = chain.gated == "force"
    held = np.arange(K)
    if n_hold > 1:                                  # the reference held like the force loop
        held = (held // n_hold) * n_hold
    if chain.slow_delay:                            # and, like it, one hold late
        held = np.concatenate([np.repeat(held[:1], min(n_hold, K)), held[:K - n_hold]])
    fresh = n_hold > 1 or chain.slow_delay
    if fresh:
        ref = ref[held]
    # the force loop's output is gated in the slow task: with the delay, the fast loop gets it
    # one hold after enable_at
    n_gate = n_en + (n_hold if chain.slow_delay else 0)
    if gate_force:                                  # the force loop's reference is off, too
        ref = ref if fresh else ref.copy()          # not the caller's array
        ref[:n_gate] = 0.0
    step = _reading_step(robot)
    if chain.hall_offset:                           # the raw counts' offset rides on the noise
        if offset is None:
            offset = np.zeros((K, 1))
        offset += chain.hall_offset * step
    if offset is not None:                          # in sensor steps (the loop reads it one
        offset /= step                              # sample ahead)
    # the loop reads each input where it is, a column per trial (or one for all of them)
    none = np.zeros((1, 1))
    inputs = (np.ascontiguousarray(ref, dtype=float),
              none[:0] if offset is None else offset,
              none if dist is None else np.ascontiguousarray(dist, dtype=float),
              np.ascontiguousarray(env_sig, dtype=float).reshape(K, ne))

    # -- the working vectors at the start --------------------------------------------------------
    q = robot.encoder_step
    clip = p.v_max if ni.voltage_saturation else 1.0   # the friction's sign, scaled to the clip
    v = np.zeros((B, lay.n_work))
    ia, iw = plant.index("theta_a"), plant.index("omega_a")
    if initial is not None:
        init = np.asarray(initial, dtype=float)
        if init.shape != (lay.n_state, B):
            if init.ndim == 2 and init.shape == (lay.n_state, 1):
                init = np.broadcast_to(init, (lay.n_state, B))
            else:
                raise ValueError(f"initial must be a final_state of shape ({lay.n_state}, {B}) "
                                 f"(or ({lay.n_state}, 1)), got {init.shape}")
        v[:, :lay.n_state] = init.T
    else:
        v[:, lay.deflection] = v[:, :nx] @ plant.c_deflection
        # counts_prev = first count, so the first velocity difference is zero
        v[:, lay.counts_prev] = np.floor(v[:, ia] / q) if ni.encoder_quantization else v[:, ia] / q
        v[:, lay.counts_angle_prev] = v[:, lay.counts_angle] = v[:, ia] / q
        v[:, lay.one] = 1.0
        v[:, lay.deflection_steps] = v[:, lay.deflection] / step
        v[:, lay.friction_sign] = v[:, iw] * (clip / p.omega_s)
        # no edge yet: the first period is "forever"
        v[:, lay.edge_time] = -1e12
    if offset is not None:                          # the first sample's noise (later: the loop)
        v[:, lay.deflection_steps] += offset[0]
    bounds_map = robot.divergence_bounds()
    bounds = np.full(lay.n_state, np.inf)
    for s, b in bounds_map.items():
        if s in plant.states:
            bounds[plant.index(s)] = b
    bounds[lay.controller] = 1e12
    bounds[lay.velocity_estimate] = bounds_map["omega_a"] * 10

    # -- the compiled loop's numbers and arrays -------------------------------------------------
    fa, fb = robot.velocity_filter()
    window = chain.capture_counts
    L = Loop(
        nx=nx, counts_prev=lay.counts_prev, velocity=lay.velocity_estimate,
        c0=lay.controller.start, nxc=lay.n_controller,
        applied_prev=lay.applied_prev if lay.delay else -1, deflection=lay.deflection,
        hall_filter=lay.hall_filter, reading=lay.reading, capture=lay.capture,
        edge_time=lay.edge_time, angle_prev=lay.counts_angle_prev, angle=lay.counts_angle,
        angle_step=lay.counts_angle_step, late=lay.reading_late, logged=lay.reading_logged,
        steps=lay.deflection_steps, fric_sign=lay.friction_sign, applied=lay.applied,
        counts=lay.counts, command=lay.command, reference=lay.reference,
        noise_next=lay.noise_next, disturbance=lay.disturbance, env0=lay.environment.start,
        n_env=ne, n_state=lay.n_state, i_angle=ia, i_speed=iw,
        delay=bool(ni.computation_delay), quant_e=bool(ni.encoder_quantization),
        quant_f=bool(ni.force_quantization), sat=bool(ni.voltage_saturation),
        fric=bool(ni.friction), filt=bool(chain.force_filter), plain=_plain_reading(chain),
        slow_delay=bool(chain.slow_delay), tel_lag=bool(chain.telemetry_lag),
        gate_force=gate_force, capture_on=chain.velocity == "capture",
        zero_gate=bool(chain.auto_zero_gate), wall=wall is not None,
        wall_filtered=bool(wall and wall["filtered"]),
        n_hold=n_hold, n_en=n_en, n_gate=n_gate, n_cal=chain.samples(chain.auto_zero, ts),
        window=int(window), log_every=int(log_every), check_every=int(check_every),
        q=float(q), ts=float(ts), fa=float(fa), fb=float(fb), clip=float(clip),
        omega_s=float(p.omega_s), step=float(step), dz=float(chain.dead_zone),
        wall_a=float(wall["filter"][0]) if wall else 0.0,
        wall_b=float(wall["filter"][1]) if wall else 0.0)
    b_fric = -p.tau_c * Bd[:, 1] / clip if ni.friction else np.zeros(nx)
    plant_arrays = (np.ascontiguousarray(Ad), np.ascontiguousarray(Bd[:, 0]),
                    np.ascontiguousarray(b_fric), np.ascontiguousarray(Bd[:, 2:]),
                    np.ascontiguousarray(plant.c_deflection, dtype=float))
    ctrl, wall_arrays = _controller_arrays(fused, wall, Cm_ctrl)
    ring = np.empty((B, window, 2))
    ring[:, :, 0] = -1e12                           # "forever" ago: the first speed is ~0
    ring[:, :, 1] = np.floor(v[:, ia] / q)[:, None]
    state = (np.zeros(B), np.zeros(B), ring, np.zeros((B, 2)), np.zeros((B, lay.n_controller)),
             np.zeros(nx))
    n_log = (K + log_every - 1) // log_every
    log = np.zeros((B, n_log, lay.n_work))
    diverged_step = np.full(B, -1, dtype=np.int64)
    if fused is not None:
        samples_run = run(L, v, inputs, plant_arrays, ctrl, wall_arrays, state, log, bounds,
                          diverged_step)
    else:
        samples_run = _run_python(controller, L, v, inputs, plant_arrays, state, log, bounds,
                                  diverged_step, Cm_ctrl)

    # a diverged trial's final state is zero, unless it is one of the last to diverge
    v[(diverged_step >= 0) & (diverged_step < samples_run)] = 0.0
    final_state = v[:, :lay.n_state].T.copy()
    log_j = (samples_run + log_every - 1) // log_every
    if log_j < n_log:                  # stopped early: hold the last logged sample
        log[:, log_j:] = log[:, log_j - 1:log_j]
    for b in np.flatnonzero(diverged_step >= 0):
        jb = _first_bad_sample(log[b, :, :lay.n_state], bounds)
        if jb is None:                 # went out of bounds between two logged samples
            jb = min(int(diverged_step[b]) // log_every, n_log - 1)
        jb = max(jb, 1)
        log[b, jb:] = log[b, jb - 1]   # a diverged trial holds its last valid values
        diverged_step[b] = min(int(diverged_step[b]), jb * log_every)
    return _make_trace(robot, lay, log, t[::log_every], Cm, diverged_step, final_state, ts,
                       samples_run)


def _controller_form(controller, ts: float):
    """``(lti, wall)``: the controller's fused state-space form (None for a Python function)
    and, for the one-sided wall, its law's numbers (None otherwise)."""
    wall_form = getattr(controller, "compiled_form", None)
    if wall_form is not None:
        wall = wall_form(ts)
        return wall["inner"], wall
    return _controller_lti(controller, ts), None


def _controller_arrays(fused, wall, Cm_ctrl):
    """The compiled controller's arrays over the measurement columns of the working vector it
    reads: ``(A, Br, Bv, C, Dr, Dv, cols)`` and the wall's ``(k, c, x_row, v_row)``."""
    if fused is None:
        ctrl = (np.zeros((1, 0, 0)), np.zeros((1, 0)), np.zeros((1, 0, 0)), np.zeros((1, 0)),
                np.zeros(1), np.zeros((1, 0)), np.zeros(0, dtype=np.int64))
        return ctrl, (np.zeros(1), np.zeros(1), np.zeros(0), np.zeros(0))
    cols = np.flatnonzero(np.any(Cm_ctrl != 0.0, axis=0)).astype(np.int64)
    C = Cm_ctrl[:, cols]
    ctrl = tuple(np.ascontiguousarray(a, dtype=float) for a in (
        fused.A, fused.Br[:, :, 0], fused.Bm @ C, fused.C[:, 0, :], fused.Dr[:, 0, 0],
        (fused.Dm @ C)[:, 0, :])) + (cols,)
    if wall is None:
        return ctrl, (np.zeros(1), np.zeros(1), np.zeros(cols.size), np.zeros(cols.size))
    row = {name: k for k, name in enumerate(MEASUREMENTS)}
    return ctrl, tuple(np.ascontiguousarray(a, dtype=float) for a in (
        wall["stiffness"], wall["damping"], C[row["pulley_angle"]], C[row["pulley_velocity"]]))


def _run_python(controller, L, v, inputs, plant_arrays, state, log, bounds, diverged,
                Cm_ctrl) -> int:
    """The slower path: a Python controller called once a sample with every trial's
    measurements, between the compiled sensor and plant steps. Returns the samples run."""
    B, K = v.shape[0], inputs[0].shape[0]
    every_sample = bool(getattr(controller, "every_sample", False))
    meas_buf = np.empty((len(MEASUREMENTS), B))
    meas = Measurements(meas_buf)
    u = np.empty(B)
    ts = L.ts
    for k in range(K):
        sense_all(k, L, v, inputs, state, diverged)
        held = k < L.n_en and not L.gate_force          # the loop is enabled at enable_at
        if held and not every_sample:
            u[:] = 0.0                  # not called: its states stay as reset, like the fused
        else:
            np.dot(Cm_ctrl, v.T, out=meas_buf)
            out = controller(k * ts, meas, v[:, L.reference])
            if held:
                u[:] = 0.0                                   # its output is not applied yet
            else:
                u[:] = out
                u += v[:, L.disturbance]
        if advance_all(k, K, L, u, v, plant_arrays, state, log, bounds, diverged) == 0:
            return k + 1
    return K


def _first_bad_sample(z: np.ndarray, bounds: np.ndarray) -> int | None:
    """First logged sample at which a state is out of bounds (or not finite), or None."""
    with np.errstate(all="ignore"):
        ok = np.all(np.abs(z) <= bounds, axis=1)
    bad = np.flatnonzero(~ok)
    return int(bad[0]) if bad.size else None


def _make_trace(robot, lay, log, t, Cm, diverged_step, final_state, ts, samples_run) -> Trace:
    """The trace from the logged working vectors ``log`` (trials, samples, n_work)."""
    p = robot.params
    plant = robot.plant
    nx = len(plant.states)
    x = log[:, :, :nx]                                      # (B, K, nx)
    meas = log @ Cm.T                                       # (B, K, nm)
    mrow = {name: k for k, name in enumerate(MEASUREMENTS)}

    def st(name, default=None):
        if name in plant.states:
            return x[:, :, plant.index(name)]
        return default

    volt = log[:, :, lay.applied_prev] if lay.delay else log[:, :, lay.applied]
    omega_a = st("omega_a")
    current = st("i")
    if current is None:
        current = (volt - omega_a / p.Kb) / p.R
    theta_g = st("theta_g", st("theta_a"))
    env = log[:, :, lay.environment]                         # (B, K, n_env)
    zeros = np.zeros_like(theta_g)
    theta_h = st("theta_h")
    omega_h = st("omega_h")
    if theta_h is None:
        if "theta_h" in plant.inputs:
            k = plant.inputs.index("theta_h") - 2
            theta_h = env[:, :, k]
            omega_h = env[:, :, k + 1]
        else:
            theta_h, omega_h = zeros, zeros
    torque = x @ plant.c_torque
    if lay.n_env:
        torque = torque + env @ plant.d_torque[2:]
    ds = diverged_step.astype(float)
    diverged_at = np.where(ds >= 0, ds * ts, np.inf)

    def m(name):
        return np.ascontiguousarray(meas[:, :, mrow[name]])

    return Trace(
        t=t, reference=log[:, :, lay.reference].copy(), command=log[:, :, lay.command].copy(),
        voltage=volt.copy(), current=np.ascontiguousarray(current),
        theta_a=st("theta_a").copy(), omega_a=omega_a.copy(), theta_p=theta_g / robot.N,
        theta_h=np.ascontiguousarray(theta_h), omega_h=np.ascontiguousarray(omega_h),
        force=torque / p.Lh, theta_a_meas=m("theta_a"), omega_a_meas=m("omega_a"),
        velocity_meas=m("velocity"), force_meas=m("force"),
        pulley_velocity_meas=m("pulley_velocity"),
        diverged_at=diverged_at, ts=ts, samples_run=int(samples_run), final_state=final_state)


class _Idle:
    """A controller that does nothing, in the fused form: what the warm-up runs."""

    class _Form:
        batch, nx = 1, 0
        A, C, Br, Bm = np.zeros((1, 0, 0)), np.zeros((1, 1, 0)), np.zeros((1, 0, 1)), None
        Dr, Dm = np.zeros((1, 1, 1)), np.zeros((1, 1, len(MEASUREMENTS)))

    _Form.Bm = np.zeros((1, 0, len(MEASUREMENTS)))

    def lti(self, ts):
        return self._Form

    def __call__(self, t, meas, ref):
        return 0.0


def _compile_once() -> None:
    """Compile the loops (or load them from the disk cache) now, at the engine's first import,
    not inside the first run (a slider's callback): a few samples on both paths. Says so when
    it compiles, which happens once per installation (and after an upgrade of numba)."""
    idle = _Idle()
    if cached():                    # load the compiled path; the Python path loads when used
        simulate(Robot(), idle, duration=3 * Robot().sample_time)
        return
    print(f"handson_lab: compiling the virtual robot's engine (once; about 10 s; cached in "
          f"{cache_folder()})", flush=True)
    simulate(Robot(), idle, duration=3 * Robot().sample_time)
    simulate(Robot(), idle.__call__, duration=3 * Robot().sample_time)


_compile_once()
