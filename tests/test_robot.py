"""The virtual robot: physics, discretization, non-idealities, environments, bad input."""

import math
import warnings

import numpy as np
import pytest
import scipy.signal
from scipy.integrate import solve_ivp

from handson_lab.controllers import PD, PI, lab_force_cascade
from handson_lab.device import DEVICE
from handson_lab.models import rigid_motor_ss
from handson_lab.models.plant import discretize_zoh, plant_model
from handson_lab.robot import (
    NONLINEAR, Clamped, Detached, Free, Hand, Nonidealities, PositionProfile, Robot,
    TorqueProfile, flexure_scale, flexure_step, simulate,
)

N = DEVICE.rg * DEVICE.rc
CLEAN = Nonidealities().replace(encoder_quantization=False, force_quantization=False,
                                sensor_noise=False)


# -- physics of the linear plant ---------------------------------------------------------------
def test_rigid_detached_plant_matches_models_rigid_motor_ss():
    # an independent model (models/motor.py, the analysis notebooks' check) of the same motor
    p = DEVICE.replace(Jp=1e-30)            # Detached carries no pulley; rigid_motor_ss adds Jp
    pm = plant_model(p, Detached(), drive_compliance=False)
    assert pm.states == ("i", "theta_a", "omega_a")
    ref = rigid_motor_ss(p)
    perm = [1, 2, 0]                        # rigid_motor_ss orders [theta_a, omega_a, i]
    A = pm.A[np.ix_(perm, perm)]
    np.testing.assert_allclose(A, ref.A, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(pm.B[perm, 0], ref.B[:, 0], rtol=1e-12)


def test_clamped_stall_equilibrium_matches_hand_calculation():
    # at stall the current is V/R; the flexure carries Km*i through the reduction N
    pm = plant_model(DEVICE, Clamped())
    V = 1.0
    x = np.linalg.solve(pm.A, -pm.B[:, 0] * V)
    i = x[pm.index("i")]
    assert i == pytest.approx(V / DEVICE.R, rel=1e-9)
    force = (pm.c_torque @ x) / DEVICE.Lh
    assert force == pytest.approx(DEVICE.Km * V / DEVICE.R * N / DEVICE.Lh, rel=1e-9)
    twist = x[pm.index("theta_a")] - x[pm.index("theta_g")]
    assert twist == pytest.approx(DEVICE.Km * i / DEVICE.kg, rel=1e-9)


def test_plant_modes_are_where_the_parameters_put_them():
    pm = plant_model(DEVICE, Free())
    eig = np.linalg.eigvals(pm.A)
    J2 = DEVICE.Jg + DEVICE.Jp / N ** 2
    w_drive = math.sqrt(DEVICE.kg * (1 / DEVICE.Ja + 1 / J2))      # ~3150 rad/s (500 Hz)
    w_handle = math.sqrt(DEVICE.kf / DEVICE.Jh)                       # ~5090 rad/s (810 Hz)
    imag = np.sort(np.abs(eig.imag[eig.imag > 0]))
    assert imag[0] == pytest.approx(w_drive, rel=0.02)
    assert imag[1] == pytest.approx(w_handle, rel=0.02)
    fastest = eig.real.min()
    assert fastest == pytest.approx(-DEVICE.R / DEVICE.L, rel=0.02)   # electrical pole
    assert fastest < -2e4


def test_zoh_discretization_is_exact():
    pm = plant_model(DEVICE, Hand())
    Ad, Bd = discretize_zoh(pm.A, pm.B, 1e-4)
    C = np.eye(pm.A.shape[0])
    Ad2, Bd2, *_ = scipy.signal.cont2discrete((pm.A, pm.B, C, 0 * C[:, :pm.B.shape[1]]), 1e-4,
                                              method="zoh")
    np.testing.assert_allclose(Ad, Ad2, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(Bd, Bd2, rtol=1e-9, atol=1e-12)


# -- against a stiff reference integration, with saturation -----------------------------------
class _Meas:
    pass


def _reference_run(robot, ctrl, ref_value, K):
    """Sampled-data loop written independently: Radau between samples, friction continuous."""
    p, pm, ts = robot.params, robot.plant, robot.sample_time
    ia, iw = pm.index("theta_a"), pm.index("omega_a")
    fa, fb = robot.velocity_filter()
    ctrl.reset(1, ts)
    x = np.zeros(len(pm.states))
    vf, th_prev, u_prev = 0.0, 0.0, 0.0
    X = np.zeros((K, x.size))
    for k in range(K):
        X[k] = x
        m = _Meas()
        m.theta_a = np.array([x[ia]])
        m.omega_a = np.array([vf])
        m.velocity, m.theta_out = m.omega_a / p.rg, m.theta_a / p.rg
        m.deflection = np.array([pm.c_deflection @ x])
        m.torque = p.kf * m.deflection
        m.force = m.torque / p.Lh
        m.handle_angle, m.handle_velocity = m.theta_a / N - m.deflection, m.omega_a / N
        m.pulley_angle, m.pulley_velocity = m.theta_a / N, m.omega_a / N
        u = float(np.clip(ctrl(k * ts, m, ref_value)[0], -p.v_max, p.v_max))
        vf_next = fa * vf + fb * (x[ia] - th_prev) / ts
        th_prev = x[ia]
        V, u_prev = u_prev, u                      # one-sample computation delay

        def f(t, xx, V=V):
            tau = -p.tau_c * np.clip(xx[iw] / p.omega_s, -1.0, 1.0)
            return pm.A @ xx + pm.B[:, 0] * V + pm.B[:, 1] * tau

        x = solve_ivp(f, (0.0, ts), x, method="Radau", rtol=1e-9, atol=1e-12).y[:, -1]
        vf = vf_next
    return X


def test_agrees_with_stiff_reference_integration_under_saturation():
    robot = Robot(environment=Free(), nonideal=CLEAN)
    K = 300
    tr = simulate(robot, PD(5.0, 0.01), 20.0, K * robot.sample_time)
    assert np.mean(np.abs(tr.voltage[0]) >= DEVICE.v_max - 1e-9) > 0.2   # saturation active
    X = _reference_run(robot, PD(5.0, 0.01), 20.0, K)
    pm = robot.plant
    for name, state in (("theta_a", "theta_a"), ("omega_a", "omega_a"), ("current", "i"),
                        ("theta_h", "theta_h")):
        a = getattr(tr, name)[0]
        b = X[:, pm.index(state)]
        assert np.max(np.abs(a - b)) <= 0.005 * np.max(np.abs(b)), name


# -- the simulation loop ------------------------------------------------------------------------
def test_batch_of_gains_equals_separate_runs():
    r = Robot(environment=Free())
    kp = np.array([0.5, 2.0, 8.0])
    both = simulate(r, PD(kp, 1.3e-3), 2 * np.pi, 0.2)
    for j, k in enumerate(kp):
        one = simulate(r, PD(k, 1.3e-3), 2 * np.pi, 0.2)
        np.testing.assert_allclose(both.theta_a[j], one.theta_a[0], rtol=1e-12, atol=1e-12)


def test_function_controller_equals_fused_controller():
    r = Robot()
    fused = simulate(r, lab_force_cascade(), 2.0, 0.1, seed=3)
    piece = lab_force_cascade()

    class AsFunction:              # hides .lti, so the simulation calls it sample by sample
        def reset(self, n, ts):
            piece.reset(n, ts)

        def __call__(self, t, meas, ref):
            return piece(t, meas, ref)

    stepped = simulate(r, AsFunction(), 2.0, 0.1, seed=3)
    np.testing.assert_allclose(stepped.force_meas, fused.force_meas, atol=1e-12)
    np.testing.assert_allclose(stepped.voltage, fused.voltage, atol=1e-9)


def test_plain_function_controller():
    r = Robot(environment=Free())
    tr = simulate(r, lambda t, m, ref: 0.5 * (ref - m.theta_a) - 1.3e-3 * m.omega_a,
                  2 * np.pi, 0.5)
    fused = simulate(r, PD(0.5, 1.3e-3), 2 * np.pi, 0.5)
    np.testing.assert_allclose(tr.theta_a, fused.theta_a, rtol=1e-9, atol=1e-9)


def test_continuation_equals_one_run():
    r = Robot()
    ctrl = PI(2.0, 30.0, "force")
    r_clean = r.replace(sensor_noise=False)
    whole = simulate(r_clean, ctrl, 1.0, 0.2)
    a = simulate(r_clean, ctrl, 1.0, 0.1)
    b = simulate(r_clean, ctrl, 1.0, 0.1, initial=a.final_state)
    np.testing.assert_allclose(np.concatenate([a.force, b.force], axis=1), whole.force,
                               rtol=1e-9, atol=1e-12)


def test_logging_decimates():
    tr = simulate(Robot(), lab_force_cascade(), 1.0, 0.1, log_every=200)
    assert tr.t.size == 5
    np.testing.assert_allclose(np.diff(tr.t), 0.02)


# -- each non-ideality is a switch that does what it says ---------------------------------------
def _pd_step(robot, kp=5.0, step=20.0, duration=0.05):
    return simulate(robot, PD(kp, 0.01), step, duration)


def test_voltage_saturation_switch():
    r = Robot(environment=Free())
    on = _pd_step(r)
    off = _pd_step(r.replace(voltage_saturation=False))
    assert np.max(np.abs(on.voltage)) == pytest.approx(24.0)
    assert np.max(np.abs(off.voltage)) > 90.0
    assert np.max(np.abs(on.command)) > 90.0          # the command itself is not clipped


def test_computation_delay_switch():
    r = Robot(environment=Free())
    on = _pd_step(r)
    off = _pd_step(r.replace(computation_delay=False))
    np.testing.assert_allclose(on.voltage[0, 1:], np.clip(on.command[0, :-1], -24, 24))
    assert on.voltage[0, 0] == 0.0
    np.testing.assert_allclose(off.voltage[0], np.clip(off.command[0], -24, 24))


def test_encoder_quantization_switch():
    r = Robot(environment=Free())
    q = 2 * math.pi / 64
    on = _pd_step(r)
    counts = on.theta_a_meas / q
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    assert np.all(on.theta_a_meas <= on.theta_a + 1e-12)      # a count is read on entering it
    off = _pd_step(r.replace(encoder_quantization=False))
    np.testing.assert_allclose(off.theta_a_meas, off.theta_a, rtol=1e-12, atol=1e-12)


def test_force_quantization_and_noise_switches():
    r = Robot()
    step = DEVICE.kf * DEVICE.q_defl / DEVICE.Lh
    assert step == pytest.approx(0.05)                         # the published resolution
    on = simulate(r, lab_force_cascade(), 2.0, 0.1)
    levels = on.force_meas / step
    np.testing.assert_allclose(levels, np.round(levels), atol=1e-9)
    same = simulate(r, lab_force_cascade(), 2.0, 0.1)
    other = simulate(r, lab_force_cascade(), 2.0, 0.1, seed=1)
    np.testing.assert_array_equal(on.force_meas, same.force_meas)      # seeded
    assert not np.array_equal(on.force_meas, other.force_meas)
    clean = simulate(r.replace(force_quantization=False, sensor_noise=False),
                     lab_force_cascade(), 2.0, 0.1)
    # without noise or quantization the reading is the spring force kf*deflection/Lh
    pm = r.plant
    spring = DEVICE.kf * clean.theta_p / DEVICE.Lh
    np.testing.assert_allclose(clean.force_meas, spring, rtol=1e-9, atol=1e-12)
    assert pm.states[-1] == "omega_g"


def test_velocity_filter_switch():
    r = Robot(environment=Free())
    on = _pd_step(r)
    th = on.theta_a_meas[0]
    raw = np.diff(th, prepend=th[0]) / 1e-4
    expect = scipy.signal.lfilter([0.0, 0.004988], [1.0, -0.995], raw)   # 0.004988/(z-0.995)
    np.testing.assert_allclose(on.omega_a_meas[0], expect, rtol=1e-9, atol=1e-9)
    off = _pd_step(r.replace(velocity_filter=False))
    th = off.theta_a_meas[0]
    np.testing.assert_allclose(off.omega_a_meas[0], np.diff(th, prepend=th[0]) / 1e-4,
                               rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(on.velocity_meas, on.omega_a_meas / DEVICE.rg)


def test_friction_switch_changes_top_speed():
    r = Robot(environment=Free())
    w_on = simulate(r, lambda t, m, ref: 24.0, duration=0.1).omega_a[0, -1]
    w_off = simulate(r.replace(friction=False), lambda t, m, ref: 24.0,
                     duration=0.1).omega_a[0, -1]
    b = DEVICE.Km / (DEVICE.Kb * DEVICE.R) + DEVICE.bm
    assert w_off - w_on == pytest.approx(DEVICE.tau_c / b, rel=0.02)


def test_model_switches_remove_states():
    r = Robot(environment=Free())
    assert "theta_g" not in r.replace(drive_compliance=False).plant.states
    assert "i" not in r.replace(inductance=False).plant.states
    tr = simulate(r.replace(inductance=False), lambda t, m, ref: 24.0, duration=0.01)
    # with L = 0 the current is (V - ke*omega)/R, logged all the same
    np.testing.assert_allclose(tr.current[0], (tr.voltage[0] - tr.omega_a[0] / DEVICE.Kb)
                               / DEVICE.R)


def test_ideal_nonidealities_is_all_off():
    ideal = Nonidealities.ideal()
    assert not any(getattr(ideal, n) for n in Nonidealities.names())


# -- environments -------------------------------------------------------------------------------
def test_clamped_handle_does_not_move_and_free_handle_follows_pulley():
    c = simulate(Robot(environment=Clamped()), lab_force_cascade(), 2.0, 0.2)
    assert np.all(c.theta_h == 0.0)
    f = simulate(Robot(environment=Free()), PD(0.5, 1.3e-3), 2 * math.pi, 0.5)
    np.testing.assert_allclose(f.theta_h[0, -1], f.theta_p[0, -1], rtol=1e-3)


def test_torque_on_the_handle_deflects_the_flexure():
    tau = 0.2                                   # N*m pushing the handle
    r = Robot(environment=TorqueProfile(tau)).replace(sensor_noise=False,
                                                      force_quantization=False)
    tr = simulate(r, PD(5.0, 0.01), 0.0, 0.5)   # the motor holds its angle
    assert tr.force_meas[0, -1] == pytest.approx(-tau / DEVICE.Lh, rel=0.02)


def test_position_profile_prescribes_the_handle():
    prof = PositionProfile(lambda t: 0.01 * np.sin(2 * np.pi * 5 * t))
    r = Robot(environment=prof).replace(sensor_noise=False, force_quantization=False)
    tr = simulate(r, PD(0.5, 1.3e-3), 0.0, 0.2)
    np.testing.assert_allclose(tr.theta_h[0], 0.01 * np.sin(2 * np.pi * 5 * tr.t), atol=1e-12)
    np.testing.assert_allclose(tr.force_meas[0], DEVICE.kf * (tr.theta_p[0] - tr.theta_h[0])
                               / DEVICE.Lh, rtol=1e-9, atol=1e-9)


def test_hand_spring_pulls_the_handle():
    hand = Hand(mass=0.2, stiffness=200.0, damping=4.0, anchor=0.1)
    tr = simulate(Robot(environment=hand), PI(0.0, 1e-9, "force"), 0.0, 0.3)
    # the motor (stiff drive, barely backdrivable) holds, so the handle deflects the flexure
    # towards the hand's anchor until the spring and the flexure balance
    k_hand = 200.0 * DEVICE.Lh ** 2
    expect = k_hand * 0.1 / (k_hand + DEVICE.kf)
    assert tr.theta_h[0, -1] - tr.theta_p[0, -1] == pytest.approx(expect, rel=0.05)


# -- bad input ----------------------------------------------------------------------------------
def test_unstable_gain_diverges_cleanly_and_stops_early():
    r = Robot(environment=Free()).replace(voltage_saturation=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")             # no RuntimeWarning flood
        tr = simulate(r, PD(np.array([0.5, 3000.0]), np.array([1.3e-3, 1.0])), 2 * np.pi, 2.0)
    assert math.isinf(tr.diverged_at[0])
    assert 0.0 < tr.diverged_at[1] < 0.2
    for name in ("theta_a", "omega_a", "current", "voltage", "force", "force_meas"):
        assert np.all(np.isfinite(getattr(tr, name))), name
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        alone = simulate(r, PD(3000.0, 1.0), 2 * np.pi, 2.0)
    assert alone.samples_run < 0.1 * 20000          # stopped once every trial had diverged
    assert np.all(np.isfinite(alone.theta_a))


def test_workspace_limit_counts_as_diverged():
    tr = simulate(Robot(environment=Free()), lambda t, m, r: 24.0, duration=1.0)
    assert 0.2 < tr.diverged_at[0] < 1.0          # the handle left +-40 deg


@pytest.mark.parametrize("call, word", [
    (lambda: simulate(Robot(), PD(1.0), 0.0, -1.0), "duration"),
    (lambda: simulate(Robot(), PD(1.0), 0.0), "duration"),
    (lambda: simulate(Robot(), PD(1.0), np.zeros((10, 2, 2))), "reference"),
    (lambda: simulate(Robot(), PD(1.0), np.array([0.0, np.nan])), "reference"),
    (lambda: simulate(Robot(), PD(1.0), 0.0, 0.1, log_every=0), "log_every"),
    (lambda: simulate(Robot(), PD(np.ones(3)), np.zeros((1000, 2))), "trials"),
    (lambda: simulate(Robot(), "not a controller", 0.0, 0.1), "controller"),
    (lambda: simulate("robot", PD(1.0), 0.0, 0.1), "robot"),
    (lambda: Robot(ts=-1.0), "ts"),
    (lambda: Robot(environment="wall"), "environment"),
    (lambda: Robot().replace(bogus=1.0), "bogus"),
    (lambda: Nonidealities(friction="yes"), "friction"),
    (lambda: Nonidealities().replace(gravity=False), "gravity"),
    (lambda: Hand(mass=-1.0), "mass"),
    (lambda: simulate(Robot(environment=TorqueProfile(lambda t: t[:3])), PD(1.0), 0.0, 0.1),
     "TorqueProfile.torque"),
])
def test_invalid_arguments_raise_clear_value_errors(call, word):
    with pytest.raises(ValueError, match=word):
        call()


def test_sea_plant_ss_in_models_shares_the_simulations_physics():
    import control

    from handson_lab.models import sea_plant_ss

    sys_ = sea_plant_ss()
    assert sys_.output_labels == ["theta_a", "theta_p", "force"]
    # stall force per volt: Km/R through the reduction, over the lever
    assert control.dcgain(sys_)[2, 0] == pytest.approx(DEVICE.Km / DEVICE.R * N / DEVICE.Lh,
                                                       rel=1e-9)


def test_plant_matches_drivetrain_figure3_model():
    # models/drivetrain.py (the analysis notebooks' Figure 3, written separately) with the
    # same numbers: the rotor's damping there is b1, the gear node's b2; torque in, not volts
    from handson_lab.models.drivetrain import TwoInertiaDrive

    p = DEVICE
    J2 = p.Jg + p.Jp / N ** 2
    f3 = TwoInertiaDrive(J1=p.Ja, b1=p.Km / (p.Kb * p.R) + p.bm, J2=J2, b2=0.0, k2=p.kg, N=N,
                         kf=p.kf, bg=p.bg, bf=p.bf)
    theirs = f3.state_space(handle="clamped", output="T_sens")
    pm = plant_model(p, Clamped(), inductance=False)
    w = np.array([1.0, 30.0, 1000.0, 3100.0, 2e4])
    mine = np.array([pm.c_torque @ np.linalg.solve(1j * wk * np.eye(pm.A.shape[0]) - pm.A,
                                                   pm.B[:, 0]) for wk in w])
    ref = np.array([(theirs.C @ np.linalg.solve(1j * wk * np.eye(4) - theirs.A, theirs.B))[0, 0]
                    for wk in w]) * p.Km / p.R          # T_act = (Km/R) V when L = 0
    np.testing.assert_allclose(mine, ref, rtol=1e-9)


def test_trace_trial_selects_one_row():
    from handson_lab.controllers import PD
    from handson_lab.robot import Free, Robot, simulate

    tr = simulate(Robot(environment=Free()), PD([1.0, 2.0], 1e-3), 1.0, 0.01)
    one = tr.trial(1)
    assert one.n_trials == 1 and one.theta_a.shape == (1, tr.theta_a.shape[1])
    np.testing.assert_array_equal(one.command[0], tr.command[1])
    np.testing.assert_array_equal(tr.trial(-1).voltage, tr.trial(1).voltage)
    with pytest.raises(IndexError):
        tr.trial(2)


def test_the_linear_preset_switches_off_exactly_the_nonlinearities():
    lin = Nonidealities.linear()
    assert all(not getattr(lin, n) for n in NONLINEAR)
    assert all(getattr(lin, n) for n in Nonidealities.names() if n not in NONLINEAR)
    assert Nonidealities.ideal().replace(**{n: True for n in Nonidealities.names()
                                            if n not in NONLINEAR}) == lin


def test_one_step_of_each_flexure_reading():
    p = DEVICE
    assert flexure_step(p, "deflection") == p.q_defl
    assert flexure_step(p, "force") == pytest.approx(0.05)          # the paper's resolution
    assert Robot().force_step == flexure_step(p, "force")
    for m in ("deflection", "torque", "force"):
        assert flexure_step(p, m) == pytest.approx(p.q_defl * flexure_scale(p, m), rel=1e-15)
    with pytest.raises(ValueError, match="flexure"):
        flexure_scale(p, "velocity")
