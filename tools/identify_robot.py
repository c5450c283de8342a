"""Identify the virtual robot's free parameters from the real robot's two force-sweep logs.

The handout and the paper fix the motor, the gearing and the flexure's nominal stiffness; they do
not fix what the force loop's shape depends on most: the flexure's *effective* stiffness as the
loop sees it (stiffness times the Hall sensor's calibration), the drive's viscous damping and its
Coulomb friction. This script runs the original Module 6 protocol on the virtual robot (preset
``module6``, the signal chain as built: :func:`handson_lab.experiments.force_bandwidth_sweep`)
and fits those three parameters, by least squares of simulated against measured gains (dB, 24
frequencies, both logs at once), to ``BW_1_-1.5.mat`` and ``BW_2_-3.mat``.

It prints the identified values, their spread (the same fit on each log alone, and one standard
deviation from the fit's Jacobian), the RMS error, the peak and the -3 dB bandwidth per log
against the targets (<= 1.0 dB RMS, peak within 0.5 dB and 0.5 Hz, bandwidth within 5 %), and the
ridge along which the force logs cannot tell stiffness from damping.

Usage: ``python tools/identify_robot.py [--quick]`` with ``HANDSON_LAB_SAMPLE_LOGS`` naming the
logs' folder (``make identify`` sets it like ``.ci/run``). ``--quick`` only evaluates the
identified values stored in ``handson_lab/device.py``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np
from scipy.optimize import least_squares

from handson_lab.device import DEVICE, IDENTIFIED, IDENTIFIED_DEVICE
from handson_lab.experiments.sweep import force_bandwidth_sweep
from handson_lab.matlog import sample_logs
from handson_lab.measure.sweep import SweepResult
from handson_lab.robot import Robot

NAMES = ("kf", "bm", "tau_c")                 # the parameters identified, SI units
LOGS = {1.0: "BW_1_-1.5.mat", 2.0: "BW_2_-3.mat"}
TARGETS = {"rms_db": 1.0, "peak_db": 0.5, "peak_hz": 0.5, "bw_rel": 0.05}


def _log(name: str):
    """The real log ``name`` from the sample logs' folder (:func:`~handson_lab.matlog.sample_logs`)."""
    found = {p.name: p for p in sample_logs(required=True)}
    if name not in found:
        raise FileNotFoundError(f"{name} is not among the sample logs {sorted(found)}")
    return found[name]


def _db(g):
    return 20.0 * np.log10(np.asarray(g, dtype=float))


def simulate_logs(values: dict, amplitudes) -> dict:
    """The simulated sweep at each amplitude for parameter ``values`` (dict of SI values)."""
    robot = Robot(params=DEVICE.replace(**values))
    return {a: force_bandwidth_sweep(a, robot=robot) for a in amplitudes}


def compare(sim: SweepResult, real: SweepResult) -> dict:
    """RMS (dB), peak (dB, Hz) and -3 dB bandwidth (Hz) of a simulated against a real sweep."""
    gs, gr = _db(sim.gains), _db(real.gains)
    bs, br = sim.bandwidth().hz, real.bandwidth().hz
    return {"rms_db": float(np.sqrt(np.mean((gs - gr) ** 2))),
            "peak_db": (float(gs.max()), float(gr.max())),
            "peak_hz": (float(sim.frequencies[gs.argmax()]), float(real.frequencies[gr.argmax()])),
            "bw_hz": (float(bs), float(br))}


def report(values: dict, real: dict, label: str) -> bool:
    sims = simulate_logs(values, real)
    ok = True
    print(f"\n{label}: " + ", ".join(f"{k} = {v:.4g}" for k, v in values.items()))
    print(f"{'log':>14} {'RMS dB':>7} {'peak dB sim/real':>17} {'peak Hz sim/real':>17} "
          f"{'-3 dB Hz sim/real':>18} {'bw err':>7}  targets")
    for a, rs in real.items():
        c = compare(sims[a], rs)
        bw_err = c["bw_hz"][0] / c["bw_hz"][1] - 1.0
        met = (c["rms_db"] <= TARGETS["rms_db"]
               and abs(c["peak_db"][0] - c["peak_db"][1]) <= TARGETS["peak_db"]
               and abs(c["peak_hz"][0] - c["peak_hz"][1]) <= TARGETS["peak_hz"]
               and abs(bw_err) <= TARGETS["bw_rel"])
        ok &= met
        print(f"{LOGS[a]:>14} {c['rms_db']:7.2f} {c['peak_db'][0]:8.2f}/{c['peak_db'][1]:<8.2f} "
              f"{c['peak_hz'][0]:8.1f}/{c['peak_hz'][1]:<8.1f} {c['bw_hz'][0]:9.2f}/"
              f"{c['bw_hz'][1]:<8.2f} {100 * bw_err:+6.1f} %  {'met' if met else 'MISSED'}")
    return ok


