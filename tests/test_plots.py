import io
import math
import re
from types import SimpleNamespace

import control
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import same_color
from matplotlib.figure import Figure
from PIL import Image

from handson_lab import analysis, measure, plots, style, views, widgets
from handson_lab.style import REF_COLOR


def _plain(text):
    return text.replace("\N{NO-BREAK SPACE}", " ")


def _texts(fig):
    out = [t.get_text() for ax in fig.axes for t in ax.texts]
    for ax in fig.axes:
        leg = ax.get_legend()
        if leg:
            out += [t.get_text() for t in leg.get_texts()]
    return [_plain(t) for t in out]


def _legend_texts(ax):
    leg = ax.get_legend()
    return [_plain(t.get_text()) for t in leg.get_texts()] if leg else []


def _figure_in(text, name):
    """The number after ``name`` in an annotation and its unit: "rise 4.40 ms" -> (4.40, "ms")."""
    m = re.search(name + r" ([0-9.]+) (µs|ms|s)\b", _plain(text))
    assert m, f"no {name} with a time unit in {text!r}"
    return float(m.group(1)), m.group(2)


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


def test_several_curves_stay_visible_where_they_coincide():
    G = control.tf([1], [1, 1])
    fig = plots.bode_plot([G, G], ["full", "reduced"])
    curves = [l for l in fig.axes[0].lines if l.get_label() in ("full", "reduced")]
    # the later curve is drawn thinner, on top of the earlier one
    assert curves[0].get_linewidth() > curves[1].get_linewidth()
    assert curves[0].get_zorder() < curves[1].get_zorder()


def test_gain_plot_in_db_where_the_minus_3_db_level_is_drawn():
    f = np.logspace(0, 3, 30)
    g = 2.0 / np.sqrt(1 + (f / 50) ** 2)
    fig = plots.gain_plot(f, g, "data", reference=2.0, gain_label="gain |ω/V| ((rad/s)/V)")
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and ax.get_yscale() == "linear"
    assert ax.get_ylabel() == "gain |ω/V| (dB re 1 (rad/s)/V)"
    curve = [l for l in ax.lines if l.get_label() == "data"][0]
    np.testing.assert_allclose(curve.get_ydata(), 20 * np.log10(g))
    dot = [l for l in ax.lines if l.get_marker() == "o" and len(l.get_xdata()) == 1][0]
    # the first-order corner: the exact -3.01 dB crossing of 1/sqrt(1 + (f/50)^2) is f = 50
    assert dot.get_xdata()[0] == pytest.approx(50, rel=0.02)
    assert dot.get_ydata()[0] == pytest.approx(20 * math.log10(2.0) - 3.0103, abs=1e-3)


def test_gain_plot_writes_the_bandwidths_in_the_legend_on_request():
    # two first-order lags, corners 20 and 50 Hz: their -3.01 dB points, not notes on the axes
    f = np.logspace(0, 3, 60)
    gains = [1 / np.sqrt(1 + (f / fc) ** 2) for fc in (20.0, 50.0)]
    ax = plots.gain_plot([f, f], gains, ["slow", "fast"], reference=1.0,
                         bandwidth_in_legend=True).axes[0]
    said = {l.get_label().split(", bandwidth ")[0]: float(l.get_label().split()[-2])
            for l in ax.lines if ", bandwidth " in l.get_label()}
    assert said == pytest.approx({"slow": 20.0, "fast": 50.0}, rel=0.01)
    assert not [t for t in ax.texts if t.get_text().startswith("bandwidth")]
    noted = plots.gain_plot([f, f], gains, ["slow", "fast"], reference=1.0).axes[0]
    assert [float(t.get_text().split()[1]) for t in noted.texts] == pytest.approx(
        [20.0, 50.0], rel=0.01)


def test_gain_plot_keeps_the_log_gain_axis_on_request():
    f = np.logspace(0, 3, 30)
    g = 1 / np.sqrt(1 + (f / 50) ** 2)
    fig = plots.gain_plot(f, g, "data", scale="log")
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    dot = [l for l in ax.lines if l.get_marker() == "o" and len(l.get_xdata()) == 1][0]
    assert dot.get_xdata()[0] == pytest.approx(50, rel=0.02)
    assert plots.gain_plot(f, g, mark_bandwidth=False).axes[0].get_yscale() == "log"
    with pytest.raises(ValueError, match="scale"):
        plots.gain_plot(f, g, scale="linear")


