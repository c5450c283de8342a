"""What a slider redraws: figures built once and updated in place, fast enough to follow a drag.

A view has ``update(result, label) -> Figure``: :class:`LoopView` shows a closed loop's step
response beside its Bode magnitude, :class:`TraceView` a step test of the robot beside its
voltage. The gain panels of :mod:`handson_lab.widgets` render a view's figure on every move;
static figures, drawn once, are in :mod:`handson_lab.plots`. Both follow the conventions of
:mod:`handson_lab.style`. A view keeps its axes, texts and legends and only moves data, and
lays out its margins from a cache of text sizes (constrained layout would double a redraw's
time), on whole pixels of the image. The panels render with an Agg renderer that keeps each
text it has rasterized (text is most of a redraw) and write the PNG themselves (a third of
Pillow's time); ``benchmarks/bench_widgets.py`` times a redraw.

>>> import control
>>> view = LoopView()
>>> fig = view.update(control.tf([50.0], [1.0, 50.0]), "a first-order loop")
>>> view.bode_title.get_text()
'bandwidth 50 rad/s (7.96 Hz)'
"""

from __future__ import annotations

import math
import struct
import zlib

import matplotlib as mpl
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg, get_hinting_flag
from matplotlib.figure import Figure
from matplotlib.font_manager import fontManager, get_font
from matplotlib.ft2font import FT2Font
from matplotlib.ticker import FixedLocator, FuncFormatter, MaxNLocator, NullLocator
from matplotlib.transforms import ScaledTranslation

from . import analysis
from .measure.step import response_metrics
from .measure.sweep import HALF_POWER_DB
from .style import (INSTANT, LEVEL, UNSTABLE_STYLE, format_frequency, format_pole, format_time,
                    half_power_label)

try:  # matplotlib 3.11's glyph interface; on an older matplotlib the panels draw text as usual
    from matplotlib.ft2font import RenderMode
except ImportError:
    RenderMode = None

__all__ = ["LoopView", "TraceView"]


#: Text rasters drawn by panels, kept across redraws and figures: (string, font, size, dpi,
#: angle, antialiasing, hinting, place within a pixel) -> (coverage mask, left, top).
_TEXT_RASTERS: dict = {}
#: Text extents (width, height, descent in px) by (string, font, dpi, hinting).
_TEXT_METRICS: dict = {}
#: Ascent, descent and line gap (px) of a font by (font, dpi).
_FONT_HEIGHTS: dict = {}
_TEXT_CACHE_SIZE = 8192  # entries of each cache; a full cache starts again empty


