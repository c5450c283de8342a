"""Figures with their key numbers marked: Bode, measured gain, step response, root locus.

Every function returns the ``matplotlib.figure.Figure`` it drew (it does not call ``show``), takes
one system or a list of them, and says "unstable" on the axes where a system is unstable instead
of drawing a diverging curve. Frequencies are in rad/s with Hz beside them; times in seconds.
"""

from __future__ import annotations

import math

import control
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FixedLocator, FuncFormatter, MaxNLocator, NullLocator

from . import analysis
from .checks import frequency_grid

__all__ = ["bode_plot", "gain_plot", "step_plot", "root_locus_plot", "mark_unstable",
           "LoopView", "TraceView"]

_UNSTABLE_STYLE = dict(color="tab:red", fontsize=16, fontweight="bold", ha="center",
                       va="center")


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
    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(nrows, 1, sharex=sharex, squeeze=False)[:, 0]
    return fig, axes


def mark_unstable(ax, text: str = "unstable") -> None:
    """Write ``text`` across the middle of ``ax`` (used instead of a diverging curve)."""
    ax.text(0.5, 0.5, text, transform=ax.transAxes, **_UNSTABLE_STYLE)


def _fmt_freq(w):
    return f"{w:.3g} rad/s ({w / (2 * math.pi):.3g} Hz)"


def _mark_bandwidth(ax, w_b, level_db, color):
    ax.axvline(w_b, color=color, ls=":", lw=1)
    ax.plot([w_b], [level_db], "o", color=color, ms=5)
    ax.annotate(f"$\\omega_b$ = {_fmt_freq(w_b)}", (w_b, level_db), textcoords="offset points",
                xytext=(6, 6), color=color, fontsize=9)


def bode_plot(systems, labels=None, *, omega=None, mark_bandwidth: bool = True,
              level_db: float = analysis.HALF_POWER_DB, phase: bool = True, title: str | None = None) -> Figure:
    """Bode plot of one or more SISO systems, with the −3 dB level and the bandwidth marked.

    The −3 dB level is drawn relative to each system's DC gain; the bandwidth (first crossing
    of that level) is marked and labelled in rad/s and Hz. Systems without a finite DC gain
    (an integrator) are drawn without the marker; unstable ones are labelled "unstable".

    Parameters
    ----------
    systems : system or list of systems
    labels : str or list of str, optional
    omega : array, optional
        Frequencies in rad/s; default spans every pole and zero.
    """
    systems = _as_list(systems)
    labels = _labels(labels, len(systems))
    w = np.asarray(omega, dtype=float) if omega is not None else frequency_grid(*systems, n=600)
    fig, axes = _new_figure(2 if phase else 1, figsize=(7.0, 5.0 if phase else 3.6))
    ax_m = axes[0]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    any_unstable = False
    for k, (sys, label) in enumerate(zip(systems, labels)):
        c = colors[k % len(colors)]
        resp = control.frequency_response(sys, w)
        mag = np.asarray(resp.magnitude).reshape(-1)
        ph = np.unwrap(np.asarray(resp.phase).reshape(-1)) * 180 / math.pi
        stable = analysis.is_stable(sys)
        any_unstable |= not stable
        ax_m.semilogx(w, 20 * np.log10(mag), color=c,
                      label=label + ("" if stable else " (unstable)"))
        if phase:
            axes[1].semilogx(w, ph, color=c)
        g0 = abs(analysis.dc_gain(sys))
        if mark_bandwidth and stable and math.isfinite(g0) and g0 > 0:
            level = 20 * math.log10(g0) + level_db
            ax_m.axhline(level, color=c, ls="--", lw=0.8, alpha=0.7)
            w_b = analysis.bandwidth(sys, level_db=level_db)
            if math.isfinite(w_b) and w[0] <= w_b <= w[-1]:
                _mark_bandwidth(ax_m, w_b, level, c)
    if any_unstable and len(systems) == 1:
        mark_unstable(ax_m, "unstable: no steady sinusoidal response")
    ax_m.set_ylabel("magnitude (dB)")
    ax_m.grid(True, which="both", alpha=0.3)
    ax_m.legend(loc="lower left", fontsize=9)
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
              level_db: float = analysis.HALF_POWER_DB, reference: float | None = None, title: str | None = None,
              gain_label: str = "gain |G| (output/input)") -> Figure:
    """Bode gain plot of measured data on logarithmic axes, with the −3 dB level marked.

    Parameters
    ----------
    freq : array or list of arrays
        Frequencies in ``freq_unit`` ("Hz" or "rad/s"), ascending.
    gains : array or list of arrays
        Measured gains, linear (not dB).
    reference : float, optional
        The gain the −3 dB level is taken from; default: each data set's lowest-frequency gain.
    """
    if freq_unit not in ("Hz", "rad/s"):
        raise ValueError(f"freq_unit must be 'Hz' or 'rad/s', got {freq_unit!r}")
    gains_l = gains if (isinstance(gains, (list, tuple)) and np.ndim(gains[0]) == 1) else [gains]
    freq_l = freq if (isinstance(freq, (list, tuple)) and np.ndim(freq[0]) == 1) else [freq]
    if len(freq_l) == 1 and len(gains_l) > 1:
        freq_l = freq_l * len(gains_l)
    if len(freq_l) != len(gains_l):
        raise ValueError(f"{len(freq_l)} frequency arrays for {len(gains_l)} gain arrays")
    labels = _labels(labels, len(gains_l), prefix="data")
    fig, (ax,) = _new_figure(1, figsize=(7.0, 3.8))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (f, g, label) in enumerate(zip(freq_l, gains_l, labels)):
        c = colors[k % len(colors)]
        f = np.asarray(f, dtype=float)
        g = np.asarray(g, dtype=float)
        ax.loglog(f, g, "o-", ms=3, color=c, label=label)
        if mark_bandwidth:
            ref = g[0] if reference is None else reference
            lvl = ref * 10 ** (level_db / 20)
            ax.axhline(lvl, color=c, ls="--", lw=0.8, alpha=0.7)
            fb = analysis.bandwidth_from_gains(f, g, level_db=level_db, reference=reference)
            if math.isfinite(fb):
                ax.axvline(fb, color=c, ls=":", lw=1)
                ax.plot([fb], [lvl], "o", color=c, ms=5)
                ax.annotate(f"bandwidth {fb:.3g} {freq_unit}", (fb, lvl),
                            textcoords="offset points", xytext=(6, 6 + 12 * k), color=c,
                            fontsize=9)
    ax.set_xlabel(f"frequency ({freq_unit})")
    ax.set_ylabel(gain_label)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="lower left", fontsize=9)
    if title:
        ax.set_title(title)
    return fig


