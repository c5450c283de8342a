"""The original Module 6 force loop, signal chain as built, as a discrete-time python-control
system: a per-sample reference implementation of what the virtual robot does.

:func:`discrete_module6_loop` is a ``control.nlsys`` with ``dt`` = the robot's sample time
(0.1 ms) whose update function runs, for one trial in plain scalar Python, every step between
the sensors and the amplifier that ``../shared/handout/original-lab.md`` ("Common to every
model") lists, then the plant's exact zero-order-hold step. It is written from the handout and
the engine's documented semantics, not from the engine's matrices, so that
``tests/test_chain_against_control.py`` checks every chain element of
:func:`handson_lab.robot.simulate` at once, and ``benchmarks/bench_sweep.py`` times the same
loop in python-control.

One sample ``k`` (time ``k*ts``), in the order the firmware runs it:

1. encoder: the rotor angle in counts, ``floor(theta_a/q)`` (encoder quantization);
2. Hall sensor: the deflection (plus the sensor noise, an input of the system) in ADC counts of
   85/4096 N plus the sensor's raw offset (``hall_offset``), rounded (force quantization);
   auto-zero (SID 982): the raw counts pass for the first 0.1 s, then the mean of those 1000
   samples is subtracted;
3. 1 kHz task, every 10th sample (Rate Transitions SIDs 1006 and 1138): the dead-zoned (+-2
   counts, Simulink's Dead Zone) output of the force filter and the reference are sampled, and
   the force P 6.5 (rad/s)/N computes the velocity reference, times the enable Step at 0.2 s
   (SID 1048); the telemetry (SID 1026, read by the 10 kHz task before the 1 kHz task runs)
   gets the reading of the sample before;
4. Rate Transition SID 1083: the 10 kHz loop gets the 1 kHz task's velocity reference one
   hold (1 ms) after it was computed;
5. capture unit: when the count changes, the time of the last edge crossed is interpolated
   between samples ``k-1`` and ``k`` (the continuous angle crosses the count boundary
   linearly); the pulley velocity is the count change since the edge ``capture_counts`` edges
   before (4 as built: one encoder line) over the time between the two, held until the next
   edge (two counts in one sample, as in 4 N sweeps near full speed, count twice;
   ``test_two_counts_in_one_sample_at_4_n``); velocity P 1.2 V/(rad/s) on it from the start;
6. amplifier: the command clipped to +-v_max; with the computation delay, applied from ``k+1``;
7. friction: the creep-band Coulomb torque from the rotor speed at ``k``, held over the sample;
8. plant: ``x[k+1] = Ad x[k] + Bd [V, tau_fric]`` (``robot.discrete``); the force filter
   0.004988/(z - 0.995) steps on the zeroed counts of sample ``k``.

The system's inputs are the force reference (N, before the hold) and the sensor noise (rad of
deflection); its outputs are the loop's force, the held, dead-zoned, filtered reading (N), and
the force the telemetry reads (N), which the host logs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: N of handle force per Hall ADC count: force = counts x (5/4096) x (1/5) x 85 N
#: (original-lab.md, "Common to every model", "hall2Force").
HALL_N_PER_COUNT = (5.0 / 4096.0) * (1.0 / 5.0) * 85.0

#: N: one step of the logged force, int32(1000*x) of a value in units of 85 N
#: (original-lab.md, "telemetry").
LOGGED_FORCE_STEP = 85.0 / 1000.0

#: s: the host's logging period, 50 Hz (original-lab.md, "telemetry").
LOG_PERIOD = 0.02

#: s: the calibration before the sweep, t' = clock - 0.1 s (original-lab.md, "Module 6 protocol").
CALIBRATION = 0.1

# names of the loop's states after the plant's, in order
_EXTRA = ("v_prev", "counts_prev", "angle_prev", "capture", "zero_sum", "zero", "filt",
          "reading", "vref_new", "vref_used", "ring")


def _dead_zone(x: float, width: float) -> float:
    """Simulink's Dead Zone block: 0 inside +-width, shifted by the width outside."""
    if x > width:
        return x - width
    if x < -width:
        return x + width
    return 0.0