class _PanelRenderer(RendererAgg):
    """An Agg renderer that keeps what it has rasterized of each text.

    Drawing text is most of a panel's redraw: laying out each string and rendering each glyph
    (matplotlib does both again on every draw). This renderer keeps each text's coverage (one
    mask per string, font, size, angle and place within a pixel) and its extents, so that a
    redraw pays for new texts only: a title that changes, a tick label at a new place. A mask
    holds the glyphs as matplotlib renders and places them, and Agg blends it as it blends
    glyphs: the image is matplotlib's to one level of 255 (a few levels where the glyphs of a
    rotated text overlap). Mathtext and TeX are drawn by matplotlib as usual, as is all text
    on a matplotlib whose glyph interface is not the one known here (3.11:
    ``FT2Font._layout``, ``_set_transform`` and ``_render_glyph``).
    """

    _glyph_api = RenderMode is not None and all(
        hasattr(FT2Font, name) for name in ("_layout", "_render_glyph", "_set_transform"))

    def get_text_width_height_descent(self, s, prop, ismath):
        if ismath:
            return super().get_text_width_height_descent(s, prop, ismath)
        key = (s, hash(prop), self.dpi, mpl.rcParams["text.hinting"])
        found = _TEXT_METRICS.get(key)
        if found is None:
            if len(_TEXT_METRICS) >= _TEXT_CACHE_SIZE:
                _TEXT_METRICS.clear()
            found = _TEXT_METRICS[key] = super().get_text_width_height_descent(s, prop,
                                                                               ismath)
        return found

    def _get_font_height_metrics(self, prop):
        """Ascent, descent and line gap (px) of the font of ``prop``, as ``Text`` reads them
        from the font's tables when it lays a string out (matplotlib 3.11 asks the renderer
        first, which keeps them here instead of opening the tables for every text)."""
        key = (hash(prop), self.dpi)
        found = _FONT_HEIGHTS.get(key)
        if found is None:
            found = (None, None, None)
            font = get_font(fontManager._find_fonts_by_props(prop))
            for table_name, gap, ascent, descent in (
                    ("OS/2", "sTypoLineGap", "sTypoAscender", "sTypoDescender"),
                    ("hhea", "lineGap", "ascent", "descent")):
                table = font.get_sfnt_table(table_name)
                if table is not None:
                    scale = (prop.get_size_in_points() * self.dpi / 72
                             / font.get_sfnt_table("head")["unitsPerEm"])
                    found = (table[ascent] * scale, -table[descent] * scale, table[gap] * scale)
                    break
            _FONT_HEIGHTS[key] = found
        return found

    def draw_text(self, gc, x, y, s, prop, angle, ismath=False, mtext=None):
        if ismath or not self._glyph_api:
            return super().draw_text(gc, x, y, s, prop, angle, ismath, mtext)
        features = mtext.get_fontfeatures() if mtext is not None else None
        language = mtext.get_language() if mtext is not None else None
        # To 1e-6 px (a text that round-off moved by 1e-13 px is the same text); FreeType's y
        # is upwards. The pixel, and the place within it (the glyphs' antialiasing):
        x, up = round(x, 6), round(self.height - y, 6)
        xi, yi = math.floor(x), math.floor(up)
        fx, fy = x - xi, up - yi
        aa = bool(gc.get_antialiased())
        key = (s, hash(prop), self.dpi, angle, aa, mpl.rcParams["text.hinting"],
               None if features is None else tuple(features), language, fx, fy)
        found = _TEXT_RASTERS.get(key)
        if found is None:
            if len(_TEXT_RASTERS) >= _TEXT_CACHE_SIZE:
                _TEXT_RASTERS.clear()
            found = _TEXT_RASTERS[key] = self._rasterize(
                s, prop, angle, aa, features, language, fx, fy)
        mask, left, top = found
        if mask is not None:
            # draw_text_image's y is downwards, to the mask's bottom side (as matplotlib's).
            self._renderer.draw_text_image(mask, xi + left,
                                           int(self.height) - (yi + top) + mask.shape[0], 0, gc)

    def _rasterize(self, s, prop, angle, aa, features, language, fx, fy):
        """The coverage of ``s`` with its origin at (``fx``, ``fy``) px, y upwards: the glyphs
        rendered as matplotlib renders them and united as Agg would blend them one by one."""
        flags = get_hinting_flag()
        size = prop.get_size_in_points()
        cos, sin = math.cos(math.radians(angle)), math.sin(math.radians(angle))
        rotation = (0x10000 * np.array([[cos, -sin], [sin, cos]])).round().astype(int)
        mode = RenderMode.NORMAL if aa else RenderMode.MONO
        glyphs, sized = [], set()
        for item in self._prepare_font(prop)._layout(s, flags=flags, features=features,
                                                     language=language):
            font = item.ft_object
            if id(font) not in sized:  # a fallback font may take over some glyphs
                font.set_size(size, self.dpi)
                sized.add(id(font))
            font._set_transform(rotation, [round(0x40 * (fx + item.x * cos - item.y * sin)),
                                           round(0x40 * (fy + item.x * sin + item.y * cos))])
            bitmap = font._render_glyph(item.glyph_index, flags, mode)
            if bitmap.buffer.size:
                glyphs.append((bitmap.buffer, bitmap.left, bitmap.top))
        if not glyphs:
            return None, 0, 0
        left = min(g[1] for g in glyphs)
        top = max(g[2] for g in glyphs)
        width = max(g[1] + g[0].shape[1] for g in glyphs) - left
        height = top - min(g[2] - g[0].shape[0] for g in glyphs)
        # Agg blends one colour over itself: coverage a then b gives 1 - (1 - a)(1 - b).
        clear = np.ones((height, width), dtype=np.float32)  # the product of the (1 - a)
        full = 255.0 if aa else 1.0
        for buffer, gl, gt in glyphs:
            rows, cols = buffer.shape
            clear[top - gt:top - gt + rows, gl - left:gl - left + cols] *= 1 - buffer / full
        return np.round((1 - clear) * 255).astype(np.uint8), left, top


