"""Benchmark: the virtual robot's compiled engine against a plain numba loop of the same chain
and against python-control on the same loop, and its start-up.

Run:  python benchmarks/bench_engine.py [--control-trials 2]

What it prints (every figure wall time, best of five unless said; the machine's load first):

1. the full-chain Module 6 sweep (``force_bandwidth_sweep``: 24 trials x 4.1 s at 10 kHz, every
   block of ``forcesin.slx``, the sine fits included), and the simulation alone (``simulate`` on
   the 24 trials' references, the noise drawn inside);
2. the same 24 trials through ``benchmarks/numba_chain.py``, a plain numba loop written for this
   one chain (the noise drawn the same way), and the ratio (bar: the engine within 1.5x);
3. python-control on the same loop (``benchmarks/control_chain.py``, ``input_output_response``
   on a discrete-time ``nlsys``) on a few trials, EXTRAPOLATED to 24, and the ratio (bar >= 200x);
4. the three's agreement: the force sample by sample and the fitted gains;
5. one 2 s run at 10 kHz (bar <= 5 ms);
6. a new interpreter's first robot run, the compiled code on disk (bar <= 1 s), and with an
   empty cache, i.e. the first run ever (bar <= 15 s), both from the first import on.
"""

from __future__ import annotations

import os

# The kernels of `make lab` (tools/lab.py) and of the hub run on one OpenBLAS thread: its helper
# threads would otherwise spin beside the fits' small matrix products and double the CPU time.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import control_chain  # noqa: E402
import numba_chain  # noqa: E402
from handson_lab.experiments import force_bandwidth_sweep  # noqa: E402
from handson_lab.measure import LAB_FREQUENCIES  # noqa: E402
from handson_lab.presets import preset  # noqa: E402
from handson_lab.robot import simulate  # noqa: E402

AMPLITUDE = 1.0
FIRST_RUN = """
import time
t0, c0 = time.perf_counter(), time.process_time()
from handson_lab.presets import preset
from handson_lab.robot import simulate
p = preset("module6")
simulate(p.robot(), p.controller, 1.0, 2.0)
print(time.perf_counter() - t0, time.process_time() - c0)
"""


CPU = []          # the CPU time of the last best(): on a loaded machine, closer to idle wall time


def best(fn, runs: int = 5) -> float:
    """The best wall time of ``runs`` calls (and the best CPU time into ``CPU``)."""
    out, cpu = math.inf, math.inf
    for _ in range(runs):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        out, cpu = min(out, time.perf_counter() - t0), min(cpu, time.process_time() - c0)
    CPU[:] = [cpu]
    return out


def cpu() -> str:
    return f"CPU {CPU[0]:.3f} s"


