"""Figures with their key numbers marked: Bode, measured gain, step response, root locus.

Every function returns the ``matplotlib.figure.Figure`` it drew (it does not call ``show``), takes
one system or a list of them, and says "unstable" on the axes where a system is unstable instead
of drawing a diverging curve. Frequencies are in rad/s with Hz beside them; times are computed in
seconds and shown in the unit that fits (:func:`format_time`). Every dashed or dotted reference
line (a final value, a settling band, the −3 dB level, a bandwidth, a supply limit) has a legend
entry, and every figure is laid out so that no label is cut at its edge.
"""

from __future__ import annotations

import math
import re

import control
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import FixedLocator, FuncFormatter, MaxNLocator, NullLocator
from matplotlib.transforms import ScaledTranslation

from . import analysis
from .checks import frequency_grid

__all__ = ["bode_plot", "gain_plot", "step_plot", "root_locus_plot", "mark_unstable",
           "format_time", "format_quantity", "LoopView", "TraceView"]

_UNSTABLE_STYLE = dict(color="tab:red", fontsize=16, fontweight="bold", ha="center",
                       va="center")
#: Style of the reference lines: dashed for a level (final value, −3 dB, supply limit),
#: dotted for an instant or a frequency (settling time, bandwidth) and for a band.
_LEVEL, _INSTANT = "--", ":"
_REF_COLOR = "0.35"  # legend proxies for reference lines drawn in each curve's own colour
_MINUS = "\N{MINUS SIGN}"


# ---------------------------------------------------------------------------------------------
# Numbers as a student reads them
# ---------------------------------------------------------------------------------------------

_SUPERSCRIPT = str.maketrans("-0123456789", "\N{SUPERSCRIPT MINUS}⁰¹²³⁴⁵⁶⁷⁸⁹")


def _significant(x: float, sig: int) -> str:
    """``x`` in plain decimal notation rounded to ``sig`` significant figures (no exponent):
    0.490, 2.51, 1230."""
    if x == 0:
        return "0"
    exponent = math.floor(math.log10(abs(x)))
    decimals = sig - 1 - exponent
    x = round(x, decimals)
    if x != 0 and math.floor(math.log10(abs(x))) != exponent:  # 9.996 -> 10.0: one digit more
        decimals -= 1
    text = f"{x:.{max(decimals, 0)}f}"
    return text.replace("-", _MINUS)


def format_quantity(value: float, unit: str = "", sig: int = 3) -> str:
    """A number with ``sig`` significant figures and its unit, readable at any size.

    Plain decimals from 0.001 to 99 999 (``0.490 V/rad``, ``3000 V/rad``); outside that range a
    power of ten (``1.00×10⁻⁵ V·s/rad``), never Python's ``1e-05``.

    Parameters
    ----------
    value : float
        The number, in ``unit``.
    unit : str
        Written after the number (a no-break space between); empty for none.
    sig : int
        Significant figures (at least 1).

    See Also
    --------
    format_time : a duration in µs, ms or s.
    """
    if sig < 1:
        raise ValueError(f"sig must be at least 1, got {sig!r}")
    value = float(value)
    tail = f"\N{NO-BREAK SPACE}{unit}" if unit else ""
    if math.isnan(value):
        return "n/a"
    if math.isinf(value):
        return ("\N{INFINITY}" if value > 0 else _MINUS + "\N{INFINITY}") + tail
    if value == 0:
        return "0" + tail
    # Round first, then choose the notation: 0.00099996 is "0.00100", not "1.00×10⁻³".
    value = round(value, sig - 1 - math.floor(math.log10(abs(value))))
    exponent = math.floor(math.log10(abs(value)))
    if -3 <= exponent < 5:
        return _significant(value, sig) + tail
    mantissa = f"{value / 10.0**exponent:.{sig - 1}f}".replace("-", _MINUS)
    return (mantissa + "\N{MULTIPLICATION SIGN}10" + str(exponent).translate(_SUPERSCRIPT)
            + tail)


