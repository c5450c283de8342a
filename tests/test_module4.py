"""Module 4's chapter, checked against independent computations on the same library calls: the
pivot's stiffness, the locked handle, the output impedance and the ripple path derived here in
SymPy against the state-space models, and the virtual robot's linear parts against pre-lab 2."""
import math

import numpy as np
import pytest
import sympy as sp
from scipy.optimize import brentq

from handson_lab import analysis, checks, models, presets, symbolic
from handson_lab.device import DEVICE, IDENTIFIED_DEVICE
from handson_lab.experiments import impedance as zexp
from handson_lab.models import output_impedance as zmodels
from handson_lab.params import TABLE1 as P, TABLE2 as Q
from handson_lab.presets import preset
from handson_lab.robot import Clamped, Nonidealities, Robot

s = sp.Symbol("s")
k, Jh, Lh, bf = sp.symbols("k J_h L_h b_f", positive=True)
J, b, N, Km, R, L, ke = sp.symbols("J b N K_m R L k_e", positive=True)
Kf, Kp, Ki = sp.symbols("K_f K_p K_i", positive=True)
V, I, Th, Ta, T = sp.symbols("V I Theta_h Theta_a T")
GAINS = {Kf: 5, Kp: 15, Ki: 20}  # the backdrivable mode's, original-lab.md


def _numbers(params, stiffness, damping=0.0):
    return {J: models.reflected_inertia(params), b: params.bm, N: params.rg * params.rc,
            Km: params.Km, R: params.R, L: params.L, ke: 1 / params.Kb, k: stiffness,
            bf: damping, Lh: Q.Lh, **GAINS}


def _motor(volts):
    """The winding and the rotor (motor side) with the flexure's torque T on the pulley."""
    return [sp.Eq(volts, (L * s + R) * I + ke * s * Ta),
            sp.Eq(J * s**2 * Ta + b * s * Ta, Km * I - T / N),
            sp.Eq(T, (k + bf * s) * (Ta / N - Th))]


def test_the_pivot_is_formula_1_times_the_lever():
    E, Iw, lam, alpha, l, w, t = sp.symbols("E I lambda alpha l w t", positive=True)
    kfc = 8 * E * Iw * (1 - 3 * lam + 3 * lam**2) * sp.cos(alpha) / (l * Lh)
    value = symbolic.evaluate(kfc.subs(Iw, w * t**3 / 12), {**Q.as_dict(), "lambda": Q.lam})
    assert models.pivot_stiffness(Q) == pytest.approx(value * Q.Lh, rel=1e-12)


def test_the_locked_handle_is_a_mass_spring_with_its_half_power_point():
    k_pivot = models.pivot_stiffness(Q)
    G = symbolic.to_tf(k / (Jh * s**2 + k), s, {k: k_pivot, Jh: P.Jh})
    ss = zmodels.locked_handle_ss(P, stiffness=k_pivot)
    checks.assert_same_tf(G, -ss[1, 0], rtol=1e-9, what="-T_sens/T_ext")
    wn = math.sqrt(k_pivot / P.Jh)
    half = brentq(lambda x: abs(complex(ss[1, 0](1j * x))) - 1 / math.sqrt(2), 1.01 * wn,
                  100 * wn, xtol=1e-9)
    assert half == pytest.approx(math.sqrt(1 + math.sqrt(2)) * wn, rel=1e-9)


@pytest.mark.parametrize("case", ["unpowered", "locked", "force_control"])
def test_the_output_impedance_derived_here_is_the_state_space_model(case):
    k_pivot = models.pivot_stiffness(Q)
    if case == "locked":
        Z = k / s
    else:
        volts = 0 if case == "unpowered" else (Kp + Ki / s) * (-Kf * T / Lh - s * Ta / N)
        sol = sp.solve(_motor(volts), [I, Ta, T], dict=True)[0]
        Z = sp.cancel(-sol[T] / (s * Th))
    gains = dict(force_gain=5, velocity_kp=15, velocity_ki=20, lever=Q.Lh)
    checks.assert_same_tf(symbolic.to_tf(Z.subs(bf, 0), s, _numbers(P, k_pivot)),
                          zmodels.output_impedance_ss(
                              P, case, stiffness=k_pivot,
                              **(gains if case == "force_control" else {})),
                          rtol=1e-8, what=f"Z_out ({case})")
    assert sp.limit(s * Z.subs(bf, 0), s, sp.oo) == k  # every case: the sensor's spring