def step_plot(systems, labels=None, *, T: float | None = None, annotate: bool = True,
              amplitude: float = 1.0, ylabel: str = "output", title: str | None = None,
              n: int = 1500) -> Figure:
    """Step responses on one axes, with overshoot, rise time and settling time annotated.

    Each stable system's legend entry gives its overshoot (%), 10–90 % rise time and 2 %
    settling time; the peak and the settling instant are marked on its curve. An unstable
    system is not simulated: its entry says "unstable" and the axes say so too.

    Parameters
    ----------
    amplitude : float
        Size of the step (in the input's unit); the response is scaled by it.
    T : float, optional
        Horizon in s; default: long enough for the slowest stable system to settle.
    """
    systems = _as_list(systems)
    labels = _labels(labels, len(systems))
    kinds = [analysis.classify(s) for s in systems]
    if T is None:
        horizons = [analysis.default_step_time(s) for s, k in zip(systems, kinds)
                    if k != "unstable"]
        T = max(horizons) if horizons else 1.0
    fig, (ax,) = _new_figure(1, figsize=(7.0, 3.8))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (sys, label, kind) in enumerate(zip(systems, labels, kinds)):
        c = colors[k % len(colors)]
        if kind == "unstable":
            unstable_poles = analysis.poles(sys)
            worst = unstable_poles[np.argmax(unstable_poles.real)]
            ax.plot([], [], color=c, label=f"{label}: unstable (pole at {worst:.3g})")
            continue
        t, y = analysis.simulate_step(sys, T, n=n)
        y = amplitude * y
        if kind == "integrating":
            ax.plot(t, y, color=c, label=f"{label} (integrates: no final value)")
            continue
        target = amplitude * analysis.dc_gain(sys)
        m = analysis.response_metrics(t, y, target, initial=0.0)
        text = (f"{label}: overshoot {m.overshoot:.1f} %, rise {m.rise_time * 1e3:.3g} ms, "
                f"settling {m.settling_time * 1e3:.3g} ms") if annotate else label
        ax.plot(t, y, color=c, label=text)
        if annotate:
            if m.overshoot > 0.1:
                ax.plot([m.peak_time], [m.peak], "^", color=c, ms=5)
            if math.isfinite(m.settling_time):
                ax.axvline(m.settling_time, color=c, ls=":", lw=1)
            ax.axhline(target, color=c, ls="--", lw=0.6, alpha=0.6)
    if all(k == "unstable" for k in kinds):
        mark_unstable(ax)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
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


