"""answers.record_tf: a transfer function recorded in one call, as its numerator, denominator
and poles, each compared with a hand computation."""

import control
import pytest

from handson_lab import answers, style


@pytest.fixture(autouse=True)
def _clean():
    answers.clear()
    yield
    answers.clear()


def recorded():
    return {a.key: a for a in answers.recorded()}


def test_coefficients_are_made_monic_and_the_real_poles_listed_highest_first():
    # 2 / (2 s^2 + 6 s + 4) = 1 / ((s + 1)(s + 2))
    answers.record_tf("m1.G", control.tf([2.0], [2.0, 6.0, 4.0]), unit="rad/V", poles=True,
                      note="a test", show=False)
    got = recorded()
    assert got["m1.G.num"].value == [1.0]
    assert got["m1.G.den"].value == [1.0, 3.0, 2.0]
    assert got["m1.G.poles"].value == pytest.approx([-1.0, -2.0])
    assert got["m1.G.num"].unit == "rad/V (coefficients, s^k)"
    assert got["m1.G.poles"].unit == "rad/s"


def test_complex_poles_and_no_poles_unless_asked():
    answers.record_tf("m2.G", control.tf([5.0], [1.0, 2.0, 5.0]), unit="-", show=False)
    assert set(recorded()) == {"m2.G.num", "m2.G.den"}
    answers.record_tf("m2.H", control.tf([5.0], [1.0, 2.0, 5.0]), unit="-", poles="a pair",
                      show=False)
    poles = recorded()["m2.H.poles"]
    assert poles.note == "a pair"
    assert [complex(p["re"], p["im"]) for p in poles.value] == pytest.approx([-1 + 2j, -1 - 2j])


def test_other_readings_are_accepted_for_the_parts_they_change():
    # 1/(s(s + 2)) against a reading that changes the pole: the numerator stays
    answers.record_tf("m1.G", control.tf([1.0], [1.0, 2.0, 0.0]), unit="rad/V", poles=True,
                      show=False, alternatives={"b read otherwise": control.tf([2.0],
                                                                               [2.0, 6.0, 0.0])})
    got = recorded()
    assert got["m1.G.num"].alternatives == ()
    assert got["m1.G.den"].alternatives == ({"reading": "b read otherwise",
                                             "value": [1.0, 3.0, 0.0]},)
    (alt,) = got["m1.G.poles"].alternatives
    assert alt["reading"] == "b read otherwise" and alt["value"] == pytest.approx([0.0, -3.0])


def test_the_page_shows_the_transfer_function_factored_not_its_arrays(capsys):
    answers.record_tf("m1.G", control.tf([2.0], [2.0, 6.0, 4.0]), unit="rad/V", poles=True)
    out = capsys.readouterr().out
    assert "m1.G: numerator, denominator and poles recorded (rad/V)" in out
    assert "[" not in out                      # no coefficient array on the page


def test_the_factored_form_reads_the_gain_and_the_corners():
    # 23 (1 + s/0.1) / (s (1 + s/2) (1 + 2*0.2 s/50 + s^2/50^2)), expanded by hand
    w, z = 50.0, 0.2
    num = [23.0 / 0.1, 23.0]
    den = control.tf([1.0 / 2, 1.0], [1.0]) * control.tf([1 / w**2, 2 * z / w, 1.0], [1.0])
    G = control.tf(num, list(den.num_array[0, 0]) + [0.0])
    text = style.factored_latex(G)
    assert text.startswith("\\frac{23.0\\,\\left(1 + \\frac{s}{0.100}\\right)}{s\\,")
    assert "\\left(1 + \\frac{s}{2.00}\\right)" in text
    assert "\\left(1 + 0.400\\frac{s}{50.0} + \\frac{s^2}{50.0^2}\\right)" in text
    # a zero on the right half-plane, a gain that needs a power of ten
    assert style.factored_latex(control.tf([-3e7, 3e7], [1.0, 1.0])) == (
        "\\frac{3.00\\times10^{7}\\,\\left(1 - \\frac{s}{1.00}\\right)}"
        "{\\left(1 + \\frac{s}{1.00}\\right)}")


def test_a_pole_and_a_zero_alike_at_the_figures_shown_cancel():
    G = control.tf([1.0, 370.02], [1.0, 370.0]) * control.tf([2.0], [1.0, 0.1])
    assert style.factored_latex(G) == "\\frac{20.0}{\\left(1 + \\frac{s}{0.100}\\right)}"
