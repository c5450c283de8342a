"""Module 4's models, measurements and protocols: the locked handle, Z_out, torque ripple.

Each model's matrices are checked against an independent computation: the Laplace-domain
equations of motion solved numerically, frequency by frequency (numpy), or the textbook form
of the system; the measurements against signals with a known answer; the protocols on the
linear virtual robot against its own plant (``models.sea_plant_ss``, python-control).
"""

import math

import control
import numpy as np
import pytest
from matplotlib.figure import Figure

from handson_lab.device import DEVICE
from handson_lab.experiments import impedance as zexp
from handson_lab.figures import impedance as zfig
from handson_lab.measure import impedance as zmeas
from handson_lab.models import hand_parameters, pivot_stiffness, sea_plant_ss
from handson_lab.models.output_impedance import (IMPEDANCE_CASES, locked_handle_ss,
                                                 output_impedance_ss, ripple_ss)
from handson_lab.params import TABLE1, TABLE2
from handson_lab.controllers import PI
from handson_lab.robot import Clamped, Nonidealities, Robot, SignalChain

K = pivot_stiffness(TABLE2)                 # N*m/rad, Module 4's pivot
GAINS = dict(force_gain=5.0, velocity_kp=15.0, velocity_ki=20.0)
W = np.logspace(-2, 4.5, 40)                # rad/s


def _z(sys, w):
    return np.array([complex(sys(1j * x)) for x in np.atleast_1d(w)])


def _laplace_solution(p, s, case, *, k, bf=0.0, inductance=True, force_gain=0.0,
                      velocity_kp=0.0, velocity_ki=0.0, lever=TABLE2.Lh, clamp=False,
                      force_kp=0.0):
    """The equations of motion at one complex frequency, solved as a 3x3 linear system.

    Unknowns [I, Theta_a, T_sens]; the input is Theta_h = 1/s (a unit handle velocity) for the
    impedance, or V_r = 1 with Theta_h = 0 (``clamp``) for the ripple. Written from the physics,
    not from the models' matrices.
    """
    N = p.rg * p.rc
    J = p.Ja + p.Jg + p.Jp / N**2
    ke = 1.0 / p.Kb
    L = p.L if inductance else 0.0
    th_h = 0.0 if clamp else 1.0 / s
    A = np.zeros((3, 3), complex)
    b = np.zeros(3, complex)
    # electrical: V - (L s + R) I - ke s Theta_a = 0, with V = Vr + C(s) * (...)
    A[0] = [-(L * s + p.R), -ke * s, 0.0]
    if case == "force_control":
        C = velocity_kp + velocity_ki / s
        # V = C (-Kf T/lever - s Theta_a / N)
        A[0, 1] += -C * s / N
        A[0, 2] += -C * force_gain / lever
    if clamp:
        b[0] = -1.0                                   # V_r = 1
        A[0, 2] += -force_kp / lever                  # V = V_r - kp T/lever
    # rotor: J s^2 Theta_a + bm s Theta_a - Km I + T/N = 0
    A[1] = [-p.Km, J * s**2 + p.bm * s, 1.0 / N]
    # flexure: T - (k + bf s)(Theta_a/N - Theta_h) = 0
    A[2] = [0.0, -(k + bf * s) / N, 1.0]
    b[2] = -(k + bf * s) * th_h
    return np.linalg.solve(A, b)


# -- the locked handle -----------------------------------------------------------------------

def test_locked_handle_is_the_textbook_mass_spring():
    sys = locked_handle_ss(TABLE1, stiffness=K, damping=1e-4)
    textbook = control.tf([1e-4, K], [TABLE1.Jh, 1e-4, K])
    assert np.allclose(_z(-sys[1, 0], W), _z(textbook, W), rtol=1e-10)
    assert np.allclose(_z(sys[0, 0], W), _z(control.tf([1], [TABLE1.Jh, 1e-4, K]), W),
                       rtol=1e-10)
    undamped = locked_handle_ss(TABLE1, stiffness=K)
    wn = np.abs(np.linalg.eigvals(undamped.A))
    assert np.allclose(wn, math.sqrt(K / TABLE1.Jh), rtol=1e-12)


