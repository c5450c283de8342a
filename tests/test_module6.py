"""Module 6's notebook, executed headless: without the real logs (HANDSON_LAB_SAMPLE_LOGS naming
an empty folder: the notebook says where to get them and runs on) and, where the logs are found,
with them; its answer key and its student edition, checked like the other modules'; and the
chapter's numbers against independent computations on the same library calls: the virtual
robot's sweeps against the linear sampled-data loop, the speed bound against its derivation, no
run above the bound's 4/pi ceiling, the voltage limit lifted, one large-force trial in time,
and the real logs' fit against what MATLAB stored in them."""
import json
import math
import os
import time
from pathlib import Path

import nbformat
import numpy as np
import pytest
import sympy as sp

from handson_lab import analysis, models, student
from handson_lab.answers import ANSWERS_ENV, EXPECTED_KEYS, Answer
from handson_lab.cli import execute
from handson_lab.device import DEVICE
from handson_lab.experiments import bandwidth as bwx
from handson_lab.experiments.sweep import force_bandwidth_sweep
from handson_lab.matlog import SAMPLE_LOGS_ENV, sample_logs
from handson_lab.calibration import identified
from handson_lab.measure import LAB_FREQUENCIES, SweepResult
from handson_lab.params import TABLE1, TABLE2
from handson_lab.presets import preset

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "notebooks" / "06_force_bandwidth.ipynb"
#: The notebook's budget under the README's test command, kernel start included (s); the run
#: here may take longer on a loaded machine, so the test allows twice that and prints the time.


def _run(folder: Path, logs: Path):
    """Execute the notebook with the logs looked for in ``logs``; its records by key."""
    answers_file = folder / "answers.jsonl"
    answers_file.touch()
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(SAMPLE_LOGS_ENV, str(logs))
        mp.setenv(ANSWERS_ENV, str(answers_file))
        mp.setenv("HANDSON_LAB_HEADLESS", "1")
        start = time.perf_counter()
        stderr = execute(NOTEBOOK, timeout=300)
        took = time.perf_counter() - start
    records = {}
    for line in answers_file.read_text(encoding="utf-8").splitlines():
        a = Answer.from_dict(json.loads(line))
        records[a.key] = a
    print(f"{NOTEBOOK.name} with logs from {logs}: {took:.1f} s (load {os.getloadavg()[0]:.1f})")
    return records, stderr, took


@pytest.fixture(scope="module")
def without_logs(tmp_path_factory):
    """The notebook run once with HANDSON_LAB_SAMPLE_LOGS naming an empty folder."""
    folder = tmp_path_factory.mktemp("m6_no_logs")
    empty = folder / "no_logs"
    empty.mkdir()
    return _run(folder, empty)


def test_module_6_runs_without_the_real_logs(without_logs):
    records, stderr, took = without_logs
    assert stderr == [], stderr
    assert set(EXPECTED_KEYS["m6"]) <= set(records)
    assert "m6.real.bw" not in records
    bw = {k: records[f"m6.bw.{k}"].value for k in ("small", "medium", "large")}
    assert bw["large"] < bw["small"]
    assert records["m6.decrease.large"].value == pytest.approx(
        100 * (1 - bw["large"] / bw["small"]))
    pairs = records["m6.slew_bound"].value
    assert pairs[0::2] == [1.0, 2.0, 4.0]
    assert pairs[1] == pytest.approx(2 * pairs[3]) == pytest.approx(4 * pairs[5])
    # the key reads Table 1's bm as the back-EMF's damping (B): the top speed V*Kb over N
    top_B = DEVICE.v_max * TABLE1.Kb / (TABLE1.rg * TABLE1.rc)
    assert pairs[1] == pytest.approx(TABLE1.kf / TABLE2.Lh * top_B / (2 * math.pi), rel=1e-9)
    assert any("(A)" in a["reading"] for a in records["m6.slew_bound"].alternatives)


def test_module_6_runs_with_the_real_logs(tmp_path):
    paths = sample_logs()
    if not paths:
        pytest.fail("no real sample logs: the pack ships them in data/ (or set "
                    "HANDSON_LAB_SAMPLE_LOGS)")
    records, stderr, took = _run(tmp_path, paths[0].parent)
    assert stderr == [], stderr
    assert set(EXPECTED_KEYS["m6"]) <= set(records)
    real = records["m6.real.bw"].value
    assert len(real) == 2 * len(paths)


def test_module_6_student_edition_shows_no_value_of_its_key(without_logs):
    records, _, _ = without_logs
    edition = student.student_edition(nbformat.read(NOTEBOOK, as_version=4),
                                      source_name=NOTEBOOK.name)
    assert student.find_leaks(edition, list(records.values())) == []


