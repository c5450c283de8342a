"""The identified robot against the real robot's two force sweeps, computed the way
tools/identify_robot.py reports it: the fit on both logs against its targets, and each log's
fit predicting the other log (cross-validation). The fits are the ones the script stored in
handson_lab/identified.json."""

import dataclasses

import numpy as np
import pytest

from handson_lab import device
from repo_scripts import load_script

ir = load_script("tools/identify_robot.py")


@pytest.fixture(scope="module")
def real():
    return ir.real_logs()


@pytest.fixture(scope="module")
def fitted(real):
    values = device.IDENTIFICATION["both"]["values"]
    sims = ir.simulate_logs(values, list(real))
    return {a: ir.compare(sims[a], real[a]) for a in real}


def test_the_labs_robot_is_the_fit_on_both_logs():
    assert device.IDENTIFICATION["both"]["fitted_on"] == sorted(ir.LOGS.values())
    for n in ir.NAMES:
        assert device.IDENTIFIED_DEVICE[n].value == device.IDENTIFICATION["both"]["values"][n]
        lo, hi, _ = ir.BOUNDS[n]
        assert lo < device.IDENTIFIED[n] < hi, n
    assert not device.IDENTIFICATION["both"]["at_bound"]


#: Targets the fit on both logs misses (README, "Calibration"): the real robot loses more gain
#: at 0.5 Hz than the model (about 0.6 dB at 1 N, 0.4 dB at 2 N), lags it by 8-12 degrees at
#: 11-12 Hz at 1 N, and peaks 1 Hz lower at 2 N. Each fails the day it is met.
MISSED = {(1.0, "gain_rms_db"), (1.0, "phase_rms_deg"), (1.0, "low_db"), (2.0, "low_db"),
          (2.0, "peak_hz")}


def _target(amplitude, figure):
    if (amplitude, figure) in MISSED:
        return pytest.param(amplitude, figure, marks=pytest.mark.xfail(
            strict=True, reason="a target the identified robot misses (README, Calibration)"))
    return pytest.param(amplitude, figure)


@pytest.mark.parametrize("amplitude, figure", [_target(a, f) for a in sorted(ir.LOGS)
                                               for f in sorted(ir.FITTED)])
def test_the_fit_on_both_logs_meets_its_targets(fitted, amplitude, figure):
    assert abs(fitted[amplitude][figure]) <= ir.FITTED[figure], fitted[amplitude]


@pytest.mark.parametrize("fitted_on, predicted", [(1.0, 2.0), (2.0, 1.0)])
def test_each_logs_fit_predicts_the_other_log(real, fitted_on, predicted):
    fit = device.IDENTIFICATION[f"{fitted_on:g} N"]
    assert fit["fitted_on"] == [ir.LOGS[fitted_on]]
    sim = ir.simulate_logs(fit["values"], [predicted])[predicted]
    c = ir.compare(sim, real[predicted])
    for figure, bar in ir.PREDICTED.items():
        assert abs(c[figure]) <= bar, (figure, c)


def test_the_residuals_are_zero_for_a_log_against_itself(real):
    r = real[1.0]
    assert np.all(ir.residuals(r, r) == 0.0)
    # and they see a phase error: the same sweep a millisecond late at every frequency
    late = dataclasses.replace(r, phases=r.phases - 2 * np.pi * r.frequencies * 1e-3)
    assert np.max(np.abs(ir.residuals(late, r))) > 0.8