class _PanelCanvas(FigureCanvasAgg):
    """An Agg canvas that draws with :class:`_PanelRenderer`."""

    def get_renderer(self):
        # The base class decides the size (whole pixels on matplotlib 3.11, the figure's exact
        # size on 3.10) and when a new renderer is due; this canvas draws with a panel
        # renderer of that size.
        renderer = super().get_renderer()
        if not isinstance(renderer, _PanelRenderer):
            renderer = self.renderer = _PanelRenderer(renderer.width, renderer.height,
                                                      self.figure.dpi)
        return renderer


def _png(rgba: np.ndarray) -> bytes:
    """A PNG of an image (rows x columns x RGBA, uint8): RGB when it is opaque, rows unfiltered,
    deflated at level 1. A third of the time Pillow takes at its lightest compression, for a
    file of about the same size: a slider redraw is worth more than a few kilobytes."""
    height, width, _ = rgba.shape
    opaque = bool(np.all(rgba[..., 3] == 255))
    pixels = rgba[..., :3] if opaque else rgba
    rows = np.zeros((height, 1 + width * pixels.shape[2]), dtype=np.uint8)  # filter 0: none
    rows[:, 1:] = pixels.reshape(height, -1)

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    header = struct.pack(">IIBBBBB", width, height, 8, 2 if opaque else 6, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header)
            + chunk(b"IDAT", zlib.compress(rows.tobytes(), 1)) + chunk(b"IEND", b""))


def _envelope(t: np.ndarray, y: np.ndarray, columns: int = 600):
    """``(t, y)`` thinned to each of ``columns`` spans' first sample, minimum and maximum in
    time order: at a panel's width a line drawn through them covers the same pixels as one
    through every sample (a 2 s run at 10 kHz has 20,000), in a fraction of the drawing time."""
    n = t.size
    per = n // columns
    if per < 4:
        return t, y
    m = per * columns
    spans = y[:m].reshape(columns, per)
    lo, hi = spans.argmin(axis=1), spans.argmax(axis=1)
    base = np.arange(columns) * per
    idx = np.sort(np.concatenate([base, base + np.minimum(lo, hi), base + np.maximum(lo, hi),
                                  np.arange(m, n)]))
    idx = idx[np.concatenate([[True], np.diff(idx) > 0])]
    return t[idx], y[idx]


