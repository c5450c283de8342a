"""The virtual robot's Module 6 loop, signal chain as built, against an independent per-sample
implementation of the same loop as a discrete-time python-control system
(``benchmarks/control_chain.py``): the loop's force sample by sample, the logged force and the
fitted gains. Every chain element (Hall counts, raw offset and auto-zero, force filter, 1 kHz
hold, dead zone, the 1 kHz task's delay, capture unit, force-loop enable, the telemetry's lag and
Floor) and every non-ideality the preset robot has on (saturation, computation
delay, both quantizations, friction, sensor noise: the same draws fed to both) is in both."""

import numpy as np
import pytest

from handson_lab.experiments import force_bandwidth_sweep
from handson_lab.presets import preset
from handson_lab.robot import simulate
from repo_scripts import load_script

cc = load_script("benchmarks/control_chain.py")

FREQS = (2.0, 9.0)          # Hz: below the peak and near the -3 dB edge
AMPLITUDE = 1.0             # N, the small-force sweep (LAUNCH.m's first)
SHORT = 0.5                 # s after calibration: enable at 0.2 s and many capture edges
#: N: the two implementations do the same floating-point work in a different order; the loop
#: holds floor() and round() of the sensors, but no sample lands within ~1e-12 of a count
#: boundary here (the agreement measured is ~1e-14 N), so the force agrees to rounding
TOL_N = 1e-9


@pytest.fixture(scope="module")
def runs():
    """Both sides on the protocol's whole trials (0.1 s calibration + 4 s) from rest, the same
    noise draws: the engine at every sample and through the sweep machinery."""
    p6 = preset("module6")
    robot = p6.robot()
    refs = np.column_stack([cc.module6_reference(robot, f, AMPLITUDE) for f in FREQS])
    K = refs.shape[0]
    engine = simulate(robot, p6.controller, refs, log_every=1, seed=0).force_meas
    sweep = force_bandwidth_sweep(AMPLITUDE, frequencies=FREQS, seed=0)
    noise = cc.engine_noise(robot, K, len(FREQS), seed=0)
    loop = cc.discrete_module6_loop(robot)
    ours = [cc.run_module6_trial(robot, f, AMPLITUDE, noise=noise[:, b], sys=loop)
            for b, f in enumerate(FREQS)]
    return dict(robot=robot, engine=engine, sweep=sweep, ours=ours, noise=noise)


def test_preset_robot_has_the_nonidealities_both_sides_model(runs):
    ni = runs["robot"].nonideal
    for name in ("voltage_saturation", "computation_delay", "encoder_quantization",
                 "force_quantization", "friction", "sensor_noise"):
        assert getattr(ni, name), name
    assert np.std(runs["noise"]) > 0                       # the noise really is fed to both


def test_loop_force_agrees_sample_by_sample(runs):
    # the trace's force is the telemetry's reading (the held reading one sample late)
    for b, f in enumerate(FREQS):
        ours = runs["ours"][b].force_logged
        theirs = runs["engine"][b]
        assert ours.shape == theirs.shape
        assert np.max(np.abs(ours - theirs)) < TOL_N, f"{f} Hz"
        # the run is not trivial: the loop moved (enable), the dead zone and hold acted
        assert np.ptp(ours) > AMPLITUDE
        assert np.count_nonzero(np.diff(ours)) > 100


def test_logged_force_and_fitted_gain_agree(runs):
    sweep = runs["sweep"]
    spt = runs["ours"][0].force_log.size
    for b, f in enumerate(FREQS):
        tri = runs["ours"][b]
        np.testing.assert_allclose(tri.force_log, sweep.y_all[b * spt:(b + 1) * spt],
                                   rtol=0, atol=TOL_N)
        gain = cc.fitted_gain(tri, f, AMPLITUDE)
        d_db = 20 * np.log10(gain / sweep.gains[b])
        assert abs(d_db) < 0.01, f"{f} Hz: {d_db:+.4f} dB"


@pytest.mark.parametrize("change", [dict(dead_zone=3.0), dict(hold=0.002),
                                    dict(auto_zero=0.05), dict(enable_at=0.21),
                                    dict(hall_offset=-2000.0), dict(capture_counts=1)])
def test_a_broken_chain_element_is_caught(runs, change):
    """The comparison can fail: one chain element changed on the python-control side only."""
    robot = runs["robot"]
    broken = robot.replace(chain=robot.chain.replace(**change))
    tri = cc.run_module6_trial(broken, FREQS[0], AMPLITUDE, trial_time=SHORT,
                               noise=runs["noise"][:, 0])
    assert np.max(np.abs(tri.force_logged - runs["engine"][0, :tri.force.size])) > 1e3 * TOL_N


def test_loop_rejects_a_chain_it_does_not_implement(runs):
    robot = runs["robot"]
    with pytest.raises(ValueError, match="chain"):
        cc.discrete_module6_loop(robot.replace(chain=robot.chain.replace(velocity="filtered")))


def test_two_counts_in_one_sample_at_4_n(runs):
    """At 4 N the rotor passes two encoder counts in one sample (near full speed) soon after
    the enable; both sides then must time the capture unit's edge the same way."""
    robot, p6, amplitude = runs["robot"], preset("module6"), 4.0
    ref = cc.module6_reference(robot, 6.0, amplitude, trial_time=0.3)
    noise = cc.engine_noise(robot, ref.size, 1, seed=0)
    engine = simulate(robot, p6.controller, ref, log_every=1, seed=0).force_meas[0]
    ours = cc.run_module6_trial(robot, 6.0, amplitude, trial_time=0.3, noise=noise[:, 0])
    assert np.max(np.abs(ours.force_logged - engine)) < TOL_N