def test_the_ripple_path_and_its_three_corners():
    k_pivot = models.pivot_stiffness(Q)
    device = Robot(params=IDENTIFIED_DEVICE).replace(kf=k_pivot)
    sol = sp.solve(_motor(V)[:2] + [sp.Eq(T, (k + bf * s) * Ta / N)], [I, Ta, T], dict=True)[0]
    ratio = sp.cancel(sol[T] / V * R / (N * Km))
    G = symbolic.to_tf(ratio, s, _numbers(device.params, k_pivot, device.params.bf))
    checks.assert_same_tf(G, zmodels.ripple_ss(device.params, stiffness=k_pivot,
                                               damping=device.params.bf), rtol=1e-8,
                          what="T_sens/T_cmd")
    p = device.params
    brake = p.bm + p.Km / (p.Kb * p.R)
    corners = [k_pivot / ((p.rg * p.rc) ** 2 * brake), brake / models.reflected_inertia(p),
               p.R / p.L]
    exact = sorted(-analysis.poles(G).real)
    for wc, pole in zip(corners, exact):
        assert wc == pytest.approx(pole, rel=0.05)


@pytest.fixture(scope="module")
def lab():
    k_pivot = models.pivot_stiffness(Q)
    device = Robot(params=IDENTIFIED_DEVICE).replace(
        kf=k_pivot, bf=DEVICE.bf * math.sqrt(k_pivot / DEVICE.kf))
    motion = zexp.hand_motion([1.0, 4.0, 12.0], amplitudes=[0.09, 0.03, 0.01], settle=0.25)
    return device, k_pivot, motion


def test_the_linear_robot_is_pre_lab_2_and_the_unpowered_robot_too(lab):
    device, k_pivot, motion = lab
    f = np.asarray(motion.frequencies)
    p = device.params
    kw = dict(stiffness=k_pivot, damping=p.bf)
    on = zmodels.output_impedance_ss(p, "force_control", force_gain=5, velocity_kp=15,
                                     velocity_ki=20, lever=p.Lh, **kw)
    off = zmodels.output_impedance_ss(p, "unpowered", **kw)
    bd = preset("module4_backdrivable")
    linear = device.replace(nonideal=Nonidealities.linear().replace(velocity_filter=False))
    run = zexp.impedance_run(linear, bd.controller, motion)
    db = 20 * np.log10(run.measured.magnitudes / np.abs(analysis.response(on, 2 * np.pi * f)))
    assert np.all(np.abs(db) <= 0.5), db
    run_off = zexp.impedance_run(bd.robot(device), zexp.unpowered(), motion)
    db = 20 * np.log10(run_off.measured.magnitudes / np.abs(analysis.response(off, 2 * np.pi * f)))
    assert np.all(np.abs(db) <= 3.0), db


def test_the_pulse_slews_at_top_speed_and_a_long_pulse_settles_where_the_p_loop_balances(lab):
    """The original pulse is 1 % of its 5 s period: 50 ms of 100 V added to the P loop's
    command. The amplifier gives 24 V through it, so the motor runs at its no-load speed into
    the clamped flexure and the torque rises at k times the pulley's top speed; the pulse ends
    at half the P loop's stall balance. (Read earlier as a 50 % pulse, the claim was that balance:
    it still holds for a pulse long enough to reach it, checked here with a 2.5 s one.)"""
    device = lab[0]
    pulse = preset("module4_pulse")
    robot = pulse.robot(device.replace(environment=Clamped()))
    p = robot.params
    run = zexp.pulse_run(robot, pulse.controller, pulse.disturbance, start=2.5, duration=1.0,
                         log_every=1)
    on = run.injected > 0
    width = on.sum() * (run.t[1] - run.t[0])
    assert width == pytest.approx(0.01 * 5.0, abs=2e-4)
    assert np.mean(np.abs(run.applied[on]) >= p.v_max - 1e-9) > 0.95   # on the rails
    rate = p.kf * models.no_load_speed(p) / p.rc        # N*m/s: k times the top speed
    late = on & (run.t >= run.t[on][0] + 0.02)          # the motor up to speed
    assert np.polyfit(run.t[late], run.true_torque[late], 1)[0] == pytest.approx(rate, rel=0.05)
    peak = run.true_torque.max()
    assert 0.8 * rate * width < peak <= rate * width
    gain = robot.N * p.Km / p.R  # N*m per V at stall, at the pulley
    volts, kp = pulse.gains["amplitude"][0] * pulse.gains["gain"][0], pulse.gains["kp"][0]
    plateau = gain * volts / (1 + gain * kp / p.Lh)
    assert peak < 0.6 * plateau
    long = zexp.pulse_run(robot, pulse.controller, lambda t: presets.pulse(t, width=0.5),
                          start=2.5, duration=3.0)
    held = (long.t > 5.0) & (long.t < 5.5)
    assert long.true_torque[held].mean() == pytest.approx(plateau, rel=0.05)


