"""Identify the virtual robot's free parameters on the real robot's two force sweeps, gain and
phase, cross-validate, and predict a sweep it was not fitted to.

The handout and the paper fix the motor, the gearing and the flexure's nominal stiffness; they do
not fix what the force loop's shape depends on most: the flexure's *effective* stiffness as the
loop sees it (stiffness times the Hall sensor's calibration), the drive's viscous damping and its
Coulomb friction. This script runs the original Module 6 protocol on the virtual robot (preset
``module6``, every block of ``forcesin.slx``: :func:`handson_lab.experiments.amplitude_runs`)
and fits those three parameters by least squares on every trial of ``BW_1_-1.5.mat`` and
``BW_2_-3.mat``: the gain (dB, weighed per 0.3 dB), the phase against the reference (weighed per
5 degrees) and the trial's mean force against its bias (weighed per 0.085 N, one telemetry step).

It prints the fit, the correlations of the parameters (the kf-bm ridge), each parameter's
distance from its data-sheet value and whether a bound holds it; the same fit on each log alone
and that fit's prediction of the other log (cross-validation); and the 3 N sweep the fit
predicts, with its spread along the ridge. ``--write`` stores the three fits in
``handson_lab/identified.json``, which :mod:`handson_lab.device` reads.

Usage: ``.venv/bin/python tools/identify_robot.py [--quick] [--write]`` (about 10 minutes on an
idle machine; ``--quick`` only evaluates the stored fits).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from handson_lab import device
from handson_lab.experiments import amplitude_runs
from handson_lab.matlog import sample_logs
from handson_lab.measure.sweep import SweepResult
from handson_lab.models.motor import no_load_speed
from handson_lab.robot import Robot

NAMES = ("kf", "bm", "tau_c")                 # the parameters identified, SI units
LOGS = {1.0: "BW_1_-1.5.mat", 2.0: "BW_2_-3.mat"}
BIAS_RATIO = -1.5                             # the original protocol's bias, -1.5*A
#: The bounds of the fit and where they come from.
BOUNDS = {
    "kf": (3.0, 8.0, "the paper's 4.0 and the handout's 5.0 N*m/rad, widened by 25 % for the "
                     "Hall sensor's calibration"),
    "bm": (1e-8, 2e-5, "from almost none to three times DEVICE's 6.5e-6 N*m*s/rad (calibrated "
                       "on the published bandwidths)"),
    "tau_c": (1e-5, 3e-3, "up to the friction that keeps the 24 V no-load speed within 15 % "
                          "of the published 145 rpm at the gear output (printed below)"),
}
#: What one unit of each residual is worth: the done-when's gain and phase bars, a log step.
WEIGHTS = {"gain_db": 0.3, "phase_deg": 5.0, "mean_n": 0.085}
#: Targets: the fit on both logs, and a prediction of the log it was not fitted on.
FITTED = {"gain_rms_db": 0.3, "phase_rms_deg": 5.0, "low_db": 0.1, "peak_db": 0.5,
          "peak_hz": 0.5, "bw_rel": 0.03}
PREDICTED = {"gain_rms_db": 0.5, "bw_rel": 0.05}
STORE = Path(device.__file__).with_name("identified.json")
FIT_WINDOW = slice(50, 200)                   # Bode_fit.m's samples of each 200-sample trial


def real_logs() -> dict[float, SweepResult]:
    """The two real sweeps, by amplitude (N), from :func:`~handson_lab.matlog.sample_logs`."""
    found = {p.name: p for p in sample_logs(required=True)}
    missing = [n for n in LOGS.values() if n not in found]
    if missing:
        raise FileNotFoundError(f"{', '.join(missing)} not among the sample logs {sorted(found)}")
    return {a: SweepResult.from_log(found[name]) for a, name in LOGS.items()}


def simulate_logs(values: dict, amplitudes) -> dict[float, SweepResult]:
    """The simulated sweep at each amplitude (N) for parameter ``values`` (SI), in one batch."""
    robot = Robot(params=device.IDENTIFIED_DEVICE.replace(**values))
    runs = amplitude_runs(robot, {str(a): a for a in amplitudes}, bias_ratio=BIAS_RATIO)
    return {a: runs[str(a)] for a in amplitudes}


def trial_means(sweep: SweepResult) -> np.ndarray:
    """N: each trial's mean force over the fitted window, less the bias."""
    y = np.asarray(sweep.y_all, dtype=float).reshape(sweep.frequencies.size, -1)
    return y[:, FIT_WINDOW].mean(axis=1) - sweep.bias


