"""Controller pieces: their laws, composition, gains per trial, and Module 5's cascade."""

import numpy as np
import pytest

from handson_lab.controllers import (
    PD, PI, Cascade, Impedance, LAB_FORCE_GAINS, lab_force_cascade, lab_velocity_pi,
)
from handson_lab.device import DEVICE
from handson_lab.robot import Hand, MEASUREMENTS, Measurements, Robot, TorqueProfile, simulate


def meas(**values):
    buf = np.zeros((len(MEASUREMENTS), 1))
    for k, name in enumerate(MEASUREMENTS):
        buf[k] = values.get(name, 0.0)
    return Measurements(buf)


def test_pd_law():
    pd = PD(2.0, 0.1)
    pd.reset(1, 1e-4)
    u = pd(0.0, meas(theta_a=0.5, omega_a=3.0), 1.5)
    assert u[0] == pytest.approx(2.0 * (1.5 - 0.5) - 0.1 * 3.0)


def test_pi_law_is_forward_euler():
    pi = PI(2.0, 10.0, "force")
    pi.reset(1, 0.01)
    u = [pi(0.0, meas(force=0.0), 1.0)[0] for _ in range(3)]
    # e = 1 each sample; I[k] = 0.01*k*e
    np.testing.assert_allclose(u, [2.0, 2.1, 2.2])


def test_cascade_equals_stages_by_hand():
    outer, inner = PI(3.0, 20.0, "force"), PI(8.0, 40.0, "velocity")
    casc = Cascade(PI(3.0, 20.0, "force"), PI(8.0, 40.0, "velocity"))
    for c in (outer, inner, casc):
        c.reset(1, 1e-4)
    rng = np.random.default_rng(0)
    for _ in range(50):
        m = meas(force=rng.normal(), velocity=rng.normal())
        r = rng.normal()
        v_ref = outer(0.0, m, r)
        expect = inner(0.0, m, v_ref)
        assert casc(0.0, m, r)[0] == pytest.approx(expect[0], rel=1e-12)


def test_array_gains_make_one_trial_each():
    sys_ = PD(np.array([1.0, 2.0, 3.0]), 0.01).lti(1e-4)
    assert sys_.batch == 3
    assert Cascade(PI(np.array([1.0, 2.0]), 5.0, "force"), lab_velocity_pi()).lti(1e-4).batch == 2
    with pytest.raises(ValueError, match="different lengths"):
        PI(np.ones(2), np.ones(3), "force")


@pytest.mark.parametrize("make, word", [
    (lambda: PD(np.nan), "kp"),
    (lambda: PD(1.0, "x"), "kd"),
    (lambda: PI(1.0, 1.0, "torque_estimate"), "measure"),
    (lambda: PD(1.0, position="theta_p"), "position"),
    (lambda: Impedance(1.0, lever=0.0), "lever"),
    (lambda: Cascade(), "at least one"),
    (lambda: Cascade(PD(1.0), lambda t, m, r: 0.0), "pieces"),
    (lambda: PD(np.ones((2, 2))), "1-D"),
])
def test_bad_controller_arguments(make, word):
    with pytest.raises(ValueError, match=word):
        make()


def test_step_by_step_needs_reset():
    with pytest.raises(RuntimeError, match="reset"):
        PD(1.0)(0.0, meas(), 0.0)


def test_impedance_cascade_renders_a_virtual_spring():
    # Module 5: impedance -> force -> velocity. A torque on the handle displaces it by
    # tau / k_virtual once the force loop has settled
    k_virtual, tau = 1.0, 0.1
    ctrl = Cascade(Impedance(k_virtual, 0.02), PI(LAB_FORCE_GAINS["kp"], LAB_FORCE_GAINS["ki"],
                                                  "force"), lab_velocity_pi())
    tr = simulate(Robot(environment=TorqueProfile(tau)), ctrl, 0.0, 1.0)
    assert not tr.diverged[0]
    assert tr.theta_h[0, -1] == pytest.approx(tau / k_virtual, rel=0.05)
    assert tr.force_meas[0, -1] == pytest.approx(-tau / DEVICE.Lh, rel=0.05)


def test_zero_impedance_is_backdrivable():
    # Module 4/5: with F_ref = 0 the robot follows the hand; unpowered, the 683:1 drive holds
    hand = Hand(mass=0.2, stiffness=200.0, damping=4.0, anchor=0.1)
    ctrl = Cascade(Impedance(0.0, 0.0), PI(LAB_FORCE_GAINS["kp"], LAB_FORCE_GAINS["ki"], "force"),
                   lab_velocity_pi())
    on = simulate(Robot(environment=hand), ctrl, 0.0, 1.0)
    off = simulate(Robot(environment=hand), lambda t, m, r: 0.0, 0.0, 1.0)
    assert on.theta_h[0, -1] == pytest.approx(0.1, rel=0.05)
    assert off.theta_h[0, -1] < 0.03
    assert abs(np.mean(on.force_meas[0, -1000:])) < 0.1


def test_lab_force_cascade_defaults():
    c = lab_force_cascade()
    kp = c.stages[0].kp
    assert kp == LAB_FORCE_GAINS["kp"]
    assert c.stages[1].measure == "velocity"