def format_time(seconds: float, sig: int = 3) -> str:
    """A duration in the unit that fits: ns, µs, ms or s, with ``sig`` significant figures.

    ``format_time(3.44) == "3.44 s"``, ``format_time(0.00344) == "3.44 ms"``,
    ``format_time(2.5e-5) == "25.0 µs"``; ``inf`` (a response that does not settle within the
    record) reads "beyond the record", NaN reads "n/a".

    Parameters
    ----------
    seconds : float
        The duration in s.
    sig : int
        Significant figures.

    See Also
    --------
    format_quantity : any number with its unit.
    """
    t = float(seconds)
    if math.isnan(t):
        return "n/a"
    if math.isinf(t):
        return "beyond the record" if t > 0 else f"{_MINUS}\N{INFINITY} s"
    if t == 0:
        return "0\N{NO-BREAK SPACE}s"
    for scale, unit in ((1.0, "s"), (1e-3, "ms"), (1e-6, "µs"), (1e-9, "ns")):
        # Round first: 0.9996 s is "1.00 s", not "1000 ms".
        if abs(float(_significant(t / scale, sig).replace(_MINUS, "-"))) >= 1 or unit == "ns":
            return f"{_significant(t / scale, sig)}\N{NO-BREAK SPACE}{unit}"
    raise AssertionError("unreachable")


def _fmt_freq(w):
    return f"{w:.3g} rad/s ({w / (2 * math.pi):.3g} Hz)"


def _fmt_pole(p) -> str:
    """A pole in rad/s: ``12.5 rad/s`` on the real axis, ``−3 ± 40j rad/s`` off it."""
    p = complex(p)
    re_text = format_quantity(p.real)
    if abs(p.imag) <= 1e-9 * max(1.0, abs(p)):
        return f"{re_text} rad/s"
    return f"{re_text} ± {format_quantity(abs(p.imag))}j rad/s"


def _math_symbol(label: str) -> str:
    """``K_p`` -> ``$K_p$`` (typeset with its subscript); anything else unchanged."""
    return f"${label}$" if re.fullmatch(r"[A-Za-z]+_\{?[A-Za-z0-9]+\}?", label) else label


def _db_text(level_db: float) -> str:
    return f"{level_db:+.2f}".replace("-", _MINUS)


# ---------------------------------------------------------------------------------------------
# Figure building blocks
# ---------------------------------------------------------------------------------------------

def _as_list(x):
    if isinstance(x, (list, tuple)):
        return list(x)
    return [x]


def _labels(labels, n, prefix="G"):
    if labels is None:
        return [prefix if n == 1 else f"{prefix}{i + 1}" for i in range(n)]
    labels = _as_list(labels)
    if len(labels) != n:
        raise ValueError(f"{len(labels)} labels for {n} systems")
    return labels


def _new_figure(nrows=1, figsize=(7.0, 4.0), sharex=True):
    # Figure() rather than plt.subplots(): the pyplot state machine would keep every figure
    # alive (and draw each twice in a notebook); callers display the returned figure.
    # Constrained layout keeps every label inside the figure.
    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(nrows, 1, sharex=sharex, squeeze=False)[:, 0]
    return fig, axes


def _curve_widths(n: int) -> list[float]:
    """Line widths for ``n`` curves on one axes, the first the widest: curves that coincide
    (a reduced model on its full one) stay visible as a thin line on a wide one."""
    if n == 1:
        return [1.5]
    return [1.2 + 1.3 * (n - 1 - k) / (n - 1) for k in range(n)]


def _reference_entries(ax, entries, n_curves):
    """Legend handles for reference lines: the line itself when there is one curve, a grey
    proxy of its style ("in each curve's colour") when several curves each have one."""
    handles = []
    for artist, label in entries:
        if artist is None:
            continue
        if n_curves == 1:
            artist.set_label(label)
            handles.append(artist)
        else:
            handles.append(Line2D([], [], color=_REF_COLOR, ls=artist.get_linestyle(),
                                  lw=artist.get_linewidth(), marker=artist.get_marker(),
                                  label=f"{label} (each curve's colour)"))
    return handles


def _legend(ax, extra=(), **kw):
    handles, _ = ax.get_legend_handles_labels()
    seen = {id(h) for h in handles}
    handles += [h for h in extra if id(h) not in seen]
    return ax.legend(handles=handles, **kw)


def mark_unstable(ax, text: str = "unstable") -> None:
    """Write ``text`` across the middle of ``ax`` (used instead of a diverging curve)."""
    ax.text(0.5, 0.5, text, transform=ax.transAxes, **_UNSTABLE_STYLE)


def _mark_bandwidth(ax, w_b, level_db, color, text, k=0):
    line = ax.axvline(w_b, color=color, ls=_INSTANT, lw=1)
    ax.plot([w_b], [level_db], "o", color=color, ms=5)
    # Below and left of the marker, under the flat low-frequency part of the curve (above it
    # the text would run into the axes' top edge); each further curve's one line lower, so
    # near-equal bandwidths do not collide.
    ax.annotate(text, (w_b, level_db), textcoords="offset points", xytext=(-5, -6 - 12 * k),
                ha="right", va="top", color=color, fontsize=9)
    return line