P6 = preset("module6")
F_LAB = np.asarray(LAB_FREQUENCIES)
STEP = float(np.diff(F_LAB)[0])


@pytest.fixture(scope="module")
def robot():
    return P6.robot()


@pytest.fixture(scope="module")
def runs(robot):
    return bwx.amplitude_runs(robot)


def _linear(robot, delays=True):
    """The linear loop; with ``delays``, the as-built chain's 1 ms ones (slow task to fast
    loop, telemetry) as the preset has them."""
    gains = {k: v for k, (v, _) in P6.gains.items()}
    late = dict(slow_delay=P6.chain.slow_delay, telemetry_lag=P6.chain.telemetry_lag)
    return models.module6_force_loop(robot.params, **gains, hold=P6.chain.hold,
                                     filter_gain=DEVICE.filter_gain,
                                     filter_pole=DEVICE.filter_pole, ts=robot.sample_time,
                                     **(late if delays else {}))


def test_the_linear_loops_delays_are_one_hold_each(robot):
    """Each switch is z^-n, n samples of one hold: the log's delay multiplies the response by
    exp(-j w hold); the one in the loop keeps the static gain and, taking phase from the loop,
    raises its peak."""
    T = _linear(robot, delays=False)
    gains = {k: v for k, (v, _) in P6.gains.items()}

    def with_(**switch):
        return models.module6_force_loop(robot.params, **gains, hold=P6.chain.hold,
                                         filter_gain=DEVICE.filter_gain,
                                         filter_pole=DEVICE.filter_pole,
                                         ts=robot.sample_time, **switch)

    hold = P6.chain.hold
    w = 2 * np.pi * np.array([0.0, 3.0, 11.0])
    np.testing.assert_allclose(analysis.response(with_(telemetry_lag=True), w),
                               analysis.response(T, w) * np.exp(-1j * w * hold), rtol=1e-9)
    slow = with_(slow_delay=True)
    assert analysis.response(slow, [0.0])[0] == pytest.approx(analysis.response(T, [0.0])[0],
                                                              rel=1e-9)
    w = 2 * np.pi * F_LAB
    assert np.max(np.abs(analysis.response(slow, w))) > np.max(np.abs(analysis.response(T, w)))


def test_the_friction_free_robot_lies_on_the_linear_loop(robot, runs):
    """The linear loop with the chain's two 1 ms delays (the slow task's output to the fast
    loop in the loop, the telemetry's after it), against the sweep of the robot without
    friction: within 0.5 dB, where the loop without the delay in it is not (its peak is
    lower by about half a decibel)."""
    assert P6.chain.slow_delay and P6.chain.telemetry_lag
    T = _linear(robot)
    assert analysis.is_stable(T)
    f_linear = analysis.bandwidth(T) / (2 * math.pi)
    no_friction = force_bandwidth_sweep(1.0, robot=robot.replace(friction=False))
    g = np.abs(analysis.response(T, 2 * np.pi * F_LAB))
    assert np.max(np.abs(no_friction.gains_db - 20 * np.log10(g))) < 0.5
    g_early = np.abs(analysis.response(_linear(robot, delays=False), 2 * np.pi * F_LAB))
    assert np.max(np.abs(no_friction.gains_db - 20 * np.log10(g_early))) > 0.5
    # within the frequency that moves the model's gain 0.25 dB at its -3 dB crossing
    slope = np.gradient(20 * np.log10(g), F_LAB)[np.searchsorted(F_LAB, f_linear)]
    assert no_friction.bandwidth().hz == pytest.approx(f_linear, abs=0.25 / abs(slope))
    assert runs.bandwidth("small").hz <= no_friction.bandwidth().hz + 0.25 / abs(slope)


def test_the_speed_bound_is_its_derivation():
    t, f, A, k, L, w = sp.symbols("t f A k L w", positive=True)
    speed = sp.diff(L / k * A * sp.sin(2 * sp.pi * f * t), t)
    # the speed is its value at t = 0 times a cosine: it peaks there
    assert sp.simplify(speed / speed.subs(t, 0) - sp.cos(2 * sp.pi * f * t)) == 0
    f_max = sp.solve(sp.Eq(speed.subs(t, 0), w), f)[0]
    bound = bwx.SlewBound(5.0, 0.062, 2.0)
    for a in (1.0, 2.0, 4.0):
        assert bound.frequency(a) == pytest.approx(
            float(f_max.subs({k: 5.0, L: 0.062, w: 2.0, A: a})), rel=1e-12)


def test_no_run_beats_the_triangle_ceiling(robot, runs):
    bound = bwx.slew_bound(robot.params)
    for n in runs.names:
        ceiling = bound.TRIANGLE_FACTOR * bound.gain(F_LAB, runs.amplitude(n))
        # 0.2 dB for the fit on a log quantized in 0.085 N steps
        assert np.max(runs[n].gains_db - 20 * np.log10(ceiling)) < 0.2, n