def test_step_plot_annotates_metrics():
    T = control.tf([16.0], [1, 4, 16])  # zeta = 0.5: 16.3 % overshoot
    fig = plots.step_plot(T, "T")
    (label,) = [t for t in _texts(fig) if t.startswith("T:")]
    assert "overshoot 16.3 %" in label and "rise" in label and "settling" in label
    assert fig.axes[0].get_xlabel() == "time (s)"


def test_step_plot_writes_times_in_the_unit_that_fits():
    fig = plots.step_plot(control.tf([1.0], [1.0, 1.0]), "slow")  # tau = 1 s
    (label,) = [t for t in _texts(fig) if t.startswith("slow:")]
    # 10-90 % rise of a first-order lag: tau ln 9 = 2.20 s; 2 % settling: tau ln 50 = 3.91 s
    # (read off 1500 samples, so within a sample)
    rise, unit = _figure_in(label, "rise")
    assert unit == "s" and rise == pytest.approx(math.log(9), rel=0.01)
    settling, unit = _figure_in(label, "settling")
    assert unit == "s" and settling == pytest.approx(math.log(50), rel=0.01)
    assert "e+" not in label


def test_step_plot_says_unstable_and_draws_no_diverging_curve():
    fig = plots.step_plot(control.tf([1], [1, -1]), "U")
    assert "unstable" in _texts(fig)
    assert all(len(l.get_xdata()) == 0 for l in fig.axes[0].lines)


def test_step_plot_integrating_system_without_final_value():
    fig = plots.step_plot(control.tf([1], [1, 1, 0]), "I", T=1.0)
    assert any("integrates" in t for t in _texts(fig))


def test_a_speed_step_settles_where_the_position_integrates():
    # Position of a motor: K / (s (tau s + 1)); its speed s * G has the same pole at the origin
    # in its coefficients, cancelled by the zero that s brings.
    K, tau = 30.0, 2e-3
    position = control.tf([K], [tau, 1, 0])
    speed = control.tf([1, 0], [1]) * position
    assert analysis.stability(speed) == "integrating"  # what the poles alone say
    fig_pos = plots.step_plot(position, "position", T=0.02)
    fig_speed = plots.step_plot(speed, "speed", T=0.02)
    assert any("integrates" in t for t in _texts(fig_pos))
    assert not any("integrates" in t for t in _texts(fig_speed))
    (label,) = [t for t in _texts(fig_speed) if t.startswith("speed:")]
    assert "overshoot 0.0 %" in label
    rise, unit = _figure_in(label, "rise")
    assert unit == "ms" and rise == pytest.approx(tau * math.log(9) * 1e3, rel=0.01)
    # the final value marked is the first-order model's K, and the curve reaches it
    ax = fig_speed.axes[0]
    (final,) = [l for l in ax.lines if l.get_linestyle() == "--"]
    assert final.get_ydata()[0] == pytest.approx(K)
    curve = [l for l in ax.lines if l.get_label().startswith("speed:")][0]
    t, y = curve.get_xdata(), curve.get_ydata()
    np.testing.assert_allclose(y, K * (1 - np.exp(-t / tau)), atol=1e-6 * K)


def test_a_sampled_speed_settles_too():
    ts = 1e-3
    z = control.tf([1, 0], [1], ts)
    position = control.tf([ts], [1, -1], ts) * control.tf([0.5], [1, -0.5], ts)
    speed = (z - 1) / (ts * z) * position
    assert analysis.stability(speed) == "integrating"
    settled = plots._origin_cancelled(speed)
    assert analysis.stability(settled) == "stable" and settled.dt == ts
    checks_w = np.logspace(-1, 3, 50)
    np.testing.assert_allclose(analysis.response(settled, checks_w),
                               analysis.response(speed, checks_w), rtol=1e-9)
    assert plots._origin_cancelled(position) is position


def test_root_locus_marks_the_crossing_gain_with_its_unit():
    G = control.tf([1], [1, 2, 3, 0])  # limit K = 6
    fig = plots.root_locus_plot(G, gain_unit="V/rad")
    texts = _texts(fig)
    assert any("K = 6 V/rad" in t for t in texts)
    assert any("stability limit K = 6 V/rad" in t for t in _legend_texts(fig.axes[0]))
    marks = [l for l in fig.axes[0].lines if l.get_marker() == "s"][0]
    np.testing.assert_allclose(np.abs(marks.get_ydata()), math.sqrt(3), rtol=1e-6)


