"""Slider redraw latency of Module 2's force-loop panel (rendering included). Bar: median <= 100 ms.

The panel of ``notebooks/02_noncollocation.ipynb`` (lab 2): a Kp slider with ten notches per
decade from 1 to 3162 V/N. Each notch is a 0.2 s step test of the clamped virtual robot (PI force
loop, 1 N step, 2000 samples at 10 kHz); all 36 ran once, as one batch, when the cell ran, so a
move looks its run up and redraws the force reading and the voltage through
:class:`handson_lab.views.TraceView`, rendered to PNG. 25 moves across the slider, past the
chatter gain and the stability limit. Also printed: the one-off cost of the batch.
"""

import os
import statistics
import time

import numpy as np

from handson_lab import experiments, views
from handson_lab.controllers import LAB_FORCE_GAINS, PI
from handson_lab.robot import Clamped, Robot
from handson_lab.widgets import grid_panel

robot = Robot(environment=Clamped())
KI_RATIO = LAB_FORCE_GAINS["ki"] / LAB_FORCE_GAINS["kp"]


def main(moves: int = 25) -> float:
    t0 = time.perf_counter()
    gains = np.logspace(0.0, 3.5, 36)
    runs = experiments.step_test(robot, PI(gains, KI_RATIO * gains, "force"), 1.0,
                                 duration=0.2, signal="force_meas")
    panel = grid_panel({"Kp": gains}, runs.trial, values={"Kp": 10.0}, units={"Kp": "V/N"},
                       view=views.TraceView(ylabel="force reading (N)",
                                            v_max=robot.params.v_max))
    setup = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    times, cpu = [], []  # wall clock; this process's CPU time (what a move costs, load aside)
    for k in rng.permutation(gains.size)[:moves]:
        t0, c0 = time.perf_counter(), time.process_time()
        panel.sliders["Kp"].value = float(gains[k])
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    med = statistics.median(times)
    print(f"Module 2 force-loop panel (robot grid, {moves} moves): median {med * 1e3:.0f} ms, "
          f"90th percentile {np.percentile(times, 90) * 1e3:.0f} ms, "
          f"max {max(times) * 1e3:.0f} ms (bar: median <= 100 ms); CPU median "
          f"{statistics.median(cpu) * 1e3:.0f} ms, max {max(cpu) * 1e3:.0f} ms; "
          f"batch of {gains.size} runs and first draw {setup * 1e3:.0f} ms")
    return med


if __name__ == "__main__":
    print(f"load average: {os.getloadavg()[0]:.2f} ({os.cpu_count()} cores)")
    main()