def root_locus_plot(G, *, gain_unit: str = "", xlim=None, ylim=None, title: str | None = None,
                    label: str = "K") -> Figure:
    """Root locus of 1 + K G(s) = 0 for K >= 0, with the gain at the imaginary-axis crossing.

    Open-loop poles are crosses, zeros circles. Where the locus crosses into the right half
    plane, the crossing points are marked with K and the frequency; where it never does, the
    axes say "stable for every gain". ``xlim``/``ylim`` (rad/s) zoom on a region; the locus
    itself is computed over the whole gain range either way.
    """
    crossing = analysis.p_gain_limit(G)
    gains = _locus_gains(G, crossing)
    data = control.root_locus_map(G, gains=gains)
    loci = np.asarray(data.loci)
    fig, (ax,) = _new_figure(1, figsize=(6.5, 4.8))
    for j in range(loci.shape[1]):
        ax.plot(loci[:, j].real, loci[:, j].imag, "-", color="tab:blue", lw=1.3)
    p = analysis.poles(G)
    num, _ = analysis.tf_coefficients(G)
    z = np.roots(num) if len(num) > 1 else np.array([])
    ax.plot(p.real, p.imag, "x", color="k", ms=8, mew=2, label="open-loop poles")
    if z.size:
        ax.plot(z.real, z.imag, "o", mfc="none", color="k", ms=8, mew=1.5, label="zeros")
    ax.axvline(0, color="0.5", lw=0.8)
    ax.axhline(0, color="0.5", lw=0.8)
    unit = f" {gain_unit}" if gain_unit else ""
    if crossing.bounded:
        w = crossing.omega
        ax.plot([0, 0], [w, -w], "s", color="tab:red", ms=7,
                label=f"limit {label} = {crossing.gain:.4g}{unit}")
        ax.annotate(f"{label} = {crossing.gain:.4g}{unit}\nat $\\omega$ = {w:.4g} rad/s",
                    (0, w), textcoords="offset points", xytext=(8, 4), color="tab:red",
                    fontsize=9)
    else:
        ax.text(0.02, 0.95, "stable for every gain K > 0", transform=ax.transAxes,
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



def _title(ax):
    """A title as plain text at a fixed place: ``set_title`` would re-measure every tick label
    on each redraw to dodge them, a large part of a slider's redraw time."""
    return ax.text(0.5, 1.02, "", transform=ax.transAxes, ha="center", va="bottom", fontsize=9)


def _lean_axes(*axes):
    """Few tick labels on the linear axes of a view that is redrawn often (text is costly)."""
    for ax in axes:
        ax.yaxis.set_major_locator(MaxNLocator(5))
        if ax.get_xscale() == "linear":
            ax.xaxis.set_major_locator(MaxNLocator(6))


class LoopView:
    """A step response beside a Bode magnitude plot of one closed loop, redrawn in place.

    Built once; :meth:`update` moves the curves, the markers and the text to a new system
    without re-creating axes, which keeps a slider's redraw fast. An unstable system clears the
    curves and says "unstable" on both axes.
    """

    def __init__(self, *, ylabel: str = "output / reference", omega=None,
                 figsize=(10.0, 3.4), n: int = 600):
        self.w = np.logspace(-1, 5, 300) if omega is None else np.asarray(omega, dtype=float)
        self.n = n
        self.fig = Figure(figsize=figsize)
        self.fig.subplots_adjust(left=0.07, right=0.98, bottom=0.16, top=0.88, wspace=0.22)
        self.ax_step, self.ax_bode = self.fig.subplots(1, 2)
        (self.step_line,) = self.ax_step.plot([], [], color="tab:blue")
        self.final_line = self.ax_step.axhline(1.0, color="0.5", ls="--", lw=0.6)
        self.settle_line = self.ax_step.axvline(0.0, color="tab:blue", ls=":", lw=1)
        (self.bode_line,) = self.ax_bode.semilogx(self.w, np.zeros_like(self.w),
                                                  color="tab:blue")
        self.level_line = self.ax_bode.axhline(analysis.HALF_POWER_DB, color="0.5", ls="--",
                                               lw=0.8)
        self.bw_line = self.ax_bode.axvline(1.0, color="tab:blue", ls=":", lw=1)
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
        _lean_axes(self.ax_step, self.ax_bode)
        self.ax_bode.set_ylabel("magnitude (dB)")
        self.ax_bode.set_xlim(self.w[0], self.w[-1])
        for ax in (self.ax_step, self.ax_bode):
            ax.grid(True, which="major", alpha=0.3)  # minor log grid lines cost redraw time
        self.step_title = _title(self.ax_step)
        self.bode_title = _title(self.ax_bode)
        self.warn = [ax.text(0.5, 0.5, "", transform=ax.transAxes, **_UNSTABLE_STYLE)
                     for ax in (self.ax_step, self.ax_bode)]

    def update(self, T, label: str = "") -> Figure:
        """Show closed loop ``T``; returns the figure."""
        kind = analysis.classify(T)
        stable = kind == "stable"
        for txt in self.warn:
            txt.set_text("" if stable else "unstable")
        for artist in (self.step_line, self.final_line, self.settle_line, self.bode_line,
                       self.level_line, self.bw_line):
            artist.set_visible(stable)
        if not stable:
            worst = analysis.poles(T)[np.argmax(analysis.poles(T).real)]
            self.step_title.set_text(f"{label}: unstable, pole at {worst:.3g} rad/s")
            self.bode_title.set_text("")
            return self.fig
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
                                 f"{m.rise_time * 1e3:.3g} ms, settling "
                                 f"{m.settling_time * 1e3:.3g} ms")
        mag_db = 20 * np.log10(np.maximum(np.abs(analysis.response(T, self.w)), 1e-300))
        self.bode_line.set_ydata(mag_db)
        level = 20 * math.log10(abs(g0)) + analysis.HALF_POWER_DB
        self.level_line.set_ydata([level, level])
        w_b = analysis.bandwidth(T)
        self.bw_line.set_xdata([w_b, w_b])
        top = float(np.max(mag_db))
        self.ax_bode.set_ylim(max(float(np.min(mag_db)), top - 120) - 5, top + 5)
        self.bode_title.set_text(f"bandwidth {_fmt_freq(w_b)}")
        return self.fig


