"""Slider redraw latency of Module 1's PD gain panel (rendering included).

Moves the Kp slider through 25 values from 0.01 to 2000 V/rad (the last ones past the stability
limit, where the panel says "unstable") and times each move: the callback computes the closed
loop of the full third-order motor model, updates the step and Bode views and renders them to
PNG, as in the notebook. Bar: median <= 100 ms.
"""

import statistics
import time

import control
import numpy as np

from handson_lab import models
from handson_lab.params import TABLE1
from handson_lab.widgets import Gain, GainPanel

G_full = models.rigid_motor_ss(TABLE1)


def closed_loop(Kp, Kd):
    return control.feedback(control.tf([Kd, Kp], [1]) * G_full, 1)


def main(moves: int = 25) -> float:
    panel = GainPanel({"Kp": Gain(1e-3, 3e3, 0.49, unit="V/rad", log=True),
                       "Kd": Gain(1e-5, 1e-1, 1.34e-3, unit="V*s/rad", log=True)}, closed_loop)
    times = []
    for kp in np.logspace(-2, np.log10(2000), moves):
        t0 = time.perf_counter()
        panel.sliders["Kp"].value = float(kp)
        times.append(time.perf_counter() - t0)
    med = statistics.median(times)
    print(f"slider redraw ({moves} moves): median {med * 1e3:.0f} ms, "
          f"90th percentile {np.percentile(times, 90) * 1e3:.0f} ms, "
          f"max {max(times) * 1e3:.0f} ms (bar: median <= 100 ms)")
    return med


if __name__ == "__main__":
    main()