def discrete_module6_loop(robot, force_kp: float | None = None,
                          velocity_kp: float | None = None):
    """The Module 6 loop on ``robot`` as a discrete-time ``control.nlsys`` (``dt`` = ts).

    Parameters
    ----------
    robot : handson_lab.robot.Robot
        Its parameters, its non-idealities (saturation, computation delay, encoder and force
        quantization, friction, drive compliance and inductance through the plant; the sensor
        noise comes in as the input ``noise``) and its signal chain (``hall_counts``,
        ``force_filter`` and the ``"capture"`` velocity must be on: that is the loop this
        implements; ``auto_zero``, ``hold``, ``dead_zone``, ``enable_at`` are read from it).
        The handle must be clamped (the plant has no environment inputs).
    force_kp, velocity_kp : float, optional
        (rad/s)/N and V/(rad/s); ``preset("module6")``'s 6.5 and 1.2 by default.

    Returns
    -------
    control.NonlinearIOSystem
        Inputs ``f_ref`` (N) and ``noise`` (rad of deflection), output ``force`` (N), states
        the plant's then ``v_prev, counts_prev, angle_prev, last_edge, capture, zero_sum, zero,
        filt, reading, ref_held``; start from :func:`initial_state`.

    Raises
    ------
    ValueError
        If the robot's chain or environment is not the one this loop implements (Module 6's:
        the 1 kHz task's delay, the force-loop gate and the telemetry lag on).

    See Also
    --------
    run_module6_trial : one trial of the original protocol through ``input_output_response``.
    """
    import control
    from handson_lab.presets import preset

    chain, ni, p = robot.chain, robot.nonideal, robot.params
    if not (chain.hall_counts and chain.force_filter and chain.velocity == "capture"
            and chain.slow_delay and chain.gated == "force" and chain.telemetry_lag
            and not chain.auto_zero_gate):
        raise ValueError("robot.chain must be Module 6's (preset('module6').chain), "
                         f"got {chain!r}")
    plant = robot.plant
    if len(plant.inputs) != 2:
        raise ValueError(f"robot.environment must be Clamped() (no environment inputs), got "
                         f"{robot.environment!r}")
    gains = preset("module6").gains
    kpf = gains["force_kp"][0] if force_kp is None else float(force_kp)
    kpv = gains["velocity_kp"][0] if velocity_kp is None else float(velocity_kp)

    ts = robot.sample_time
    Ad, Bd = robot.discrete
    b_volts, b_fric = Bd[:, 0].copy(), Bd[:, 1].copy()
    nx = len(plant.states)
    ia, iw = plant.index("theta_a"), plant.index("omega_a")
    c_defl = np.asarray(plant.c_deflection, dtype=float)
    q = robot.encoder_step                                   # rad of the rotor per count
    pulley_rad_per_count = q / robot.N
    hall_rad = HALL_N_PER_COUNT * p.Lh / p.kf                # rad of deflection per Hall count
    fa, fb = robot.velocity_filter()                         # 0.995, 0.004988 at 0.1 ms
    n_hold = max(int(round(chain.hold / ts)), 1)
    n_cal = int(round(chain.auto_zero / ts))
    n_en = int(round(chain.enable_at / ts))
    width = float(chain.dead_zone)
    offset = float(chain.hall_offset)
    W = int(chain.capture_counts)
    vmax, tau_c, omega_s = p.v_max, p.tau_c, p.omega_s
    sat, delay = ni.voltage_saturation, ni.computation_delay
    quant_e, quant_f, fric = ni.encoder_quantization, ni.force_quantization, ni.friction
    (V_PREV, C_PREV, A_PREV, CAP, ZSUM, ZERO, FILT, READ, VNEW, VUSED,
     RING) = range(nx, nx + 11)
    # the last W edges: their times (samples) and the counts just after each
    EDGE_T = list(range(nx + 11, nx + 11 + W))
    EDGE_C = list(range(nx + 11 + W, nx + 11 + 2 * W))

    def reading_at(k, s):
        """The held reading (counts) at sample k."""
        return _dead_zone(s[FILT], width) if k % n_hold == 0 else s[READ]

    def updfcn(t, x, u, params):
        k = int(round(t / ts))
        s = x.tolist()
        nxt = list(s)
        # 1. encoder
        angle = s[ia] / q
        counts = float(math.floor(angle)) if quant_e else angle
        # 2. Hall reading, in counts, auto-zeroed
        raw = (float(c_defl @ x[:nx]) + float(u[1])) / hall_rad + offset
        if quant_f:
            raw = float(round(raw))
        if k < n_cal:
            nxt[ZSUM] = s[ZSUM] + raw
            if k == n_cal - 1:
                nxt[ZERO] = nxt[ZSUM] / n_cal
            hall = raw
        else:
            hall = raw - s[ZERO]
        # 3. the 1 kHz task: the held reading and reference, the force P times the enable step;
        # 4. its output reaches this loop one hold later
        reading = reading_at(k, s)
        nxt[READ] = reading
        if k % n_hold == 0:
            on = 1.0 if k >= n_en else 0.0
            nxt[VUSED] = s[VNEW]
            nxt[VNEW] = on * kpf * (float(u[0]) - reading * HALL_N_PER_COUNT)
        # 5. capture unit over the last W edges
        step = counts - s[C_PREV]
        if not quant_e:
            nxt[CAP] = step                  # no counts, no edges: the plain difference
        elif step != 0.0:
            # the last count boundary crossed: ``counts`` going up, ``counts + 1`` going down
            boundary = counts if step > 0 else counts + 1.0
            t_edge = (k - 1) + (boundary - s[A_PREV]) / (angle - s[A_PREV])
            oldest = (int(s[RING]) + 1) % W          # the edge W edges back
            nxt[CAP] = (counts - s[EDGE_C[oldest]]) / (t_edge - s[EDGE_T[oldest]])
            nxt[EDGE_T[oldest]], nxt[EDGE_C[oldest]] = t_edge, counts
            nxt[RING] = float(oldest)
        pulley_velocity = nxt[CAP] * pulley_rad_per_count / ts
        nxt[C_PREV], nxt[A_PREV] = counts, angle
        # velocity P, on from the start
        command = kpv * (nxt[VUSED] - pulley_velocity)
        # 6. amplifier
        applied = min(max(command, -vmax), vmax) if sat else command
        volts = s[V_PREV] if delay else applied
        nxt[V_PREV] = applied
        # 7. friction, held over the sample
        tau = -tau_c * min(max(s[iw] / omega_s, -1.0), 1.0) if fric else 0.0
        # 8. plant (exact ZOH) and the force filter
        out = np.array(nxt)
        out[:nx] = Ad @ x[:nx] + b_volts * volts + b_fric * tau
        out[FILT] = fa * s[FILT] + fb * hall
        return out

    def outfcn(t, x, u, params):
        # the telemetry's copy is made before this sample's hold: the reading of sample k - 1
        return np.array([reading_at(int(round(t / ts)), x) * HALL_N_PER_COUNT,
                         x[READ] * HALL_N_PER_COUNT])

    edges = [f"edge_t{i}" for i in range(W)] + [f"edge_c{i}" for i in range(W)]
    return control.nlsys(updfcn, outfcn, inputs=["f_ref", "noise"],
                         outputs=["force", "force_logged"],
                         states=list(plant.states) + list(_EXTRA) + edges, dt=ts,
                         name="module6_chain_loop")


