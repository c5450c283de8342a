"""Figures with their key numbers marked: Bode, measured gain, step response, root locus.

Every function returns the ``matplotlib.figure.Figure`` it drew (it does not call ``show``), takes
one system or a list of them, and says "unstable" on the axes where a system is unstable instead
of drawing a diverging curve. Frequencies are in rad/s with Hz beside them; times are computed in
seconds and shown in the unit that fits (:func:`~handson_lab.style.format_time`). Every dashed
or dotted reference line (a final value, a settling band, the −3 dB level, a bandwidth, a supply
limit) has a legend entry, and every figure is laid out so that no label is cut at its edge.
What a slider redraws is in :mod:`handson_lab.views`; the results of the robot's experiments
draw themselves through these functions (``SweepResult.plot()``, ``RippleScan.plot()``).
"""

from __future__ import annotations

import math

import control
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from . import analysis
from .analysis import frequency_grid
from .measure.step import response_metrics
from .measure.sweep import HALF_POWER_DB, measured_bandwidth
from .style import (DEFAULT_GAIN_LABEL, INSTANT, LEVEL, REF_COLOR, UNSTABLE_STYLE, db_label,
                    db_text, format_frequency, format_pole, format_time, gain_unit_text,
                    half_power_label, math_symbol)

__all__ = ["bode_plot", "gain_plot", "step_plot", "root_locus_plot", "ripple_plot",
           "mark_unstable"]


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
            handles.append(Line2D([], [], color=REF_COLOR, ls=artist.get_linestyle(),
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
    ax.text(0.5, 0.5, text, transform=ax.transAxes, **UNSTABLE_STYLE)


def _mark_bandwidth(ax, w_b, level_db, color, text, k=0):
    line = ax.axvline(w_b, color=color, ls=INSTANT, lw=1)
    ax.plot([w_b], [level_db], "o", color=color, ms=5)
    # Below and left of the marker, under the flat low-frequency part of the curve (above it
    # the text would run into the axes' top edge); each further curve's one line lower, so
    # near-equal bandwidths do not collide.
    if text:
        ax.annotate(text, (w_b, level_db), textcoords="offset points", xytext=(-5, -6 - 12 * k),
                    ha="right", va="top", color=color, fontsize=9)
    return line


# ---------------------------------------------------------------------------------------------
# Static figures
# ---------------------------------------------------------------------------------------------

def bode_plot(systems, labels=None, *, omega=None, mark_bandwidth: bool = True,
              level_db: float = HALF_POWER_DB, phase: bool = True,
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
            level_line = ax_m.axhline(level, color=c, ls=LEVEL, lw=0.8, alpha=0.7)
            w_b = analysis.bandwidth(sys, level_db=level_db)
            if math.isfinite(w_b) and w[0] <= w_b <= w[-1]:
                bw_line = _mark_bandwidth(ax_m, w_b, level, c,
                                          f"$\\omega_b$ = {format_frequency(w_b)}", k)
    if any_unstable and len(systems) == 1:
        mark_unstable(ax_m, "unstable: no steady sinusoidal response")
    ax_m.set_ylabel("magnitude (dB)")
    ax_m.grid(True, which="both", alpha=0.3)
    refs = _reference_entries(ax_m, [(level_line, half_power_label(level_db)),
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


def gain_plot(freq, gains, labels=None, *, freq_unit: str = "Hz", mark_bandwidth: bool = True,
              level_db: float = HALF_POWER_DB, reference: float | None = None,
              title: str | None = None, gain_label: str = DEFAULT_GAIN_LABEL,
              scale: str | None = None, phases=None,
              bandwidth_in_legend: bool = False) -> Figure:
    """Bode gain plot of measured data against log frequency, with the −3 dB level marked.

    The gain is shown in dB where the −3 dB level is drawn (a student compares the two), and on
    a logarithmic axis of the linear gain otherwise or when asked (``scale="log"``). Several
    data sets share the axes with different markers, the first drawn widest, so that sets
    that coincide both stay visible. With ``phases``, the measured phases go on a second axes
    below, in degrees.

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
    bandwidth_in_legend : bool
        Write each bandwidth in its data set's legend entry instead of beside its marker
        (for several curves whose notes would run into each other).
    title : str, optional
    gain_label : str
        The gain's name and unit, e.g. ``"|θa / θref|"`` or ``"gain |ω/V| ((rad/s)/V)"``; in dB
        the unit becomes the reference ("dB re 1 (rad/s)/V").
    scale : {"dB", "log"}, optional
        Default: "dB" when the level is marked, "log" otherwise.
    phases : array or list of arrays, optional
        Measured phases (rad), one array per data set (``None`` for a set without).

    See Also
    --------
    handson_lab.measure.measured_bandwidth : the number marked.
    handson_lab.measure.SweepResult.plot : a sweep drawn with this.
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
    if phases is not None:
        phases_l = list(phases) if (isinstance(phases, (list, tuple))
                                    and (phases[0] is None or np.ndim(phases[0]) == 1)) \
            else [phases]
        if len(phases_l) != len(gains_l):
            raise ValueError(f"{len(phases_l)} phase arrays for {len(gains_l)} gain arrays")
        fig, (ax, ax_ph) = _new_figure(2, figsize=(7.0, 5.6))
    else:
        fig, (ax,) = _new_figure(1, figsize=(7.0, 3.8))
    to_hz = 1.0 if freq_unit == "Hz" else 1.0 / (2.0 * math.pi)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    widths = _curve_widths(len(gains_l))
    markers = "osD^v"
    to_axis = (lambda g: 20 * np.log10(g)) if scale == "dB" else (lambda g: g)
    level_line = bw_line = None
    for k, (f, g, label) in enumerate(zip(freq_l, gains_l, labels)):
        c = colors[k % len(colors)]
        f = np.asarray(f, dtype=float)
        g = np.asarray(g, dtype=float)
        if mark_bandwidth:
            ref = g[0] if reference is None else reference
            lvl = ref * 10 ** (level_db / 20)
            fb = measured_bandwidth(f * to_hz, g, level_db=level_db,
                                    reference="first" if reference is None else reference
                                    ).hz / to_hz
            note = f"bandwidth {fb:.3g} {freq_unit}" if math.isfinite(fb) else None
            if note and bandwidth_in_legend:
                label = f"{label}, {note}"
        ax.plot(f, to_axis(g), "-", marker=markers[k % len(markers)], ms=2.5 + widths[k],
                mfc="none" if k else c, lw=widths[k], color=c, label=label, zorder=2 + k)
        if mark_bandwidth:
            level_line = ax.axhline(to_axis(lvl), color=c, ls=LEVEL, lw=0.8, alpha=0.7)
            if note:
                bw_line = _mark_bandwidth(ax, fb, to_axis(lvl), c,
                                          None if bandwidth_in_legend else note, k)
        if phases is not None and phases_l[k] is not None:
            ax_ph.plot(f, np.degrees(np.asarray(phases_l[k], dtype=float)), "-",
                       marker=markers[k % len(markers)], ms=2.5 + widths[k],
                       mfc="none" if k else c, lw=widths[k], color=c, zorder=2 + k)
    ax.set_xscale("log")
    if scale == "log":
        ax.set_yscale("log")
    if phases is not None:
        ax_ph.set_ylabel("phase (deg)")
        ax_ph.grid(True, which="both", alpha=0.3)
        ax_ph.set_xlabel(f"frequency ({freq_unit})")
    else:
        ax.set_xlabel(f"frequency ({freq_unit})")
    ax.set_ylabel(db_label(gain_label) if scale == "dB" else gain_label)
    ax.grid(True, which="both", alpha=0.3)
    ref_name = "reference" if reference is not None else "lowest-frequency gain"
    refs = _reference_entries(ax, [(level_line, f"{ref_name} {db_text(level_db)} dB"),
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
    # The tolerances of analysis.stability: round-off relative to the fastest pole, or to the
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
    handson_lab.measure.response_metrics : the numbers annotated.
    """
    systems = _as_list(systems)
    labels = _labels(labels, len(systems))
    reduced = [_origin_cancelled(s) for s in systems]
    kinds = [analysis.stability(r) for r in reduced]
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
            ax.plot([], [], color=c, label=f"{label}: unstable (pole at {format_pole(worst)})")
            continue
        t, y = analysis.simulate_step(sys, T, n=n)
        y = amplitude * y
        if kind == "integrating":
            ax.plot(t, y, color=c, lw=widths[k], zorder=2 + k,
                    label=f"{label} (integrates: no final value)")
            continue
        target = amplitude * analysis.dc_gain(sys)
        m = response_metrics(t, y, target, initial=0.0)
        text = (f"{label}: overshoot {m.overshoot:.1f} %, rise {format_time(m.rise_time)}, "
                f"settling {format_time(m.settling_time)}") if annotate else label
        ax.plot(t, y, color=c, lw=widths[k], zorder=2 + k, label=text)
        if annotate:
            if m.overshoot > 0.1:
                (peak_mark,) = ax.plot([m.peak_time], [m.peak], "^", color=c, ms=5, ls="none")
            if math.isfinite(m.settling_time):
                settle_line = ax.axvline(m.settling_time, color=c, ls=INSTANT, lw=1)
            final_line = ax.axhline(target, color=c, ls=LEVEL, lw=0.6, alpha=0.6)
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
    handson_lab.analysis.critical_gain : the crossing marked.
    """
    crossing = analysis.critical_gain(G)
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
    unit = gain_unit_text(gain_unit)
    symbol = math_symbol(label)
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


def ripple_plot(scans, *, chatter_rms: float | None = None, window: float | None = None,
                marks=(), noise_gain: float | None = None, deflection_axis: bool = False,
                ylim=None, title: str | None = None, gain_unit: str = "V/N",
                diverged_level: float = 30.0) -> Figure:
    """The voltage ripple against the gain: the curve behind a chatter gain (Modules 2 and 3).

    Each :class:`~handson_lab.experiments.RippleScan` is drawn on log axes with its own colour
    and marker; the trials the verdict calls saturated are ringed, the diverged ones (whose
    ripple has no value) crossed at ``diverged_level``. The chatter criterion is a red line,
    and each of ``marks`` a dotted vertical line with its text in the legend.

    Parameters
    ----------
    scans : mapping of str to RippleScan
        Label -> scan, drawn in order.
    chatter_rms, window : float, optional
        The criterion's threshold (V RMS) and its final window (s); by default
        :data:`handson_lab.measure.CHATTER_CRITERION`'s.
    marks : sequence of (gain, text) or (gain, text, scan label or colour)
        Gains to mark (a chatter gain, a predicted limit), in the gain's unit; the third item
        takes a scan's colour (its label) or names a colour; otherwise the next free colour.
    noise_gain : float, optional
        Draw the noise estimate of the ripple, ``ripple = K/noise_gain``
        (:func:`~handson_lab.experiments.noise_chatter_gain` at 1 V RMS gives ``noise_gain``).
    deflection_axis : bool
        Add a second panel with the gains as volts per radian of the flexure's deflection
        (``RippleScan.deflection_gains``), where pivots of different stiffness compare.
    ylim : (float, float), optional
        The ripple axis (V RMS).
    title : str, optional
    gain_unit : str
        The gain's unit, for the axis label.
    diverged_level : float
        Where a diverged trial is marked (V RMS).

    See Also
    --------
    handson_lab.experiments.ripple_scan : the scans.
    """
    from .measure.verdict import CHATTER_CRITERION

    chatter_rms = CHATTER_CRITERION["chatter_rms"] if chatter_rms is None else chatter_rms
    window = CHATTER_CRITERION["window"] if window is None else window
    if not scans:
        raise ValueError("ripple_plot needs at least one scan")
    n_ax = 2 if deflection_axis else 1
    fig = Figure(figsize=(10.0, 4.8) if deflection_axis else (8.0, 5.6), layout="constrained")
    axes = list(fig.subplots(1, n_ax, sharey=True, squeeze=False)[0])
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    colors = {label: cycle[k % len(cycle)] for k, label in enumerate(scans)}
    spare = iter(cycle[len(scans):] + cycle[:len(scans)])
    markers = "osD^v"
    if noise_gain is not None:
        lo = min(float(np.min(sc.gains)) for sc in scans.values())
        hi = max(float(np.max(sc.gains)) for sc in scans.values())
        axes[0].loglog([lo, hi], [lo / noise_gain, hi / noise_gain], "--", color="0.3", lw=2.5,
                       alpha=0.45, label="reading noise × K_p (estimate)", zorder=1)
    for k, (label, sc) in enumerate(scans.items()):
        c, m = colors[label], markers[k % len(markers)]
        status = np.array(sc.statuses)
        for j, (ax, x) in enumerate(zip(axes, (sc.gains, sc.deflection_gains))):
            ax.loglog(x, sc.ripple, m + "-", ms=3, lw=1, color=c, mfc="none" if j else c,
                      label=f"{label}: voltage ripple" if j == 0 else None, zorder=2)
            for word, marker in (("saturated", "o"), ("oscillating", "s"), ("diverged", "x")):
                hit = status == word
                if not hit.any():
                    continue
                y = sc.ripple[hit] if word != "diverged" else np.full(hit.sum(), diverged_level)
                where = "" if word != "diverged" else f" (marked at {diverged_level:g} V)"
                ax.plot(x[hit], y, marker, color=c, mfc="none", ms=8, ls="none",
                        label=f"{label}: {word}{where}" if j == 0 else None)
    for ax in axes:
        ax.axhline(chatter_rms, color="tab:red", lw=1,
                   label=f"chatter criterion, {chatter_rms:g} V RMS" if ax is axes[0] else None)
        ax.grid(True, which="major", alpha=0.3)
    for mark in marks:
        gain, text = mark[0], mark[1]
        c = mark[2] if len(mark) > 2 else next(spare)
        c = colors.get(c, c)
        axes[0].axvline(gain, color=c, ls=INSTANT, lw=1.5, label=text)
    if ylim is not None:
        axes[0].set_ylim(ylim)
    axes[0].set_xlabel(f"K_p ({gain_unit})")
    axes[0].set_ylabel(f"voltage ripple, last {window:g} s (V RMS)")
    if deflection_axis:
        axes[1].set_xlabel("K_p · k / L_h (V per rad of deflection)")
    if title:
        fig.suptitle(title, fontsize=11)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center",
               ncols=3 if deflection_axis else 2, fontsize=8)
    return fig