def _half_power_label(level_db):
    if abs(level_db - analysis.HALF_POWER_DB) < 1e-9:
        return f"half-power level (DC gain {_db_text(level_db)} dB)"
    return f"DC gain {_db_text(level_db)} dB"


# ---------------------------------------------------------------------------------------------
# Static figures
# ---------------------------------------------------------------------------------------------

def bode_plot(systems, labels=None, *, omega=None, mark_bandwidth: bool = True,
              level_db: float = analysis.HALF_POWER_DB, phase: bool = True,
              title: str | None = None) -> Figure:
    """Bode plot of one or more SISO systems, with the −3 dB level and the bandwidth marked.

    The −3 dB level (dashed) is drawn relative to each system's DC gain; the bandwidth (first
    crossing of that level, dotted) is marked and labelled in rad/s and Hz. Systems without a
    finite DC gain (an integrator) are drawn without the marker; unstable ones are labelled
    "unstable". Several systems share the axes, the first drawn widest so that curves that
    coincide both stay visible.

    Parameters
    ----------
    systems : system or list of systems
    labels : str or list of str, optional
    omega : array, optional
        Frequencies in rad/s; default spans every pole and zero.
    mark_bandwidth : bool
        Draw the level and the bandwidth.
    level_db : float
        The level below the DC gain (dB); default half power, −3.01 dB.
    phase : bool
        Add the phase plot below the magnitude.
    title : str, optional

    See Also
    --------
    handson_lab.analysis.bandwidth : the number marked.
    """
    systems = _as_list(systems)
    labels = _labels(labels, len(systems))
    w = np.asarray(omega, dtype=float) if omega is not None else frequency_grid(*systems, n=600)
    fig, axes = _new_figure(2 if phase else 1, figsize=(7.0, 5.0 if phase else 3.6))
    ax_m = axes[0]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    widths = _curve_widths(len(systems))
    any_unstable = False
    level_line = bw_line = None
    for k, (sys, label) in enumerate(zip(systems, labels)):
        c = colors[k % len(colors)]
        resp = control.frequency_response(sys, w)
        mag = np.asarray(resp.magnitude).reshape(-1)
        ph = np.unwrap(np.asarray(resp.phase).reshape(-1)) * 180 / math.pi
        stable = analysis.is_stable(sys)
        any_unstable |= not stable
        ax_m.semilogx(w, 20 * np.log10(mag), color=c, lw=widths[k], zorder=2 + k,
                      label=label + ("" if stable else " (unstable)"))
        if phase:
            axes[1].semilogx(w, ph, color=c, lw=widths[k], zorder=2 + k)
        g0 = abs(analysis.dc_gain(sys))
        if mark_bandwidth and stable and math.isfinite(g0) and g0 > 0:
            level = 20 * math.log10(g0) + level_db
            level_line = ax_m.axhline(level, color=c, ls=_LEVEL, lw=0.8, alpha=0.7)
            w_b = analysis.bandwidth(sys, level_db=level_db)
            if math.isfinite(w_b) and w[0] <= w_b <= w[-1]:
                bw_line = _mark_bandwidth(ax_m, w_b, level, c,
                                          f"$\\omega_b$ = {_fmt_freq(w_b)}", k)
    if any_unstable and len(systems) == 1:
        mark_unstable(ax_m, "unstable: no steady sinusoidal response")
    ax_m.set_ylabel("magnitude (dB)")
    ax_m.grid(True, which="both", alpha=0.3)
    refs = _reference_entries(ax_m, [(level_line, _half_power_label(level_db)),
                                     (bw_line, "bandwidth $\\omega_b$")], len(systems))
    _legend(ax_m, refs, loc="lower left", fontsize=8)
    if phase:
        axes[1].set_ylabel("phase (deg)")
        axes[1].grid(True, which="both", alpha=0.3)
    axes[-1].set_xlabel("frequency $\\omega$ (rad/s)")
    _hz_axis(ax_m)
    if title:
        ax_m.set_title(title)
    return fig


def _hz_axis(ax):
    sec = ax.secondary_xaxis("top", functions=(lambda w: w / (2 * math.pi),
                                               lambda f: f * 2 * math.pi))
    sec.set_xlabel("frequency (Hz)", fontsize=9)


