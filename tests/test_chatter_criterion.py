"""The chatter criterion as notebooks quote it (measure.CHATTER_CRITERION) is the one that runs."""
import numpy as np
import pytest

from handson_lab import experiments, measure
from handson_lab.experiments import LAB_CHATTER_DURATION
from handson_lab.measure import CHATTER_CRITERION, classify_run
from handson_lab.measure.verdict import oscillation_verdict


def test_criterion_values_are_the_stated_ones():
    assert dict(CHATTER_CRITERION) == {"window": 0.1, "block": 0.005, "chatter_rms": 1.0,
                                       "saturated_fraction": 0.5}
    assert LAB_CHATTER_DURATION == 0.4
    with pytest.raises(TypeError):
        CHATTER_CRITERION["chatter_rms"] = 2.0  # read-only: it describes classify, not sets it


@pytest.mark.parametrize("factor, status", [(1.05, "chattering"), (0.95, "stable")])
def test_threshold_is_classify_threshold(factor, status):
    """A 2 kHz buzz of RMS just above / below the quoted threshold is judged as quoted."""
    t = np.arange(0, 0.3, 1e-4)
    rms = factor * CHATTER_CRITERION["chatter_rms"]
    v = 3.0 + rms * np.sqrt(2) * np.sin(2 * np.pi * 2000 * t)
    assert classify_run(t, v).status == status


def test_block_sets_what_counts_as_fast():
    """Ripple much slower than 1/block hardly counts; ripple much faster counts in full."""
    t = np.arange(0, 0.3, 1e-4)
    f_block = 1 / CHATTER_CRITERION["block"]
    slow = 2.0 * np.sqrt(2) * np.sin(2 * np.pi * f_block / 10 * t)
    fast = 2.0 * np.sqrt(2) * np.sin(2 * np.pi * f_block * 10 * t)
    assert measure.voltage_ripple(t, slow) < 0.5
    assert measure.voltage_ripple(t, fast) == pytest.approx(2.0, rel=0.02)


def test_ripple_blocks_miss_a_slow_oscillation_that_the_oscillation_verdict_catches():
    """The blind spot the oscillation verdict was added for (issue 9, item 7): a 20 Hz swing of
    the voltage by +-4 V leaves only 0.51 V RMS about each 5 ms block's mean (a block spans
    phi = 2*pi*20*0.005 rad of it: RMS = A/sqrt(2) * sqrt(1 - sinc^2(phi/2))), so classify_run
    calls it stable; the force it drives, judged by measure.oscillation_verdict against one
    Hall count, oscillates."""
    t = np.arange(0, 2.0, 1e-4)
    a, f = 4.0, 20.0
    swing = a * np.sin(2 * np.pi * f * t)
    half = np.pi * f * CHATTER_CRITERION["block"]
    expected = a / np.sqrt(2) * np.sqrt(1 - (np.sin(half) / half) ** 2)
    assert measure.voltage_ripple(t, 3.0 + swing) == pytest.approx(expected, rel=0.01)
    assert expected < 0.6 * CHATTER_CRITERION["chatter_rms"]
    assert classify_run(t, 3.0 + swing).status == "stable"
    count = 85 / 4096                                    # N per Hall count (original-lab.md)
    force = -1.5 + 0.1 * np.sin(2 * np.pi * 20 * t - 1.0)
    assert oscillation_verdict(t, force, quantum=count).status == "oscillating"