def fit(real: dict, start: dict) -> tuple[dict, np.ndarray, float]:
    """Least squares in log-parameters; returns values, 1-sigma relative spread, RMS dB."""
    target = np.concatenate([_db(r.gains) for r in real.values()])

    def residual(z):
        vals = dict(zip(NAMES, np.exp(z)))
        sims = simulate_logs(vals, real)
        return np.concatenate([_db(sims[a].gains) for a in real]) - target

    z0 = np.log([start[n] for n in NAMES])
    sol = least_squares(residual, z0, diff_step=0.03, x_scale=1.0, max_nfev=40,
                        bounds=(np.log([2.0, 1e-8, 1e-5]), np.log([15.0, 5e-5, 5e-3])))
    dof = max(sol.fun.size - len(NAMES), 1)
    s2 = float(sol.fun @ sol.fun) / dof
    try:
        cov = np.linalg.inv(sol.jac.T @ sol.jac) * s2
        spread = np.sqrt(np.diag(cov))          # in log units: relative 1-sigma
        corr = cov / np.outer(spread, spread)
    except np.linalg.LinAlgError:
        spread, corr = np.full(len(NAMES), np.inf), None
    vals = dict(zip(NAMES, np.exp(sol.x)))
    if corr is not None:
        print("   correlation of the log-parameters (kf, bm, tau_c):")
        for row in corr:
            print("     " + " ".join(f"{c:+.2f}" for c in row))
    return vals, spread, math.sqrt(float(sol.fun @ sol.fun) / sol.fun.size)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="only check the values stored in device.py (no fit)")
    args = ap.parse_args(argv)
    real = {a: SweepResult.from_log(_log(name)) for a, name in LOGS.items()}
    t0 = time.perf_counter()
    stored = {n: IDENTIFIED_DEVICE[n].value for n in NAMES}
    ok = report(stored, real, "stored in device.py (IDENTIFIED_DEVICE)")
    report({n: DEVICE[n].value for n in NAMES}, real, "before identification (DEVICE)")
    if args.quick:
        print(f"\n{time.perf_counter() - t0:.0f} s")
        return 0 if ok else 1
    print("\nfit on both logs:")
    both, spread, rms = fit(real, stored)
    report(both, real, "identified (both logs)")
    for n, s in zip(NAMES, spread):
        print(f"   {n}: {both[n]:.4g}  (1 sigma {100 * s:.1f} %)")
    for a in real:
        print(f"\nfit on {LOGS[a]} alone:")
        one, _, _ = fit({a: real[a]}, {n: DEVICE[n].value for n in NAMES})
        print("   " + ", ".join(f"{n} = {one[n]:.4g}" for n in NAMES))
    print("\nthe ridge: a stiffer flexure and a more damped drive give the same loop gain")
    for kf in (0.8 * both["kf"], 1.2 * both["kf"]):
        res = least_squares(
            lambda z: np.concatenate([_db(s.gains) for s in simulate_logs(
                {"kf": kf, "bm": math.exp(z[0]), "tau_c": both["tau_c"]}, real).values()])
            - np.concatenate([_db(r.gains) for r in real.values()]),
            [math.log(both["bm"])], diff_step=0.05, max_nfev=12,
            bounds=([math.log(1e-8)], [math.log(2e-4)]))
        print(f"   kf = {kf:.3g} N*m/rad: best bm = {math.exp(res.x[0]):.3g} N*m*s/rad, "
              f"RMS {math.sqrt(float(res.fun @ res.fun) / res.fun.size):.2f} dB")
    print(f"\n{time.perf_counter() - t0:.0f} s; stored values {'meet' if ok else 'MISS'} the "
          f"targets; {IDENTIFIED!r}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