def _split_unit(label: str) -> tuple[str, str]:
    """``"gain |ω/V| ((rad/s)/V)"`` -> ``("gain |ω/V|", "(rad/s)/V")``: a trailing
    parenthesised unit (parentheses may nest), or ``(label, "")``."""
    label = label.rstrip()
    if not label.endswith(")"):
        return label, ""
    depth = 0
    for i in range(len(label) - 1, -1, -1):
        depth += {")": 1, "(": -1}.get(label[i], 0)
        if depth == 0:
            return label[:i].rstrip(), label[i + 1:-1]
    return label, ""


_DEFAULT_GAIN_LABEL = "gain |G| (output/input)"


def _db_label(gain_label: str) -> str:
    """The axis label of a gain in dB: the gain's unit becomes the dB reference."""
    name, unit = _split_unit(gain_label)
    if gain_label == _DEFAULT_GAIN_LABEL or not unit:
        return f"{name} (dB)"
    return f"{name} (dB re 1 {unit})"


def gain_plot(freq, gains, labels=None, *, freq_unit: str = "Hz", mark_bandwidth: bool = True,
              level_db: float = analysis.HALF_POWER_DB, reference: float | None = None,
              title: str | None = None, gain_label: str = _DEFAULT_GAIN_LABEL,
              scale: str | None = None) -> Figure:
    """Bode gain plot of measured data against log frequency, with the −3 dB level marked.

    The gain is shown in dB where the −3 dB level is drawn (a student compares the two), and on
    a logarithmic axis of the linear gain otherwise or when asked (``scale="log"``). Several
    data sets share the axes with different markers, the first drawn widest, so that sets
    that coincide both stay visible.

    Parameters
    ----------
    freq : array or list of arrays
        Frequencies in ``freq_unit`` ("Hz" or "rad/s"), ascending.
    gains : array or list of arrays
        Measured gains, linear (not dB).
    labels : str or list of str, optional
    freq_unit : str
    mark_bandwidth : bool
        Draw the level (dashed) and the bandwidth (dotted).
    level_db : float
        The level below the reference (dB); default half power, −3.01 dB.
    reference : float, optional
        The gain the −3 dB level is taken from (linear); default: each data set's
        lowest-frequency gain.
    title : str, optional
    gain_label : str
        The gain's name and unit, e.g. ``"|θa / θref|"`` or ``"gain |ω/V| ((rad/s)/V)"``; in dB
        the unit becomes the reference ("dB re 1 (rad/s)/V").
    scale : {"dB", "log"}, optional
        Default: "dB" when the level is marked, "log" otherwise.

    See Also
    --------
    handson_lab.analysis.bandwidth_from_gains : the number marked.
    """
    if freq_unit not in ("Hz", "rad/s"):
        raise ValueError(f"freq_unit must be 'Hz' or 'rad/s', got {freq_unit!r}")
    if scale is None:
        scale = "dB" if mark_bandwidth else "log"
    if scale not in ("dB", "log"):
        raise ValueError(f"scale must be 'dB' or 'log', got {scale!r}")
    gains_l = gains if (isinstance(gains, (list, tuple)) and np.ndim(gains[0]) == 1) else [gains]
    freq_l = freq if (isinstance(freq, (list, tuple)) and np.ndim(freq[0]) == 1) else [freq]
    if len(freq_l) == 1 and len(gains_l) > 1:
        freq_l = freq_l * len(gains_l)
    if len(freq_l) != len(gains_l):
        raise ValueError(f"{len(freq_l)} frequency arrays for {len(gains_l)} gain arrays")
    labels = _labels(labels, len(gains_l), prefix="data")
    fig, (ax,) = _new_figure(1, figsize=(7.0, 3.8))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    widths = _curve_widths(len(gains_l))
    markers = "osD^v"
    to_axis = (lambda g: 20 * np.log10(g)) if scale == "dB" else (lambda g: g)
    level_line = bw_line = None
    for k, (f, g, label) in enumerate(zip(freq_l, gains_l, labels)):
        c = colors[k % len(colors)]
        f = np.asarray(f, dtype=float)
        g = np.asarray(g, dtype=float)
        ax.plot(f, to_axis(g), "-", marker=markers[k % len(markers)], ms=2.5 + widths[k],
                mfc="none" if k else c, lw=widths[k], color=c, label=label, zorder=2 + k)
        if mark_bandwidth:
            ref = g[0] if reference is None else reference
            lvl = ref * 10 ** (level_db / 20)
            level_line = ax.axhline(to_axis(lvl), color=c, ls=_LEVEL, lw=0.8, alpha=0.7)
            fb = analysis.bandwidth_from_gains(f, g, level_db=level_db, reference=reference)
            if math.isfinite(fb):
                bw_line = _mark_bandwidth(ax, fb, to_axis(lvl), c,
                                          f"bandwidth {fb:.3g} {freq_unit}", k)
    ax.set_xscale("log")
    if scale == "log":
        ax.set_yscale("log")
    ax.set_xlabel(f"frequency ({freq_unit})")
    ax.set_ylabel(_db_label(gain_label) if scale == "dB" else gain_label)
    ax.grid(True, which="both", alpha=0.3)
    ref_name = "reference" if reference is not None else "lowest-frequency gain"
    refs = _reference_entries(ax, [(level_line, f"{ref_name} {_db_text(level_db)} dB"),
                                   (bw_line, "bandwidth")], len(gains_l))
    _legend(ax, refs, loc="lower left", fontsize=8)
    if title:
        ax.set_title(title)
    return fig


