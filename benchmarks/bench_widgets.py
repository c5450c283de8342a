"""Slider redraw latency of Module 1's gain panels (rendering included). Bar: median <= 100 ms.

1. The pre-lab PD panel: each move computes the closed loop of the full third-order motor model,
   updates the step and Bode views and renders them to PNG. Kp moves through 25 values from
   0.01 to 2000 V/rad, the last ones past the stability limit (the panel says "unstable").
2. The lab panel: Kp and Kd sliders that run a 0.3 s step test of the virtual robot at the
   exact gains on each move (as the notebook's panel does) and redraw the response and voltage
   traces, with the encoder's counts and the friction as checkboxes. 25 moves over the ranges of
   a 16 x 16 grid, chattering corners included.
"""

import os

# The kernels of `make lab` (tools/lab.py) and of the hub run on one OpenBLAS thread: its helper
# threads would otherwise spin beside every small matrix product and double the CPU time.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import math
import statistics
import time

import control
import numpy as np

from handson_lab import experiments, models, views
from handson_lab.controllers import PD
from handson_lab.params import TABLE1
from handson_lab.robot import Free, Robot
from handson_lab.widgets import Gain, GainPanel, robot_panel


def timed_moves(panel, moves):
    """Wall-clock and CPU seconds of each move. The CPU time is this process's, all threads:
    on a shared machine the wall clock also counts the waits for a core; above the wall clock
    it counts OpenBLAS's helper threads, which spin beside even 5 x 5 matrix products
    (``OPENBLAS_NUM_THREADS=1`` stops them)."""
    times, cpu = [], []
    for name, value in moves:
        t0, c0 = time.perf_counter(), time.process_time()
        panel.sliders[name].value = float(value)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return times, cpu


def report(what, timed):
    times, cpu = timed
    print(f"{what} ({len(times)} moves): median {statistics.median(times) * 1e3:.0f} ms, "
          f"90th percentile {np.percentile(times, 90) * 1e3:.0f} ms, "
          f"max {max(times) * 1e3:.0f} ms (bar: median <= 100 ms); CPU median "
          f"{statistics.median(cpu) * 1e3:.0f} ms, max {max(cpu) * 1e3:.0f} ms")


def prelab_panel():
    G_full = models.rigid_motor_ss(TABLE1)
    panel = GainPanel({"Kp": Gain(1e-3, 3e3, 0.49, unit="V/rad", log=True),
                       "Kd": Gain(1e-5, 1e-1, 1.34e-3, unit="V*s/rad", log=True)},
                      lambda Kp, Kd: control.feedback(control.tf([Kd, Kp], [1]) * G_full, 1))
    return panel, [("Kp", kp) for kp in np.logspace(-2, np.log10(2000), 25)]


def lab_panel():
    kp_grid, kd_grid = np.geomspace(0.3, 300, 16), np.geomspace(1e-5, 1e-1, 16)
    robot = Robot(environment=Free())

    def run(Kp, Kd, counts, friction):
        r = robot.replace(encoder_quantization=counts, friction=friction)
        return experiments.step_test(r, PD(Kp, Kd), 2 * math.pi, duration=0.3).trial(0)

    panel = robot_panel({"Kp": Gain(0.3, 300, 3.0, log=True),
                         "Kd": Gain(1e-5, 1e-1, 4.6e-3, log=True)}, run,
                        switches={"counts": ("encoder counts", True),
                                  "friction": ("friction", True)}, view=views.TraceView())
    rng = np.random.default_rng(0)
    moves = [("Kp" if k % 2 else "Kd", (kp_grid if k % 2 else kd_grid)[rng.integers(16)])
             for k in range(25)]
    return panel, moves


if __name__ == "__main__":
    print(f"load average: {os.getloadavg()[0]:.2f} ({os.cpu_count()} cores)")
    for what, make in (("pre-lab PD panel", prelab_panel), ("lab PD panel (robot run live)",
                                                            lab_panel)):
        panel, moves = make()
        report(what, timed_moves(panel, moves))
