import math

import pytest

from handson_lab.params import TABLE1, TABLE2, Parameter, ParameterSet, to_si


def test_table1_conversions_against_hand_values():
    assert TABLE1.Ja == pytest.approx(1.3e-7)  # 1.3 g*cm^2 = 1.3e-3 kg * 1e-4 m^2
    assert TABLE1.Jp == pytest.approx(1.47e-6)
    assert TABLE1.kf == pytest.approx(5.0)  # 5000 N*mm/rad
    assert TABLE1.L == pytest.approx(4.52e-4)
    assert TABLE1.bm == pytest.approx(2.5e-5)
    assert TABLE1.Km == pytest.approx(0.0162)
    assert TABLE1.Kb == pytest.approx(61.7)
    assert TABLE1.rc == pytest.approx(73 / 9)
    assert TABLE1.tau_m == pytest.approx(5.31e-3)
    # the reading of Kb: its inverse is the back-EMF constant, equal to Km in SI
    assert 1 / TABLE1.Kb == pytest.approx(TABLE1.Km, rel=1e-3)


def test_table2_conversions():
    assert TABLE2.E == pytest.approx(2e11)
    assert TABLE2.alpha == pytest.approx(math.pi / 4)
    assert TABLE2.Lh == pytest.approx(0.062)
    assert TABLE2.l == pytest.approx(0.05933)


def test_each_value_keeps_its_handout_value_unit_and_source():
    p = TABLE1["bm"]
    assert (p.handout_value, p.handout_unit, p.unit) == (0.025, "N-mm-s/rad", "N*m*s/rad")
    assert "Table 1" in p.source and "N-mm/s" in p.reading
    assert all(TABLE1[k].source for k in TABLE1)


def test_immutable():
    with pytest.raises(Exception):
        TABLE1.parameters[0].value = 1.0  # type: ignore[misc]
    with pytest.raises(Exception):
        TABLE1.name = "x"  # type: ignore[misc]


def test_replace_makes_a_derived_set_and_leaves_the_original():
    stiff = TABLE1.replace(kf=10.0)
    assert stiff.kf == 10.0 and TABLE1.kf == 5.0
    assert stiff.Ja == TABLE1.Ja
    assert stiff["kf"].handout_value is None and "changed" in stiff["kf"].source


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), "abc"])
def test_bad_values_name_the_parameter(bad):
    with pytest.raises(ValueError, match="kf"):
        TABLE1.replace(kf=bad)


def test_unknown_parameter_is_named():
    with pytest.raises(ValueError, match="'kq'"):
        TABLE1.replace(kq=1.0)
    with pytest.raises(AttributeError, match="kq"):
        TABLE1.kq  # noqa: B018
    with pytest.raises(KeyError, match="kq"):
        TABLE1["kq"]


def test_unknown_unit_and_duplicates():
    with pytest.raises(ValueError, match="furlong"):
        to_si(1.0, "furlong")
    p = Parameter("x", "x", 1.0, "m")
    with pytest.raises(ValueError, match="twice"):
        ParameterSet("dup", (p, p))


def test_table_view_shows_handout_units_beside_si():
    text = str(TABLE1.table())
    assert "1.3 gr-cm^2" in text and "1.3e-07 kg*m^2" in text
    html = TABLE1.table()._repr_html_()
    assert "<table>" in html and "5000 N-mm/rad" in html and "5 N*m/rad" in html