class _Blit:
    """A figure redrawn in part: everything but what changes is drawn once and kept as an
    image, and each render puts back that image and draws only what changes on it.

    ``changing`` holds whole axes (their limits, ticks and every artist move) and single
    artists of otherwise fixed axes; an artist is drawn again with every artist of its axes
    stacked above it (spines, texts, the legend), so the image is the one a full draw makes.
    The kept image is made again whenever the dpi, the figure's size, an axes' place or a
    fixed axes' limits change.
    """

    def __init__(self, fig: Figure, changing):
        self.fig, self.changing = fig, list(changing)
        self._key, self._background = None, None
        self._over = []
        for a in self.changing:
            ax = getattr(a, "axes", None)
            if ax is not None and ax is not a:
                children = ax.get_children()
                # above it: a higher zorder, or the same and drawn later (matplotlib's order)
                self._over += [c for k, c in enumerate(children) if c is not ax.patch and (
                    c.get_zorder() > a.get_zorder() or c.get_zorder() == a.get_zorder()
                    and k > children.index(a))]
        self._over.sort(key=lambda c: c.get_zorder())

    def rgba(self) -> np.ndarray:
        """The figure's pixels (rows x columns x RGBA, uint8) at its own dpi."""
        fig = self.fig
        canvas = fig.canvas if isinstance(fig.canvas, _PanelCanvas) else _PanelCanvas(fig)
        fixed = [ax for ax in fig.axes if ax not in self.changing]
        key = (fig.dpi, tuple(fig.bbox.bounds),
               tuple(tuple(ax.get_position().bounds) for ax in fig.axes),
               tuple(ax.get_xlim() + ax.get_ylim() for ax in fixed))
        hidden = self.changing + self._over
        if key != self._key:
            # animated artists are left out of a draw; only for this one (a savefig of the
            # figure must still show them)
            for a in hidden:
                a.set_animated(True)
            try:
                canvas.draw()
            finally:
                for a in hidden:
                    a.set_animated(False)
            self._background, self._key = canvas.copy_from_bbox(fig.bbox), key
        else:
            canvas.restore_region(self._background)
        renderer = canvas.get_renderer()
        for a in hidden:
            a.draw(renderer)
        return np.asarray(renderer.buffer_rgba())

    def png(self) -> bytes:
        """The figure as PNG bytes (see :func:`_png`)."""
        return _png(self.rgba())


def _round_limits(lo: float, hi: float) -> tuple[float, float]:
    """Limits a little outside ``lo``..``hi`` (5 % below, 10 % above), rounded outwards to a
    twentieth of a power of ten of the span: successive redraws then mostly share limits, and
    their tick labels sit where the panels' renderer has drawn them before."""
    span = (hi - lo) or 1.0
    step = 10.0 ** math.floor(math.log10(span)) / 20
    return (math.floor((lo - 0.05 * span) / step) * step,
            math.ceil((hi + 0.1 * span) / step) * step)


def _title(ax):
    """A title as plain text at a fixed place: ``set_title`` would re-measure every tick label
    on each redraw to dodge them, a large part of a slider's redraw time."""
    place = ax.transAxes + ScaledTranslation(0, 4 / 72, ax.figure.dpi_scale_trans)
    return ax.text(0.5, 1.0, "", transform=place, ha="center", va="bottom", fontsize=9)


def _lean_axes(*axes):
    """Few tick labels on the linear axes of a view that is redrawn often (text is costly)."""
    for ax in axes:
        ax.yaxis.set_major_locator(MaxNLocator(5, steps=[1, 2, 2.5, 5, 10]))
        if ax.get_xscale() == "linear":
            ax.xaxis.set_major_locator(MaxNLocator(6, steps=[1, 2, 2.5, 5, 10]))


