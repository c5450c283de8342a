"""Slider and checkbox latency of Module 2's force-loop panel, running the robot live
(rendering included). Bar: median <= 100 ms.

The panel of ``notebooks/02_noncollocation.ipynb`` (lab 2), built as the notebook builds it: a
Kp slider from 1.3 to 126 V/N on the original explicit-force preset (the signal chain as
built, the handle clamped), each move a step test of ``experiments.oscillation_duration``
seconds at 10 kHz at the slider's exact gain, judged by the oscillation verdict, redrawn through
:class:`handson_lab.views.TraceView` and rendered to PNG; two checkboxes switch the dead zone
and the rounding of the Hall counts. 25 moves across the slider, past the chatter gain and the
stability limit, then 6 clicks of the boxes.
"""

import os

# The kernels of `make lab` (tools/lab.py) and of the hub run on one OpenBLAS thread: its helper
# threads would otherwise spin beside every small matrix product and double the CPU time.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import statistics
import time

import numpy as np

from handson_lab import experiments, presets, views
from handson_lab.widgets import Gain, robot_panel

KI_RATIO = experiments.LAB_FORCE_KI_RATIO
F_STEP = 1.0                                           # N


def module2(kp):
    return presets.preset("module2_force", kp=kp, ki=KI_RATIO * kp)


def main(moves: int = 25) -> float:
    robot = module2(1.0).robot()
    chain = robot.chain
    duration = experiments.oscillation_duration(robot)

    def force_step(Kp, dead_zone, counts):
        r = robot.replace(chain=chain.replace(dead_zone=chain.dead_zone if dead_zone else 0.0),
                          force_quantization=counts)
        return experiments.step_test(r, module2(Kp).controller, F_STEP, duration=duration,
                                     signal="force_meas", criterion="oscillation").trial(0)

    t0 = time.perf_counter()
    panel = robot_panel({"Kp": Gain(5.0 * 10 ** -0.6, 5.0 * 10 ** 1.4, 5.0, unit="V/N",
                                    log=True)},
                        force_step, switches={"dead_zone": ("dead zone", True),
                                              "counts": ("Hall counts", True)},
                        view=views.TraceView(ylabel="force reading (N)",
                                             v_max=robot.params.v_max))
    setup = time.perf_counter() - t0
    notches = panel.sliders["Kp"].notches
    rng = np.random.default_rng(0)
    times, cpu = [], []  # wall clock; this process's CPU time (what a move costs, load aside)
    for k in rng.permutation(notches.size)[:moves]:
        t0, c0 = time.perf_counter(), time.process_time()
        panel.sliders["Kp"].slider.value = int(k)         # a key press's move to a notch
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    clicks, clicks_cpu = [], []
    for name in ("dead_zone", "counts") * 3:
        box = panel.checkboxes[name]
        t0, c0 = time.perf_counter(), time.process_time()
        box.value = not box.value
        clicks.append(time.perf_counter() - t0)
        clicks_cpu.append(time.process_time() - c0)
    med = statistics.median(times)
    print(f"Module 2 force-loop panel, the robot run live ({duration:g} s at 10 kHz a move, "
          f"{moves} moves): median {med * 1e3:.0f} ms, 90th percentile "
          f"{np.percentile(times, 90) * 1e3:.0f} ms, max {max(times) * 1e3:.0f} ms (bar: median "
          f"<= 100 ms); CPU median {statistics.median(cpu) * 1e3:.0f} ms, max "
          f"{max(cpu) * 1e3:.0f} ms; checkbox clicks ({len(clicks)}): median "
          f"{statistics.median(clicks) * 1e3:.0f} ms, max {max(clicks) * 1e3:.0f} ms (CPU "
          f"median {statistics.median(clicks_cpu) * 1e3:.0f} ms); first draw "
          f"{setup * 1e3:.0f} ms")
    return med


if __name__ == "__main__":
    print(f"load average: {os.getloadavg()[0]:.2f} ({os.cpu_count()} cores)")
    main()