def test_in_the_hands_band_the_backdrivable_mode_is_a_damper_twice_lh_over_kf():
    """Under force control Z_out(0) = Lh/Kf, but only below the velocity PI's corner Ki/Kp:
    above it the P part alone turns the pulley against the drive's damping N^2 b, and a
    quasi-static balance (no inertia, the flexure stiff) gives
    Z = (Lh/Kf)(1 + N^2 b/(N Km Kp/R)) over the hand's 1 to 4 Hz."""
    k_pivot = models.pivot_stiffness(Q)
    p = Robot(params=IDENTIFIED_DEVICE).params
    Z = zmodels.output_impedance_ss(p, "force_control", stiffness=k_pivot, force_gain=5,
                                    velocity_kp=15, velocity_ki=20, lever=p.Lh)
    N = p.rg * p.rc
    b = p.bm + p.Km / (p.Kb * p.R)
    assert abs(analysis.response(Z, [1e-6])[0]) == pytest.approx(p.Lh / 5, rel=1e-4)
    band = p.Lh / 5 * (1 + N**2 * b / (N * p.Km * 15 / p.R))
    for f in (1.0, 2.0, 4.0):
        assert abs(analysis.response(Z, [2 * np.pi * f])[0]) == pytest.approx(band, rel=0.05)
    # the handle angle's pole at 0, cancelled by a zero there, aside
    slowest = min(x for x in -analysis.poles(Z).real if x > 1e-6)
    assert slowest == pytest.approx(20 / 15, rel=0.05)


def _fundamental_and_rest(run, f):
    """The push's fundamental amplitude (N) in the window at f Hz, and the RMS of the rest."""
    from handson_lab.measure.impedance import phasor
    (_, a, b), = [w for w in run.motion.windows() if w[0] == f]
    sel = (run.trace.t >= a) & (run.trace.t < b)
    t, x = run.trace.t[sel], run.trace.force[0, sel]
    P = phasor(t, x, f)
    rest = x - (P * np.exp(2j * np.pi * f * t)).real
    return abs(P), float(np.std(rest - np.polyval(np.polyfit(t, rest, 1), t)))


def test_the_sensors_read_under_the_truth_by_the_dead_zones_describing_function(lab):
    """At 1 Hz, controller on, the force is a dozen Hall counts: the reading loses 2 counts at
    every sample, and the measured |Z| over the true one is the dead zone's describing
    function at that amplitude, 1 - (2/pi)(asin x + x sqrt(1 - x^2)), x = d/A."""
    from handson_lab.robot import HALL_COUNT
    device = lab[0]
    bd = preset("module4_backdrivable")
    robot = bd.robot(device)
    motion = zexp.hand_motion([1.0], amplitudes=[0.09], settle=0.25)
    run = zexp.impedance_run(robot, bd.controller, motion)
    (true,), (meas,) = run.true.estimates, run.measured.estimates
    counts = true.torque_amplitude / device.params.Lh / HALL_COUNT
    x = robot.chain.dead_zone / counts
    assert 5 < counts < 30
    described = 1 - 2 / math.pi * (math.asin(x) + x * math.sqrt(1 - x * x))
    assert meas.magnitude / true.magnitude == pytest.approx(described, rel=0.03)
    # the push carries the loop's mode beside the hand's 1 Hz; the linear robot lets it die
    fund, rest = _fundamental_and_rest(run, 1.0)
    assert rest > 0.03 * fund
    linear = device.replace(nonideal=Nonidealities.linear().replace(velocity_filter=False))
    fund, rest = _fundamental_and_rest(zexp.impedance_run(linear, bd.controller, motion), 1.0)
    assert rest < 0.01 * fund


def test_at_200_hz_the_ripple_at_the_sensor_is_what_the_model_gives_in_counts(lab):
    """20 V of ripple at 200 Hz reaches the sensor as less than one Hall count, as the rigid
    model says; the drive train's mode near 500 Hz, outside it, lifts the robot's by a fifth."""
    from handson_lab.robot import HALL_COUNT
    device, k_pivot, _ = lab
    p = device.params
    G = zmodels.ripple_ss(p, stiffness=k_pivot, damping=p.bf)
    clamped = device.replace(environment=Clamped(), nonideal=Nonidealities.linear())
    sweep = zexp.ripple_sweep(clamped, [200.0], 20.0, duration=1.5)
    asked = float(zexp.commanded_torque(clamped, 20.0))
    model = abs(analysis.response(G, [2 * np.pi * 200.0])[0]) * asked / (HALL_COUNT * p.Lh)
    robot_counts = abs(sweep.ratio_true[0]) * asked / (HALL_COUNT * p.Lh)
    assert model < robot_counts < 1.3 * model < 1
