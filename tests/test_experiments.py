"""Experiments: sine fit, Bode protocol, bandwidth, step metrics, classification, gain search."""

import math
import warnings

import numpy as np
import pytest
import scipy.optimize

from handson_lab.controllers import PD, PI, lab_force_cascade, lab_velocity_pi
from handson_lab.device import DEVICE
from handson_lab.experiments import (
    GainSearch, continuous_force, gain_search, pd_chatter_gain, sine_sweep, speed_test, step_test,
)
from handson_lab.measure import (
    LAB_FREQUENCIES, bode_gains, classify_run, fit_sine, measured_bandwidth, response_metrics,
)
from handson_lab.models import no_load_speed
from handson_lab.robot import Detached, Free, Robot


def varpro_amplitude(t, y, f_hint):
    """Independent least-squares sine fit: variable projection over the frequency.

    For each frequency the best amplitude and phase are linear; the frequency minimizing the
    residual is found by a dense scan then Brent's method. No Levenberg-Marquardt involved.
    """
    def resid(w):
        X = np.column_stack([np.sin(w * t), np.cos(w * t)])
        c, *_ = np.linalg.lstsq(X, y, rcond=None)
        return float(np.sum((X @ c - y) ** 2)), c

    w0 = 2 * math.pi * f_hint
    grid = np.linspace(0.8 * w0, 1.2 * w0, 801)
    k = int(np.argmin([resid(w)[0] for w in grid]))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    w = scipy.optimize.minimize_scalar(lambda w: resid(w)[0], bounds=(lo, hi),
                                       method="bounded", options={"xatol": 1e-12}).x
    return math.hypot(*resid(w)[1]), w


# -- sine fit ---------------------------------------------------------------------------------
def test_fit_sine_recovers_a_known_sinusoid_with_free_frequency():
    rng = np.random.default_rng(0)
    t = 10.0 + 0.02 * np.arange(150)            # global time, as in the original logs
    y = 1.7 * np.sin(2 * np.pi * 3.02 * t + 0.4) + 0.01 * rng.normal(size=t.size)
    fit = fit_sine(t, y, frequency_hint=3.0)     # hint off by 0.7 %: the frequency is free
    assert fit.amplitude == pytest.approx(1.7, rel=2e-3)
    assert fit.frequency == pytest.approx(3.02, rel=1e-4)
    np.testing.assert_allclose(fit(t), 1.7 * np.sin(2 * np.pi * 3.02 * t + 0.4), atol=0.02)


def test_fit_sine_is_the_least_squares_optimum():
    # distorted, noisy, biased data: the fit must be the true LS minimum, which an
    # independent variable-projection search finds too
    rng = np.random.default_rng(1)
    t = 36.0 + 0.02 * np.arange(150)
    for f in (0.5, 4.5, 11.5):
        w = 2 * np.pi * f
        y = (0.8 * np.sin(w * t + 1.0) + 0.15 * np.sin(3 * w * t) + 0.05
             + 0.03 * rng.normal(size=t.size))
        a_ref, w_ref = varpro_amplitude(t, y, f)
        fit = fit_sine(t, y, frequency_hint=f)
        assert fit.amplitude == pytest.approx(a_ref, rel=1e-7)
        assert fit.omega == pytest.approx(w_ref, rel=1e-8)
        fft_start = fit_sine(t, y)               # MATLAB-like: start from the FFT peak
        assert fft_start.amplitude == pytest.approx(a_ref, rel=1e-7)


