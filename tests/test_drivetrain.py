import math

import control
import numpy as np
import pytest
import sympy as sp

from handson_lab import analysis, checks, symbolic
from handson_lab.models import drivetrain
from handson_lab.models.drivetrain import TwoInertiaDrive
from handson_lab.params import TABLE1

S = drivetrain.SYMBOLS
UNKNOWNS = [S["Theta_a"], S["Theta_2"], S["T_sens"]]


def test_table1_drive_follows_the_readings():
    f = TwoInertiaDrive.from_table1(TABLE1)
    N = 84 * 73 / 9
    assert f.N == pytest.approx(N)
    assert f.J2 == pytest.approx(5e-9 + 1.47e-6 / N**2)
    assert f.b1 == pytest.approx(0.0162 / 61.7 / 10.7)  # Km * ke / R
    assert f.k2 == pytest.approx(4.0 / 84)  # 4000 N*mm/rad / rg
    assert TwoInertiaDrive.from_table1(TABLE1, k2_reading="N-m/rad").k2 == pytest.approx(4000 / 84)
    with pytest.raises(ValueError, match="k2_reading"):
        TwoInertiaDrive.from_table1(TABLE1, k2_reading="furlong")


def test_mode_frequency_hand_value():
    f = TwoInertiaDrive(J1=1.0, b1=0.0, J2=1.0, b2=0.0, k2=2.0, N=1.0)
    assert f.mode_frequency() == pytest.approx(2.0)


@pytest.mark.parametrize("handle, output", [("free", "theta_a"), ("free", "theta_2"),
                                            ("clamped", "theta_a"), ("clamped", "T_sens")])
def test_equations_of_motion_agree_with_state_space(handle, output):
    f = TwoInertiaDrive.from_table1(TABLE1).replace(bg=1e-6, bf=1e-4)
    eqs = drivetrain.equations_of_motion(handle)
    out = {"theta_a": S["Theta_a"], "theta_2": S["Theta_2"], "T_sens": S["T_sens"]}[output]
    G = symbolic.to_tf(symbolic.solve_transfer_function(eqs, UNKNOWNS, out, S["T_act"]),
                       drivetrain.s, f.subs())
    checks.assert_same_tf(G, f.state_space(handle=handle, output=output), rtol=1e-8)


def test_clamped_static_gain_is_the_lever_ratio():
    f = TwoInertiaDrive.from_table1(TABLE1)
    G = f.state_space(handle="clamped", output="T_sens")
    assert analysis.dc_gain(G) == pytest.approx(f.N, rel=1e-9)


def test_force_limit_scales_inversely_with_sensor_stiffness():
    f = TwoInertiaDrive.from_table1(TABLE1)
    lim = [analysis.critical_gain(f.replace(kf=k).state_space(handle="clamped",
                                                              output="T_sens")).gain
           for k in (5.0, 2.5)]
    assert lim[1] / lim[0] == pytest.approx(2.0, rel=0.01)


def test_bad_arguments():
    f = TwoInertiaDrive.from_table1(TABLE1)
    with pytest.raises(ValueError, match="T_sens"):
        f.state_space(output="T_sens")
    with pytest.raises(ValueError, match="handle"):
        drivetrain.equations_of_motion("glued")
    with pytest.raises(ValueError, match="J1"):
        f.replace(J1=0.0)
    with pytest.raises(ValueError, match="bg"):
        f.replace(bg=-1.0)
    with pytest.raises(ValueError, match="k2"):
        f.replace(k2=math.nan)


def test_transfer_function_helper_errors():
    s, X, U = sp.symbols("s X U")
    with pytest.raises(ValueError, match="not among"):
        symbolic.solve_transfer_function([sp.Eq(s * X, U)], [X], sp.Symbol("Y"), U)


def test_transfer_function_method_is_the_symbolic_solution_substituted():
    f = TwoInertiaDrive.from_table1(TABLE1)
    checks.assert_same_tf(f.transfer_function(handle="clamped", output="T_sens"),
                          f.state_space(handle="clamped", output="T_sens"), rtol=1e-8)


def test_characteristic_polynomial_is_the_closed_loops_denominator():
    # 1 + K G with G = theta_a/T_act: the closed loop's poles are the polynomial's roots
    f = TwoInertiaDrive.from_table1(TABLE1)
    K = sp.Symbol("K", positive=True)
    G_sym = drivetrain.symbolic_transfer_function("free", "theta_a").subs(f.subs())
    poly = symbolic.characteristic_polynomial(G_sym, K)
    roots = [complex(r) for r in sp.Poly(poly.subs(K, 2.0), drivetrain.s).nroots()]
    closed = analysis.poles(control.feedback(2.0 * f.state_space(), 1))
    np.testing.assert_allclose(np.sort_complex(closed), np.sort_complex(roots), rtol=1e-6)
