"""The virtual device's parameters and the readings behind them."""

import math

import numpy as np
import pytest

from handson_lab.device import DEVICE, EXTRA_SYMBOLS, LEAF_THICKNESS_TOLERANCE, PAPER_DEVICE
from handson_lab.models import (
    as_built_pivot, hand_parameters, no_load_speed, pivot_beam_stiffness, pivot_stiffness,
    total_ratio,
)
from handson_lab.params import TABLE1, TABLE2


def test_device_has_every_table1_symbol_and_the_extras():
    for s in TABLE1:
        assert s in DEVICE
    for s in EXTRA_SYMBOLS:
        assert s in DEVICE and DEVICE[s].source, s
    for s in ("kg", "bg", "bf", "tau_c", "sigma_defl", "i_cont", "bm"):
        assert DEVICE[s].source and (DEVICE[s].reading or "chosen" in DEVICE[s].source), s


def test_handout_bm_is_the_back_emf_damping():
    # the reading behind the device's bm: Table 1's bm equals Km*ke/R and Ja/tau_m
    ke = 1 / TABLE1.Kb
    assert TABLE1.bm == pytest.approx(TABLE1.Km * ke / TABLE1.R, rel=0.02)
    assert TABLE1.bm == pytest.approx(TABLE1.Ja / TABLE1.tau_m, rel=0.03)
    # counted twice it would cap the gear-output speed near 83 rpm
    rpm = no_load_speed(TABLE1.extend(*[DEVICE[s] for s in ("v_max",)])) * 60 / (2 * math.pi)
    assert rpm == pytest.approx(83, abs=2)


def test_drive_mode_near_500_hz_below_nyquist():
    J2 = DEVICE.Jg + DEVICE.Jp / total_ratio(DEVICE) ** 2
    f = math.sqrt(DEVICE.kg * (1 / DEVICE.Ja + 1 / J2)) / (2 * math.pi)
    assert 450 < f < 550
    assert f < 0.5 / DEVICE.ts
    zeta = DEVICE.bg / (2 * math.sqrt(DEVICE.kg * DEVICE.Ja * J2 / (DEVICE.Ja + J2)))
    assert zeta == pytest.approx(0.05, rel=1e-6)


def test_resolutions_and_ratio():
    assert DEVICE.rg == pytest.approx(185193 / 2197)
    assert DEVICE.kf * DEVICE.q_defl / DEVICE.Lh == pytest.approx(0.05)
    assert 2 * math.pi / DEVICE.counts_per_rev == pytest.approx(0.0982, rel=1e-3)
    assert DEVICE.filter_gain / (1 - DEVICE.filter_pole) == pytest.approx(0.9976)


def test_paper_device_differs_only_in_kf():
    assert PAPER_DEVICE.kf == 4.0 and DEVICE.kf == 5.0
    for s in DEVICE:
        if s != "kf":
            assert PAPER_DEVICE[s] == DEVICE[s]


def test_hand_parameters():
    J, k, b = hand_parameters(0.2, 200.0, 4.0)
    assert J == pytest.approx(0.2 * 0.062 ** 2)
    assert k == pytest.approx(200 * 0.062 ** 2)
    with pytest.raises(ValueError, match="stiffness"):
        hand_parameters(stiffness=-1.0)


# -- Module 3's compliant pivot -------------------------------------------------------------------
def test_pivot_beam_model_against_the_closed_forms():
    """The beam model knows neither formula: it gives the paper's 8(3l^2-3l+1)EI/l, and formula
    (1) times Lh is that times cos(alpha)."""
    g = TABLE2
    EI = g.E * g.w * g.t ** 3 / 12
    paper = 8 * (3 * g.lam ** 2 - 3 * g.lam + 1) * EI / g.l
    k, drift = pivot_beam_stiffness(g)
    # the leaves' axial compliance, of order (t/l)^2, is all that separates them
    assert k == pytest.approx(paper, rel=(g.t / g.l) ** 2)
    assert k < paper
    assert pivot_stiffness(g) == pytest.approx(k * math.cos(g.alpha), rel=(g.t / g.l) ** 2)
    assert pivot_beam_stiffness(g, elements=1)[0] == pytest.approx(k, rel=1e-9)  # exact elements
    assert abs(drift[1]) < 1e-3 * g.l  # the body turns about the crossing point
    # leaves crossing at their middles: the known 2EI/l of a symmetric cross-spring pivot
    mid = g.replace(lam=0.5)
    assert pivot_beam_stiffness(mid)[0] == pytest.approx(2 * EI / g.l, rel=1e-3)
    # and the angle between the leaves does not enter (it would only if they were parallel)
    assert pivot_beam_stiffness(g.replace(alpha=math.radians(30)))[0] == pytest.approx(k, rel=1e-3)


def test_pivot_stiffness_at_another_thickness_follows_the_beam_model():
    for t in (0.6e-3, 1.4e-3):
        beam, _ = pivot_beam_stiffness(TABLE2.replace(t=t))
        assert pivot_stiffness(thickness=t) == pytest.approx(beam * math.cos(TABLE2.alpha),
                                                             rel=(t / TABLE2.l) ** 2)
    with pytest.raises(ValueError, match="thickness"):
        pivot_stiffness(thickness=-1e-3)


def test_as_built_pivot_is_seeded_and_within_tolerance():
    tol = LEAF_THICKNESS_TOLERANCE.value
    assert tol == pytest.approx(0.035e-3) and LEAF_THICKNESS_TOLERANCE.source
    a, b = as_built_pivot(3), as_built_pivot(3)
    assert a == b
    assert as_built_pivot(4).thickness != a.thickness
    assert a.nominal_stiffness == pytest.approx(pivot_stiffness())
    assert a.stiffness == pytest.approx(a.nominal_stiffness * (a.thickness / TABLE2.t) ** 3)
    assert a.deviation == pytest.approx((a.thickness / TABLE2.t) ** 3 - 1)
    t = np.array([as_built_pivot(s).thickness for s in range(4000)]) - TABLE2.t
    assert np.all(np.abs(t) <= tol)
    assert abs(t.mean()) < 0.05 * tol
    # a normal of sigma tol/2 truncated at 2 sigma has a standard deviation 0.88 sigma
    assert t.std() == pytest.approx(0.88 * tol / 2, rel=0.05)
    exact = as_built_pivot(0, tolerance=0.0)
    assert exact.thickness == TABLE2.t and exact.deviation == 0.0
    for bad in (dict(seed=-1), dict(seed=1.5), dict(tolerance=-1e-6), dict(tolerance=2e-3)):
        with pytest.raises(ValueError):
            as_built_pivot(**bad)