def test_the_batched_fits_equal_minpacks_levenberg_marquardt_one_trial_at_a_time():
    # bode_gains fits every trial at once; scipy's least_squares(method="lm") (MINPACK's lmder)
    # from the same start, one trial at a time and to its tightest tolerances, finds the same
    # minimum: the parameters to the valley's flatness, the cost to its rounding
    rng = np.random.default_rng(4)
    spt, freqs = 200, (0.5, 3.0, 7.5, 12.0)
    t_all = 0.02 * np.arange(spt * len(freqs))
    y_all = np.concatenate([
        -1.5 + 0.7 * np.sin(2 * np.pi * f * 1.01 * t + 0.3 * i) + 0.1 * np.sin(6 * np.pi * f * t)
        + 0.05 * rng.normal(size=spt)
        for i, (f, t) in enumerate(zip(freqs, t_all.reshape(len(freqs), spt)))])
    for with_offset in (False, True):
        _, fits = bode_gains(t_all, y_all, 1.0, -1.5, n_trials=len(freqs), frequencies=freqs,
                             with_offset=with_offset)
        for i, (f, fit) in enumerate(zip(freqs, fits)):
            t = t_all[i * spt + 50:(i + 1) * spt]
            y = y_all[i * spt + 50:(i + 1) * spt] + 1.5
            tc = t - t.mean()
            X = np.column_stack([np.sin(2 * np.pi * f * tc), np.cos(2 * np.pi * f * tc)]
                                + ([np.ones_like(tc)] if with_offset else []))
            c, *_ = np.linalg.lstsq(X, y, rcond=None)
            start = [np.hypot(c[0], c[1]), 2 * np.pi * f, np.arctan2(c[1], c[0])] + \
                ([c[2]] if with_offset else [])

            def resid(p):
                return p[0] * np.sin(p[1] * tc + p[2]) - y + (p[3] if with_offset else 0.0)

            sol = scipy.optimize.least_squares(resid, start, method="lm", xtol=1e-15,
                                               ftol=1e-15, gtol=1e-15, max_nfev=5000)
            assert abs(sol.x[0]) == pytest.approx(fit.amplitude, rel=1e-8)
            assert abs(sol.x[1]) == pytest.approx(fit.omega, rel=1e-8)
            assert np.sqrt(np.mean(sol.fun ** 2)) == pytest.approx(fit.rms_residual, rel=1e-9)
            if with_offset:
                assert sol.x[3] == pytest.approx(fit.offset, abs=1e-8)


def test_fit_without_offset_differs_from_fit_with_offset():
    t = 1.0 + 0.02 * np.arange(150)           # 1.5 cycles at 0.5 Hz: the offset leaks in
    y = np.sin(2 * np.pi * 0.5 * t) + 0.5
    assert fit_sine(t, y, with_offset=True).amplitude == pytest.approx(1.0, rel=1e-6)
    assert abs(fit_sine(t, y).amplitude - 1.0) > 0.05   # the original's fit has no offset


def test_bode_gains_uses_samples_50_to_199_of_each_trial_and_subtracts_the_bias():
    n, spt = 3, 200
    t_all = 0.02 * np.arange(n * spt + 1)        # the original preallocates one extra sample
    y_all = np.zeros(n * spt + 1)
    amps = [0.9, 0.6, 0.3]
    for i, (f, a) in enumerate(zip((0.5, 1.0, 1.5), amps)):
        tt = t_all[i * spt:(i + 1) * spt]
        y = -3.0 + a * 2.0 * np.sin(2 * np.pi * f * tt)
        y[:50] = 1e3                              # garbage in the discarded first second
        y_all[i * spt:(i + 1) * spt] = y
    gains, fits = bode_gains(t_all, y_all, 2.0, -3.0, n_trials=n)
    np.testing.assert_allclose(gains, amps, rtol=1e-8)
    with pytest.raises(ValueError, match="need"):
        bode_gains(t_all[:500], y_all[:500], 2.0, -3.0, n_trials=n)


# -- bandwidth --------------------------------------------------------------------------------
def test_bandwidth_interpolates_the_minus_3_db_crossing():
    f = np.array([1.0, 2.0, 4.0, 8.0])
    g = 10 ** (np.array([0.0, -1.0, -2.0, -4.0]) / 20)
    bw = measured_bandwidth(f, g, level_db=-3.0)
    assert bw.found
    assert bw.hz == pytest.approx(4.0 * 2 ** 0.5, rel=1e-9)   # half-way in log f
    assert measured_bandwidth(f, g).hz > bw.hz  # the default is half power, -3.01 dB
    assert not measured_bandwidth(f, np.ones(4)).found
    assert math.isinf(measured_bandwidth(f, np.ones(4)).hz)
    assert measured_bandwidth(f, g * 2, reference="first", level_db=-3.0).hz == pytest.approx(bw.hz)
    # the original plots' 20*ln axis reaches "-3" much earlier (gain 0.861)
    assert measured_bandwidth(f, g, scale="matlab_ln").hz < bw.hz
    with pytest.raises(ValueError, match="gains"):
        measured_bandwidth(f, -g)
    with pytest.raises(ValueError, match="scale"):
        measured_bandwidth(f, g, scale="dB")


