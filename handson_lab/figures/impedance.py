"""Module 4's figures: the locked handle, the output impedance, what a hand feels (force
against angle), torque ripple, the pulse.

Static figures return the ``matplotlib.figure.Figure`` they drew (no ``show``), as
:mod:`handson_lab.plots` does; :class:`ImpedanceGainView` is the slider view of the force gain
against ``Z_out``, redrawn in place like :mod:`handson_lab.views`' views. Every reference line
(a level, a corner, a natural frequency, a band) has a legend entry or a label of its own.
Impedances are in N*m*s/rad (torque per angular velocity at the pulley side), frequencies in
Hz on the measured figures and rad/s with Hz on top on the pre-lab ones.
"""

from __future__ import annotations

import math
from typing import Callable, Mapping

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator

from ..analysis import response
from ..measure.impedance import phasor
from ..measure.sweep import HALF_POWER_DB
from ..style import INSTANT, LEVEL, REF_COLOR, UNSTABLE_STYLE, format_frequency

__all__ = ["locked_bode_figure", "impedance_bode_figure", "impedance_comparison_figure",
           "ripple_ratio_figure", "pulse_figure", "force_angle_loops", "ripple_trace_figure", "ImpedanceGainView"]

_COLORS = plt.rcParams["axes.prop_cycle"].by_key()["color"]


def _figure(nrows=1, figsize=(7.0, 4.0)):
    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(nrows, 1, sharex=True, squeeze=False)[:, 0]
    return fig, axes


def _hz_axis(ax):
    sec = ax.secondary_xaxis("top", functions=(lambda w: w / (2 * math.pi),
                                               lambda f: f * 2 * math.pi))
    sec.set_xlabel("frequency (Hz)", fontsize=9)


def _db(x):
    return 20.0 * np.log10(np.maximum(np.abs(x), 1e-300))


