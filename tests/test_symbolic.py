import math

import numpy as np
import pytest
import sympy as sp

from handson_lab import analysis, symbolic
from handson_lab.params import TABLE1

s, a, b, K = sp.symbols("s a b K", positive=True)


def coeffs(G):
    return [list(c) for c in analysis.tf_coefficients(G)]


def test_first_order_exact():
    G = symbolic.to_tf(2 / (3 * s + 6), s)
    assert coeffs(G) == [[2 / 3], [1.0, 2.0]]


def test_substitution_by_symbol_and_by_name():
    G = symbolic.to_tf(b / (s * (s + a)), s, {a: 4.0, "b": 8.0})
    assert coeffs(G) == [[8.0], [1.0, 4.0, 0.0]]


def test_latex_style_names_match_parameters():
    Ja, bm = sp.symbols("J_a b_m", positive=True)
    assert symbolic.evaluate(Ja / bm, TABLE1) == pytest.approx(1.3e-7 / 2.5e-5)


def test_common_factors_cancel_before_numbers_go_in():
    G = symbolic.to_tf((s + a) / ((s + a) * (s + b)), s, {a: 1.0, b: 2.0})
    assert coeffs(G) == [[1.0], [1.0, 2.0]]


def test_missing_value_is_named():
    with pytest.raises(ValueError, match="b"):
        symbolic.to_tf(1 / (s + b), s, {a: 1.0})


def test_nonfinite_value_rejected():
    with pytest.raises(ValueError, match="finite"):
        symbolic.to_tf(1 / (s + a), s, {a: float("nan")})


def test_motor_against_hand_coefficients():
    # Km / (s [(J s + bm)(L s + R) + Km ke]) with J = Ja + Jg + Jp/(rg rc)^2, by hand
    p = TABLE1
    J = p.Ja + p.Jg + p.Jp / (p.rg * p.rc) ** 2
    ke = 1 / p.Kb
    Js, L, R, bm, Km, kes = sp.symbols("J L R b_m K_m k_e", positive=True)
    G = symbolic.to_tf(Km / (s * ((Js * s + bm) * (L * s + R) + Km * kes)), s,
                       {Js: J, "L": p.L, "R": p.R, "bm": p.bm, "Km": p.Km, kes: ke})
    num, den = analysis.tf_coefficients(G)
    lead = J * p.L
    np.testing.assert_allclose(num, [p.Km / lead], rtol=1e-12)
    np.testing.assert_allclose(den, [1, (J * p.R + p.bm * p.L) / lead,
                                     (p.bm * p.R + p.Km * ke) / lead, 0], rtol=1e-12)


def test_routh_array_third_order():
    r = symbolic.routh_array(s**3 + 2 * s**2 + 3 * s + K, s)
    assert list(r[:, 0]) == [1, 2, sp.Rational(1, 2) * (6 - K), K] or \
        sp.simplify(r[2, 0] - (6 - K) / 2) == 0


def test_routh_zero_in_first_column_uses_epsilon():
    r = symbolic.routh_array(s**4 + s**3 + 2 * s**2 + 2 * s + 3, s)
    assert r[2, 0].has(sp.Symbol("epsilon", positive=True))


def test_routh_critical_gain():
    assert symbolic.routh_critical_gain(s**3 + 2 * s**2 + 3 * s + K, K, s) == pytest.approx(6.0)
    assert symbolic.routh_critical_gain(s**2 + 3 * s + K, K, s) == math.inf
    with pytest.raises(ValueError, match="unstable"):
        symbolic.routh_critical_gain(s**3 - s**2 + s + K, K, s)


def test_tf_latex():
    G = symbolic.to_tf(1 / (s + 2), s)
    assert symbolic.tf_latex(G, name="G") == r"G = \frac{1}{s + 2}"
    assert "a" in symbolic.tf_latex(1 / (s + a), s)
