"""Gain-slider panels: sliders for named controller gains that redraw figures.

>>> from handson_lab.widgets import Gain, gain_panel          # doctest: +SKIP
>>> panel = gain_panel({"Kp": Gain(0.01, 5, 0.49, unit="V/rad", log=True)},
...                    lambda Kp: control.feedback(Kp * G, 1))  # doctest: +SKIP

The function takes the gains as keyword arguments and returns what to draw:

* a python-control system (a closed loop): the panel shows its step response beside its Bode
  magnitude plot, with overshoot, rise and settling time and the bandwidth, redrawn in place
  (fast: see ``benchmarks/``), or "unstable" where the loop is unstable;
* a figure, or a list of figures, for anything else: each move renders them to PNG and closes
  them, so nothing accumulates however long a student plays.

Each slider moves over notches: geometric for a log-scale gain, evenly spaced otherwise, at
most :data:`MAX_PRESSES` steps from end to end unless the gain asks for a finer step, so the
arrow keys cross a range of several decades in a few dozen presses. Beside each slider its
value is written with its unit to three significant figures (``0.490 V/rad``,
``1.00×10⁻⁵ V·s/rad``). The sliders of a panel share one description width and one length,
so their tracks line up. A slider starts at the gain's exact value and keeps it until it is
moved; :attr:`GainPanel.defaults` keeps the starting values for cells that need them after a
student has played.

A panel over robot experiments (:func:`robot_panel`) runs the virtual robot at the sliders'
gains on each move (a run of a few milliseconds, compiled), and its checkboxes switch a block
of the robot (the delay, the saturation, the dead zone...) on or off, so a student sees what
the block does at any gain.

Executed headless (``HANDSON_LAB_HEADLESS=1``, as ``make test`` and ``make html`` set it), a panel
draws its default state once as an ordinary output and returns; nothing waits for a slider.
"""

from __future__ import annotations

import io
import math
import os
import traceback
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import control
import ipywidgets as W
import numpy as np
import traitlets
from matplotlib.figure import Figure

from .style import format_quantity
from .views import LoopView, _PanelCanvas, _png

__all__ = ["Gain", "GainSlider", "GainPanel", "gain_panel", "robot_panel",
           "is_headless",
           "render_png", "MAX_PRESSES"]

#: Key presses (one notch each) that take a slider from one end to the other, at most, when
#: the gain does not set its own step.
MAX_PRESSES = 50
#: Length of every slider, description included, so that the tracks of a panel line up.
SLIDER_WIDTH = "440px"


def is_headless() -> bool:
    """True when notebooks run without a person at them (CI, nbval, nbconvert)."""
    return os.environ.get("HANDSON_LAB_HEADLESS", "").strip().lower() in {"1", "true", "yes"}


@dataclass(frozen=True)
class Gain:
    """A slider's range: ``min <= value <= max`` (in ``unit``); ``log`` for a log-scale slider.

    ``step`` is the distance between notches: in decades for a log-scale slider (0.1: ten
    notches a decade), in ``unit`` otherwise. By default it is the smallest round step (1, 2,
    2.5 or 5 times a power of ten) that crosses the range in at most :data:`MAX_PRESSES` notches.
    ``description`` replaces the gain's name beside the slider.
    """

    min: float
    max: float
    value: float
    unit: str = ""
    log: bool = False
    step: float | None = None
    description: str | None = None

    def __post_init__(self):
        for name in ("min", "max", "value"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"Gain.{name} must be a finite number, got {v!r}")
        if not self.min < self.max:
            raise ValueError(f"Gain: min ({self.min}) must be below max ({self.max})")
        if not self.min <= self.value <= self.max:
            raise ValueError(f"Gain: value {self.value} is outside [{self.min}, {self.max}]")
        if self.log and self.min <= 0:
            raise ValueError(f"Gain: a log slider needs min > 0, got {self.min}")
        if self.step is not None and not (isinstance(self.step, (int, float))
                                          and math.isfinite(self.step) and self.step > 0):
            raise ValueError(f"Gain.step must be a positive number, got {self.step!r}")

    def notches(self) -> np.ndarray:
        """The values the slider stops at (in ``unit``), ``min`` first and ``max`` last."""
        lo, hi = (math.log10(self.min), math.log10(self.max)) if self.log else (self.min,
                                                                                self.max)
        step = self.step or _round_step((hi - lo) / MAX_PRESSES)
        n = max(1, math.ceil((hi - lo) / step - 1e-9))
        x = np.minimum(lo + step * np.arange(n + 1), hi)  # the last interval may be shorter
        values = 10.0**x if self.log else x
        values[0], values[-1] = self.min, self.max
        return values