def test_locked_handle_defaults_to_the_tables_flexure():
    sys = locked_handle_ss(DEVICE)
    assert np.allclose(np.abs(np.linalg.eigvals(sys.A)), math.sqrt(DEVICE.kf / DEVICE.Jh))


# -- the output impedance ----------------------------------------------------------------------

@pytest.mark.parametrize("inductance", [True, False])
@pytest.mark.parametrize("case", ["unpowered", "force_control"])
def test_output_impedance_solves_the_equations_of_motion(case, inductance):
    kw = GAINS if case == "force_control" else {}
    sys = output_impedance_ss(TABLE1, case, stiffness=K, damping=2e-4, inductance=inductance,
                              **kw)
    for w in W:
        s = 1j * w
        T = _laplace_solution(TABLE1, s, case, k=K, bf=2e-4, inductance=inductance, **kw)[2]
        z_eq = -T / (s * (1.0 / s))                   # -T_sens / (s Theta_h), Theta_h = 1/s
        assert complex(sys(s)) == pytest.approx(z_eq, rel=1e-8)


def test_unpowered_is_the_spring_in_series_with_the_drive():
    p = DEVICE
    N = p.rg * p.rc
    J = p.Ja + p.Jg + p.Jp / N**2
    sys = output_impedance_ss(p, "unpowered", stiffness=K)
    s = 1j * W
    drive = N**2 * (J * s + p.bm + p.Km / p.Kb / (p.L * s + p.R))
    series = 1.0 / (s / K + 1.0 / drive)
    assert np.allclose(_z(sys, W), series, rtol=1e-9)
    # passive: no negative damping anywhere
    assert np.all(_z(sys, W).real >= 0)


def test_locked_is_the_spring_and_every_case_tends_to_it():
    locked = output_impedance_ss(DEVICE, "locked", stiffness=K, damping=1e-4)
    assert np.allclose(_z(locked, W), K / (1j * W) + 1e-4, rtol=1e-12)
    w_hi = np.array([3e5, 1e6])
    for case in ("unpowered", "force_control"):
        kw = GAINS if case == "force_control" else {}
        z = _z(output_impedance_ss(DEVICE, case, stiffness=K, **kw), w_hi)
        assert np.allclose(z * 1j * w_hi, K, rtol=2e-2), case


def test_force_control_is_lever_over_gain_at_low_frequency():
    for gain in (1.0, 5.0, 50.0):
        sys = output_impedance_ss(DEVICE, "force_control", stiffness=K, force_gain=gain,
                                  velocity_kp=15.0, velocity_ki=20.0)
        assert abs(complex(sys(1e-5j))) == pytest.approx(DEVICE.Lh / gain, rel=1e-4)
    # far below the unpowered actuator's damping through N^2
    off = output_impedance_ss(DEVICE, "unpowered", stiffness=K)
    assert abs(complex(off(1e-5j))) > 1000 * DEVICE.Lh / 5.0


def test_output_impedance_rejects_bad_input():
    with pytest.raises(ValueError, match="case"):
        output_impedance_ss(DEVICE, "free")
    with pytest.raises(ValueError, match="force_gain"):
        output_impedance_ss(DEVICE, "force_control", stiffness=K)
    with pytest.raises(ValueError, match="force_control"):
        output_impedance_ss(DEVICE, "unpowered", force_gain=5.0)
    with pytest.raises(ValueError, match="stiffness"):
        output_impedance_ss(DEVICE, "locked", stiffness=-1.0)
    with pytest.raises(ValueError, match="damping"):
        locked_handle_ss(DEVICE, damping=float("nan"))
    assert IMPEDANCE_CASES == ("unpowered", "locked", "force_control")


# -- the ripple path ---------------------------------------------------------------------------

@pytest.mark.parametrize("force_kp", [0.0, 15.0])
def test_ripple_solves_the_equations_of_motion(force_kp):
    p = DEVICE
    N = p.rg * p.rc
    sys = ripple_ss(p, stiffness=K, damping=1e-4, force_kp=force_kp)
    for w in W:
        s = 1j * w
        T = _laplace_solution(p, s, "ripple", k=K, bf=1e-4, clamp=True, force_kp=force_kp)[2]
        assert complex(sys(s)) == pytest.approx(T / (N * p.Km / p.R), rel=1e-8)
    stall = 1.0 / (1.0 + N * p.Km * force_kp / (p.R * p.Lh))
    assert control.dcgain(sys) == pytest.approx(stall, rel=1e-9)