def phase_deg(sweep: SweepResult) -> np.ndarray:
    return np.degrees(np.unwrap(np.asarray(sweep.phases, dtype=float)))


def residuals(sim: SweepResult, real: SweepResult) -> np.ndarray:
    """Gain, phase and mean-force errors of one sweep, each in units of :data:`WEIGHTS`."""
    return np.concatenate([(sim.gains_db - real.gains_db) / WEIGHTS["gain_db"],
                           (phase_deg(sim) - phase_deg(real)) / WEIGHTS["phase_deg"],
                           (trial_means(sim) - trial_means(real)) / WEIGHTS["mean_n"]])


def compare(sim: SweepResult, real: SweepResult) -> dict:
    """The figures the targets judge: RMS errors, 0.5 Hz gain, peak and -3 dB bandwidth."""
    gs, gr = sim.gains_db, real.gains_db
    bs, br = sim.bandwidth().hz, real.bandwidth().hz
    return {"gain_rms_db": float(np.sqrt(np.mean((gs - gr) ** 2))),
            "phase_rms_deg": float(np.sqrt(np.mean((phase_deg(sim) - phase_deg(real)) ** 2))),
            "low_db": float(gs[0] - gr[0]),
            "peak_db": float(gs.max() - gr.max()),
            "peak_hz": float(sim.frequencies[gs.argmax()] - real.frequencies[gr.argmax()]),
            "bw_rel": float(bs / br - 1.0), "bw_hz": (float(bs), float(br)),
            "mean_rms_n": float(np.sqrt(np.mean((trial_means(sim) - trial_means(real)) ** 2)))}


def meets(c: dict, targets: dict) -> bool:
    return all(abs(c[k]) <= v for k, v in targets.items())


def report(values: dict, real: dict, label: str, targets: dict, logs=None) -> bool:
    """Print the comparison of ``values`` with each real log in ``logs``; True if all meet."""
    logs = list(real) if logs is None else logs
    sims = simulate_logs(values, logs)
    print(f"\n{label}: " + ", ".join(f"{k} = {v:.4g}" for k, v in values.items()))
    print(f"{'log':>14} {'gain RMS':>9} {'phase RMS':>10} {'0.5 Hz':>7} {'peak':>13} "
          f"{'-3 dB sim/real':>15} {'mean RMS':>9}")
    ok = True
    for a in logs:
        c = compare(sims[a], real[a])
        met = meets(c, targets)
        ok &= met
        print(f"{LOGS[a]:>14} {c['gain_rms_db']:6.2f} dB {c['phase_rms_deg']:7.1f} deg "
              f"{c['low_db']:+5.2f} {c['peak_db']:+5.2f} dB {c['peak_hz']:+4.1f} Hz "
              f"{c['bw_hz'][0]:6.2f}/{c['bw_hz'][1]:<5.2f} ({100 * c['bw_rel']:+.1f} %) "
              f"{c['mean_rms_n']:6.3f} N  {'met' if met else 'MISSED'}")
    return ok


def fit(real: dict, start: dict, amplitudes) -> dict:
    """Least squares in log-parameters on the logs ``amplitudes``; values, spread, correlation."""
    v0 = np.array([start[n] for n in NAMES])
    lo = np.log([BOUNDS[n][0] for n in NAMES] / v0) + 1.0
    hi = np.log([BOUNDS[n][1] for n in NAMES] / v0) + 1.0

    def values(z):
        return dict(zip(NAMES, (v0 * np.exp(z - 1.0)).tolist()))

    def residual(z):
        sims = simulate_logs(values(z), amplitudes)
        return np.concatenate([residuals(sims[a], real[a]) for a in amplitudes])

    # z = 1 at the start, so that least_squares' relative step (3 %) is 3 % of each parameter
    sol = least_squares(residual, np.ones(len(NAMES)), bounds=(lo, hi), diff_step=0.03,
                        max_nfev=40)
    dof = max(sol.fun.size - len(NAMES), 1)
    cov = np.linalg.pinv(sol.jac.T @ sol.jac) * float(sol.fun @ sol.fun) / dof
    sigma = np.sqrt(np.diag(cov))                     # log units: relative 1 sigma
    at_bound = [n for n, z, a, b in zip(NAMES, sol.x, lo, hi) if min(z - a, b - z) < 1e-3]
    return {"values": values(sol.x), "sigma": dict(zip(NAMES, sigma.tolist())),
            "covariance": cov.tolist(), "fitted_on": [LOGS[a] for a in amplitudes],
            "at_bound": at_bound, "cost": float(sol.cost), "evaluations": int(sol.nfev)}