def _origin_cancelled(sys):
    """``sys`` with the pole-zero pairs at the integrator point (s = 0, or z = 1 sampled)
    divided out (the same system when there is no such pair).

    ``s * G(s)`` for a position transfer function ``G`` with a pole at the origin is a speed
    that settles; its coefficients still hold the cancelling pair, which the poles alone would
    read as an integrator.
    """
    num, den = analysis.tf_coefficients(sys)
    p = analysis.poles(sys)
    zeros = np.roots(num) if num.size > 1 and np.any(num) else np.array([])
    sampled = sys.isdtime(strict=True)
    root = 1.0 if sampled else 0.0
    # The tolerances of analysis.classify: round-off relative to the fastest pole, or to the
    # unit circle.
    tol = 1e-9 if sampled else 1e-12 * max([1.0, *np.abs(p)])
    n_poles = int(np.count_nonzero(np.abs(p - root) < tol))
    n_zeros = int(np.count_nonzero(np.abs(zeros - root) < tol))
    pairs = min(n_poles, n_zeros)
    if pairs == 0:
        return sys
    factor = [1.0, -root]
    for _ in range(pairs):
        num = np.polydiv(num, factor)[0]
        den = np.polydiv(den, factor)[0]
    return control.tf(num, den, sys.dt if sampled else 0)


def step_plot(systems, labels=None, *, T: float | None = None, annotate: bool = True,
              amplitude: float = 1.0, ylabel: str = "output", title: str | None = None,
              n: int = 1500) -> Figure:
    """Step responses on one axes, with overshoot, rise time and settling time annotated.

    Each stable system's legend entry gives its overshoot (%), 10–90 % rise time and 2 %
    settling time; the peak (triangle), the final value (dashed) and the settling instant
    (dotted) are marked on its curve. A system whose output integrates (a pole at the origin
    left after cancelling pole-zero pairs there, e.g. a position driven by a voltage) is drawn
    without final value and said to integrate; ``s * G`` of such a position, a speed, settles
    and is annotated like any stable response. An unstable system is not simulated: its entry
    says "unstable" and the axes say so too.

    Parameters
    ----------
    systems : system or list of systems
    labels : str or list of str, optional
    T : float, optional
        Horizon in s; default: long enough for the slowest stable system to settle.
    annotate : bool
        Write the metrics into the legend and mark them.
    amplitude : float
        Size of the step (in the input's unit); the response is scaled by it.
    ylabel, title : str
    n : int
        Samples of each simulated response.

    See Also
    --------
    handson_lab.analysis.response_metrics : the numbers annotated.
    """
    systems = _as_list(systems)
    labels = _labels(labels, len(systems))
    reduced = [_origin_cancelled(s) for s in systems]
    kinds = [analysis.classify(r) for r in reduced]
    if T is None:
        horizons = [analysis.default_step_time(r) for r, k in zip(reduced, kinds)
                    if k != "unstable"]
        T = max(horizons) if horizons else 1.0
    fig, (ax,) = _new_figure(1, figsize=(7.0, 3.8))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    widths = _curve_widths(len(systems))
    final_line = settle_line = peak_mark = None
    for k, (sys, label, kind) in enumerate(zip(reduced, labels, kinds)):
        c = colors[k % len(colors)]
        if kind == "unstable":
            unstable_poles = analysis.poles(sys)
            worst = unstable_poles[np.argmax(unstable_poles.real)]
            ax.plot([], [], color=c, label=f"{label}: unstable (pole at {_fmt_pole(worst)})")
            continue
        t, y = analysis.simulate_step(sys, T, n=n)
        y = amplitude * y
        if kind == "integrating":
            ax.plot(t, y, color=c, lw=widths[k], zorder=2 + k,
                    label=f"{label} (integrates: no final value)")
            continue
        target = amplitude * analysis.dc_gain(sys)
        m = analysis.response_metrics(t, y, target, initial=0.0)
        text = (f"{label}: overshoot {m.overshoot:.1f} %, rise {format_time(m.rise_time)}, "
                f"settling {format_time(m.settling_time)}") if annotate else label
        ax.plot(t, y, color=c, lw=widths[k], zorder=2 + k, label=text)
        if annotate:
            if m.overshoot > 0.1:
                (peak_mark,) = ax.plot([m.peak_time], [m.peak], "^", color=c, ms=5, ls="none")
            if math.isfinite(m.settling_time):
                settle_line = ax.axvline(m.settling_time, color=c, ls=_INSTANT, lw=1)
            final_line = ax.axhline(target, color=c, ls=_LEVEL, lw=0.6, alpha=0.6)
    if all(k == "unstable" for k in kinds):
        mark_unstable(ax)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    refs = _reference_entries(ax, [(final_line, "final value"),
                                   (settle_line, "2 % settling time"),
                                   (peak_mark, "peak")], len(systems))
    _legend(ax, refs, loc="lower right", fontsize=8)
    if title:
        ax.set_title(title)
    return fig


