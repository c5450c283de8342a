"""answers.record_tf: a transfer function recorded in one call, as its numerator, denominator
and poles, each compared with a hand computation."""

import control
import pytest

from handson_lab import answers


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