def print_fit(res: dict) -> None:
    cov = np.asarray(res["covariance"])
    s = np.sqrt(np.diag(cov))
    print("   fitted on " + " and ".join(res["fitted_on"]) + f" ({res['evaluations']} runs)")
    nominal = device.DEVICE
    for n in NAMES:
        v = res["values"][n]
        print(f"   {n:>5} = {v:.4g} {nominal[n].unit} (1 sigma {100 * res['sigma'][n]:.0f} %; "
              f"DEVICE {nominal[n].value:.3g}, {100 * (v / nominal[n].value - 1):+.0f} %)"
              + ("  AT ITS BOUND" if n in res["at_bound"] else ""))
    print("   correlation of the log-parameters (" + ", ".join(NAMES) + "):")
    for row in cov / np.outer(s, s):
        print("     " + " ".join(f"{c:+.2f}" for c in row))
    p = device.IDENTIFIED_DEVICE.replace(**res["values"])
    rpm = no_load_speed(p) * 60 / (2 * math.pi)
    print(f"   24 V no-load speed {rpm:.0f} rpm at the gear output (published 145 rpm, "
          f"{100 * (rpm / 145 - 1):+.0f} %)")


def ridge_predictions(fits: dict, amplitude: float, bias: float) -> list[tuple[float, float]]:
    """The -3 dB bandwidth (Hz) and the peak gain (dB) of a sweep at ``amplitude``, ``bias``
    for the fit on both logs and one sigma either way along its ridge
    (:func:`handson_lab.calibration.identified`)."""
    from handson_lab.calibration import identified
    from handson_lab.experiments import force_bandwidth_sweep

    out = []
    for k in (-1.0, 0.0, 1.0):
        robot = Robot(params=identified("both", k, fits=fits))
        sweep = force_bandwidth_sweep(amplitude, bias=bias, robot=robot)
        out.append((float(sweep.bandwidth().hz), float(np.max(sweep.gains_db))))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="only evaluate the stored fits")
    ap.add_argument("--write", action="store_true",
                    help=f"store the fits in {STORE.relative_to(STORE.parents[1])}")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    real = real_logs()
    if args.quick:
        fits = json.loads(STORE.read_text())
    else:
        start = {n: device.IDENTIFIED_DEVICE[n].value for n in NAMES}
        fits = {"both": fit(real, start, [1.0, 2.0]),
                "1 N": fit(real, start, [1.0]), "2 N": fit(real, start, [2.0])}
    ok = True
    print("fit on both logs:")
    print_fit(fits["both"])
    ok &= report(fits["both"]["values"], real, "the fit against both logs", FITTED)
    for one, other in ((1.0, 2.0), (2.0, 1.0)):
        key = f"{one:g} N"
        print(f"\nfit on {LOGS[one]} alone, predicting {LOGS[other]}:")
        print_fit(fits[key])
        ok &= report(fits[key]["values"], real, "its prediction", PREDICTED, logs=[other])
    print("\nthe 3 N sweep (bias -4.5 N), predicted along the ridge (-1, 0, +1 sigma):")
    for (bw, peak), k in zip(ridge_predictions(fits, 3.0, -4.5), (-1, 0, 1)):
        print(f"   {k:+d} sigma: -3 dB at {bw:.2f} Hz, peak {peak:+.2f} dB")
    if args.write:
        STORE.write_text(json.dumps(fits, indent=1) + "\n")
        print(f"\nwrote {STORE}")
    print(f"\n{time.perf_counter() - t0:.0f} s; {'every target met' if ok else 'a target MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