def test_ripple_corners_are_the_sensors_the_motors_and_the_windings():
    p = DEVICE
    N = p.rg * p.rc
    J = p.Ja + p.Jg + p.Jp / N**2
    b = p.bm + p.Km / (p.Kb * p.R)
    poles = np.sort(-np.linalg.eigvals(ripple_ss(p, stiffness=K).A).real)
    assert poles == pytest.approx([K / (N**2 * b), b / J, p.R / p.L], rel=0.05)


# -- measurements ------------------------------------------------------------------------------

def test_phasor_reads_amplitude_and_phase_through_offset_and_drift():
    t = np.arange(0, 1.5, 1e-3)
    y = 0.3 * np.cos(2 * np.pi * 4 * t + 0.7) + 2.0 + 0.5 * t
    Y = zmeas.phasor(t, y, 4.0)
    assert abs(Y) == pytest.approx(0.3, rel=1e-6)
    assert np.angle(Y) == pytest.approx(0.7, abs=1e-6)


@pytest.mark.parametrize("kind,expected_phase", [("spring", -90.0), ("damper", 0.0),
                                                 ("mass", 90.0)])
def test_impedance_at_reads_springs_dampers_and_masses(kind, expected_phase):
    f, t = 3.0, np.arange(0, 2, 1e-3)
    w = 2 * np.pi * f
    theta = 0.05 * np.sin(w * t)
    omega, alpha = 0.05 * w * np.cos(w * t), -0.05 * w**2 * np.sin(w * t)
    # T_sens is minus the torque the load takes: -k theta, -b omega, -J alpha
    torque = {"spring": -2.0 * theta, "damper": -0.3 * omega, "mass": -1e-3 * alpha}[kind]
    est = zmeas.impedance_at(t, theta, torque, f)
    value = {"spring": 2.0 / w, "damper": 0.3, "mass": 1e-3 * w}[kind]
    assert est.magnitude == pytest.approx(value, rel=1e-6)
    assert est.phase_deg == pytest.approx(expected_phase, abs=1e-4)
    assert est.velocity_amplitude == pytest.approx(0.05 * w, rel=1e-6)


def test_impedance_from_readings_undoes_a_known_filter():
    f, t = 5.0, np.arange(0, 2, 1e-3)
    w, k = 2 * np.pi * f, 2.0
    theta_h = 0.05 * np.sin(w * t)
    delta = 0.01 * np.sin(w * t + 0.3)                 # the flexure's deflection
    h = 0.6 * np.exp(-0.4j)                            # a filter on the reading
    read = np.abs(h) * 0.01 * np.sin(w * t + 0.3 + np.angle(h))
    est = zmeas.impedance_from_readings(t, theta_h + delta, read, f, k, reading_response=h)
    direct = zmeas.impedance_at(t, theta_h, k * delta, f)
    assert est.impedance == pytest.approx(direct.impedance, rel=1e-9)
    with pytest.raises(ValueError, match="reading_response"):
        zmeas.impedance_from_readings(t, theta_h, read, f, k, reading_response=0.0)


def test_measurements_reject_bad_input():
    t = np.arange(0, 1, 1e-3)
    with pytest.raises(ValueError, match="period"):
        zmeas.phasor(t, np.sin(t), 0.5)
    with pytest.raises(ValueError, match="same length"):
        zmeas.impedance_at(t, t[:-1], t, 5.0)
    with pytest.raises(ValueError, match="frequency"):
        zmeas.phasor(t, t, -1.0)
    with pytest.raises(ValueError, match="does not move"):
        zmeas.impedance_at(t, np.zeros_like(t), np.sin(t), 5.0)
    with pytest.raises(ValueError, match=r"windows\[0\]"):
        zmeas.impedance_windows(t, t, t, [(5.0, 0.5)])
    with pytest.raises(ValueError, match="no ripple"):
        zmeas.ripple_ratio_at(t, np.sin(t), np.zeros_like(t), 5.0)


# -- the hand, the motion and the protocols ----------------------------------------------------