class TraceView:
    """A step test on the (virtual) robot, redrawn in place: the response over its target and
    settling band, and the voltage the controller commanded against the supply limit.

    :meth:`update` takes a one-trial :class:`handson_lab.experiments.StepResult` (use
    ``result.trial(k)`` for one of a batch). A run classified as not stable says so in red.
    """

    def __init__(self, *, ylabel: str = "θa (rad, motor)", v_max: float = 24.0,
                 figsize=(10.0, 3.4)):
        self.fig = Figure(figsize=figsize)
        self.fig.subplots_adjust(left=0.07, right=0.98, bottom=0.16, top=0.86, wspace=0.22)
        self.ax_y, self.ax_v = self.fig.subplots(1, 2, sharex=True)
        (self.y_line,) = self.ax_y.plot([], [], color="tab:blue", lw=1.2)
        self.target_line = self.ax_y.axhline(0.0, color="0.4", ls="--", lw=0.8)
        self.band = [self.ax_y.axhline(0.0, color="0.6", ls=":", lw=0.8) for _ in range(2)]
        (self.v_line,) = self.ax_v.plot([], [], color="tab:orange", lw=0.8)
        for sign in (1, -1):
            self.ax_v.axhline(sign * v_max, color="tab:red", ls="--", lw=0.8)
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
            self.title_y.set_text(f"{label}\n{verdict.status} from t = {verdict.time:.3g} s")
        else:
            self.warn.set_text("")
            self.title_y.set_text(f"{label}\novershoot {m.overshoot:.1f} %, rise "
                                  f"{m.rise_time * 1e3:.3g} ms, settling "
                                  f"{m.settling_time * 1e3:.3g} ms")
        return self.fig
