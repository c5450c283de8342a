"""Make ``bode_example.csv``: a simulated Bode measurement of the HandsOn-SEA motor.

The handout's ``Bode_example.m`` (on the course's SUCourse site) is not available, so Module 1's
pre-lab exercise 2 uses this file instead. It is what a frequency-response measurement of the
motor's voltage-to-speed response would give: the rigid motor model of handout Table 1 (with the
inductance) sampled at 41 log-spaced frequencies from 1 Hz to 2 kHz, with 3 % multiplicative
measurement noise on the gain and 2 degrees on the phase, from a fixed seed so the file is the
same on every machine.

Run ``python data/make_bode_example.py`` to write it again; ``tests/test_data.py`` checks that the
committed file is what this script makes.
"""

from __future__ import annotations

import sys
from pathlib import Path

import control
import numpy as np

from handson_lab import models, params

SEED = 403  # the course number: any fixed seed makes the file reproducible
GAIN_NOISE = 0.03  # relative, 1 sigma
PHASE_NOISE_DEG = 2.0

HEADER = """\
Simulated Bode measurement of the HandsOn-SEA motor: voltage V (V) in, motor speed (rad/s) out.
Made by data/make_bode_example.py from the rigid motor model of handout Table 1 (seed 403,
3 % gain noise, 2 deg phase noise). Stands in for the handout's unavailable Bode_example.m.
columns: frequency_Hz, gain_rad_per_s_per_V, phase_deg"""


def make(seed: int = SEED) -> np.ndarray:
    """Rows of (frequency in Hz, gain in rad/s per V, phase in degrees)."""
    rng = np.random.default_rng(seed)
    f = np.logspace(0, np.log10(2000.0), 41)
    speed = control.tf([1, 0], [1]) * models.rigid_motor_ss(params.TABLE1)  # s*theta_a/V
    h = np.asarray(speed(2j * np.pi * f)).reshape(-1)
    gain = np.abs(h) * (1 + GAIN_NOISE * rng.standard_normal(f.size))
    phase = np.degrees(np.unwrap(np.angle(h))) + PHASE_NOISE_DEG * rng.standard_normal(f.size)
    return np.column_stack([f, gain, phase])


def write(path: Path) -> None:
    np.savetxt(path, make(), delimiter=",", fmt="%.6g", header=HEADER)


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).with_name("bode_example.csv")
    write(out)
    print(f"wrote {out}")