# -- step metrics -----------------------------------------------------------------------------
def test_step_metrics_on_a_second_order_response():
    zeta, wn = 0.5, 20.0
    t = np.linspace(0, 2, 20001)
    wd = wn * math.sqrt(1 - zeta ** 2)
    y = 2.0 * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2)
                                            * np.sin(wd * t)))
    m = response_metrics(t, y, 2.0, initial=0.0)
    assert m.overshoot == pytest.approx(100 * math.exp(-zeta * math.pi
                                                               / math.sqrt(1 - zeta ** 2)),
                                                rel=1e-3)
    assert m.settling_time == pytest.approx(0.4, rel=0.15)   # ~4/(zeta*wn) for 2 %
    assert abs(m.steady_state_error) < 1e-6
    m2 = response_metrics(t, 0.9 * y, 2.0, initial=0.0)
    assert m2.steady_state_error == pytest.approx(0.2, rel=1e-3)
    assert math.isinf(m2.settling_time)


def test_step_test_prelab_pd_is_stable_and_overdamped():
    res = step_test(Robot(environment=Free()), PD(0.5, 1.3e-3), 2 * math.pi, duration=1.0)
    m, v = res.metrics[0], res.verdicts[0]
    assert v.status == "stable"
    assert m.overshoot < 5.0
    # friction leaves a small dead band: a few encoder counts at 0.5 V/rad
    assert abs(m.steady_state_error) < 10 * 2 * math.pi / 64
    assert res.y.shape == (1, 10000)


# -- classification ---------------------------------------------------------------------------
def test_classify_criterion_on_synthetic_commands():
    t = np.arange(5000) * 1e-4
    calm = 2.0 + 0.01 * np.sin(2 * np.pi * 3 * t)
    assert classify_run(t, calm).status == "stable"
    buzz = calm + np.where(t > 0.3, 1.5 * np.sign(np.sin(2 * np.pi * 800 * t)), 0.0)
    v = classify_run(t, buzz)
    assert v.status == "chattering"
    assert v.time == pytest.approx(0.3, abs=0.006)
    rails = 40 * np.sign(np.sin(2 * np.pi * 300 * t))
    assert classify_run(t, rails).status == "saturated"
    assert classify_run(t, calm, diverged_at=0.12).status == "diverged"
    just_below = calm + 0.9 * np.sign(np.sin(2 * np.pi * 800 * t))
    assert classify_run(t, just_below).status == "stable"          # 0.9 V RMS < 1 V
    with pytest.raises(ValueError, match="window"):
        classify_run(t[:100], calm[:100])


# -- gain search ------------------------------------------------------------------------------
def test_gain_limit_for_pd_position_brackets_the_instability():
    r = Robot(environment=Free())
    gl = gain_search(r, lambda k: PD(k, 2.6e-3 * k), np.geomspace(0.5, 300, 12),
                    reference=2 * math.pi, duration=0.5, refine=4)
    assert 20 < gl.limit < 300
    assert gl.last_stable < gl.limit
    statuses = gl.statuses
    first_bad = statuses.index(next(s for s in statuses if s != "stable"))
    assert all(s == "stable" for s in statuses[:first_bad])
    assert gl.gains[first_bad] == gl.limit
    # check the verdicts against a direct run at the two gains
    res = step_test(r, PD(np.array([gl.last_stable, gl.limit]),
                          2.6e-3 * np.array([gl.last_stable, gl.limit])), 2 * math.pi,
                    duration=0.5)
    assert [v.unstable for v in res.verdicts] == [False, True]


def test_force_chatter_gain_scales_inversely_with_flexure_stiffness():
    gains = np.geomspace(0.5, 5000, 30)
    lim = {}
    for kf in (5.0, 0.5):
        gl = gain_search(Robot().replace(kf=kf), lambda k: PI(k, 10 * k, "force"), gains,
                        reference=1.0, duration=0.4)
        lim[kf] = gl.limit
    ratio = lim[0.5] / lim[5.0]
    assert 5.0 < ratio < 20.0                 # the handout: limit ~ 1/stiffness


# -- sweeps -----------------------------------------------------------------------------------
def test_sweep_layout_and_fits():
    sw = sine_sweep(Robot(), lab_force_cascade(), 1.0, -1.5, frequencies=[1.0, 3.0, 6.0])
    assert sw.t_all.shape == sw.y_all.shape == (600,)
    np.testing.assert_allclose(np.diff(sw.t_all), 0.02)
    assert [f.frequency for f in sw.fits] == pytest.approx([1.0, 3.0, 6.0], rel=0.01)
    assert np.all((sw.gains > 0.7) & (sw.gains < 1.3))
    assert not sw.unstable
    assert np.all(sw.saturated_fraction == 0.0)
    # the log goes through the same analysis
    g2, _ = bode_gains(sw.t_all, sw.y_all, 1.0, -1.5, n_trials=3, frequencies=[1, 3, 6])
    np.testing.assert_allclose(g2, sw.gains, rtol=1e-12)