def _round_step(at_least: float) -> float:
    """The smallest of 1, 2, 2.5, 5 times a power of ten that is >= ``at_least``."""
    decade = 10.0 ** math.floor(math.log10(at_least))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        if m * decade >= at_least * (1 - 1e-12):
            return m * decade
    raise AssertionError("unreachable")


def _as_gain(name, spec) -> Gain:
    if isinstance(spec, Gain):
        return spec
    try:
        return Gain(*spec)
    except TypeError:
        raise ValueError(
            f"gain {name!r}: give a Gain(min, max, value, ...) or a tuple (min, max, value), "
            f"got {spec!r}") from None


def render_png(fig: Figure, dpi: int = 80) -> bytes:
    """PNG bytes of a figure, its text drawn from the panels' cache of text rasters.

    ``savefig`` draws the figure (at ``dpi``, in its colours); :func:`_png` encodes it. A
    figure that no window or pyplot manages keeps the panels' canvas (the next render reuses
    it); a managed one gets its own canvas back afterwards.
    """
    old = fig.canvas
    own = isinstance(old, _PanelCanvas)
    canvas = old if own else _PanelCanvas(fig)
    try:
        buf = io.BytesIO()
        fig.savefig(buf, format="rgba", dpi=dpi)
    finally:
        if not own and getattr(old, "manager", None) is not None:
            fig.set_canvas(old)
    height, width = np.asarray(canvas.renderer.buffer_rgba()).shape[:2]
    return _png(np.frombuffer(buf.getbuffer(), dtype=np.uint8).reshape(height, width, 4))


def _close(fig):
    import matplotlib.pyplot as plt

    plt.close(fig)  # harmless for a Figure that pyplot never managed


class GainSlider(W.HBox):
    """One gain: a slider over its notches and a readout of the value with its unit.

    ``value`` is the gain in its unit (not the notch index): set it from Python to any value in
    range (it is kept exactly, and the slider goes to the nearest notch); moving the slider
    sets it to the notch's value. Observe ``value`` to follow the gain.

    Parameters
    ----------
    name : str
        The gain's name (shown unless ``gain.description`` replaces it).
    gain : Gain
    notches : array, optional
        The values the slider stops at; default ``gain.notches()``.
    description_width, readout_width : str
        CSS widths, shared by the sliders of a panel so that their tracks line up.
    continuous_update : bool
        Follow the slider while it is dragged, not only where it is released.
    """

    value = traitlets.Float()

    def __init__(self, name: str, gain: Gain, *, notches=None, description_width: str = "4em",
                 readout_width: str = "12em", continuous_update: bool = True):
        self.gain_name, self.gain = name, gain
        self.notches = np.asarray(gain.notches() if notches is None else notches, dtype=float)
        self._moving = False
        n = self.notches.size - 1
        self.slider = W.IntSlider(
            value=self._nearest(gain.value), min=0, max=n, step=1, readout=False,
            description=gain.description or name, continuous_update=continuous_update,
            style={"description_width": description_width},
            layout=W.Layout(width=SLIDER_WIDTH),
            tooltip=(f"{format_quantity(gain.min, gain.unit)} to "
                     f"{format_quantity(gain.max, gain.unit)}, {n} steps"
                     + (" (log scale)" if gain.log else "")))
        self.readout = W.Label(layout=W.Layout(width=readout_width, margin="0 0 0 0.8em"))
        super().__init__(children=[self.slider, self.readout])
        self.value = float(gain.value)
        self._show()
        self.slider.observe(self._moved, names="value")

    def _nearest(self, v: float) -> int:
        if self.gain.log:
            return int(np.argmin(np.abs(np.log(self.notches) - math.log(v))))
        return int(np.argmin(np.abs(self.notches - v)))

    @traitlets.validate("value")
    def _clip(self, proposal):
        v = float(proposal["value"])
        if not math.isfinite(v):
            raise traitlets.TraitError(f"gain {self.gain_name!r}: {v!r} is not a finite number")
        return min(max(v, self.gain.min), self.gain.max)

    @traitlets.observe("value")
    def _follow(self, change):
        if hasattr(self, "slider") and not self._moving:
            self._moving = True
            try:
                self.slider.value = self._nearest(change["new"])
            finally:
                self._moving = False
        self._show()

    def _moved(self, change):
        if self._moving:
            return
        self._moving = True
        try:
            self.value = float(self.notches[change["new"]])
        finally:
            self._moving = False

    def _show(self):
        if hasattr(self, "readout"):
            self.readout.value = format_quantity(self.value, self.gain.unit)