def test_root_locus_says_when_no_unit_was_given():
    G = control.tf([1], [1, 2, 3, 0])
    for kwargs in ({}, {"gain_unit": None}, {"gain_unit": ""}):
        texts = _texts(plots.root_locus_plot(G, **kwargs))
        limit_labels = [t for t in texts if "= 6" in t]
        assert limit_labels and all("(unit not given)" in t for t in limit_labels)
    texts = _texts(plots.root_locus_plot(G, gain_unit="1", label="K_p"))
    assert any("$K_p$ = 6 (dimensionless)" in t for t in texts)


def test_root_locus_stable_for_every_gain():
    fig = plots.root_locus_plot(control.tf([1], [1, 3, 0]))
    assert any("stable for every gain" in t for t in _texts(fig))


def test_loop_view_updates_in_place_and_says_unstable():
    view = views.LoopView()
    fig = view.update(control.tf([15.0], [1, 15]), "fast")
    assert "bandwidth 15 rad/s" in view.bode_title.get_text()
    assert view.bw_line.get_xdata()[0] == pytest.approx(15.0)
    # the -3 dB line in dB, from the DC gain
    assert view.level_line.get_ydata()[0] == pytest.approx(-3.0103, abs=1e-4)
    rise, unit = _figure_in(view.step_title.get_text(), "rise")
    assert unit == "ms" and rise == pytest.approx(math.log(9) / 15 * 1e3, rel=0.01)
    fig2 = view.update(control.tf([1.0], [1, -1]), "bad")
    assert fig2 is fig and [t.get_text() for t in view.warn] == ["unstable", "unstable"]
    assert not view.step_line.get_visible()
    assert "pole at 1.00 rad/s" in _plain(view.step_title.get_text())


def test_loop_view_offers_the_gain_on_a_log_axis():
    view = views.LoopView(gain_scale="log")
    view.update(control.tf([30.0], [1, 15]), "x")  # DC gain 2
    assert view.ax_bode.get_yscale() == "log"
    assert view.level_line.get_ydata()[0] == pytest.approx(2 / math.sqrt(2))
    assert view.bw_line.get_xdata()[0] == pytest.approx(15.0)
    with pytest.raises(ValueError, match="gain_scale"):
        views.LoopView(gain_scale="linear")


def _robot_steps():
    from handson_lab.controllers import PD
    from handson_lab.experiments import step_test
    from handson_lab.robot import Free, Robot

    return step_test(Robot(environment=Free()), PD([3.0, 300.0], [4.6e-3, 1e-3]), 2 * math.pi,
                     duration=0.2)


def test_trace_view_shows_a_robot_step_and_says_when_it_chatters():
    r = _robot_steps()
    view = views.TraceView()
    view.update(r.trial(0), "good")
    assert "overshoot" in view.title_y.get_text() and view.warn.get_text() == ""
    np.testing.assert_array_equal(view.y_line.get_ydata(), r.y[0])
    view.update(r.trial(1), "too much gain")
    assert view.warn.get_text() == r.verdicts[1].status != "stable"
    assert "±24 V supply limit" in _legend_texts(view.ax_v)


def test_trace_view_redrawn_in_part_is_the_image_of_a_full_draw():
    r = _robot_steps()
    view = views.TraceView()
    for k in (0, 1, 0, 1):  # stable, chattering (its warning, other limits), and back
        view.update(r.trial(k), f"trial {k}")
        part = np.asarray(Image.open(io.BytesIO(view.png(72))).convert("RGBA"))
        full = np.asarray(Image.open(io.BytesIO(widgets.render_png(view.fig, 72)))
                          .convert("RGBA"))
        np.testing.assert_array_equal(part, full)


def test_a_long_trace_is_thinned_to_its_spans_extremes():
    rng = np.random.default_rng(1)
    t = np.arange(20_011) * 1e-4
    y = np.cumsum(rng.normal(size=t.size))
    tt, yy = views._envelope(t, y, columns=500)
    assert tt.size < 4 * 500 + 40 and np.all(np.diff(tt) > 0)
    assert tt[0] == t[0] and tt[-1] == t[-1]
    per = t.size // 500
    for k in range(500):  # each span's lowest and highest sample are kept
        span = slice(k * per, (k + 1) * per)
        inside = (tt >= t[span][0]) & (tt <= t[span][-1])
        assert yy[inside].min() == y[span].min() and yy[inside].max() == y[span].max()