def _locus_gains(G, crossing):
    num, den = analysis.tf_coefficients(G)
    if crossing.bounded:
        k0 = crossing.gain
    else:
        # A gain scale at which K*N is comparable with D: where the locus does its moving.
        k0 = abs(den[-1] / num[-1]) if num[-1] != 0 and den[-1] != 0 else 1.0
        k0 = k0 if k0 > 0 else 1.0
    return np.concatenate([[0.0], k0 * np.logspace(-6, 3, 1500)])


def _gain_unit_text(gain_unit: str | None) -> str:
    if gain_unit is None or not gain_unit.strip():
        return " (unit not given)"
    if gain_unit.strip() in ("1", "dimensionless", "-"):
        return " (dimensionless)"
    return f" {gain_unit.strip()}"


def root_locus_plot(G, *, gain_unit: str | None = "", xlim=None, ylim=None,
                    title: str | None = None, label: str = "K") -> Figure:
    """Root locus of 1 + K G(s) = 0 for K >= 0, with the gain at the imaginary-axis crossing.

    Open-loop poles are crosses, zeros circles. Where the locus crosses into the right half
    plane, the crossing points are marked with K, its unit and the frequency; where it never
    does, the axes say "stable for every gain". ``xlim``/``ylim`` (rad/s) zoom on a region; the
    locus itself is computed over the whole gain range either way.

    Parameters
    ----------
    G : SISO system
        The loop transfer function without the gain.
    gain_unit : str
        The unit of K (e.g. ``"V/rad"``); ``"1"`` for a dimensionless gain. Without one the
        label says "(unit not given)" rather than show a bare number.
    xlim, ylim : (float, float), optional
    title : str, optional
    label : str
        The gain's name; ``"K_p"`` is typeset with its subscript.

    See Also
    --------
    handson_lab.analysis.p_gain_limit : the crossing marked.
    """
    crossing = analysis.p_gain_limit(G)
    gains = _locus_gains(G, crossing)
    data = control.root_locus_map(G, gains=gains)
    loci = np.asarray(data.loci)
    fig, (ax,) = _new_figure(1, figsize=(6.5, 4.8))
    for j in range(loci.shape[1]):
        ax.plot(loci[:, j].real, loci[:, j].imag, "-", color="tab:blue", lw=1.3,
                label="root locus" if j == 0 else None)
    p = analysis.poles(G)
    num, _ = analysis.tf_coefficients(G)
    z = np.roots(num) if len(num) > 1 else np.array([])
    ax.plot(p.real, p.imag, "x", color="k", ms=8, mew=2, ls="none", label="open-loop poles")
    if z.size:
        ax.plot(z.real, z.imag, "o", mfc="none", color="k", ms=8, mew=1.5, ls="none",
                label="zeros")
    ax.axvline(0, color="0.5", lw=0.8)
    ax.axhline(0, color="0.5", lw=0.8)
    unit = _gain_unit_text(gain_unit)
    symbol = _math_symbol(label)
    if crossing.bounded:
        w = crossing.omega
        ax.plot([0, 0], [w, -w], "s", color="tab:red", ms=7, ls="none",
                label=f"stability limit {symbol} = {crossing.gain:.4g}{unit}")
        ax.annotate(f"{symbol} = {crossing.gain:.4g}{unit}\nat $\\omega$ = {w:.4g} rad/s "
                    f"({w / (2 * math.pi):.4g} Hz)",
                    (0, w), textcoords="offset points", xytext=(8, 4), color="tab:red",
                    fontsize=9)
    else:
        ax.text(0.02, 0.95, f"stable for every gain {symbol} > 0", transform=ax.transAxes,
                color="tab:green", fontsize=11, fontweight="bold", va="top")
    if xlim is not None:
        ax.set_xlim(xlim)
    if ylim is not None:
        ax.set_ylim(ylim)
    ax.set_xlabel("Re(s) (rad/s)")
    ax.set_ylabel("Im(s) (rad/s)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    if title:
        ax.set_title(title)
    return fig


# ---------------------------------------------------------------------------------------------
# Views redrawn in place by the sliders
# ---------------------------------------------------------------------------------------------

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
    in the margins are measured (tick labels, axis labels, the titles), from a cache of text
    sizes, and the axes and their axis labels are placed from those sizes; matplotlib then
    need not search for the axis labels' places either.
    """

    PAD = 5.0  # px (at 100 dpi) kept free at the figure's edge and between neighbours

    def __init__(self, fig, axes, titles=()):
        from matplotlib.backends.backend_agg import RendererAgg

        self.fig, self.axes, self.titles = fig, list(axes), list(titles)
        self._renderer = RendererAgg(1, 1, fig.dpi)
        self._sizes: dict = {}

    def _size(self, text: str, prop) -> tuple[float, float]:
        """Width and height (px) of ``text`` set in ``prop``; several lines stacked."""
        key = (text, hash(prop))
        if key not in self._sizes:
            lines = text.split("\n")
            line_h = self._renderer.get_text_width_height_descent("lp", prop, False)[1]
            w = max(self._renderer.get_text_width_height_descent(
                s, prop, s.count("$") >= 2 and s.count("$") % 2 == 0)[0] for s in lines)
            self._sizes[key] = (w, line_h * (1 + 1.2 * (len(lines) - 1)))
        return self._sizes[key]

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
            ylabel_at.append(yreach + yw + label_pad)
            xlabel_at.append(xreach + xh + ax.xaxis.labelpad * fig.dpi / 72)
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
        left = pad + lefts[0]
        gaps = [pad + rights[k - 1] + lefts[k] for k in range(1, len(self.axes))]
        right = pad + rights[-1]
        bottom, top = pad + max(bottoms), pad + max(tops)
        axes_w = (width - left - right - sum(gaps)) / len(self.axes)
        axes_h = height - bottom - top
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


class LoopView:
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
    n : int
        Samples of the step response.
    gain_scale : {"dB", "log"}
        The Bode magnitude in dB (default: compared with the −3 dB line) or as |T| on a log
        axis.
    """

    def __init__(self, *, ylabel: str = "output / reference", omega=None,
                 figsize=(10.0, 3.4), n: int = 600, gain_scale: str = "dB"):
        if gain_scale not in ("dB", "log"):
            raise ValueError(f"gain_scale must be 'dB' or 'log', got {gain_scale!r}")
        self.gain_scale = gain_scale
        self.w = np.logspace(-1, 5, 300) if omega is None else np.asarray(omega, dtype=float)
        self.n = n
        self.fig = Figure(figsize=figsize)
        self.ax_step, self.ax_bode = self.fig.subplots(1, 2)
        (self.step_line,) = self.ax_step.plot([], [], color="tab:blue")
        self.final_line = self.ax_step.axhline(1.0, color="0.5", ls=_LEVEL, lw=0.6,
                                               label="final value")
        self.settle_line = self.ax_step.axvline(0.0, color="tab:blue", ls=_INSTANT, lw=1,
                                                label="2 % settling time")
        (self.bode_line,) = self.ax_bode.plot(self.w, np.ones_like(self.w), color="tab:blue")
        self.ax_bode.set_xscale("log")
        if gain_scale == "log":
            self.ax_bode.set_yscale("log")
            self.ax_bode.yaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
            self.ax_bode.yaxis.set_minor_locator(NullLocator())
        level_text = _half_power_label(analysis.HALF_POWER_DB)
        self.level_line = self.ax_bode.axhline(1.0, color="0.5", ls=_LEVEL, lw=0.8,
                                               label=level_text)
        self.bw_line = self.ax_bode.axvline(1.0, color="tab:blue", ls=_INSTANT, lw=1,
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
        self.warn = [ax.text(0.5, 0.5, "", transform=ax.transAxes, **_UNSTABLE_STYLE)
                     for ax in (self.ax_step, self.ax_bode)]
        self._layout = _RowLayout(self.fig, (self.ax_step, self.ax_bode),
                                  (self.step_title, self.bode_title))
        self._layout.fit()

    def update(self, T, label: str = "") -> Figure:
        """Show closed loop ``T``; returns the figure."""
        kind = analysis.classify(T)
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
            self.step_title.set_text(f"{label}\nunstable: pole at {_fmt_pole(worst)}")
            self.bode_title.set_text("")
            return self._layout.fit()
        t, y = analysis.simulate_step(T, n=self.n)
        g0 = analysis.dc_gain(T)
        m = analysis.response_metrics(t, y, g0, initial=0.0)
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
        level = abs(g0) * 10 ** (analysis.HALF_POWER_DB / 20)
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
        self.bode_title.set_text(f"bandwidth {_fmt_freq(w_b)}")
        return self._layout.fit()


class TraceView:
    """A step test on the (virtual) robot, redrawn in place: the response over its target and
    settling band, and the voltage the controller commanded against the supply limit.

    :meth:`update` takes a one-trial :class:`handson_lab.experiments.StepResult` (use
    ``result.trial(k)`` for one of a batch). A run classified as not stable says so in red. The
    target (dashed), the settling band (dotted) and the supply limit (dashed) are in the
    legends.

    Parameters
    ----------
    ylabel : str
        Label of the response's axis (with its unit).
    v_max : float
        Supply limit (V), drawn at ±``v_max``.
    figsize : (float, float)
        Inches.
    """

    def __init__(self, *, ylabel: str = "θa (rad, motor)", v_max: float = 24.0,
                 figsize=(10.0, 3.4)):
        self.fig = Figure(figsize=figsize)
        self.ax_y, self.ax_v = self.fig.subplots(1, 2, sharex=True)
        (self.y_line,) = self.ax_y.plot([], [], color="tab:blue", lw=1.2)
        self.target_line = self.ax_y.axhline(0.0, color="0.4", ls=_LEVEL, lw=0.8,
                                             label="target")
        self.band = [self.ax_y.axhline(0.0, color="0.6", ls=_INSTANT, lw=0.8,
                                       label="settling band" if k == 0 else None)
                     for k in range(2)]
        (self.v_line,) = self.ax_v.plot([], [], color="tab:orange", lw=0.8)
        self.limit_lines = [self.ax_v.axhline(sign * v_max, color="tab:red", ls=_LEVEL, lw=0.8,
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
                                   **_UNSTABLE_STYLE)
        # Fixed places: the response settles at the top right; the voltage, after its first
        # burst, stays near zero, so its legend sits just above the lower limit line.
        self.ax_y.legend(loc="lower right", fontsize=8)
        self.ax_v.legend(loc="lower right", bbox_to_anchor=(1.0, 0.1), fontsize=8)
        self._layout = _RowLayout(self.fig, (self.ax_y, self.ax_v), (self.title_y,))
        self._layout.fit()

    def update(self, result, label: str = "") -> Figure:
        """Show trial 0 of ``result``; returns the figure."""
        t, y = result.t, result.y[0]
        u = result.trace.command[0]
        m, verdict = result.metrics[0], result.verdicts[0]
        target = result.target
        self.y_line.set_data(t, y)
        self.v_line.set_data(t, u)
        self.target_line.set_ydata([target, target])
        for line, sign in zip(self.band, (1, -1)):
            line.set_ydata([target + sign * m.band] * 2)
        self.ax_y.set_xlim(t[0], t[-1])
        lo, hi = min(0.0, float(np.min(y))), max(float(np.max(y)), target)
        span = (hi - lo) or 1.0
        self.ax_y.set_ylim(lo - 0.05 * span, hi + 0.1 * span)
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