class GainPanel:
    """Sliders for named gains and the figures they drive.

    Parameters
    ----------
    gains : mapping of name -> Gain or (min, max, value)
    draw : callable
        ``draw(**gains)`` returns a python-control system (shown as step response and Bode
        magnitude), a Figure, or a sequence of Figures.
    dpi : int
        Resolution of the rendered images (lower is faster).
    continuous_update : bool
        Redraw while a slider is dragged, not only where it is released.
    ylabel : str
        Label of the step response's axis, when ``draw`` returns a system.
    view : object, optional
        Something with ``update(result, label) -> Figure`` that redraws a persistent figure
        from what ``draw`` returns (e.g. :class:`handson_lab.views.TraceView` for robot step
        tests); by default a system goes to a :class:`~handson_lab.views.LoopView`. A view
        with ``set_dpi(dpi)`` is told the panel's ``dpi``, to lay its figure out in the pixels
        it is rendered in.
    gain_scale : {"dB", "log"}
        The default view's Bode magnitude: in dB (compared with the −3 dB line) or |T| on a
        log axis.
    notches : mapping of name -> array, optional
        The values a gain's slider stops at, instead of ``Gain.notches()``.
    switches : mapping of name -> bool or (description, bool), optional
        Checkboxes beside the sliders, passed to ``draw`` as keywords ``True``/``False`` (for
        example a block of the robot switched on or off); the value is where each starts.

    Attributes
    ----------
    values : dict
        The current gains; read them in a later cell to carry a tuned value on.
    defaults : dict
        The gains the panel started at (they do not move with the sliders).
    sliders : dict of GainSlider
        ``sliders[name].value`` is the gain in its unit.
    checkboxes : dict of ipywidgets.Checkbox
        ``checkboxes[name].value`` is the switch; :attr:`switched` has them all.

    See Also
    --------
    robot_panel : a panel whose ``draw`` runs the virtual robot on each move.
    """

    def __init__(self, gains: Mapping[str, Gain | tuple], draw: Callable[..., Figure |
                 Sequence[Figure]], *, dpi: int = 72, continuous_update: bool = True,
                 ylabel: str = "output / reference", view=None, gain_scale: str = "dB",
                 notches: Mapping[str, Sequence[float]] | None = None,
                 switches: Mapping[str, bool | tuple[str, bool]] | None = None):
        if not callable(draw):
            raise TypeError(f"draw must be a function of the gains, got {draw!r}")
        if not gains:
            raise ValueError("a gain panel needs at least one gain")
        self.gains = {name: _as_gain(name, spec) for name, spec in gains.items()}
        notches = dict(notches or {})
        unknown = set(notches) - set(self.gains)
        if unknown:
            raise KeyError(f"notches for {', '.join(sorted(unknown))}: the panel has no such "
                           f"gain ({', '.join(self.gains)})")
        self.draw = draw
        self.dpi = dpi
        self.ylabel = ylabel
        self.gain_scale = gain_scale
        self._view = view
        if hasattr(view, "set_dpi"):  # a view laid out in the pixels it is rendered in
            view.set_dpi(dpi)
        # One description width and one readout width for the panel: aligned tracks.
        names = {name: g.description or name for name, g in self.gains.items()}
        description_width = f"{max(len(s) for s in names.values()) * 0.7 + 1.5:.1f}em"
        sliders = {}
        for name, g in self.gains.items():
            sliders[name] = GainSlider(name, g, notches=notches.get(name),
                                       continuous_update=continuous_update,
                                       description_width=description_width)
        longest = max(len(format_quantity(v, s.gain.unit)) for s in sliders.values()
                      for v in s.notches)
        for s in sliders.values():
            s.readout.layout.width = f"{longest * 0.6 + 1:.1f}em"
        self.sliders = sliders
        self.checkboxes = {name: _checkbox(name, spec) for name, spec in (switches or {}).items()}
        clash = set(self.checkboxes) & set(self.gains)
        if clash:
            raise ValueError(f"{', '.join(sorted(clash))} is both a gain and a switch")
        self.images: list[W.Image] = []
        self.message = W.HTML()
        self.figure_box = W.HBox()
        controls = [W.VBox(list(self.sliders.values()))]
        if self.checkboxes:
            controls.append(W.HBox(list(self.checkboxes.values())))
        self.widget = W.VBox(controls + [self.message, self.figure_box])
        for s in self.sliders.values():
            s.observe(self._on_change, names="value")
        for c in self.checkboxes.values():
            c.observe(self._on_change, names="value")
        self.pngs: list[bytes] = []
        self.redraw()

    @property
    def values(self) -> dict[str, float]:
        return {name: float(s.value) for name, s in self.sliders.items()}

    @property
    def switched(self) -> dict[str, bool]:
        """The checkboxes' states, by name."""
        return {name: bool(c.value) for name, c in self.checkboxes.items()}

    @property
    def defaults(self) -> dict[str, float]:
        return {name: float(g.value) for name, g in self.gains.items()}

    def set(self, **values: float) -> None:
        """Move sliders programmatically (one redraw per slider moved); each gain keeps the
        exact value given, the slider shows the nearest notch."""
        for name, v in values.items():
            if name not in self.sliders:
                raise KeyError(f"no gain {name!r}; the panel has {', '.join(self.sliders)}")
            self.sliders[name].value = v

    def _label(self) -> str:
        return ", ".join([f"{k} = {format_quantity(v, self.gains[k].unit)}"
                          for k, v in self.values.items()]
                         + [f"{self.checkboxes[k].description} {'on' if on else 'off'}"
                            for k, on in self.switched.items()])

    def _on_change(self, _change):
        self.redraw()

    def redraw(self) -> list[bytes]:
        """Call ``draw`` with the current gains and show its figures. Returns the PNGs."""
        try:
            figs = self.draw(**self.values, **self.switched)
        except Exception as exc:  # a student's draw function must not kill the panel
            self.message.value = ("<pre style='color:#b00'>draw() failed with these gains:\n"
                                  + "".join(traceback.format_exception_only(type(exc), exc))
                                  + "</pre>")
            return self.pngs
        if isinstance(figs, control.LTI) and self._view is None:
            self._view = LoopView(ylabel=self.ylabel, gain_scale=self.gain_scale, dpi=self.dpi)
        if self._view is not None:
            fig = self._view.update(figs, self._label())
            # a view that redraws only what changed renders itself
            self.pngs = [self._view.png(self.dpi) if hasattr(self._view, "png")
                         else render_png(fig, self.dpi)]
        else:
            figs = [figs] if isinstance(figs, Figure) else list(figs)
            try:
                self.pngs = [render_png(f, self.dpi) for f in figs]
            finally:
                for f in figs:
                    _close(f)
        self.message.value = ""
        if len(self.images) != len(self.pngs):
            self.images = [W.Image(format="png") for _ in self.pngs]
            self.figure_box.children = self.images
        for img, png in zip(self.images, self.pngs):
            img.value = png
        return self.pngs

    def _ipython_display_(self):
        from IPython.display import HTML, Image, display

        if is_headless():
            display(HTML(f"<i>Gain panel at its default state ({self._label()}); the sliders "
                         "move in JupyterLab.</i>"))
            for png in self.pngs:
                display(Image(png))
        else:
            display(self.widget)


