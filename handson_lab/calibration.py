"""The paper's published specifications, measured on the virtual robot the way the lab would.

Each figure of ``device-facts.md`` ("Measured specifications (the paper, Table II)") that the
virtual robot can be asked about is reproduced by an experiment of
:mod:`handson_lab.experiments` under controllers built like the original lab's:

===================== ============ ===========================================================
specification          published    experiment
===================== ============ ===========================================================
velocity bandwidth     14 Hz        Module 1's PI velocity loop (Kp = 8, Ki = 40, LAUNCH.m) on
                                    the detached motor, sine sweep at 10 rad/s (the first
                                    amplitude of module 1's graphall.m), 0.5-20 Hz
small force bandwidth  12 Hz        Module 6's force loop (PI force around the PI velocity
                                    loop), clamped handle, A = 1 N, bias -1.5 N, 0.5-20 Hz
large force bandwidth  7 Hz         the same controller, A = 4 N, bias -6 N (LAUNCH.m's largest)
nominal speed          145 rpm      24 V on the free handle, steady gear-output speed
continuous force       15 N         force held at the motor's continuous current ``i_cont``
===================== ============ ===========================================================

The sweeps run past the original 12 Hz (to 20 Hz) because two of the published bandwidths sit at
or above 12 Hz and a crossing cannot be read beyond the last frequency measured.

Two calibrations live here. :func:`reproduce_specs` is the older one: :data:`DEVICE`'s ``bm``
and the invented force cascade (:func:`~handson_lab.controllers.lab_force_cascade`) were chosen
so that the paper's figures come out. :func:`predict_specs` is the robot identified on the real
logs (:data:`~handson_lab.device.IDENTIFIED_DEVICE`, ``tools/identify_robot.py``) under the
original presets (:mod:`handson_lab.presets`), each figure marked "fitted" (the identification
used it), "predicted" (it did not) or "by construction".

The force figures of :func:`reproduce_specs` are measured on :data:`handson_lab.device.PAPER_DEVICE` (the paper's flexure,
kf = 4 N*m/rad), on which the paper measured them; :func:`reproduce_specs` takes any parameter
set, so a notebook can show what the handout's kf = 5 N*m/rad gives.

How much each agreement proves (:attr:`SpecCheck.basis`): the figures are not independent
predictions. The force PI gains were chosen to give the small-force bandwidth; one fitted
parameter, the viscous damping ``bm``, then sets the top speed, the large-force bandwidth and the
velocity bandwidth together; the continuous force holds by construction, because ``i_cont`` is
defined from it. What the calibration does show is that one parameter set, under one controller
per test, reproduces all five at once, and that the large-force drop comes from saturation (with
the voltage limit off the 4 N sweep gives the 1 N bandwidth). Two figures are fragile: the
velocity loop's linear closed-loop gain sits flat near 0.83 (a P-dominated PI), so its -3 dB
crossing exists only because the 10 rad/s sine runs into the voltage limit (at 1 or 5 rad/s
there is none; at the original's 15 rad/s it falls to about 9 Hz); and the small-force gain curve
runs near 0.707 from 12 to 20 Hz, so its crossing moves by Hertz with small changes of gain,
stiffness or noise seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .controllers import lab_force_cascade, lab_velocity_pi
from .device import IDENTIFICATION, IDENTIFIED_DEVICE, PAPER_DEVICE
from .experiments import (continuous_force, force_bandwidth_sweep, sine_sweep, speed_test,
                          velocity_bode_test)
from .params import ParameterSet
from .robot import Clamped, Detached, Robot

__all__ = ["SpecCheck", "PUBLISHED", "BASIS", "CALIBRATION_FREQUENCIES", "VELOCITY_AMPLITUDE",
           "FORCE_AMPLITUDES", "reproduce_specs", "PREDICTION_BASIS", "predict_specs",
           "identified"]

#: What each agreement rests on (see the module docstring).
BASIS = {
    "velocity bandwidth": "slew-limited: fitted through bm, exists only at a saturating amplitude",
    "small force bandwidth": "fitted: the force PI gains were chosen for it",
    "large force bandwidth": "fitted through bm; the drop from small is the voltage limit's",
    "nominal speed": "fitted: bm and tau_c set the top speed",
    "continuous force": "by construction: i_cont is defined from it",
}

#: The published figures (device-facts.md, the paper's Table II).
PUBLISHED = {
    "velocity bandwidth": (14.0, "Hz"),
    "small force bandwidth": (12.0, "Hz"),
    "large force bandwidth": (7.0, "Hz"),
    "nominal speed": (145.0, "rpm"),
    "continuous force": (15.0, "N"),
}

#: 0.5, 1.0, ... 20 Hz: the original's steps, run on past its 12 Hz.
CALIBRATION_FREQUENCIES = tuple(0.5 * k for k in range(1, 41))

#: Velocity-test amplitude (rad/s at the gear output): module 1's graphall.m's first amplitude.
#: (LAUNCH.m's 15 rad/s is above the virtual device's top speed of 13.7 rad/s at 24 V.)
VELOCITY_AMPLITUDE = 10.0

#: Small and large force amplitudes (N) with the original's bias of -1.5 A.
FORCE_AMPLITUDES = (1.0, 4.0)


@dataclass(frozen=True)
class SpecCheck:
    """One published figure next to the virtual robot's.

    Attributes
    ----------
    name, unit : str
    published, virtual : float
    basis : str
        What the agreement rests on: "fitted" (a parameter was chosen to match it), "by
        construction" (it cannot come out otherwise) or "slew-limited" (it exists only because
        the test saturates); see the module docstring.
    """

    name: str
    unit: str
    published: float
    virtual: float
    basis: str = ""

    @property
    def error(self) -> float:
        """(virtual - published) / published."""
        return (self.virtual - self.published) / self.published

    def __str__(self):
        return (f"{self.name:22s} published {self.published:6.1f} {self.unit:3s}  virtual "
                f"{self.virtual:6.1f} {self.unit:3s}  ({100 * self.error:+.0f} %, {self.basis})")


def reproduce_specs(params: ParameterSet = PAPER_DEVICE, *, seed: int = 0) -> list[SpecCheck]:
    """Measure every published figure on the virtual robot (a few seconds).

    Parameters
    ----------
    params : ParameterSet
        The device (default the paper's, :data:`~handson_lab.device.PAPER_DEVICE`).
    seed : int
        Sensor-noise seed.

    Returns
    -------
    list of SpecCheck
        In the order of :data:`PUBLISHED`.
    """
    freqs = CALIBRATION_FREQUENCIES
    vel = sine_sweep(Robot(params, Detached()), lab_velocity_pi(), VELOCITY_AMPLITUDE,
                     frequencies=freqs, signal="velocity_meas", seed=seed)
    force_loop = lab_force_cascade()                 # one controller for both amplitudes
    clamped = Robot(params, Clamped())
    small, large = (sine_sweep(clamped, force_loop, a, -1.5 * a, frequencies=freqs,
                               signal="force_meas", seed=seed) for a in FORCE_AMPLITUDES)
    return _checks(params, vel, small, large, BASIS)


#: What each figure of :func:`predict_specs` rests on.
PREDICTION_BASIS = {
    "velocity bandwidth": "predicted: the original velocity Bode test, not used in the fit",
    "small force bandwidth": "fitted: the 1 N and 2 N logs identified kf, bm and tau_c",
    "large force bandwidth": "predicted: 4 N was not logged; read as LAUNCH.m's largest",
    "nominal speed": "predicted: bm and tau_c come from the force logs, not from a speed test",
    "continuous force": "by construction: i_cont is defined from it",
}

def predict_specs(params: ParameterSet = IDENTIFIED_DEVICE, *, seed: int = 0) -> list[SpecCheck]:
    """The published figures from the identified robot under the original presets (seconds).

    The velocity bandwidth is the original velocity Bode test (``preset("module1_velocity")``,
    PI 8/40, A = 15 rad/s, detached motor, 0.5-20 Hz); the force bandwidths are the original
    Module 6 protocol (:func:`~handson_lab.experiments.force_bandwidth_sweep`, run on to 20 Hz)
    at 1 N and at 4 N (LAUNCH.m's largest amplitude, read as "large"); speed and continuous force
    as in :func:`reproduce_specs`. :attr:`SpecCheck.basis` says which were fitted.
    """
    freqs = CALIBRATION_FREQUENCIES
    vel = velocity_bode_test(Robot(params), seed=seed)
    robot = Robot(params, Clamped())
    small, large = (force_bandwidth_sweep(a, robot=robot, frequencies=freqs, seed=seed)
                    for a in FORCE_AMPLITUDES)
    return _checks(params, vel, small, large, PREDICTION_BASIS)


def _checks(params, vel, small, large, basis) -> list[SpecCheck]:
    """The five figures from the three sweeps, the speed test and the continuous force."""
    values = {
        "velocity bandwidth": vel.bandwidth().hz,
        "small force bandwidth": small.bandwidth().hz,
        "large force bandwidth": large.bandwidth().hz,
        "nominal speed": speed_test(Robot(params)).rpm,
        "continuous force": continuous_force(Robot(params)).force,
    }
    return [SpecCheck(k, PUBLISHED[k][1], PUBLISHED[k][0], float(values[k]), basis[k])
            for k in PUBLISHED]


def identified(fit: str = "both", ridge: float = 0.0, *, fits: dict | None = None
               ) -> ParameterSet:
    """A robot identified on the real force sweeps (``tools/identify_robot.py``).

    Parameters
    ----------
    fit : {"both", "1 N", "2 N"}
        Fitted on both logs (the robot the labs run on, :data:`IDENTIFIED_DEVICE`), or on the
        1 N or the 2 N log alone (the cross-validation: each predicts the other log).
    ridge : float
        Sigmas along the fit's longest axis of uncertainty, the kf-bm ridge (+1: stiffer and
        more damped): ``identified(ridge=-1)`` and ``identified(ridge=1)`` bracket what the
        logs cannot tell apart.
    fits : dict, optional
        Fits as the script makes them (default :data:`~handson_lab.device.IDENTIFICATION`).

    Returns
    -------
    ParameterSet
    """
    fits = IDENTIFICATION if fits is None else fits
    if fit not in fits:
        raise ValueError(f"unknown fit {fit!r}; fits: {', '.join(map(repr, fits))}")
    if not math.isfinite(ridge):
        raise ValueError(f"ridge must be a finite number of sigmas, got {ridge!r}")
    res = fits[fit]
    names = list(res["values"])
    w, V = np.linalg.eigh(np.asarray(res["covariance"], dtype=float))
    axis = V[:, -1] * math.sqrt(max(float(w[-1]), 0.0))     # log-parameters, one sigma
    if "kf" in names and axis[names.index("kf")] < 0:
        axis = -axis
    return IDENTIFIED_DEVICE.replace(**{n: float(res["values"][n]) * math.exp(ridge * a)
                                        for n, a in zip(names, axis)})