def first_run(cache_dir: str | None) -> tuple[float, float]:
    """Seconds (wall, CPU) from a new interpreter's first import to the end of its first 2 s
    run."""
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    out = subprocess.run([sys.executable, "-c", FIRST_RUN], capture_output=True, text=True,
                         check=True, env=env, cwd=ROOT)
    wall, used = out.stdout.strip().splitlines()[-1].split()
    return float(wall), float(used)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--control-trials", type=int, default=2,
                    help="trials of the 24 to run through python-control (default 2)")
    args = ap.parse_args(argv)
    print(f"load average at start: {', '.join(f'{x:.1f}' for x in os.getloadavg())} "
          f"({os.cpu_count()} cores)")

    p6 = preset("module6")
    robot = p6.robot()
    freqs = np.array(LAB_FREQUENCIES)
    refs = np.column_stack([control_chain.module6_reference(robot, f, AMPLITUDE) for f in freqs])
    K, B = refs.shape

    # 1. the engine
    sweep = force_bandwidth_sweep(AMPLITUDE, seed=0)
    t_sweep = best(lambda: force_bandwidth_sweep(AMPLITUDE, seed=0))
    c_sweep = cpu()
    t_sim = best(lambda: simulate(robot, p6.controller, refs, log_every=200, seed=0))
    print(f"engine: the full-chain Module 6 sweep, {B} trials x {K:,} samples "
          f"({K * B:,} trial-samples), fits included: {t_sweep:.3f} s ({c_sweep}; bar 0.1 s); "
          f"the simulation alone: {t_sim:.3f} s ({cpu()})")

    # 2. the plain numba loop of the same chain
    def plain():
        noise = control_chain.engine_noise(robot, K, B, seed=0)
        return numba_chain.plain_module6_run(robot, refs, noise)
    plain()                                                 # compile (or load) first
    t_plain = best(plain)
    print(f"plain numba loop of the same chain (benchmarks/numba_chain.py), same trials and "
          f"noise: {t_plain:.3f} s ({cpu()}); engine / plain loop: {t_sim / t_plain:.2f}x "
          f"(bar 1.5x)")

    # 3. python-control on the same loop, a few trials
    k = max(1, min(args.control_trials, B))
    pick = np.unique(np.round(np.linspace(0, B - 1, k)).astype(int))
    noise = control_chain.engine_noise(robot, K, B, seed=0)
    loop = control_chain.discrete_module6_loop(robot)
    times, trials = [], []
    for i in pick:
        t0 = time.perf_counter()
        trials.append(control_chain.run_module6_trial(robot, freqs[i], AMPLITUDE,
                                                      noise=noise[:, i], sys=loop))
        times.append(time.perf_counter() - t0)
    t_ctrl = float(np.mean(times)) * B
    print(f"python-control, the same loop (discrete-time nlsys, input_output_response), "
          f"{pick.size} of {B} trials ({', '.join(f'{f:g}' for f in freqs[pick])} Hz): "
          f"{np.mean(times):.2f} s a trial -> EXTRAPOLATED to {B} trials: {t_ctrl:.1f} s; "
          f"python-control / engine sweep: {t_ctrl / t_sweep:.0f}x, / engine simulation: "
          f"{t_ctrl / t_sim:.0f}x (bar 200x)")

    # 4. agreement: the force at every sample, and the gains fitted to each side's 50 Hz log
    engine_force = _engine_force(robot, p6, refs, pick)
    plain_force = plain()[:, pick].T
    ctrl_force = np.array([tr.force_logged for tr in trials])
    print(f"force sample by sample, {pick.size} trials: engine vs python-control "
          f"{np.max(np.abs(engine_force - ctrl_force)):.1e} N, plain loop vs python-control "
          f"{np.max(np.abs(plain_force - ctrl_force)):.1e} N")
    for j, i in enumerate(pick):
        g = [control_chain.fitted_gain(control_chain.trial_from_samples(robot, y, y), freqs[i],
                                       AMPLITUDE) for y in (engine_force[j], plain_force[j])]
        g_ctrl = control_chain.fitted_gain(trials[j], freqs[i], AMPLITUDE)
        print(f"  {freqs[i]:5.1f} Hz  gain engine {g[0]:.6f}  plain loop {g[1]:.6f}  "
              f"python-control {g_ctrl:.6f}  largest difference "
              f"{np.max(np.abs(20 * np.log10(np.array(g) / g_ctrl))):.1e} dB")

    # 5. one 2 s run
    t_log = best(lambda: simulate(robot, p6.controller, 1.0, 2.0, log_every=200), runs=20)
    c_log = CPU[0]
    t_all = best(lambda: simulate(robot, p6.controller, 1.0, 2.0), runs=20)
    print(f"one 2 s run at 10 kHz (module6 preset): {t_log * 1e3:.1f} ms (CPU "
          f"{c_log * 1e3:.1f} ms) logged at 50 Hz as the board does (bar 5 ms), "
          f"{t_all * 1e3:.1f} ms (CPU {CPU[0] * 1e3:.1f} ms) with every sample logged")

    # 6. start-up
    warm = first_run(None)
    with tempfile.TemporaryDirectory() as empty:
        cold = first_run(empty)
    print(f"a new interpreter's first 2 s run, from its first import: {warm[0]:.2f} s (CPU "
          f"{warm[1]:.2f} s) with the compiled code on disk (bar 1 s); {cold[0]:.1f} s (CPU "
          f"{cold[1]:.1f} s) with an empty cache, the first run ever (bar 15 s)")
    print(f"load average at the end: {', '.join(f'{x:.1f}' for x in os.getloadavg())}")


def _engine_force(robot, p6, refs, pick) -> np.ndarray:
    """The engine's telemetry force at every sample on the trials ``pick``, with the noise of
    the whole sweep's batch (trial ``b`` of a batch draws column ``b``)."""
    tr = simulate(robot, p6.controller, refs, log_every=1, seed=0)
    return tr.force_meas[pick]


if __name__ == "__main__":
    main()
