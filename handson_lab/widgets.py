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
from matplotlib.figure import Figure

from .plots import LoopView

__all__ = ["Gain", "GainPanel", "gain_panel", "grid_panel", "is_headless", "render_png"]


def is_headless() -> bool:
    """True when notebooks run without a person at them (CI, nbval, nbconvert)."""
    return os.environ.get("HANDSON_LAB_HEADLESS", "").strip().lower() in {"1", "true", "yes"}


@dataclass(frozen=True)
class Gain:
    """A slider's range: ``min <= value <= max`` (in ``unit``); ``log`` for a log-scale slider."""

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
    """PNG bytes of a figure."""
    buf = io.BytesIO()
    # Light compression: a slider redraw is worth more than a few kilobytes.
    fig.savefig(buf, format="png", dpi=dpi, pil_kwargs={"compress_level": 1})
    return buf.getvalue()


def _close(fig):
    import matplotlib.pyplot as plt

    plt.close(fig)  # harmless for a Figure that pyplot never managed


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
    ylabel : str
        Label of the step response's axis, when ``draw`` returns a system.
    view : object, optional
        Something with ``update(result, label) -> Figure`` that redraws a persistent figure
        from what ``draw`` returns (e.g. :class:`handson_lab.plots.TraceView` for robot step
        tests); by default a system goes to a :class:`~handson_lab.plots.LoopView`.

    Attributes
    ----------
    values : dict
        The current gains; read them in a later cell to carry a tuned value on.
    """

    def __init__(self, gains: Mapping[str, Gain | tuple], draw: Callable[..., Figure |
                 Sequence[Figure]], *, dpi: int = 72, continuous_update: bool = True,
                 ylabel: str = "output / reference", view=None):
        if not callable(draw):
            raise TypeError(f"draw must be a function of the gains, got {draw!r}")
        if not gains:
            raise ValueError("a gain panel needs at least one gain")
        self.gains = {name: _as_gain(name, spec) for name, spec in gains.items()}
        self.draw = draw
        self.dpi = dpi
        self.ylabel = ylabel
        self._view = view
        self.sliders = {name: self._slider(name, g, continuous_update)
                        for name, g in self.gains.items()}
        self.images: list[W.Image] = []
        self.message = W.HTML()
        self.figure_box = W.HBox()
        self.widget = W.VBox([W.VBox(list(self.sliders.values())), self.message,
                              self.figure_box])
        for s in self.sliders.values():
            s.observe(self._on_change, names="value")
        self.pngs: list[bytes] = []
        self.redraw()

    @staticmethod
    def _slider(name, g: Gain, continuous_update):
        label = g.description or name
        style = {"description_width": "initial"}
        layout = W.Layout(width="520px")
        if g.log:
            s = W.FloatLogSlider(value=g.value, base=10, min=math.log10(g.min),
                                 max=math.log10(g.max), step=g.step or 0.01,
                                 description=f"{label}", readout_format=".4g", style=style,
                                 layout=layout, continuous_update=continuous_update)
        else:
            s = W.FloatSlider(value=g.value, min=g.min, max=g.max,
                              step=g.step or (g.max - g.min) / 200, description=f"{label}",
                              readout_format=".4g", style=style, layout=layout,
                              continuous_update=continuous_update)
        if g.unit:
            s.description = f"{label} ({g.unit})"
        return s

    @property
    def values(self) -> dict[str, float]:
        return {name: float(s.value) for name, s in self.sliders.items()}

    def set(self, **values: float) -> None:
        """Move sliders programmatically (one redraw per slider moved)."""
        for name, v in values.items():
            if name not in self.sliders:
                raise KeyError(f"no gain {name!r}; the panel has {', '.join(self.sliders)}")
            self.sliders[name].value = v

    def _label(self) -> str:
        return ", ".join(f"{k} = {v:.4g}" + (f" {self.gains[k].unit}" if self.gains[k].unit
                                             else "") for k, v in self.values.items())

    def _on_change(self, _change):
        self.redraw()

    def redraw(self) -> list[bytes]:
        """Call ``draw`` with the current gains and show its figures. Returns the PNGs."""
        try:
            figs = self.draw(**self.values)
        except Exception as exc:  # a student's draw function must not kill the panel
            self.message.value = ("<pre style='color:#b00'>draw() failed with these gains:\n"
                                  + "".join(traceback.format_exception_only(type(exc), exc))
                                  + "</pre>")
            return self.pngs
        if isinstance(figs, control.LTI) and self._view is None:
            self._view = LoopView(ylabel=self.ylabel)
        if self._view is not None:
            self.pngs = [render_png(self._view.update(figs, self._label()), self.dpi)]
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


def grid_panel(grids: Mapping[str, Sequence[float]], result_at: Callable, *,
               values: Mapping[str, float] | None = None, units: Mapping[str, str] | None = None,
               view=None, **kwargs) -> GainPanel:
    """Sliders over precomputed results: one notch per point of geometric gain grids.

    When each result is expensive (a robot experiment), run the whole grid once, as one batch,
    and let the sliders only look results up: a move then costs a redraw, nothing more.

    Parameters
    ----------
    grids : mapping of name -> ascending geometric grid of gains (> 0)
    result_at : callable
        ``result_at(i, j, ...)``, one index per grid in order, returns what ``view`` shows.
    values : mapping, optional
        Starting gains (snapped to the nearest grid point); default the grids' middles.
    units : mapping, optional
        Units shown beside the slider names.
    view : object
        ``update(result, label) -> Figure`` (for example :class:`handson_lab.plots.TraceView`).
    """
    arrays = {}
    for name, g in grids.items():
        a = np.asarray(g, dtype=float)
        ratios = a[1:] / a[:-1] if a.size > 1 else np.array([])
        if a.ndim != 1 or a.size < 2 or np.any(a <= 0) or not np.allclose(ratios, ratios[0],
                                                                          rtol=1e-9):
            raise ValueError(f"grid {name!r} must be a geometric sequence of positive gains "
                             "(numpy.geomspace)")
        arrays[name] = a
    units = units or {}
    values = dict(values or {})

    def nearest(name, v):
        return int(np.argmin(np.abs(np.log(arrays[name]) - math.log(v))))

    gains = {}
    for name, a in arrays.items():
        start = a[nearest(name, values[name])] if name in values else a[a.size // 2]
        gains[name] = Gain(float(a[0]), float(a[-1]), float(start), unit=units.get(name, ""),
                           log=True, step=float(np.log10(a[1] / a[0])))

    def draw(**v):
        return result_at(*(nearest(name, v[name]) for name in arrays))

    return GainPanel(gains, draw, view=view, **kwargs)