def test_batch_sweep_matches_the_original_sequential_timing():
    r = Robot()
    f = [2.0, 7.0, 11.0]
    batch = sine_sweep(r, lab_force_cascade(), 4.0, -6.0, frequencies=f)
    seq = sine_sweep(r, lab_force_cascade(), 4.0, -6.0, frequencies=f, mode="sequential")
    np.testing.assert_allclose(batch.gains_db, seq.gains_db, atol=0.2)


def test_lab_protocol_defaults():
    assert LAB_FREQUENCIES == tuple(0.5 * k for k in range(1, 25))


def test_unstable_controller_in_a_sweep_reports_when_it_diverged():
    r = Robot(environment=Detached()).replace(voltage_saturation=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sw = sine_sweep(r, PI(2000.0, 0.0, "velocity"), 5.0, frequencies=[1.0, 2.0],
                        signal="velocity_meas")
    assert sw.unstable
    assert np.all(sw.diverged_at < 4.0)
    assert np.all(np.isfinite(sw.gains))


def test_sweep_rejects_bad_arguments():
    with pytest.raises(ValueError, match="amplitude"):
        sine_sweep(Robot(), lab_force_cascade(), 0.0)
    with pytest.raises(ValueError, match="mode"):
        sine_sweep(Robot(), lab_force_cascade(), 1.0, mode="parallel")
    with pytest.raises(ValueError, match="log_period"):
        sine_sweep(Robot(), lab_force_cascade(), 1.0, log_period=0.00015)
    with pytest.raises(ValueError, match="fit_start"):
        sine_sweep(Robot(), lab_force_cascade(), 1.0, fit_start=150, fit_stop=100)


# -- speed and force ratings ------------------------------------------------------------------
def test_speed_test_matches_the_motor_equations():
    s = speed_test(Robot())
    assert s.rad_s == pytest.approx(no_load_speed(DEVICE), rel=0.005)
    loaded = speed_test(Robot(), load_force=15.0)
    load = 15.0 * DEVICE.Lh / (DEVICE.rg * DEVICE.rc)
    assert loaded.rad_s == pytest.approx(no_load_speed(DEVICE, load_torque=load), rel=0.005)


def test_continuous_force_is_the_held_force_at_the_rated_current():
    c = continuous_force(Robot())
    expect = DEVICE.Km * DEVICE.i_cont * DEVICE.rg * DEVICE.rc / DEVICE.Lh
    assert c.force == pytest.approx(expect, rel=0.03)
    assert np.all(np.diff(c.currents) > 0)


def test_velocity_loop_tracks_at_low_frequency():
    sw = sine_sweep(Robot(environment=Detached()), lab_velocity_pi(), 5.0,
                    frequencies=[0.5, 2.0], signal="velocity_meas")
    # P-dominated above 1 Hz: Kp = 8 V/(rad/s) leaves ~13 % tracking error
    assert 0.8 < sw.gains[1] < 0.95
    assert sw.gains[0] > sw.gains[1]


def test_pd_chatter_gain_is_the_gain_search_with_the_labs_protocol():
    r = Robot(environment=Free())
    kd = 4.6e-3
    found = pd_chatter_gain(r, kd)
    # the lab's verdict written out: the motor angle, three windows of 0.1 s, the default's rate
    # of dying away (half in the 1 s its three 0.5 s windows span) over the 0.2 s these span
    by_hand = gain_search(r, lambda k: PD(k, kd), np.geomspace(10.0, 3000.0, 21),
                          reference=2 * math.pi, duration=0.4, refine=5,
                          criterion="oscillation", signals=("theta_a",), window=0.1,
                          decay=0.5 ** (0.2 / 1.0))
    assert found.limit == by_hand.limit and found.last_stable == by_hand.last_stable
    assert found.ties(by_hand) and by_hand.ties(found)
    # a bracket wholly above it does not tie with it
    above = GainSearch(found.gains, found.verdicts, 4 * found.limit, 2 * found.limit)
    assert not found.ties(above) and not above.ties(found)
    with pytest.raises(ValueError, match="widen kp_grid"):
        pd_chatter_gain(r, kd, kp_grid=[found.limit * 2, found.limit * 4])


def test_step_result_plots_its_trace():
    res = step_test(Robot(environment=Free()), PD([3.0, 300.0], [4.6e-3, 1e-3]), 2 * math.pi,
                    duration=0.2)
    fig = res.plot("a step", trial=1)
    assert len(fig.axes) == 2
    assert any(res.verdicts[1].status in t.get_text() for ax in fig.axes for t in ax.texts)


# -- Module 1's protocol: the tuning rule, the oscillation verdict, the sweeps ------------------
def test_fastest_settling_is_the_tuning_rule_read_by_hand():
    from handson_lab.experiments.step import LAB_PD_VERDICT

    r = Robot(environment=Free())
    kp, kd = np.array([1.0, 3.0, 30.0, 300.0]), np.array([1e-3, 4.6e-3, 1e-3, 1e-3])
    res = step_test(r, PD(kp, kd), 2 * math.pi, duration=0.4, **LAB_PD_VERDICT)
    count = r.encoder_step
    # by hand: each trial's encoder trace, its peak and when it last left the settling band
    y, t = res.y, res.t
    band = np.maximum(0.02 * 2 * math.pi, 1.5 * count)
    passing = []
    for k in range(kp.size):
        outside = np.flatnonzero(np.abs(y[k] - 2 * math.pi) > band)
        settles = t[outside[-1] + 1] if outside.size and outside[-1] + 1 < t.size else (
            math.inf if outside.size else 0.0)
        if (y[k].max() - 2 * math.pi <= count and math.isfinite(settles)
                and not res.verdicts[k].unstable):
            passing.append((settles, k))
    assert passing
    assert res.fastest_settling(count) == min(passing)[1]
    with pytest.raises(ValueError, match="overshoot"):
        res.fastest_settling(-1.0)
    with pytest.raises(ValueError, match="no trial"):
        step_test(r, PD(300.0, 1e-5), 2 * math.pi, duration=0.4,
                  **LAB_PD_VERDICT).fastest_settling(count)


def test_pd_chatter_gain_brackets_the_linear_sampled_data_limit():
    # the linear robot (every nonlinearity off) against python-control's z-plane model of the
    # same loop: the plant with a zero-order hold, the one-sample delay, the filtered difference
    import control

    from handson_lab import analysis, models
    from handson_lab.robot import Nonidealities

    kd = 1.36e-3
    r = Robot(environment=Free(), nonideal=Nonidealities.linear())
    ts = r.sample_time
    z = control.tf([1, 0], [1], ts)
    a, b = r.velocity_filter()
    plant = control.c2d(models.sea_plant_ss(r.params, Free())[0, 0], ts, "zoh")
    speed = b / (z - a) * (z - 1) / (ts * z)
    predicted = analysis.critical_gain(control.feedback(plant / z, kd * speed)).gain
    found = pd_chatter_gain(r, kd)
    assert found.last_stable / 1.02 <= predicted <= 1.02 * found.limit
    assert found.verdicts[list(found.gains).index(found.limit)].status == "oscillating"
    # the ripple criterion, asked for by name, is the search of earlier editions
    ripple = pd_chatter_gain(r, kd, criterion="ripple")
    assert all(v.status in ("stable", "chattering", "saturated", "diverged")
               for v in ripple.verdicts)
    with pytest.raises(ValueError, match="criterion"):
        pd_chatter_gain(r, kd, criterion="loud")


def test_a_buzz_below_two_counts_is_no_oscillation_but_the_ripple_test_sees_it():
    # with the delay off, past its linear limit the loop limit-cycles against the supply at a
    # frequency where the motor swings by less than two encoder counts
    from handson_lab.device import IDENTIFIED_DEVICE
    from handson_lab.experiments.step import LAB_PD_VERDICT

    r = Robot(IDENTIFIED_DEVICE, Free()).replace(computation_delay=False)
    found = pd_chatter_gain(r, 1.36e-3)
    assert math.isinf(found.limit) and found.last_stable == found.gains[-1]
    res = step_test(r, PD(found.gains[-1], 1.36e-3), 2 * math.pi, duration=0.4)
    assert res.verdicts[0].status == "saturated"
    osc = step_test(r, PD(found.gains[-1], 1.36e-3), 2 * math.pi, duration=0.4,
                    **LAB_PD_VERDICT).verdicts[0]
    assert osc.status == "stable" and osc.frequency > 100
    assert 0.5 * osc.threshold < osc.amplitude < osc.threshold


def test_module1_bandwidths_checks_its_gains():
    from handson_lab.experiments import module1_bandwidths

    for bad in ((1.0,), (1.0, -2e-3), (1.0, math.nan), "fast"):
        with pytest.raises(ValueError, match="gains|Kp|Kd"):
            module1_bandwidths(gains=bad, velocity=False)
    with pytest.raises(ValueError, match="robot"):
        module1_bandwidths(robot="the real one", gains=(1.0, 1e-3))