def test_the_cited_arm_reduced_to_the_pivot():
    assert zexp.ARM == {"mass": 0.554, "damping": 6.45, "stiffness": 135.0}
    assert "van Beek" in zexp.ARM_SOURCE and "10.1038/srep18004" in zexp.ARM_SOURCE
    J, k, b = hand_parameters(zexp.ARM["mass"], zexp.ARM["stiffness"], zexp.ARM["damping"],
                              lever=TABLE2.Lh)
    assert (J, k, b) == pytest.approx((0.554 * 0.062**2, 135.0 * 0.062**2, 6.45 * 0.062**2))


def test_hand_motion_is_smooth_with_whole_periods():
    m = zexp.hand_motion([1.0, 3.0, 7.0], velocity=0.5, settle=0.2, fit=1.0)
    assert m.amplitudes == pytest.approx([0.5 / (2 * np.pi * f) for f in (1.0, 3.0, 7.0)])
    for f, (_, start, stop) in zip(m.frequencies, m.windows()):
        assert ((stop - start) * f) == pytest.approx(round((stop - start) * f))
        assert (stop - start) * f >= 2 - 1e-9
    t = np.arange(0, m.duration, 1e-4)
    x = m(t)
    assert np.max(np.abs(np.diff(x))) <= 0.5 * 1e-4 * 1.0001   # never faster than 0.5 rad/s
    for edge in m.edges[1:-1]:                                   # full speed at the joins
        assert np.gradient(x, t)[np.searchsorted(t, edge)] == pytest.approx(0.5, rel=1e-3)
    with pytest.raises(ValueError, match="frequencies"):
        zexp.hand_motion([0.0, 1.0])
    with pytest.raises(ValueError, match="velocity"):
        zexp.hand_motion([1.0], velocity=-1.0)


@pytest.fixture(scope="module")
def linear_robot():
    return Robot(nonideal=Nonidealities.linear().replace(velocity_filter=False)).replace(
        kf=K, bf=DEVICE.bf * math.sqrt(K / DEVICE.kf))


def test_impedance_run_on_the_linear_robot_meets_the_model(linear_robot):
    motion = zexp.hand_motion([2.0, 8.0], settle=0.2, fit=0.5)
    run = zexp.impedance_run(linear_robot, zexp.unpowered(), motion, label="off")
    model = output_impedance_ss(linear_robot.params, "unpowered", stiffness=K,
                                damping=linear_robot.params.bf)
    z = np.abs(_z(model, 2 * np.pi * np.asarray(motion.frequencies)))
    assert np.allclose(run.measured.magnitudes, z, rtol=0.02)
    assert np.allclose(run.true.magnitudes, z, rtol=0.02)
    assert run.pairs()[0][0] == 2.0 and len(run.pairs()) == 2
    assert isinstance(run.plot({"model": model}), Figure)


def test_ripple_sweep_meets_the_robots_own_plant(linear_robot):
    clamped = linear_robot.replace(environment=Clamped())
    f = np.array([5.0, 50.0])
    sweep = zexp.ripple_sweep(clamped, f, [4.0, 20.0], duration=0.6, fit=0.4)
    p = clamped.params
    plant = sea_plant_ss(p, Clamped())[2, 0] * (p.Lh * p.R / (clamped.N * p.Km))
    expected = np.abs(_z(plant, 2 * np.pi * f))
    assert np.allclose(np.abs(sweep.ratio_true), expected, rtol=0.01)
    assert np.allclose(np.abs(sweep.ratio), expected, rtol=0.05)
    assert [x for x, _ in sweep.pairs()] == [5.0, 50.0]
    assert isinstance(sweep.plot({"plant": plant}, corners={"a corner": 100.0}), Figure)