# --- formatting --------------------------------------------------------------------------------

@pytest.mark.parametrize("seconds, text", [
    (3.44, "3.44 s"), (3440.0, "3440 s"), (0.00344, "3.44 ms"), (0.1466, "147 ms"),
    (2.5e-5, "25.0 µs"), (7e-10, "0.700 ns"), (0.9996, "1.00 s"), (0.0009996, "1.00 ms"),
    (0.0, "0 s"), (math.inf, "beyond the record"), (math.nan, "n/a")])
def test_format_time_chooses_the_unit(seconds, text):
    assert style.format_time(seconds).replace("\N{NO-BREAK SPACE}", " ") == text


@pytest.mark.parametrize("value, text", [
    (0.49, "0.490 V/rad"), (3000, "3000 V/rad"), (2999.9999, "3000 V/rad"),
    (1.34e-3, "0.00134 V/rad"), (9.9996e-4, "0.00100 V/rad"), (1e-5, "1.00×10⁻⁵ V/rad"),
    (123456, "1.23×10⁵ V/rad"), (-0.25, "−0.250 V/rad"), (0, "0 V/rad"),
    (math.inf, "∞ V/rad")])
def test_format_quantity_three_significant_figures(value, text):
    assert style.format_quantity(value, "V/rad").replace("\N{NO-BREAK SPACE}", " ") == text


def test_format_quantity_rejects_no_figures():
    with pytest.raises(ValueError, match="sig"):
        style.format_quantity(1.0, sig=0)


# --- every figure the library builds -----------------------------------------------------------

def _fake_step(target, scale=1.0):
    """A StepResult-like record (what TraceView reads) with a response of a given size."""
    t = np.linspace(0, 0.2, 400)
    y = target * (1 - np.exp(-t / 0.02))
    m = measure.response_metrics(t, y, target, initial=0.0)
    verdict = SimpleNamespace(unstable=False, status="stable", time=math.nan)
    return SimpleNamespace(t=t, y=y[None, :], target=target, metrics=[m], verdicts=[verdict],
                           trace=SimpleNamespace(command=(scale * np.exp(-t / 0.01))[None, :]))


def _all_figures():
    G3 = control.tf([2.65e8], [1, 23857.7, 8.686e6, 0])
    T = control.feedback(control.tf([1.3e-3, 0.49], [1]) * G3, 1)
    f = np.logspace(0, 2, 25)
    g = 200 / np.sqrt(1 + (f / 8) ** 2)
    figs = {
        "bode": plots.bode_plot(control.tf([100.0], [1.0, 1]), "one", title="t"),
        "bode_several": plots.bode_plot([T, control.tf([0.2 * 2.65e8], [1, 23857.7, 8.686e6,
                                                                       0.2 * 2.65e8]),
                                         control.tf([1], [1, -1])], ["a", "b", "c"],
                                        phase=False, title="t"),
        "gain_db": plots.gain_plot(f, g, "data", gain_label="gain |ω/V| ((rad/s)/V)", title="t"),
        "gain_log": plots.gain_plot(f, g, "data", scale="log", title="t"),
        "gain_two": plots.gain_plot([f, f], [g / 200, g / 199], ["a", "b"], reference=1.0),
        "step": plots.step_plot([T, control.tf([1.0], [1.0, 1.0])], ["fast", "slow"], T=5),
        "step_integrating": plots.step_plot(G3, "x", T=0.02, ylabel="θa (rad)"),
        "root_locus": plots.root_locus_plot(G3, gain_unit="V/rad", label="K_p",
                                            xlim=(-26000, 6000), ylim=(-9000, 9000), title="t"),
        "root_locus_stable": plots.root_locus_plot(control.tf([1], [1, 3, 0]), title="t"),
    }
    for name, sys in (("loop_view", T), ("loop_view_unstable", control.feedback(2000 * G3, 1)),
                      ("loop_view_large", control.tf([1.5e4], [1, 15]))):
        view = views.LoopView(ylabel="θa / θref")
        view.update(sys, "Kp = 0.490 V/rad, Kd = 0.00134 V·s/rad")
        figs[name] = view.fig
    log_view = views.LoopView(gain_scale="log")
    log_view.update(T, "log")
    figs["loop_view_log"] = log_view.fig
    robot = _robot_steps()
    for name, result in (("trace_view", robot.trial(0)), ("trace_view_chatter", robot.trial(1)),
                         ("trace_view_tiny", _fake_step(2e-4)),
                         ("trace_view_large", _fake_step(2500.0, scale=20.0))):
        view = views.TraceView()
        view.update(result, "Kp = 3.00 V/rad, Kd = 0.00460 V·s/rad")
        figs[name] = view.fig
    return figs


