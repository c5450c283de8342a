"""The force-loop chatter search that Modules 2 and 3 share (handson_lab.experiments)."""

import math

import control
import numpy as np
import pytest

from handson_lab import analysis, plots
from handson_lab.experiments import (
    force_chatter_gain, force_loop_critical_gain, noise_chatter_gain, ripple_scan)
from handson_lab.measure import classify_run, voltage_ripple
from handson_lab.controllers import PI
from handson_lab.robot import Clamped, Free, Nonidealities, Robot, simulate

# The loop's linear physics (drive-train mode, inductance, computation delay) with the nonlinear
# non-idealities (saturation, quantization, noise, friction) switched off.
LINEAR = Nonidealities.linear()
GRID = np.geomspace(2.0, 5000.0, 25)


# -- the ripple number behind the chatter verdict ---------------------------------------------
def test_voltage_ripple_is_the_number_classify_judges():
    t = np.arange(4000) * 1e-4
    calm = 2.0 + 0.01 * np.sin(2 * np.pi * 3 * t)
    buzz = calm + 1.5 * np.sign(np.sin(2 * np.pi * 800 * t))
    just_below = calm + 0.9 * np.sign(np.sin(2 * np.pi * 800 * t))
    levels = voltage_ripple(t, np.vstack([calm, buzz, just_below]))
    assert levels.shape == (3,)
    assert levels[0] < 1e-3
    assert levels[1] == pytest.approx(1.5, rel=0.02)
    assert levels[2] == pytest.approx(0.9, rel=0.02)
    for v, level in zip((calm, buzz, just_below), levels):
        assert (classify_run(t, v).status == "chattering") == (level > 1.0)
        assert voltage_ripple(t, v) == pytest.approx(level)
    with pytest.raises(ValueError, match="shaped"):
        voltage_ripple(t, calm[:-1])


# -- the linear sampled-data prediction -------------------------------------------------------
def test_force_loop_critical_gain_is_where_the_linear_robot_turns_unstable():
    r = Robot(nonideal=LINEAR)
    lim = force_loop_critical_gain(r)
    assert 100 < lim.gain < 5000 and 0 < lim.omega < math.pi / r.sample_time
    # a direct run of the linear robot just below and just above: the ringing decays or grows
    g = lim.gain * np.array([0.97, 1.03])
    tr = simulate(r, PI(g, 10 * g, "force"), 1.0, 0.6)
    early = voltage_ripple(tr.t[:3000], tr.voltage[:, :3000])
    late = voltage_ripple(tr.t, tr.voltage)
    assert late[0] < 0.5 * early[0], "just below the limit the loop must settle"
    assert tr.diverged[1] or late[1] > 2 * early[1], "just above it the oscillation must grow"


def test_force_loop_critical_gain_tends_to_the_continuous_limit_as_sampling_gets_fast():
    r = Robot(nonideal=LINEAR.replace(computation_delay=False), ts=1e-6)
    pl, p = r.plant, r.params
    G = control.ss(pl.A, pl.B[:, :1], (p.kf / p.Lh) * pl.c_deflection[None, :], 0.0)
    cont = analysis.critical_gain(control.tf(G))
    lim = force_loop_critical_gain(r, ki_ratio=0.0)
    assert lim.gain == pytest.approx(cont.gain, rel=0.02)
    assert lim.omega == pytest.approx(cont.omega, rel=0.02)
    # the device's own sampling (10 kHz and a one-sample delay) costs gain
    assert force_loop_critical_gain(Robot(nonideal=LINEAR), ki_ratio=0.0).gain < 0.8 * cont.gain


def test_force_limit_times_stiffness_is_a_position_limit():
    base = Robot(nonideal=LINEAR)
    products = []
    for kf in (5.0, 2.2, 0.5):
        r = base.replace(kf=kf)
        force = force_loop_critical_gain(r).gain                      # V/N
        position = force_loop_critical_gain(r, measure="deflection").gain   # V/rad of pulley angle
        assert position == pytest.approx(force * kf / r.params.Lh, rel=1e-6)
        products.append(force * kf)
    assert max(products) / min(products) < 1.005     # limit ~ 1/kf: the sensor is the spring


