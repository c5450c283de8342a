import math

import control
import numpy as np
import pytest
from matplotlib.figure import Figure

from handson_lab import analysis, plots


def _texts(fig):
    out = [t.get_text() for ax in fig.axes for t in ax.texts]
    for ax in fig.axes:
        leg = ax.get_legend()
        if leg:
            out += [t.get_text() for t in leg.get_texts()]
    return out


def test_bode_marks_bandwidth_at_the_minus_3_db_crossing():
    G = control.tf([100.0], [1, 20, 100])  # critically damped, wn = 10
    fig = plots.bode_plot(G, "G")
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    w_b = analysis.bandwidth(G)
    dots = [l for l in ax.lines if l.get_marker() == "o"]
    assert len(dots) == 1
    x, y = dots[0].get_xdata()[0], dots[0].get_ydata()[0]
    assert x == pytest.approx(w_b) and y == pytest.approx(-3.0103, abs=1e-3)
    # the marker is on the curve: |G(j w_b)| in dB is the marked level
    assert 20 * math.log10(abs(analysis.response(G, [x])[0])) == pytest.approx(y, abs=1e-6)
    assert ax.get_xscale() == "log"
    assert "rad/s" in fig.axes[-1].get_xlabel() or "rad/s" in fig.axes[1].get_xlabel()


def test_bode_several_systems_one_axes_and_unstable_label():
    fig = plots.bode_plot([control.tf([1], [1, 1]), control.tf([1], [1, -1])], ["a", "b"])
    labels = _texts(fig)
    assert "a" in labels and "b (unstable)" in labels
    assert len([l for l in fig.axes[0].lines if l.get_marker() == "o"]) == 1


def test_gain_plot_log_axes_and_marker():
    f = np.logspace(0, 3, 30)
    g = 1 / np.sqrt(1 + (f / 50) ** 2)
    fig = plots.gain_plot(f, g, "data")
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    dot = [l for l in ax.lines if l.get_marker() == "o" and len(l.get_xdata()) == 1][0]
    assert dot.get_xdata()[0] == pytest.approx(50, rel=0.02)


def test_step_plot_annotates_metrics():
    T = control.tf([16.0], [1, 4, 16])  # zeta = 0.5: 16.3 % overshoot
    fig = plots.step_plot(T, "T")
    (label,) = [t for t in _texts(fig) if t.startswith("T:")]
    assert "overshoot 16.3 %" in label and "rise" in label and "settling" in label
    assert fig.axes[0].get_xlabel() == "time (s)"


def test_step_plot_says_unstable_and_draws_no_diverging_curve():
    fig = plots.step_plot(control.tf([1], [1, -1]), "U")
    assert "unstable" in _texts(fig)
    assert all(len(l.get_xdata()) == 0 for l in fig.axes[0].lines)


def test_step_plot_integrating_system_without_final_value():
    fig = plots.step_plot(control.tf([1], [1, 1, 0]), "I", T=1.0)
    assert any("integrates" in t for t in _texts(fig))


def test_root_locus_marks_the_crossing_gain():
    G = control.tf([1], [1, 2, 3, 0])  # limit K = 6
    fig = plots.root_locus_plot(G, gain_unit="V/rad")
    texts = _texts(fig)
    assert any("K = 6 V/rad" in t for t in texts)
    marks = [l for l in fig.axes[0].lines if l.get_marker() == "s"][0]
    np.testing.assert_allclose(np.abs(marks.get_ydata()), math.sqrt(3), rtol=1e-6)


def test_root_locus_stable_for_every_gain():
    fig = plots.root_locus_plot(control.tf([1], [1, 3, 0]))
    assert any("stable for every gain" in t for t in _texts(fig))


def test_loop_view_updates_in_place_and_says_unstable():
    view = plots.LoopView()
    fig = view.update(control.tf([15.0], [1, 15]), "fast")
    assert "bandwidth 15 rad/s" in view.bode_title.get_text()
    assert view.bw_line.get_xdata()[0] == pytest.approx(15.0)
    fig2 = view.update(control.tf([1.0], [1, -1]), "bad")
    assert fig2 is fig and [t.get_text() for t in view.warn] == ["unstable", "unstable"]
    assert not view.step_line.get_visible()


def test_trace_view_shows_a_robot_step_and_says_when_it_chatters():
    from handson_lab.controllers import PD
    from handson_lab.experiments import step_test
    from handson_lab.robot import Free, Robot

    r = step_test(Robot(environment=Free()), PD([3.0, 300.0], [4.6e-3, 1e-3]), 2 * math.pi,
                  duration=0.2)
    view = plots.TraceView()
    view.update(r.trial(0), "good")
    assert "overshoot" in view.title_y.get_text() and view.warn.get_text() == ""
    np.testing.assert_array_equal(view.y_line.get_ydata(), r.y[0])
    view.update(r.trial(1), "too much gain")
    assert view.warn.get_text() == r.verdicts[1].status != "stable"
