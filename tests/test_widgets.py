import warnings

import control
import pytest
from matplotlib.figure import Figure

from handson_lab import plots
from handson_lab.widgets import Gain, GainPanel, gain_panel, is_headless

G = control.tf([11214.7], [1, 366.9, 0])


def closed_loop(Kp, Kd):
    return control.feedback(control.tf([Kd, Kp], [1]) * G, 1)


def test_headless_switch_is_set_by_the_suite():
    assert is_headless()


def test_panel_renders_default_and_redraws_on_slider_move():
    panel = gain_panel({"Kp": Gain(0.01, 10, 0.49, unit="V/rad", log=True),
                        "Kd": (0.0, 0.01, 0.0013)}, closed_loop)
    first = panel.pngs[0]
    assert first.startswith(b"\x89PNG")
    panel.sliders["Kp"].value = 2.0
    assert panel.values["Kp"] == pytest.approx(2.0)
    assert panel.pngs[0] != first


def test_unstable_gain_says_unstable_without_warnings():
    G3 = control.tf([2.65e8], [1, 23857.7, 8.686e6, 0])  # limit near 781
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        panel = GainPanel({"Kp": Gain(1, 3000, 10, log=True)},
                          lambda Kp: control.feedback(Kp * G3, 1))
        panel.set(Kp=2000)
    assert [t.get_text() for t in panel._view.warn] == ["unstable", "unstable"]
    assert "unstable" in panel._view.step_title.get_text()


def test_figure_returning_draw_and_failing_draw():
    calls = []

    def draw(k):
        calls.append(k)
        if k > 5:
            raise RuntimeError("student bug")
        return [plots.step_plot(control.tf([k], [1, k])), Figure()]

    panel = GainPanel({"k": Gain(1, 10, 2)}, draw)
    assert len(panel.pngs) == 2
    before = panel.pngs
    panel.set(k=8)
    assert "student bug" in panel.message.value and panel.pngs is before
    assert panel.values == {"k": 8.0}  # the student's slider setting is kept
    panel.set(k=3)
    assert panel.message.value == "" and calls == [2, 8, 3]


@pytest.mark.parametrize("spec, match", [((1, 0, 0.5), "below"), ((0, 1, 2), "outside"),
                                         ((0, 1, 0.5, "", True), "log"),
                                         (("a", 1, 0.5), "finite")])
def test_bad_gain_ranges(spec, match):
    with pytest.raises(ValueError, match=match):
        Gain(*spec)


def test_bad_panel_arguments():
    with pytest.raises(ValueError, match="at least one"):
        GainPanel({}, closed_loop)
    with pytest.raises(TypeError, match="draw"):
        GainPanel({"k": (0, 1, 0.5)}, None)
    with pytest.raises(ValueError, match="'k'"):
        GainPanel({"k": "x"}, closed_loop)
    panel = GainPanel({"Kp": (0.1, 1, 0.5), "Kd": (0, 0.01, 0.001)}, closed_loop)
    with pytest.raises(KeyError, match="Kx"):
        panel.set(Kx=1)


def test_panel_with_a_custom_view_redraws_in_place():
    class Recorder:
        def __init__(self):
            self.fig, self.seen = Figure(), []

        def update(self, result, label):
            self.seen.append((result, label))
            return self.fig

    view = Recorder()
    panel = GainPanel({"k": Gain(1, 10, 2, unit="V")}, lambda k: k * 10, view=view)
    panel.set(k=4)
    assert [r for r, _ in view.seen] == [20.0, 40.0]
    assert view.seen[-1][1] == "k = 4 V" and len(panel.pngs) == 1


def test_grid_panel_snaps_to_the_grid_and_looks_results_up():
    import numpy as np

    from handson_lab.widgets import grid_panel

    a, b = np.geomspace(1, 100, 5), np.geomspace(0.1, 10, 3)
    seen = []

    class View:
        def update(self, result, label):
            seen.append(result)
            return Figure()

    panel = grid_panel({"a": a, "b": b}, lambda i, j: (i, j), values={"a": 12.0}, view=View())
    assert seen[-1] == (2, 1)  # 12 -> the grid's 10; b defaults to its middle
    panel.set(a=100.0, b=0.1)
    assert seen[-1] == (4, 0)
    with pytest.raises(ValueError, match="geometric"):
        grid_panel({"a": [1, 2, 5]}, lambda i: i, view=View())