def test_force_loop_critical_gain_rejects_what_it_cannot_predict():
    with pytest.raises(ValueError, match="clamped"):
        force_loop_critical_gain(Robot(environment=Free()))
    with pytest.raises(ValueError, match="measure"):
        force_loop_critical_gain(Robot(), measure="velocity")
    with pytest.raises(ValueError, match="ki_ratio"):
        force_loop_critical_gain(Robot(), ki_ratio=-1.0)


# -- the experiment ---------------------------------------------------------------------------
def test_chatter_search_on_the_linear_robot_approaches_the_prediction():
    r = Robot(nonideal=LINEAR)
    pred = force_loop_critical_gain(r).gain
    res = force_chatter_gain(r, GRID, duration=1.0)
    # a loop close to its limit rings for long; the criterion may call that chatter, so the
    # experiment can only come in at or below the prediction (up to the search's resolution)
    assert 0.9 * pred < res.gain <= pred * (1 + res.resolution)
    assert res.resolution < 0.04


def test_chatter_search_structure_and_units():
    r = Robot()
    res = force_chatter_gain(r, GRID, seeds=(0, 1, 2))
    assert res.per_seed.shape == (3,) and res.gain == np.median(res.per_seed)
    assert res.last_stable < res.gain
    k = list(res.gains).index(res.searches[0].limit)
    assert all(v.status == "stable" for v in res.verdicts[:k])
    assert res.verdicts[k].unstable
    assert res.torque_gain() == pytest.approx(res.gain * r.params.Km / (r.params.R *
                                                                        r.params.Lh))
    # far below the dynamic limit: the practical limit is the sensor's noise through kp
    assert res.gain < 0.2 * force_loop_critical_gain(r).gain
    assert res.gain == pytest.approx(noise_chatter_gain(r), rel=0.2)


def test_practical_chatter_gain_scales_inversely_with_the_pivot_stiffness():
    g = {kf: force_chatter_gain(Robot().replace(kf=kf), GRID).gain for kf in (5.0, 0.5)}
    assert g[0.5] / g[5.0] == pytest.approx(10.0, rel=0.25)


def test_position_loop_on_the_deflection_is_the_force_loop_rescaled():
    r = Robot()
    scale = r.params.kf / r.params.Lh                   # N of handle force per rad of deflection
    force = force_chatter_gain(r, GRID, ki_ratio=0.0)
    position = force_chatter_gain(r, GRID * scale, ki_ratio=0.0, measure="deflection",
                                  reference=1.0 / scale)
    assert position.gain == pytest.approx(force.gain * scale, rel=1e-6)


def test_chatter_search_says_when_the_grid_misses_the_limit():
    with pytest.raises(ValueError, match="upwards"):
        force_chatter_gain(Robot(), np.geomspace(1, 10, 4))
    with pytest.raises(ValueError, match="downwards"):
        force_chatter_gain(Robot(), np.geomspace(500, 5000, 4))
    with pytest.raises(ValueError, match="clamped"):
        force_chatter_gain(Robot(environment=Free()), GRID)
    with pytest.raises(ValueError, match="seeds"):
        force_chatter_gain(Robot(), GRID, seeds=())
    with pytest.raises(ValueError, match="torque_gain"):
        force_chatter_gain(Robot(), GRID * 80, measure="deflection",
                           reference=0.01).torque_gain()


def test_noise_chatter_gain_follows_the_reading_noise():
    r = Robot()
    p = r.params
    sigma = (p.kf / p.Lh) * math.sqrt(p.sigma_defl**2 + p.q_defl**2 / 12)
    assert noise_chatter_gain(r) == pytest.approx(1.0 / sigma)
    assert noise_chatter_gain(r.replace(kf=0.5)) == pytest.approx(10 * noise_chatter_gain(r))
    assert noise_chatter_gain(r, chatter_rms=2.0) == pytest.approx(2 * noise_chatter_gain(r))
    assert noise_chatter_gain(r.replace(sensor_noise=False, force_quantization=False)) \
        == math.inf
    assert isinstance(Robot().environment, Clamped)