@pytest.fixture(scope="module")
def all_figures():
    return _all_figures()


def _drawn_tick_labels(axis):
    """The tick labels matplotlib draws: those of ticks inside the view interval."""
    tr = axis.get_transform()
    lo, hi = sorted(tr.transform(np.asarray(axis.get_view_interval(), dtype=float)))
    slack = 1e-9 * (hi - lo)
    out = []
    for locs, labels in ((axis.get_majorticklocs(), axis.get_majorticklabels()),
                         (axis.get_minorticklocs(), axis.get_minorticklabels())):
        for loc, label in zip(locs, labels):
            x = tr.transform(np.asarray([loc], dtype=float))[0]
            if lo - slack <= x <= hi + slack and label.get_visible() and label.get_text():
                out.append(label)
    return out


def test_no_label_is_cut_at_the_figure_edge(all_figures):
    for name, fig in all_figures.items():
        for dpi in (72, 100):  # the panels render at 72 dpi, notebooks at 100
            fig.set_dpi(dpi)
            FigureCanvasAgg(fig)
            fig.canvas.draw()
            renderer = fig.canvas.get_renderer()
            box = fig.bbox
            checked = 0
            for ax in fig.axes:
                texts = (_drawn_tick_labels(ax.xaxis) + _drawn_tick_labels(ax.yaxis)
                         + [ax.xaxis.label, ax.yaxis.label, ax.title, ax.xaxis.offsetText,
                            ax.yaxis.offsetText] + list(ax.texts))
                for text in texts:
                    if not (text.get_visible() and text.get_text()):
                        continue
                    e = text.get_window_extent(renderer)
                    checked += 1
                    assert (e.x0 >= box.x0 - 0.5 and e.x1 <= box.x1 + 0.5 and
                            e.y0 >= box.y0 - 0.5 and e.y1 <= box.y1 + 0.5), (
                        f"{name} at {dpi} dpi: {text.get_text()!r} at {e.bounds} is outside "
                        f"the figure {box.bounds}")
            assert checked > 4, name  # (some figure has few labels: 8 on matplotlib 3.10)


def test_the_views_tick_labels_stay_clear_of_the_neighbouring_axes(all_figures):
    for name in ("loop_view", "loop_view_large", "trace_view", "trace_view_tiny",
                 "trace_view_large"):
        fig = all_figures[name]
        FigureCanvasAgg(fig)
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        left, right = fig.axes[0], fig.axes[1]
        right_box = right.get_window_extent(renderer)
        widest = max(t.get_window_extent(renderer).x1 for t in
                     _drawn_tick_labels(left.xaxis) + _drawn_tick_labels(left.yaxis))
        y_labels = [t.get_window_extent(renderer).x0 for t in _drawn_tick_labels(right.yaxis)]
        y_labels.append(right.yaxis.label.get_window_extent(renderer).x0)
        assert widest < min(y_labels) < right_box.x0, name


_DASHED = ("--", ":", "-.")


def test_every_dashed_or_dotted_line_has_a_legend_entry(all_figures):
    for name, fig in all_figures.items():
        for ax in fig.axes:
            refs = [l for l in ax.lines if l.get_linestyle() in _DASHED and l.get_visible()
                    and len(l.get_xdata())]
            if not refs:
                continue
            leg = ax.get_legend()
            assert leg is not None and leg.get_visible(), f"{name}: no legend"
            handles = leg.legend_handles
            for line in refs:
                style = line.get_linestyle()
                # an entry of its style in its own colour, or a grey proxy of its style that
                # stands for the line in each curve's colour
                assert any(getattr(h, "get_linestyle", lambda: None)() == style and (
                    same_color(h.get_color(), line.get_color())
                    or same_color(h.get_color(), REF_COLOR)) for h in handles), (
                    f"{name}: a {style!r} line has no legend entry")