class _RowLayout:
    """Margins of a row of axes fitted to their labels, cheaply, on every redraw.

    Constrained layout would keep the labels inside the figure too, but it measures every
    artist twice per draw and doubles a slider's redraw time. Here only the strings that sit
    in the margins are measured (tick labels, axis labels, the titles), from the panels' cache
    of text extents, and the axes and their axis labels are placed from those sizes; matplotlib
    then need not search for the axis labels' places either. The axes' sides and the axis
    labels' offsets fall on whole pixels (at the figure's dpi): when a margin changes, the texts
    that move with it keep their place within a pixel, and the panels' renderer draws them
    from its cache.
    """

    PAD = 5.0  # px (at 100 dpi) kept free at the figure's edge and between neighbours

    def __init__(self, fig, axes, titles=()):
        self.fig, self.axes, self.titles = fig, list(axes), list(titles)
        self._renderers: dict = {}

    def _size(self, text: str, prop) -> tuple[float, float]:
        """Width and height (px) of ``text`` set in ``prop``; several lines stacked."""
        dpi = self.fig.dpi
        if dpi not in self._renderers:
            self._renderers[dpi] = _PanelRenderer(1, 1, dpi)
        measure = self._renderers[dpi].get_text_width_height_descent
        lines = text.split("\n")
        line_h = measure("lp", prop, False)[1]
        w = max(measure(s, prop, s.count("$") >= 2 and s.count("$") % 2 == 0)[0] for s in lines)
        return w, line_h * (1 + 1.2 * (len(lines) - 1))

    @staticmethod
    def _tick_labels(axis) -> list[str]:
        lo, hi = sorted(axis.get_view_interval())
        slack = 1e-9 * max(abs(lo), abs(hi), 1e-300)
        locs = [x for x in axis.get_major_locator()() if lo - slack <= x <= hi + slack]
        return [s for s in axis.get_major_formatter().format_ticks(locs) if s]

    def _tick_extent(self, axis) -> tuple[float, float, float]:
        """Widest and tallest tick label (px) and the tick's length plus its pad (px)."""
        tick = axis.get_major_ticks(1)[0]
        prop = tick.label1.get_fontproperties()
        sizes = [self._size(s, prop) for s in self._tick_labels(axis)] or [(0.0, 0.0)]
        reach = (tick.get_tick_padding() + tick.get_pad()) * self.fig.dpi / 72
        return max(w for w, _ in sizes), max(h for _, h in sizes), reach

    def fit(self):
        fig, pad = self.fig, self.PAD * self.fig.dpi / 100
        width, height = fig.bbox.width, fig.bbox.height
        lefts, rights, bottoms, tops, ylabel_at, xlabel_at = [], [], [], [], [], []
        for ax in self.axes:
            yw, _, yreach = self._tick_extent(ax.yaxis)
            xw, xh, xreach = self._tick_extent(ax.xaxis)
            label_pad = ax.yaxis.labelpad * fig.dpi / 72
            ylab = ax.yaxis.label
            ylab_h = self._size(ylab.get_text(), ylab.get_fontproperties())[1] \
                if ylab.get_text() else 0.0
            xlab = ax.xaxis.label
            xlab_h = self._size(xlab.get_text(), xlab.get_fontproperties())[1] \
                if xlab.get_text() else 0.0
            ylabel_at.append(math.ceil(yreach + yw + label_pad))
            xlabel_at.append(math.ceil(xreach + xh + ax.xaxis.labelpad * fig.dpi / 72))
            # An end tick label reaches half its width past the axes' side.
            lefts.append(max(ylabel_at[-1] + ylab_h, xw / 2))
            rights.append(xw / 2)
            bottoms.append(xlabel_at[-1] + xlab_h)
            top = 0.0
            for t in self.titles:
                if t.axes is ax and t.get_text():
                    top = max(top, 4 * fig.dpi / 72 + self._size(t.get_text(),
                                                                 t.get_fontproperties())[1])
            tops.append(top)
        # Whole pixels: each side of an axes at or beyond what its labels need, and an even
        # width and height, so that what is centred on an axes is too.
        left = math.ceil(pad + lefts[0])
        gaps = [math.ceil(pad + rights[k - 1] + lefts[k]) for k in range(1, len(self.axes))]
        right = pad + rights[-1]
        bottom, top = math.ceil(pad + max(bottoms)), pad + max(tops)
        axes_w = 2 * math.floor((width - left - right - sum(gaps)) / len(self.axes) / 2)
        axes_h = 2 * math.floor((height - bottom - top) / 2)
        if axes_w <= 0 or axes_h <= 0:
            raise ValueError("the figure is too small for its labels")
        x = left
        for k, ax in enumerate(self.axes):
            ax.set_position([x / width, bottom / height, axes_w / width, axes_h / height])
            ax.yaxis.set_label_coords(-ylabel_at[k] / axes_w, 0.5)
            ax.xaxis.set_label_coords(0.5, -xlabel_at[k] / axes_h)
            if k + 1 < len(self.axes):
                x += axes_w + gaps[k]
        return self.fig