def test_ripple_scan_agrees_with_the_chatter_search():
    r = Robot()
    res = force_chatter_gain(r, GRID)
    scan = ripple_scan(r, GRID)        # the search's first batch: same gains, same noise
    first = {g: v.status for g, v in zip(res.gains, res.verdicts) if g in set(GRID)}
    assert scan.statuses == [first[g] for g in scan.gains]
    statuses = np.array(scan.statuses)
    assert np.all(scan.ripple[statuses == "stable"] <= 1.0)
    assert np.all(scan.ripple[statuses == "chattering"] > 1.0)
    assert np.all(np.isnan(scan.ripple[statuses == "diverged"]))
    # far below the dynamic limit the ripple is the reading's noise through kp
    low = scan.gains < 0.5 * res.gain
    assert low.sum() >= 5
    np.testing.assert_allclose(scan.ripple[low] * noise_chatter_gain(r) / scan.gains[low], 1.0,
                               rtol=0.2)


def test_repeats_can_spread_the_set_point_over_the_sensor_steps():
    r = Robot()
    step = r.params.kf * r.params.q_defl / r.params.Lh          # N per Hall-sensor step
    refs = 1.0 + step * np.arange(3) / 3
    res = force_chatter_gain(r, GRID, reference=refs, seeds=(0, 1, 2))
    assert res.references == tuple(refs)
    one = [force_chatter_gain(r, GRID, reference=x, seeds=(s,)).gain
           for s, x in zip((0, 1, 2), refs)]
    np.testing.assert_allclose(res.per_seed, one)
    with pytest.raises(ValueError, match="one per seed"):
        force_chatter_gain(r, GRID, reference=refs, seeds=(0, 1))
    with pytest.raises(ValueError, match="nonzero"):
        force_chatter_gain(r, GRID, reference=0.0)


def test_lab_chatter_protocol_is_shared_and_staggered():
    from handson_lab import experiments as ex
    from handson_lab.controllers import LAB_FORCE_GAINS
    from handson_lab.presets import preset
    from handson_lab.robot.chain import HALL_COUNT

    plain = Robot(environment=Clamped())
    p = plain.params
    pts = ex.staggered_set_points(plain, 2.0, repeats=4)
    np.testing.assert_allclose(np.diff(pts), p.kf * p.q_defl / p.Lh / 4)
    assert pts[0] == 2.0
    with pytest.raises(ValueError, match="repeats"):
        ex.staggered_set_points(plain, repeats=0)
    assert ex.LAB_FORCE_KI_RATIO == LAB_FORCE_GAINS["ki"] / LAB_FORCE_GAINS["kp"]
    # as built the sensor's step is one Hall count (original-lab.md: 85/4096 N)
    built = preset("module2_force", kp=1.0, ki=1.0).robot()
    np.testing.assert_allclose(np.diff(ex.staggered_set_points(built, repeats=3)),
                               HALL_COUNT / 3)
    # the lab's protocol: the oscillation verdict on trials of oscillation_duration, the lab's
    # PI ratio, one repeat per set-point; the ripple protocol on request
    grid = np.geomspace(12.0, 40.0, 4)
    got = ex.lab_force_chatter_gain(built, pts[:2], kp_grid=grid, refine=2)
    ref = ex.force_chatter_gain(built, grid, ex.LAB_FORCE_KI_RATIO, reference=pts[:2],
                                seeds=range(2), refine=2, criterion="oscillation",
                                duration=ex.oscillation_duration(built))
    assert got.gain == ref.gain and list(got.per_seed) == list(ref.per_seed)
    assert all(v.status in ("stable", "oscillating") for v in got.verdicts)
    grid = np.geomspace(10, 200, 8)
    old = ex.lab_force_chatter_gain(plain, pts[:2], kp_grid=grid, refine=2, criterion="ripple",
                                    duration=ex.LAB_CHATTER_DURATION)
    ref = ex.force_chatter_gain(plain, grid, ex.LAB_FORCE_KI_RATIO, reference=pts[:2],
                                seeds=range(2), refine=2)
    assert old.gain == ref.gain and list(old.per_seed) == list(ref.per_seed)