def gain_panel(gains: Mapping[str, Gain | tuple], draw: Callable, **kwargs) -> GainPanel:
    """Make a :class:`GainPanel`; end a cell with it to show it."""
    return GainPanel(gains, draw, **kwargs)


def robot_panel(gains: Mapping[str, Gain | tuple], run: Callable, *, view,
                switches: Mapping[str, bool | tuple[str, bool]] | None = None,
                **kwargs) -> GainPanel:
    """Sliders (and checkboxes) that run the virtual robot on each move, at the exact gains.

    ``run(**gains, **switches)`` runs one experiment (a robot run of a few milliseconds:
    :mod:`handson_lab.robot.kernel`) and returns what ``view`` shows; a :class:`GainPanel`
    with that ``draw``.

    Parameters
    ----------
    gains : mapping of name -> Gain or (min, max, value)
    run : callable
        The experiment at the panel's gains and switches.
    view : object
        ``update(result, label) -> Figure`` (for example :class:`handson_lab.views.TraceView`).
    switches : mapping of name -> bool or (description, bool), optional
        Checkboxes, each passed to ``run`` as a keyword (a block of the robot on or off).
    """
    if not callable(run):
        raise TypeError(f"run must be a function of the gains, got {run!r}")
    return GainPanel(gains, run, view=view, switches=switches, **kwargs)


def _checkbox(name: str, spec) -> W.Checkbox:
    """A switch's checkbox from ``True``/``False`` or ``(description, True/False)``."""
    description, value = spec if isinstance(spec, tuple) else (name, spec)
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"switch {name!r} must start True or False, got {value!r}")
    return W.Checkbox(value=bool(value), description=str(description), indent=False,
                      layout=W.Layout(width="auto", margin="0 1.5em 0 0"))