def initial_state(robot) -> np.ndarray:
    """The loop at rest: plant at zero, no edge seen yet (edge times -inf, at count 0)."""
    nx = len(robot.plant.states)
    W = int(robot.chain.capture_counts)
    x0 = np.zeros(nx + len(_EXTRA) + 2 * W)
    x0[nx + len(_EXTRA):nx + len(_EXTRA) + W] = -math.inf
    return x0


def engine_noise(robot, n_samples: int, n_trials: int, seed: int | None = 0) -> np.ndarray:
    """The sensor noise the virtual robot draws for a batch: rad of deflection, shape
    ``(n_samples, n_trials)`` (``default_rng(seed).normal(0, sigma_defl)``; zeros if the
    robot's ``sensor_noise`` is off). Column ``b`` is trial ``b``'s."""
    p = robot.params
    if not (robot.nonideal.sensor_noise and p.sigma_defl > 0):
        return np.zeros((n_samples, n_trials))
    return np.random.default_rng(seed).normal(0.0, p.sigma_defl, size=(n_samples, n_trials))


def module6_reference(robot, frequency: float, amplitude: float, bias: float | None = None,
                      trial_time: float = 4.0) -> np.ndarray:
    """One trial's F_ref (N) at every sample: ``bias`` for the 0.1 s calibration, then
    ``A*sin(2*pi*f*t') + bias`` for t' = 0 ... trial_time (original-lab.md, "Module 6
    protocol"; bias -1.5*A by default)."""
    ts = robot.sample_time
    bias = -1.5 * amplitude if bias is None else bias
    n_cal = int(round(CALIBRATION / ts))
    t_loc = np.arange(int(round(trial_time / ts)) + 1) * ts
    return np.concatenate([np.full(n_cal, bias),
                           bias + amplitude * np.sin(2.0 * math.pi * frequency * t_loc)])


