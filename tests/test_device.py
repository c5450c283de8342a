"""The virtual device's parameters and the readings behind them."""

import math

import pytest

from handson_lab.device import (
    DEVICE, EXTRA_SYMBOLS, PAPER_DEVICE, hand_parameters, no_load_speed, total_ratio,
)
from handson_lab.params import TABLE1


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