def locked_bode_figure(systems: Mapping[str, object], *, natural_frequency: float,
                       half_power: float, flat_limit: float | None = None, omega=None,
                       title: str | None = None) -> Figure:
    """Pre-lab 1: Bode magnitude of the locked handle with its natural frequency and −3 dB point.

    Parameters
    ----------
    systems : mapping of str to system
        Label -> a SISO system with unit DC gain (the first is the one the marks are for).
    natural_frequency : float
        rad/s, drawn dotted and labelled.
    half_power : float
        rad/s where the magnitude falls to −3 dB for good, marked on the −3 dB level.
    flat_limit : float, optional
        rad/s up to which the magnitude stays within ±3 dB, marked on the +3 dB level.
    omega : array, optional
        rad/s; a grid around the natural frequency by default.
    title : str, optional
    """
    w = np.asarray(omega, float) if omega is not None else \
        np.logspace(math.log10(natural_frequency) - 2, math.log10(natural_frequency) + 1.5, 1500)
    fig, (ax,) = _figure(figsize=(7.0, 4.0))
    for k, (label, sys) in enumerate(systems.items()):
        ax.semilogx(w, _db(response(sys, w)), color=_COLORS[k % 10], lw=2.0 if k == 0 else 1.2,
                    label=label, zorder=3 - 0.1 * k)
    level = ax.axhline(HALF_POWER_DB, color=REF_COLOR, ls=LEVEL, lw=0.9,
                       label=f"−3 dB level ({HALF_POWER_DB:.2f} dB)")
    ax.axhline(-HALF_POWER_DB, color=REF_COLOR, ls=LEVEL, lw=0.9, alpha=0.6)
    ax.axvline(natural_frequency, color="tab:red", ls=INSTANT, lw=1.2,
               label=f"natural frequency ω_n = {format_frequency(natural_frequency)}")
    ax.plot([half_power], [HALF_POWER_DB], "o", color="tab:purple", ms=7, zorder=5,
            label=f"−3 dB point {format_frequency(half_power)}")
    if flat_limit is not None:
        ax.plot([flat_limit], [-HALF_POWER_DB], "s", color="tab:green", ms=6, zorder=5,
                label=f"+3 dB: within ±3 dB up to {format_frequency(flat_limit)}")
    level.set_zorder(1)
    ax.set_ylim(-60, 40)
    ax.set_xlim(w[0], w[-1])
    ax.set_xlabel("frequency ω (rad/s)")
    ax.set_ylabel("magnitude (dB)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    _hz_axis(ax)
    if title:
        ax.set_title(title, fontsize=10)
    return fig


def impedance_bode_figure(systems: Mapping[str, object], *, stiffness: float, omega=None,
                          extra: Mapping[str, object] | None = None,
                          title: str | None = None) -> Figure:
    """Pre-lab 2: Bode plots of ``Z_out`` (magnitude in dB re 1 N·m·s/rad, and phase).

    Parameters
    ----------
    systems : mapping of str to system
        Label -> ``Z_out`` (N·m·s/rad).
    stiffness : float or None
        The sensor's k (N·m/rad): its spring ``k/ω`` is drawn dashed, the asymptote every case
        tends to at high frequency (None: not drawn, when a system is that spring).
    omega : array, optional
        rad/s.
    extra : mapping of str to system, optional
        Further curves drawn thin and dotted (what the hand feels, ``J_h s + Z_out``).
    title : str, optional
    """
    w = np.asarray(omega, float) if omega is not None else np.logspace(-2, 5, 700)
    fig, (ax_m, ax_p) = _figure(2, figsize=(7.0, 6.6))
    for k, (label, sys) in enumerate(systems.items()):
        h = response(sys, w)
        # each curve thinner and in its own dash, so that one lying on another still shows
        style = dict(color=_COLORS[k % 10], lw=2.4 - 0.5 * k, ls=("-", "--", "-.")[k % 3],
                     zorder=3 + k)
        ax_m.semilogx(w, _db(h), label=label, **style)
        ax_p.semilogx(w, np.degrees(np.angle(h)), **style)
    for k, (label, sys) in enumerate((extra or {}).items()):
        h = response(sys, w)
        c = _COLORS[(len(systems) + k) % 10]
        ax_m.semilogx(w, _db(h), color=c, lw=1.0, ls=INSTANT, label=label, zorder=6)
        ax_p.semilogx(w, np.degrees(np.angle(h)), color=c, lw=1.0, ls=INSTANT, zorder=6)
    if stiffness is not None:  # None: a curve of the figure is the spring already
        ax_m.semilogx(w, _db(stiffness / w), color=REF_COLOR, ls=LEVEL, lw=1.0,
                      label=f"the sensor's spring k/ω (k = {stiffness:.3g} N·m/rad)", zorder=2)
    ax_m.set_ylabel("|Z_out| (dB re 1 N·m·s/rad)")
    ax_p.set_ylabel("phase of Z_out (deg)")
    ax_p.set_yticks([-90, -45, 0, 45, 90])
    ax_p.set_ylim(-100, 100)
    ax_p.set_xlabel("frequency ω (rad/s)")
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
        ax.set_xlim(w[0], w[-1])
    fig.legend(loc="outside lower center", ncol=2, fontsize=7.5)   # below: the curves fill both
    _hz_axis(ax_m)
    if title:
        ax_m.set_title(title, fontsize=10)
    return fig


def impedance_comparison_figure(runs: Mapping[str, object], models: Mapping[str, object], *,
                                band_db: float = 3.0, frequencies=None,
                                title: str | None = None) -> Figure:
    """Lab 1: the measured ``|Z|`` at each drive frequency beside the predictions.

    Parameters
    ----------
    runs : mapping of str to ImpedanceRun
        Label -> a run of :func:`handson_lab.experiments.impedance.impedance_run`; its points
        from the sensors (filled) and from the simulation's truth (crosses).
    models : mapping of str to system
        Label -> predicted ``Z_out``, drawn with a band of ±``band_db`` around it, in the
        colour of the run of the same position.
    band_db : float
    frequencies : array, optional
        Hz for the model curves.
    title : str, optional
    """
    f_all = np.concatenate([r.measured.frequencies for r in runs.values()]) if runs else \
        np.array([1.0])
    f = np.asarray(frequencies, float) if frequencies is not None else \
        np.logspace(math.log10(f_all.min() / 2), math.log10(f_all.max() * 3), 300)
    fig, (ax,) = _figure(figsize=(7.0, 4.4))
    band = 10 ** (band_db / 20)
    for k, (label, sys) in enumerate(models.items()):
        z = np.abs(response(sys, 2 * math.pi * f))
        c = _COLORS[k % 10]
        ax.loglog(f, z, color=c, lw=1.4, label=label)
        ax.fill_between(f, z / band, z * band, color=c, alpha=0.12, lw=0)
    for k, (label, run) in enumerate(runs.items()):
        c = _COLORS[k % 10]
        ax.loglog(run.measured.frequencies, run.measured.magnitudes, "o", color=c, ms=7,
                  mec="k", mew=0.6, label=f"{label}: measured (robot's sensors)", zorder=5)
        ax.loglog(run.true.frequencies, run.true.magnitudes, "x", color="k", ms=5, mew=1.0,
                  zorder=6, label="the simulation's true torque and angle" if k == 0 else None)
    ax.fill_between([], [], [], color=REF_COLOR, alpha=0.25, label=f"±{band_db:g} dB around "
                    "each prediction")
    ax.set_xlabel("frequency of the hand's motion (Hz)")
    ax.set_ylabel("|Z_out| (N·m·s/rad)")
    ax.grid(True, which="both", alpha=0.3)
    ax.set_xlim(f[0], f[-1])
    ax.legend(loc="upper right", fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    return fig


def ripple_ratio_figure(sweeps: Mapping[str, object], models: Mapping[str, object], *,
                        corners: Mapping[str, float] | None = None, frequencies=None,
                        true_points: bool = True, title: str | None = None) -> Figure:
    """Lab 2: sensor ripple over commanded ripple against frequency, corners marked.

    Parameters
    ----------
    sweeps : mapping of str to RippleSweep
        Label -> measured points (filled: the sensor's reading; crosses: the true torque).
    models : mapping of str to system
        Label -> predicted ``T_sens/T_cmd``.
    corners : mapping of str to float, optional
        Name -> rad/s, drawn as dotted vertical lines with their names.
    frequencies : array, optional
        Hz for the curves (widened, where a corner lies beyond them, to show it).
    true_points : bool
        Also draw the true torque's points.
    title : str, optional
    """
    f_all = np.concatenate([s.frequencies for s in sweeps.values()]) if sweeps else \
        np.array([1.0, 1e3])
    f = np.asarray(frequencies, float) if frequencies is not None else \
        np.logspace(math.log10(f_all.min() / 3), math.log10(f_all.max() * 2), 400)
    fc_all = [w / (2 * math.pi) for w in (corners or {}).values()]
    if fc_all and (min(fc_all) < f[0] or max(fc_all) > f[-1]):  # every corner on the axis
        f = np.logspace(math.log10(min(f[0], min(fc_all) / 2)),
                        math.log10(max(f[-1], max(fc_all) * 2)), f.size)
    fig, (ax,) = _figure(figsize=(7.4, 6.4))
    for k, (label, sys) in enumerate(models.items()):
        # the first models in the colours of the first sweeps; further ones grey and dashed
        ax.semilogx(f, _db(response(sys, 2 * math.pi * f)),
                    color=_COLORS[k % 10] if k < 2 else "0.25", lw=2.0 if k == 0 else 1.2,
                    ls="-" if k < 2 else "--", label=label)
    drawn = []
    shown = [np.zeros(0)]
    for k, (label, sw) in enumerate(sweeps.items()):
        c = _COLORS[k % 10]
        seen = np.abs(sw.ratio) > 0           # a reading that shows nothing is left out
        ax.semilogx(sw.frequencies[seen], _db(sw.ratio[seen]), "o", color=c, ms=7, mec="k",
                    mew=0.6, label=f"{label}: sensor's reading", zorder=5)
        shown.append(_db(sw.ratio[seen]))
        if true_points and not any(np.allclose(sw.ratio_true, d) for d in drawn):
            ax.semilogx(sw.frequencies, _db(sw.ratio_true), "x", color="k", ms=5, zorder=6,
                        label="true flexure torque" if not drawn else None)
            drawn.append(sw.ratio_true)
            shown.append(_db(sw.ratio_true))
    lowest = min(np.concatenate(shown).min(initial=0.0), 0.0)
    lo, hi = lowest - 15, 10
    for j, (name, w) in enumerate((corners or {}).items()):
        fc = w / (2 * math.pi)
        c = ("tab:cyan", "tab:purple", "tab:brown", "tab:pink")[j % 4]
        ax.axvline(fc, color=c, ls=INSTANT, lw=1.3, label=f"{name}: {format_frequency(w)}")
    ax.set_xlabel("ripple frequency (Hz)")
    ax.set_ylabel("|T_sens / T_cmd| (dB)")
    ax.grid(True, which="both", alpha=0.3)
    ax.set_xlim(f[0], f[-1])
    ax.set_ylim(max(lo, -250), hi)
    fig.legend(loc="outside lower center", ncol=2, fontsize=7.5)   # below: the data fill the axes
    if title:
        ax.set_title(title, fontsize=10)
    return fig


def pulse_figure(run, *, window: tuple[float, float] | None = None,
                 title: str | None = None) -> Figure:
    """Lab 2: the original lab's torque pulse: the voltages, and the torques asked and felt.

    Parameters
    ----------
    run : PulseRun
    window : (float, float), optional
        s shown; all of the run by default.
    title : str, optional
    """
    t = run.t
    sel = np.ones(t.shape, bool) if window is None else (t >= window[0]) & (t <= window[1])
    fig, (ax_v, ax_t) = _figure(2, figsize=(7.0, 5.0))
    ax_v.plot(t[sel], run.injected[sel], color="tab:gray", lw=1.2,
              label=f"added pulse, {run.injected[sel].max():.3g} V before the amplifier "
                    "(off the axis)")
    ax_v.plot(t[sel], run.applied[sel], color="tab:blue", lw=1.5,
              label="voltage applied (pulse + force loop, ±24 V limit)")
    ax_v.set_ylabel("voltage (V)")
    ax_v.set_ylim(min(-5, run.applied[sel].min() - 2), max(run.applied[sel].max(), 5) * 1.6)
    step = max(1, int(round(run.telemetry / np.median(np.diff(t)))))
    tt, asked = t[sel], run.commanded_torque[sel]
    n = asked.size // step * step          # the asked torque averaged over each logged period
    ax_t.step(tt[:n:step], asked[:n].reshape(-1, step).mean(axis=1), where="post",
              color="tab:orange", lw=1.2, label="torque the applied voltage asks at stall, "
              f"N·Km·V/R ({run.telemetry * 1e3:g} ms means)")
    ax_t.plot(t[sel], run.true_torque[sel], color="k", lw=0.8, label="true flexure torque")
    ax_t.plot(t[sel][::step], run.sensor_torque[sel][::step], ".", color="tab:red", ms=3,
              label=f"sensor's reading, logged every {run.telemetry * 1e3:g} ms")
    ax_t.set_ylabel("torque at the pulley (N·m)")
    ax_t.set_xlabel("time (s)")
    top = max(run.true_torque[sel].max(), 1e-3)
    ax_t.set_ylim(-0.2 * top, 3.0 * top)
    ax_t.text(0.01, 0.96, f"the asked torque peaks at {run.commanded_torque[sel].max():.3g} "
              "N·m\n(off the axis)", transform=ax_t.transAxes, ha="left", va="top",
              fontsize=8, color="tab:orange")
    for ax in (ax_v, ax_t):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    if title:
        ax_v.set_title(title, fontsize=10)
    return fig


def force_angle_loops(runs: Mapping[str, object], *, frequencies=None,
                      title: str | None = None) -> Figure:
    """What a hand feels: the flexure's push back on the handle (``-T_sens/Lh``, N) against
    the handle's angle at each frequency, one panel a frequency, every run in its colour.

    Thin, the last period as simulated; bold, its fundamental over the fitted window (the
    ellipse the impedance is read from), centred on that period. A loop's slope is the
    stiffness the hand meets, its area the energy one period takes from the hand (a damper) or
    gives it; what the thin curve adds is what the fundamental leaves out (a mode of the loop
    kept ringing, a drift still settling).

    Parameters
    ----------
    runs : mapping of label -> ImpedanceRun
        Runs of the same :class:`~handson_lab.experiments.impedance.HandMotion`.
    frequencies : sequence of float, optional
        Hz, the segments drawn (default every segment of the motion).
    title : str, optional
    """
    first = next(iter(runs.values()))
    windows = {f: (a, b) for f, a, b in first.motion.windows()}
    freqs = list(windows) if frequencies is None else list(frequencies)
    fig = Figure(figsize=(8.0, 3.0), layout="constrained")
    axes = fig.subplots(1, len(freqs), squeeze=False)[0]
    turn = np.exp(1j * np.linspace(0.0, 2 * math.pi, 121))
    for ax, f in zip(axes, freqs):
        start, stop = windows[f]
        for k, (label, run) in enumerate(runs.items()):
            tr = run.trace
            angle, push = 1e3 * tr.theta_h[0], -tr.force[0]
            keep = (tr.t > stop - 1.0 / f) & (tr.t <= stop)
            ax.plot(angle[keep], push[keep], color=_COLORS[k], lw=0.7, alpha=0.5)
            fitted = (tr.t >= start) & (tr.t < stop)
            a, b = (phasor(tr.t[fitted], x[fitted], f) for x in (angle, push))
            ax.plot(angle[keep].mean() + (a * turn).real, push[keep].mean() + (b * turn).real,
                    color=_COLORS[k], lw=1.6, label=label)
        ax.set_title(f"{f:g} Hz", fontsize=9)
        ax.set_xlabel("handle angle (mrad)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.axhline(0, color=REF_COLOR, lw=0.5)
    axes[0].set_ylabel("push met, −T_sens/L_h (N)", fontsize=8)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center",
               ncols=len(runs), fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def ripple_trace_figure(sweep, frequency: float, *, periods: int = 4,
                        title: str | None = None) -> Figure:
    """One trial of a ripple sweep in time: above, the ripple torque the voltage asks of the
    motor (``N Km V/R`` at the pulley, N·m); below, what the sensor reads and the true flexure
    torque (mN·m, each about its mean), over the last ``periods`` periods.

    Parameters
    ----------
    sweep : RippleSweep
        From :func:`~handson_lab.experiments.impedance.ripple_sweep` (with its trace).
    frequency : float
        Hz, one of the sweep's frequencies.
    """
    from ..experiments.impedance import commanded_torque

    j = int(np.argmin(np.abs(np.asarray(sweep.frequencies) - frequency)))
    f, v, tr = float(sweep.frequencies[j]), float(sweep.volts[j]), sweep.trace
    keep = tr.t >= tr.t[-1] - periods / f
    t = tr.t[keep]
    lever = sweep.robot.params.Lh
    asked = commanded_torque(sweep.robot, v * np.sin(2 * math.pi * f * t))
    fig, (ax_c, ax_s) = _figure(2, figsize=(7.0, 4.6))
    t_ms = 1e3 * (t - t[0])
    ax_c.plot(t_ms, asked, color=_COLORS[0], lw=1.4)
    ax_c.set_ylabel("asked, T_cmd (N·m)", fontsize=8)
    read, true = (1e3 * lever * x[j, keep] for x in (tr.force_meas, tr.force))
    ax_s.plot(t_ms, read - read.mean(), color=_COLORS[1], lw=1.0, drawstyle="steps-post",
              label="the sensor's reading (Hall counts)")
    ax_s.plot(t_ms, true - true.mean(), color=_COLORS[2], lw=1.4,
              label="the true flexure torque")
    ax_s.set_ylabel("at the sensor, mean removed (mN·m)", fontsize=8)
    ax_s.set_xlabel("time (ms)")
    ax_s.legend(loc="upper right", fontsize=8, ncols=2)
    for ax in (ax_c, ax_s):
        ax.grid(True, alpha=0.3)
    ax_c.set_title(title or f"Ripple at {f:g} Hz, {v:.3g} V, the handle clamped", fontsize=10)
    return fig


def _frequency_response(A, B, C, D, s):
    """``C (sI - A)^-1 B + D`` at the complex frequencies ``s`` (1-D), SISO, in one solve."""
    n = A.shape[0]
    M = s[:, None, None] * np.eye(n)[None] - A[None]
    x = np.linalg.solve(M, np.broadcast_to(B, (s.size, n, 1)))
    return (C @ x)[:, 0, 0] + D[0, 0]


class ImpedanceGainView:
    """The force gain against ``Z_out``, redrawn in place (a :func:`handson_lab.widgets`
    view).

    ``update((force_gain,), label)`` redraws ``|Z_out|`` under the force loop with that gain
    beside the unpowered and locked actuator's, marks the low-frequency value ``lever/gain``
    and where the curve meets the sensor's spring, and says "unstable" where the loop is.

    Parameters
    ----------
    make : callable
        ``make(force_gain) -> control.StateSpace`` of ``Z_out`` under force control.
    references : mapping of str to system
        Fixed curves (the unpowered and the locked actuator).
    stiffness : float
        N·m/rad: the sensor's spring ``k/ω`` is drawn dashed.
    lever : float
        m: the low-frequency value ``lever/force_gain`` that the text quotes.
    omega : array, optional
        rad/s.
    """

    def __init__(self, make: Callable, references: Mapping[str, object], *, stiffness: float,
                 lever: float, omega=None):
        self.make = make
        self.lever = lever
        self.stiffness = stiffness
        self.w = np.asarray(omega, float) if omega is not None else np.logspace(-1, 4, 240)
        self.fig = Figure(figsize=(7.0, 3.6))
        self.fig.subplots_adjust(left=0.11, right=0.94, bottom=0.15, top=0.86)  # room for 10^4
        ax = self.ax = self.fig.add_subplot(1, 1, 1)
        for k, (label, sys) in enumerate(references.items()):
            ax.loglog(self.w, np.abs(response(sys, self.w)), color=_COLORS[k % 10],
                      lw=1.2, label=label)
        ax.loglog(self.w, stiffness / self.w, color=REF_COLOR, ls=LEVEL, lw=1.0,
                  label="the sensor's spring k/ω")
        c = _COLORS[len(references) % 10]       # the colour after the references'
        (self.line,) = ax.loglog(self.w, np.ones_like(self.w), color=c, lw=2.2,
                                 label="force control")
        (self.low,) = ax.loglog([self.w[0], self.w[-1]], [1.0, 1.0], color=c,
                                ls=INSTANT, lw=1.0, label="lever / force gain")
        ax.set_xlim(self.w[0], self.w[-1])
        ax.set_ylim(1e-5, 1e2)  # L_h/K_f at the panel's top gain, 1000 (rad/s)/N, stays above
        ax.set_xlabel("frequency ω (rad/s)")
        ax.set_ylabel("|Z_out| (N·m·s/rad)")
        for axis, ticks in ((ax.xaxis, [0.1, 1, 10, 100, 1000, 10000]),
                            (ax.yaxis, [1e-5, 1e-4, 1e-3, 1e-2, 0.1, 1, 10, 100])):
            axis.set_major_locator(FixedLocator(ticks))
            axis.set_minor_locator(NullLocator())
            axis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=7.5)
        self.title = self.fig.text(0.5, 0.98, "", ha="center", va="top", fontsize=9)
        self.warn = ax.text(0.5, 0.8, "", transform=ax.transAxes, **UNSTABLE_STYLE)

    def update(self, state, label: str = "") -> Figure:
        """Redraw for ``state = (force_gain,)`` ((rad/s)/N)."""
        (gain,) = state
        sys = self.make(gain)
        A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
        unstable = bool(np.any(np.linalg.eigvals(A).real > 1e-9))
        self.line.set_visible(not unstable)
        self.warn.set_text("unstable" if unstable else "")
        if not unstable:
            z = np.abs(_frequency_response(A, B, C, D, 1j * self.w))
            self.line.set_ydata(z)
            z0 = self.lever / gain if gain > 0 else math.inf
            self.low.set_ydata([z0, z0])
            self.low.set_visible(math.isfinite(z0))
            above = np.flatnonzero(z >= self.stiffness / self.w / math.sqrt(2))
            meet = f"; within 3 dB of k/ω from {self.w[above[0]]:.3g} rad/s" \
                if above.size and above[0] > 0 else ""
            self.title.set_text(f"K_f = {gain:.3g} (rad/s)/N: |Z_out(0)| = L_h/K_f = "
                                f"{z0:.3g} N·m·s/rad{meet}")
        else:
            self.low.set_visible(False)
            self.title.set_text(f"K_f = {gain:.3g} (rad/s)/N: the loop is unstable")
        return self.fig