@dataclass
class Module6Trial:
    """One trial through python-control: the loop's force at every sample and as logged.

    Attributes
    ----------
    t, force, force_logged : ndarray
        s from power-up, and N every sample (10 kHz): the loop's force reading, and the one the
        telemetry reads (the sample before's).
    t_log, force_log : ndarray
        t' (s since the calibration ended, from the board's ms stamps) and N at 50 Hz,
        t' = 0.02 ... trial_time, the force
        quantized as the host logs it (0.085 N): what ``Bode_fit.m`` fits.
    """

    t: np.ndarray
    force: np.ndarray
    force_logged: np.ndarray
    t_log: np.ndarray
    force_log: np.ndarray


def run_module6_trial(robot, frequency: float, amplitude: float = 1.0, *,
                      bias: float | None = None, trial_time: float = 4.0,
                      noise: np.ndarray | None = None, sys=None) -> Module6Trial:
    """One trial of the original Module 6 protocol, from rest, through
    ``control.input_output_response`` on :func:`discrete_module6_loop`.

    Parameters
    ----------
    robot : handson_lab.robot.Robot
    frequency, amplitude : float
        Hz and N.
    bias : float, optional
        N (-1.5*A by default).
    trial_time : float
        s after the 0.1 s calibration (4 in the original).
    noise : ndarray, optional
        rad of deflection at every sample (e.g. a column of :func:`engine_noise`); none by
        default.
    sys : control.NonlinearIOSystem, optional
        A loop already built for ``robot``.
    """
    import control

    ts = robot.sample_time
    ref = module6_reference(robot, frequency, amplitude, bias, trial_time)
    K = ref.size
    noise = np.zeros(K) if noise is None else np.asarray(noise, dtype=float)[:K]
    if noise.shape != (K,):
        raise ValueError(f"noise must have {K} samples, got {noise.shape}")
    sys = discrete_module6_loop(robot) if sys is None else sys
    t = np.arange(K) * ts
    resp = control.input_output_response(sys, timepts=t, inputs=np.vstack([ref, noise]),
                                         initial_state=initial_state(robot))
    force, logged = np.asarray(resp.outputs)
    return trial_from_samples(robot, force, logged, trial_time)


def trial_from_samples(robot, force: np.ndarray, logged: np.ndarray,
                       trial_time: float = 4.0) -> Module6Trial:
    """A :class:`Module6Trial` from the loop's force and the telemetry's force at every sample
    (N, from power-up): the host's 50 Hz log of it, as :func:`run_module6_trial` makes it."""
    ts = robot.sample_time
    t = np.arange(force.size) * ts
    every = int(round(LOG_PERIOD / ts))
    n_cal = int(round(CALIBRATION / ts))
    n_log = int(round(trial_time / LOG_PERIOD))
    j = np.arange(1, n_log + 1)
    # the telemetry floors int32(1000*x) (SID 1019)
    force_log = np.floor(logged[n_cal + j * every] / LOGGED_FORCE_STEP + 1e-9) * LOGGED_FORCE_STEP
    # the board's time field, floor(1000*t) in ms computed in float32 (serial-protocol.md 1.5),
    # minus the calibration (force_bode.m: t = x(1)/1000 - 0.1)
    tick = (n_cal + j * every).astype(np.float32)
    t_log = np.floor(tick * np.float32(ts) * np.float32(1000.0)).astype(float) / 1000.0 \
        - CALIBRATION
    return Module6Trial(t, force, logged, t_log, force_log)


def fitted_gain(trial: Module6Trial, frequency: float, amplitude: float = 1.0,
                bias: float | None = None) -> float:
    """``Bode_fit.m``'s gain of one 4 s trial (samples 51 to 200, frequency free, no offset),
    by :meth:`handson_lab.measure.SweepResult.from_samples`."""
    from handson_lab.measure import SweepResult

    bias = -1.5 * amplitude if bias is None else bias
    res = SweepResult.from_samples(trial.t_log, trial.force_log, amplitude, bias,
                                   frequencies=[frequency], samples_per_trial=trial.t_log.size)
    return float(res.gains[0])