class _RowView:
    """A view whose axes sit in a row laid out by :class:`_RowLayout` (``self._layout``)."""

    def set_dpi(self, dpi: float) -> None:
        """Lay the figure out for ``dpi`` pixels per inch, the resolution it is rendered at
        (its margins then fall on whole pixels of the image)."""
        self.fig.set_dpi(dpi)
        self._layout.fit()


class LoopView(_RowView):
    """A step response beside a Bode magnitude plot of one closed loop, redrawn in place.

    Built once; :meth:`update` moves the curves, the markers and the text to a new system
    without re-creating axes, which keeps a slider's redraw fast. An unstable system clears the
    curves and says "unstable" on both axes. The dashed and dotted reference lines (final
    value, 2 % settling time, −3 dB level, bandwidth) are in the legends.

    Parameters
    ----------
    ylabel : str
        Label of the step response's axis.
    omega : array, optional
        Frequencies of the Bode plot (rad/s); default 0.1 to 10⁵ rad/s.
    figsize : (float, float)
        Inches.
    dpi : float
        Pixels per inch of the layout; :meth:`set_dpi` changes it (a gain panel sets its own).
    n : int
        Samples of the step response.
    gain_scale : {"dB", "log"}
        The Bode magnitude in dB (default: compared with the −3 dB line) or as |T| on a log
        axis.
    """

    def __init__(self, *, ylabel: str = "output / reference", omega=None,
                 figsize=(10.0, 3.4), dpi: float = 100.0, n: int = 600,
                 gain_scale: str = "dB"):
        if gain_scale not in ("dB", "log"):
            raise ValueError(f"gain_scale must be 'dB' or 'log', got {gain_scale!r}")
        self.gain_scale = gain_scale
        self.w = np.logspace(-1, 5, 300) if omega is None else np.asarray(omega, dtype=float)
        self.n = n
        self.fig = Figure(figsize=figsize, dpi=dpi)
        self.ax_step, self.ax_bode = self.fig.subplots(1, 2)
        (self.step_line,) = self.ax_step.plot([], [], color="tab:blue")
        self.final_line = self.ax_step.axhline(1.0, color="0.5", ls=LEVEL, lw=0.6,
                                               label="final value")
        self.settle_line = self.ax_step.axvline(0.0, color="tab:blue", ls=INSTANT, lw=1,
                                                label="2 % settling time")
        (self.bode_line,) = self.ax_bode.plot(self.w, np.ones_like(self.w), color="tab:blue")
        self.ax_bode.set_xscale("log")
        if gain_scale == "log":
            self.ax_bode.set_yscale("log")
            self.ax_bode.yaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
            self.ax_bode.yaxis.set_minor_locator(NullLocator())
        level_text = half_power_label(HALF_POWER_DB)
        self.level_line = self.ax_bode.axhline(1.0, color="0.5", ls=LEVEL, lw=0.8,
                                               label=level_text)
        self.bw_line = self.ax_bode.axvline(1.0, color="tab:blue", ls=INSTANT, lw=1,
                                            label="bandwidth")
        self.ax_step.set_xlabel("time (s)")
        self.ax_step.set_ylabel(ylabel)
        self.ax_bode.set_xlabel("frequency ω (rad/s)")
        # Plain-text tick labels: the default log labels are mathtext ("10^2"), whose parsing
        # costs most of a redraw.
        self.ax_bode.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
        self.ax_bode.xaxis.set_minor_locator(NullLocator())  # 48 minor ticks: a third of a redraw
        self.ax_bode.xaxis.set_major_locator(FixedLocator(
            10.0 ** np.arange(math.floor(math.log10(self.w[0])),
                              math.ceil(math.log10(self.w[-1])) + 1)))
        _lean_axes(self.ax_step)
        if gain_scale == "dB":
            _lean_axes(self.ax_bode)
        self.ax_bode.set_ylabel("magnitude (dB)" if gain_scale == "dB" else "magnitude |T|")
        self.ax_bode.set_xlim(self.w[0], self.w[-1])
        for ax in (self.ax_step, self.ax_bode):
            ax.grid(True, which="major", alpha=0.3)  # minor log grid lines cost redraw time
        # Fixed places (a "best" legend would search on every redraw): the step response
        # rises to the top right, the closed-loop magnitude falls to the bottom right.
        self.ax_step.legend(loc="lower right", fontsize=8)
        self.ax_bode.legend(loc="lower left", fontsize=8)
        self.step_title = _title(self.ax_step)
        self.bode_title = _title(self.ax_bode)
        self.warn = [ax.text(0.5, 0.5, "", transform=ax.transAxes, **UNSTABLE_STYLE)
                     for ax in (self.ax_step, self.ax_bode)]
        self._layout = _RowLayout(self.fig, (self.ax_step, self.ax_bode),
                                  (self.step_title, self.bode_title))
        self._layout.fit()

    def update(self, T, label: str = "") -> Figure:
        """Show closed loop ``T``; returns the figure."""
        kind = analysis.stability(T)
        stable = kind == "stable"
        for txt in self.warn:
            txt.set_text("" if stable else "unstable")
        for artist in (self.step_line, self.final_line, self.settle_line, self.bode_line,
                       self.level_line, self.bw_line):
            artist.set_visible(stable)
        for ax in (self.ax_step, self.ax_bode):
            ax.get_legend().set_visible(stable)
        if not stable:
            worst = analysis.poles(T)[np.argmax(analysis.poles(T).real)]
            self.step_title.set_text(f"{label}\nunstable: pole at {format_pole(worst)}")
            self.bode_title.set_text("")
            return self._layout.fit()
        t, y = analysis.simulate_step(T, n=self.n)
        g0 = analysis.dc_gain(T)
        m = response_metrics(t, y, g0, initial=0.0)
        self.step_line.set_data(t, y)
        self.final_line.set_ydata([g0, g0])
        self.settle_line.set_xdata([m.settling_time, m.settling_time])
        self.ax_step.set_xlim(0, t[-1])
        lo, hi = min(0.0, float(y.min())), max(float(y.max()), g0)
        self.ax_step.set_ylim(lo - 0.05 * (hi - lo), hi + 0.08 * (hi - lo))
        self.step_title.set_text(f"{label}\novershoot {m.overshoot:.1f} %, rise "
                                 f"{format_time(m.rise_time)}, settling "
                                 f"{format_time(m.settling_time)}")
        mag = np.maximum(np.abs(analysis.response(T, self.w)), 1e-300)
        level = abs(g0) * 10 ** (HALF_POWER_DB / 20)
        if self.gain_scale == "dB":
            mag_db = 20 * np.log10(mag)
            self.bode_line.set_ydata(mag_db)
            self.level_line.set_ydata([20 * math.log10(level)] * 2)
            top = float(np.max(mag_db))
            self.ax_bode.set_ylim(max(float(np.min(mag_db)), top - 120) - 5, top + 5)
        else:
            self.bode_line.set_ydata(mag)
            self.level_line.set_ydata([level, level])
            top = float(np.max(mag))
            self.ax_bode.set_ylim(max(float(np.min(mag)), top * 1e-6) / 1.8, top * 1.8)
        w_b = analysis.bandwidth(T)
        self.bw_line.set_xdata([w_b, w_b])
        self.bode_title.set_text(f"bandwidth {format_frequency(w_b)}")
        return self._layout.fit()