def test_the_firmware_filter_is_undone_at_the_drive_frequency(linear_robot):
    # the unpowered actuator has no loop: with the firmware's filter and hold on the reading,
    # only the measurement changes, and undoing the filter gives the plain robot's impedance
    built = linear_robot.replace(chain=SignalChain(force_filter=True, hold=1e-3))
    h = zexp.reading_response(built, 8.0)
    a, b = built.velocity_filter()
    z = np.exp(2j * np.pi * 8.0 * built.sample_time)
    hold = np.mean([z ** -m for m in range(10)])
    assert h == pytest.approx(b / (z - a) * hold, rel=1e-12)
    assert zexp.reading_response(linear_robot, 8.0) == 1.0
    motion = zexp.hand_motion([8.0], settle=0.2, fit=0.5)
    plain = zexp.impedance_run(linear_robot, zexp.unpowered(), motion)
    filtered = zexp.impedance_run(built, zexp.unpowered(), motion)
    assert filtered.measured.magnitudes == pytest.approx(plain.measured.magnitudes, rel=0.02)
    assert abs(h) < 0.8            # the filter is not negligible there: the correction matters


def test_pulse_run_and_its_figure(linear_robot):
    clamped = linear_robot.replace(environment=Clamped())
    run = zexp.pulse_run(clamped, PI(15.0, 0.0, "force"),
                         lambda t: np.where(t >= 0.05, 100.0, 0.0), duration=0.4)
    gain = clamped.N * clamped.params.Km / clamped.params.R
    plateau = gain * 100.0 / (1 + gain * 15.0 / clamped.params.Lh)
    assert run.true_torque[-1] == pytest.approx(plateau, rel=0.02)
    assert run.injected.max() == 100.0
    assert isinstance(run.plot(), Figure)


def test_protocols_reject_bad_input(linear_robot):
    assert zexp.unpowered().lti(1e-4).Dm.sum() == 0.0       # 0 V whatever it measures
    with pytest.raises(ValueError, match="motion"):
        zexp.impedance_run(linear_robot, zexp.unpowered(), [1.0])
    with pytest.raises(ValueError, match="arm"):
        zexp.impedance_run(linear_robot, zexp.unpowered(), zexp.hand_motion([5.0]),
                           arm={"weight": 1.0})
    with pytest.raises(ValueError, match="fit"):
        zexp.ripple_sweep(linear_robot, [0.5], 1.0, duration=1.0, fit=1.0)
    with pytest.raises(ValueError, match="volts"):
        zexp.ripple_sweep(linear_robot, [5.0], -1.0)
    with pytest.raises(ValueError, match="amplitudes"):
        zexp.hand_motion([1.0, 2.0], amplitudes=[0.1])
    with pytest.raises(ValueError, match="disturbance"):
        zexp.pulse_run(linear_robot, zexp.unpowered(), 5.0, duration=0.1)
    with pytest.raises(ValueError, match="frequency"):
        zexp.reading_response(linear_robot, 0.0)


# -- figures -----------------------------------------------------------------------------------

def test_static_figures_draw():
    G = -locked_handle_ss(TABLE1, stiffness=K)[1, 0]
    wn = math.sqrt(K / TABLE1.Jh)
    fig = zfig.locked_bode_figure({"locked": G}, natural_frequency=wn,
                                  half_power=wn * math.sqrt(1 + math.sqrt(2)),
                                  flat_limit=wn * math.sqrt(1 - 1 / math.sqrt(2)))
    assert isinstance(fig, Figure)
    Zs = {c: output_impedance_ss(TABLE1, c, stiffness=K,
                                 **(GAINS if c == "force_control" else {}))
          for c in IMPEDANCE_CASES}
    assert isinstance(zfig.impedance_bode_figure(Zs, stiffness=K), Figure)


def test_gain_view_redraws_and_says_unstable():
    def make(gain):
        if gain > 100:      # a stand-in for a loop that has gone unstable
            return control.ss([[0.0, 0.0], [0.0, 1.0]], [[1.0], [1.0]], [[1.0, 1.0]], [[0.0]])
        return output_impedance_ss(TABLE1, "force_control", stiffness=K, force_gain=gain,
                                   velocity_kp=15.0, velocity_ki=20.0)

    view = zfig.ImpedanceGainView(make, {"locked": output_impedance_ss(TABLE1, "locked",
                                                                       stiffness=K)},
                                  stiffness=K, lever=TABLE2.Lh)
    view.update((5.0,))
    assert view.line.get_visible() and "0.0124" in view.title.get_text()
    z = np.asarray(view.line.get_ydata())
    assert np.allclose(z, np.abs(_z(make(5.0), view.w)), rtol=1e-9)
    view.update((500.0,))
    assert not view.line.get_visible() and view.warn.get_text() == "unstable"