def test_oscillation_repeats_run_side_by_side_each_at_its_set_point():
    """The oscillation search runs its repeats in one batch per stage; with the sensor's noise
    off, each repeat's verdicts are those of its own set-point run alone (simulated directly,
    logged at the 1 kHz of the chain's hold)."""
    from handson_lab.experiments import oscillation_duration, oscillation_verdicts
    from handson_lab.presets import preset

    robot = preset("module2_force", kp=1.0, ki=1.0).robot().replace(sensor_noise=False)
    crit = force_loop_critical_gain(robot, 10.0)
    grid = crit.gain * np.array([0.5, 0.9, 1.2, 2.0])
    refs = (1.0, 2.5)
    dur = oscillation_duration(robot)
    res = force_chatter_gain(robot, grid, 10.0, reference=refs, seeds=(0, 1), duration=dur,
                             refine=3, criterion="oscillation")
    assert res.references == refs and len(res.searches) == 2
    for ref, search in zip(refs, res.searches):
        tr = simulate(robot, PI(search.gains, 10.0 * search.gains, "force"), ref, dur,
                      log_every=10)
        alone = oscillation_verdicts(robot, tr)
        assert [v.status for v in search.verdicts] == [v.status for v in alone]
        np.testing.assert_allclose([v.amplitude for v in search.verdicts],
                                   [v.amplitude for v in alone], rtol=1e-9)
        assert search.gains.size == grid.size + 3       # the ladder and its refinement
    # the limit lies in every repeat's bracket (the linear prediction, filter and hold in it)
    assert all(s.last_stable <= crit.gain * (1 + res.resolution) and
               s.limit >= crit.gain / (1 + res.resolution) for s in res.searches)


def test_noise_estimate_with_the_chain_counts_hall_counts_and_the_filter():
    """As built, the reading's step is a Hall count and the force filter b/(z - a) keeps
    b/sqrt(1 - a^2) of white noise's RMS: the hand formula, and the filter's factor checked on
    white noise through scipy.signal.lfilter."""
    import scipy.signal

    from handson_lab.presets import preset
    from handson_lab.robot import SignalChain
    from handson_lab.robot.chain import HALL_COUNT

    built = preset("module2_force", kp=1.0, ki=1.0).robot()
    p = built.params
    q = HALL_COUNT * p.Lh / p.kf                          # rad of deflection per count
    sigma = (p.kf / p.Lh) * math.sqrt(p.sigma_defl ** 2 + q ** 2 / 12)
    a, b = p.filter_pole, p.filter_gain
    white = np.random.default_rng(0).normal(size=400_000)
    factor = np.std(scipy.signal.lfilter([b], [1.0, -a], white)[10_000:])
    assert factor == pytest.approx(b / math.sqrt(1 - a * a), rel=0.02)
    assert noise_chatter_gain(built) == pytest.approx(1.0 / (sigma * b / math.sqrt(1 - a * a)))
    unfiltered = built.replace(chain=built.chain.replace(force_filter=False))
    assert noise_chatter_gain(unfiltered) == pytest.approx(1.0 / sigma)
    # without the chain the step is the robot's own (q_defl), as before
    plain = built.replace(chain=SignalChain())
    assert noise_chatter_gain(plain) == pytest.approx(
        1.0 / ((p.kf / p.Lh) * math.sqrt(p.sigma_defl ** 2 + p.q_defl ** 2 / 12)))


def test_ripple_plot_draws_each_scan_and_the_criterion():
    r = Robot()
    gains = np.geomspace(2.0, 3000.0, 12)
    scans = {"full robot": ripple_scan(r, gains), "linear robot": ripple_scan(
        r.replace(nonideal=Nonidealities.linear()), gains)}
    np.testing.assert_allclose(scans["full robot"].deflection_gains, gains * r.params.kf /
                               r.params.Lh)
    fig = plots.ripple_plot(scans, marks=[(100.0, "a mark", "linear robot")],
                            noise_gain=noise_chatter_gain(r), deflection_axis=True)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "full robot: voltage ripple" in labels and "linear robot: voltage ripple" in labels
    assert any(lab.startswith("chatter criterion") for lab in labels) and "a mark" in labels
    assert len(fig.axes) == 2
    one = scans["full robot"].plot()
    assert len(one.axes) == 1
