"""The virtual robot reproduces the paper's published specifications within +-20 %."""

import numpy as np
import pytest

from handson_lab.calibration import (
    CALIBRATION_FREQUENCIES, FORCE_AMPLITUDES, PUBLISHED, predict_specs, reproduce_specs,
)
from handson_lab.controllers import LAB_VELOCITY_GAINS, lab_force_cascade
from handson_lab.device import PAPER_DEVICE
from handson_lab.experiments import sine_sweep
from handson_lab.robot import Clamped, Robot


@pytest.fixture(scope="module")
def specs():
    checks = reproduce_specs()
    print()                                   # visible with pytest -s
    for c in checks:
        print(c)
    return {c.name: c for c in checks}


@pytest.mark.parametrize("name", list(PUBLISHED))
def test_published_figure_within_20_percent(specs, name):
    c = specs[name]
    assert abs(c.error) <= 0.20, str(c)


def test_lab_velocity_gains_are_the_original_launch_values():
    assert LAB_VELOCITY_GAINS == {"kp": 8.0, "ki": 40.0}


def test_force_bandwidth_drop_comes_from_saturation_not_gains():
    # the same controller object for both amplitudes ...
    ctrl = lab_force_cascade()
    clamped = Robot(PAPER_DEVICE, Clamped())
    freqs = CALIBRATION_FREQUENCIES[::2]
    small, large = (sine_sweep(clamped, ctrl, a, -1.5 * a, frequencies=freqs)
                    for a in FORCE_AMPLITUDES)
    assert large.bandwidth().hz < 0.8 * small.bandwidth().hz
    assert np.max(large.saturated_fraction) > 0.3          # the amplifier is at its limit
    low = np.asarray(freqs) <= 12.0
    assert np.max(small.saturated_fraction[low]) == 0.0    # 1 N never saturates in 0.5-12 Hz
    # ... and without the voltage limit the large sweep is as fast as the small one
    free = Robot(PAPER_DEVICE, Clamped()).replace(voltage_saturation=False)
    lin_small, lin_large = (sine_sweep(free, ctrl, a, -1.5 * a, frequencies=freqs)
                            for a in FORCE_AMPLITUDES)
    np.testing.assert_allclose(lin_large.gains_db, lin_small.gains_db, atol=0.3)
    assert lin_large.bandwidth().hz > 1.3 * large.bandwidth().hz


@pytest.fixture(scope="module")
def predicted():
    checks = predict_specs()
    print()
    for c in checks:
        print(c)
    return {c.name: c for c in checks}


def test_identified_robot_reports_each_figure_as_fitted_or_predicted(predicted):
    assert set(predicted) == set(PUBLISHED)
    bases = {c.basis.split(":")[0] for c in predicted.values()}
    assert bases <= {"fitted", "predicted", "by construction"}
    assert predicted["small force bandwidth"].basis.startswith("fitted")
    assert predicted["large force bandwidth"].basis.startswith("predicted")


def test_identified_robot_predictions_within_25_percent(predicted):
    # the misses are reported, not tuned away: 4 N bandwidth +21 %, velocity bandwidth -17 %
    for c in predicted.values():
        assert abs(c.error) <= 0.25, str(c)
    # the large-force bandwidth lies below the small one: the speed (voltage) limit's doing
    assert predicted["large force bandwidth"].virtual < 0.85 * predicted["small force bandwidth"].virtual