class TraceView(_RowView):
    """A step test on the (virtual) robot, redrawn in place: the response over its target and
    settling band, and the voltage the controller commanded against the supply limit.

    :meth:`update` takes a one-trial :class:`handson_lab.experiments.StepResult` (use
    ``result.trial(k)`` for one of a batch; ``result.plot()`` draws one this way). A run
    classified as not stable says so in red. The target (dashed), the settling band (dotted)
    and the supply limit (dashed) are in the legends.

    Parameters
    ----------
    ylabel : str
        Label of the response's axis (with its unit).
    v_max : float
        Supply limit (V), drawn at ±``v_max``.
    figsize : (float, float)
        Inches.
    dpi : float
        Pixels per inch of the layout; :meth:`set_dpi` changes it (a gain panel sets its own).
    """

    def __init__(self, *, ylabel: str = "θa (rad, motor)", v_max: float = 24.0,
                 figsize=(10.0, 3.4), dpi: float = 100.0):
        self.fig = Figure(figsize=figsize, dpi=dpi)
        self.ax_y, self.ax_v = self.fig.subplots(1, 2, sharex=True)
        (self.y_line,) = self.ax_y.plot([], [], color="tab:blue", lw=1.2)
        self.target_line = self.ax_y.axhline(0.0, color="0.4", ls=LEVEL, lw=0.8,
                                             label="target")
        self.band = [self.ax_y.axhline(0.0, color="0.6", ls=INSTANT, lw=0.8,
                                       label="settling band" if k == 0 else None)
                     for k in range(2)]
        (self.v_line,) = self.ax_v.plot([], [], color="tab:orange", lw=0.8)
        self.limit_lines = [self.ax_v.axhline(sign * v_max, color="tab:red", ls=LEVEL, lw=0.8,
                                              label=f"±{v_max:g} V supply limit"
                                              if sign > 0 else None)
                            for sign in (1, -1)]
        self.ax_v.set_ylim(-1.15 * v_max, 1.15 * v_max)
        self.ax_y.set_xlabel("time (s)")
        self.ax_v.set_xlabel("time (s)")
        self.ax_y.set_ylabel(ylabel)
        self.ax_v.set_ylabel("voltage command (V)")
        for ax in (self.ax_y, self.ax_v):
            ax.grid(True, alpha=0.3)
        self.title_y = _title(self.ax_y)
        _lean_axes(self.ax_y, self.ax_v)
        self.warn = self.ax_y.text(0.5, 0.5, "", transform=self.ax_y.transAxes,
                                   **UNSTABLE_STYLE)
        # Fixed places: the response settles at the top right; the voltage, after its first
        # burst, stays near zero, so its legend sits just above the lower limit line.
        self.ax_y.legend(loc="lower right", fontsize=8)
        self.ax_v.legend(loc="lower right", bbox_to_anchor=(1.0, 0.1), fontsize=8)
        self._layout = _RowLayout(self.fig, (self.ax_y, self.ax_v), (self.title_y,))
        self._layout.fit()
        # On a redraw the response's axes change whole; of the voltage's only its curve.
        self._blit = _Blit(self.fig, [self.ax_y, self.v_line])

    def png(self, dpi: float) -> bytes:
        """The figure as PNG bytes at ``dpi``, only what changed since the last one drawn
        again (laid out for ``dpi`` first if it was not)."""
        if self.fig.dpi != dpi:
            self.set_dpi(dpi)
        return self._blit.png()

    def update(self, result, label: str = "") -> Figure:
        """Show trial 0 of ``result``; returns the figure."""
        t, y = result.t, result.y[0]
        u = result.trace.command[0]
        m, verdict = result.metrics[0], result.verdicts[0]
        target = result.target
        self.y_line.set_data(*_envelope(t, y))
        self.v_line.set_data(*_envelope(t, u))
        self.target_line.set_ydata([target, target])
        for line, sign in zip(self.band, (1, -1)):
            line.set_ydata([target + sign * m.band] * 2)
        self.ax_y.set_xlim(t[0], t[-1])
        self.ax_y.set_ylim(*_round_limits(min(0.0, float(np.min(y))),
                                          max(float(np.max(y)), target)))
        if verdict.unstable:
            self.warn.set_text(verdict.status)
            self.title_y.set_text(f"{label}\n{verdict.status} from t = "
                                  f"{format_time(verdict.time)}")
        else:
            self.warn.set_text("")
            self.title_y.set_text(f"{label}\novershoot {m.overshoot:.1f} %, rise "
                                  f"{format_time(m.rise_time)}, settling "
                                  f"{format_time(m.settling_time)}")
        return self._layout.fit()