def test_the_large_force_rules_out_reading_a_of_the_motor_damping(robot, runs):
    """Table 1's bm read beside the back-EMF (A) halves the top speed: its 4/pi ceiling at
    4 N falls to -3 dB below the 4 N bandwidth the identified robot measures, which no loop can
    beat; read as the back-EMF's own damping (B), the ceiling lies above it. The top speeds
    from the torque balance V*Km/R = (Km*ke/R + bm)*N*w, by hand."""
    ke, N = 1 / TABLE1.Kb, TABLE1.rg * TABLE1.rc
    for bm, below in ((TABLE1.bm, True), (0.0, False)):
        top = DEVICE.v_max * TABLE1.Km / TABLE1.R / (TABLE1.Km * ke / TABLE1.R + bm) / N
        f_max = TABLE1.kf / TABLE2.Lh * top / (2 * math.pi * 4.0)
        ceiling_3db = 4 / math.pi * f_max * math.sqrt(2)    # (4/pi) f_max / f = 1/sqrt(2)
        assert (ceiling_3db < runs.bandwidth("large").hz) is below, (bm, ceiling_3db)
    # and the identified drive's own top speed lies near (B)'s, not (A)'s
    top_B = DEVICE.v_max * TABLE1.Kb / N
    assert bwx.slew_bound(robot.params).speed == pytest.approx(top_B, rel=0.2)


def test_the_ridge_of_the_fit_keeps_the_speed_bound_at_3_n():
    """Along the kf-bm ridge the two logs leave open, a stiffer flexure comes with a slower
    drive: the speed bound (kf/Lh)*w_max moves by far less than the sweep's step at 3 N, which
    is why the three robots of the notebook predict one 3 N bandwidth."""
    bounds = [bwx.slew_bound(identified(ridge=k)).frequency(3.0) for k in (-1, 0, 1)]
    kfs = [identified(ridge=k).kf for k in (-1, 0, 1)]
    assert kfs[0] < kfs[1] < kfs[2]
    assert max(bounds) - min(bounds) < 0.1 * STEP


def test_the_voltage_limit_lifted_gives_every_amplitude_the_small_bandwidth(robot, runs):
    """Without the supply's limit every amplitude keeps the small force's bandwidth, and the
    gains close in on the linear loop as the force grows. What parts them is the identified
    Coulomb friction (the friction-free 1 N sweep lies on the linear loop: the test above): its
    describing function's share of the loop falls as 1/A, so the RMS distance halves with each
    doubling of A. (With the friction identified on the real logs, the amplitudes are no longer
    within 0.5 dB of one another, as they were on the earlier robot: at 1 N the gain lies up to
    0.7 dB under the linear loop's.)"""
    nosat = bwx.amplitude_runs(robot.replace(voltage_saturation=False))
    g = 20 * np.log10(np.abs(analysis.response(_linear(robot), 2 * np.pi * F_LAB)))
    rms = [np.sqrt(np.mean((nosat[n].gains_db - g) ** 2)) for n in nosat.names]
    amplitudes = [nosat.amplitude(n) for n in nosat.names]
    for k in range(len(rms) - 1):
        expected = amplitudes[k + 1] / amplitudes[k]           # 1/A
        assert rms[k] / rms[k + 1] == pytest.approx(expected, rel=0.25), rms
    for n in nosat.names:
        assert nosat.bandwidth(n).hz == pytest.approx(runs.bandwidth("small").hz, abs=2 * STEP)
    assert runs.bandwidth("large").hz < runs.bandwidth("small").hz - STEP
    assert runs["large"].saturated_fraction.max() > runs["small"].saturated_fraction.max()


def test_a_large_force_past_its_bound_slews_at_the_top_rate_on_the_rails(robot):
    trace = bwx.slew_trace(4.0, 9.0, robot=robot)
    assert trace.bound.frequency(4.0) < 9.0
    assert trace.saturated_fraction > 0.4
    assert np.all(np.abs(trace.voltage) <= trace.v_max + 1e-9)
    # the force changes at the pulley's top rate, within its damping's and friction's share
    assert trace.slope == pytest.approx(trace.bound.rate, rel=0.15)
    with pytest.raises(ValueError, match="frequency"):
        bwx.slew_trace(4.0, -1.0)


def test_the_fit_of_each_real_log_is_the_one_matlab_stored():
    logs = [SweepResult.from_log(p) for p in sample_logs()]
    assert logs
    for log in logs:
        stored = 20 * np.log10(np.asarray(log.stored_gains)[:log.gains.size])
        assert np.max(np.abs(log.gains_db - stored)) < 0.01, log.source