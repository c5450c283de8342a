import math

import control
import numpy as np
import pytest

from handson_lab import analysis, measure, models
from handson_lab.params import TABLE1


def test_first_order_bandwidth_is_the_corner():
    assert analysis.bandwidth(control.tf([5], [0.1, 1])) == pytest.approx(10.0, rel=1e-9)


def test_critically_damped_bandwidth():
    wn = 10.0
    T = control.tf([wn**2], [1, 2 * wn, wn**2])
    assert analysis.bandwidth(T) == pytest.approx(wn * math.sqrt(math.sqrt(2) - 1), rel=1e-9)


def test_bandwidth_rejects_unstable_and_integrators():
    with pytest.raises(ValueError, match="unstable"):
        analysis.bandwidth(control.tf([1], [1, -1]))
    with pytest.raises(ValueError, match="DC gain"):
        analysis.bandwidth(control.tf([1], [1, 1, 0]))


def test_measured_bandwidth_interpolates_in_db_log_f():
    f = np.array([1.0, 10.0, 100.0])
    g = np.array([1.0, 1.0, 0.1])  # 0 dB, 0 dB, -20 dB: -3.01 dB at 10**(1 + 3.0103/20)
    assert measure.measured_bandwidth(f, g).hz == pytest.approx(10 ** (1 + 3.0103 / 20),
                                                                rel=1e-4)
    assert measure.measured_bandwidth(f, [1.0, 1.0, 0.9]).hz == math.inf
    with pytest.raises(ValueError, match="increasing"):
        measure.measured_bandwidth([2.0, 1.0], [1.0, 1.0])
    with pytest.raises(ValueError, match="> 0"):
        measure.measured_bandwidth([1.0, 2.0], [1.0, -1.0])


def test_step_metrics_of_a_second_order_system():
    zeta, wn = 0.5, 4.0
    m = analysis.step_metrics(control.tf([wn**2], [1, 2 * zeta * wn, wn**2]))
    expected = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    assert m.stable and m.overshoot == pytest.approx(expected, rel=1e-3)
    assert m.final_value == pytest.approx(1.0, rel=1e-3)
    assert not analysis.step_metrics(control.tf([1], [1, -2])).stable
    assert m.undershoot == 0.0 and m.steady_state_error == pytest.approx(0.0, abs=1e-3)


def test_response_metrics_undershoot_and_settling():
    t = np.linspace(0, 1, 1001)
    y = 1 - np.exp(-10 * t) * (1 + 30 * t)  # dips below 0 first: a right-half-plane zero
    m = measure.response_metrics(t, y, 1.0, initial=0.0)
    assert m.undershoot == pytest.approx(100 * (3 * np.exp(-2 / 3) - 1), rel=1e-3)  # t = 1/15
    assert 0 < m.settling_time < 1 and m.overshoot == 0.0
    with pytest.raises(ValueError, match="no step"):
        measure.response_metrics(t, np.zeros_like(t), 0.0, initial=0.0)
    assert not measure.response_metrics(t, np.full_like(t, np.nan)).stable


def test_classify():
    assert analysis.stability(control.tf([1], [1, 1])) == "stable"
    assert analysis.stability(control.tf([1], [1, 1, 0])) == "integrating"
    assert analysis.stability(control.tf([1], [1, 0, 0])) == "unstable"
    assert analysis.stability(control.tf([1], [1, -1])) == "unstable"


def test_p_gain_limit_matches_routh_for_a_cubic():
    # s^3 + 2 s^2 + 3 s + K: Routh limit K = 6 at w = sqrt(3)
    c = analysis.critical_gain(control.tf([1], [1, 2, 3, 0]))
    assert c.gain == pytest.approx(6.0, rel=1e-9) and c.omega == pytest.approx(math.sqrt(3))
    assert not analysis.critical_gain(control.tf([1], [1, 3, 0])).bounded


def test_motor_limit_from_state_space():
    c = analysis.critical_gain(models.rigid_motor_ss(TABLE1))
    p = TABLE1
    J, ke = models.reflected_inertia(p), models.back_emf_constant(p)
    routh = (J * p.R + p.bm * p.L) * (p.bm * p.R + p.Km * ke) / (J * p.L * p.Km)
    assert c.gain == pytest.approx(routh, rel=1e-6)


def test_state_space_conversion_trims_round_off():
    num, den = analysis.tf_coefficients(models.rigid_motor_ss(TABLE1))
    assert len(num) == 1 and len(den) == 4


def test_p_gain_limit_of_a_sampled_loop():
    # z-domain integrator with a one-sample delay: 1 + K*T/(z*(z-1)) = 0 -> z^2 - z + K*T = 0,
    # whose roots reach the unit circle (|z|^2 = K*T) at K*T = 1, with z = exp(+-j*pi/3).
    T = 0.01
    G = control.tf([T], [1, -1, 0], T)
    c = analysis.critical_gain(G)
    assert c.gain * T == pytest.approx(1.0, rel=1e-9)
    assert c.omega * T == pytest.approx(math.pi / 3, rel=1e-9)


def test_sampled_systems_use_the_unit_circle():
    T = 0.001
    stable = control.tf([0.1], [1, -0.9], T)  # pole at z = 0.9, DC gain 1
    assert analysis.is_stable(stable) and analysis.stability(stable) == "stable"
    assert analysis.dc_gain(stable) == pytest.approx(1.0)
    assert not analysis.is_stable(control.tf([1], [1, -1.1], T))
    assert analysis.stability(control.tf([T], [1, -1], T)) == "integrating"
    # first-order hold-equivalent of a/(s+a): bandwidth close to a for a << pi/T
    a = 10.0
    Gz = control.c2d(control.tf([a], [1, a]), T, "zoh")
    assert analysis.bandwidth(Gz) == pytest.approx(a, rel=1e-3)
