"""Impedance and ripple ratios from logged arrays: a fit at the drive frequency (Module 4).

A handle driven at a known frequency (a hand moving it, a ripple injected through the motor)
shows that frequency in every signal. :func:`phasor` fits ``a*cos(w t) + b*sin(w t)`` at that
frequency by linear least squares, with an offset and a linear drift beside it (a slow mode
still settling, a hand that wanders), and returns the complex amplitude. Ratios of two
phasors of the same window are the measured transfer function at that frequency:

- :func:`impedance_at`: the output impedance ``Z = -T_sens/(j w Theta_h)`` from a handle's
  angle and the sensor's torque (N*m*s/rad), with the sign convention of
  :mod:`handson_lab.models.output_impedance`;
- :func:`impedance_from_readings`: the same from what a robot logs, the pulley's angle (the
  encoder) and the flexure's deflection as the firmware passed it on, whose known filter is
  undone at the drive frequency;
- :func:`ripple_ratio_at`: the sensor's ripple over the commanded ripple (-).

:class:`ImpedanceEstimate` and :class:`ImpedanceMeasurement` hold the results of one window
and of one run's windows. Plain arrays in, numbers out, the same for a simulated run and a
real log (numpy only).

>>> import numpy as np
>>> t = np.arange(0, 2, 1e-3)
>>> theta = 0.1 * np.sin(2 * np.pi * 3 * t)                  # rad
>>> torque = -0.5 * 0.1 * np.sin(2 * np.pi * 3 * t)          # a spring of 0.5 N*m/rad
>>> est = impedance_at(t, theta, torque, 3.0)
>>> round(est.magnitude * 2 * np.pi * 3, 6), round(est.phase_deg, 3)   # k, and -90 deg
(0.5, -90.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .._args import finite_array, positive
from .sine import _samples

__all__ = ["phasor", "ImpedanceEstimate", "impedance_at", "impedance_from_readings",
           "ImpedanceMeasurement", "impedance_windows", "reading_impedance_windows",
           "ripple_ratio_at"]


def phasor(t, y, frequency: float, *, drift: bool = True) -> complex:
    """Complex amplitude ``Y`` of ``y`` at ``frequency``: ``y ~ Re(Y exp(j w t))`` + offset.

    Linear least squares on ``cos(w t)``, ``sin(w t)``, a constant and (``drift``) a linear
    trend, the frequency fixed at the drive's (unlike :func:`~handson_lab.measure.fit_sine`,
    which leaves it free as MATLAB's ``sin1`` fit does). ``|Y|`` is the amplitude in ``y``'s
    unit, ``angle(Y)`` its phase (rad) on the time axis as given.

    Parameters
    ----------
    t, y : array_like
        Sample times (s) and values, 1-D, same length (at least 5 samples).
    frequency : float
        The drive frequency, Hz.
    drift : bool
        Fit a linear trend beside the offset.

    Returns
    -------
    complex
    """
    t, y = _samples(t, y, "y")
    f = positive(frequency, "frequency")
    w = 2.0 * math.pi * f
    span = t[-1] - t[0] + float(np.median(np.diff(t)))    # the samples' whole extent
    if span * f < 1.0 - 1e-9:
        raise ValueError(f"the window ({span:.3g} s) holds less than one period of "
                         f"{f:g} Hz; give at least one")
    tc = t - t.mean()
    cols = [np.cos(w * t), np.sin(w * t), np.ones_like(t)] + ([tc / span] if drift else [])
    coef, *_ = np.linalg.lstsq(np.column_stack(cols), y, rcond=None)
    return complex(coef[0], -coef[1])


@dataclass(frozen=True)
class ImpedanceEstimate:
    """The output impedance at one frequency, from one window of a run.

    Attributes
    ----------
    frequency : float
        Hz.
    impedance : complex
        ``-T_sens/(j w Theta_h)``, N*m*s/rad.
    angle_amplitude, torque_amplitude : float
        The handle's angle (rad) and the sensor's torque (N*m) at that frequency.
    """

    frequency: float
    impedance: complex
    angle_amplitude: float
    torque_amplitude: float

    @property
    def magnitude(self) -> float:
        """``|Z|``, N*m*s/rad."""
        return abs(self.impedance)

    @property
    def phase_deg(self) -> float:
        """Phase of ``Z`` in degrees (-90: a spring, 0: a damper, +90: a mass)."""
        return math.degrees(math.atan2(self.impedance.imag, self.impedance.real))

    @property
    def velocity_amplitude(self) -> float:
        """The handle's velocity at that frequency, rad/s."""
        return 2.0 * math.pi * self.frequency * self.angle_amplitude


def impedance_at(t, angle, torque, frequency: float, *, drift: bool = True
                 ) -> ImpedanceEstimate:
    """The output impedance at ``frequency`` from a handle's angle and the sensor's torque.

    Parameters
    ----------
    t : array_like
        Sample times, s.
    angle : array_like
        The handle's angle ``theta_h`` (rad), as logged or reconstructed (encoder angle over
        the reduction, less the flexure's deflection).
    torque : array_like
        The sensor's torque ``T_sens = k*(theta_p - theta_h)`` (N*m); the force reading times
        the lever.
    frequency : float
        The drive frequency, Hz.
    drift : bool
        See :func:`phasor`.

    Returns
    -------
    ImpedanceEstimate
    """
    th = phasor(t, angle, frequency, drift=drift)
    tq = phasor(t, torque, frequency, drift=drift)
    if th == 0:
        raise ValueError(f"the handle does not move at {frequency:g} Hz: no impedance to "
                         "measure")
    w = 2.0 * math.pi * frequency
    return ImpedanceEstimate(float(frequency), -tq / (1j * w * th), abs(th), abs(tq))


def impedance_from_readings(t, pulley_angle, deflection, frequency: float, stiffness: float, *,
                            reading_response: complex = 1.0, drift: bool = True
                            ) -> ImpedanceEstimate:
    """The output impedance at ``frequency`` from the encoder and the flexure's reading.

    The handle's angle is the pulley's less the deflection, the sensor's torque the stiffness
    times the deflection. A deflection reading that went through a known linear filter (the
    firmware's low-pass and hold) is divided by that filter's response at the drive frequency
    before either is formed, so that a filter the robot's software applies is not taken for
    the robot's impedance.

    Parameters
    ----------
    t : array_like
        s.
    pulley_angle : array_like
        rad, pulley side (the encoder angle over the reduction).
    deflection : array_like
        rad, the flexure's deflection as read (the force reading times the lever over the
        stiffness).
    frequency : float
        Hz.
    stiffness : float
        N*m/rad, the stiffness the reading was converted with.
    reading_response : complex
        The reading's filter at ``frequency`` (1: none).
    drift : bool
        See :func:`phasor`.

    Returns
    -------
    ImpedanceEstimate
    """
    k = positive(stiffness, "stiffness")
    h = complex(reading_response)
    if not (math.isfinite(h.real) and math.isfinite(h.imag)) or h == 0:
        raise ValueError(f"reading_response must be a finite, non-zero complex gain, got "
                         f"{reading_response!r}")
    P = phasor(t, pulley_angle, frequency, drift=drift)
    D = phasor(t, deflection, frequency, drift=drift) / h
    th = P - D
    if th == 0:
        raise ValueError(f"the handle does not move at {frequency:g} Hz: no impedance to "
                         "measure")
    w = 2.0 * math.pi * frequency
    return ImpedanceEstimate(float(frequency), -k * D / (1j * w * th), abs(th), abs(k * D))


@dataclass(frozen=True)
class ImpedanceMeasurement:
    """A run's impedance, one :class:`ImpedanceEstimate` per window (drive frequency).

    Attributes
    ----------
    estimates : tuple of ImpedanceEstimate
    label : str
        What ran (a controller, a set-up).
    """

    estimates: tuple
    label: str = ""

    @property
    def frequencies(self) -> np.ndarray:
        """Hz."""
        return np.array([e.frequency for e in self.estimates])

    @property
    def magnitudes(self) -> np.ndarray:
        """``|Z|``, N*m*s/rad."""
        return np.array([e.magnitude for e in self.estimates])

    @property
    def impedances(self) -> np.ndarray:
        """Complex ``Z``, N*m*s/rad."""
        return np.array([e.impedance for e in self.estimates])

    def pairs(self) -> list[list[float]]:
        """``[[Hz, |Z| in N*m*s/rad], ...]``, for the answer key."""
        return [[float(e.frequency), float(e.magnitude)] for e in self.estimates]


def _records(**arrays) -> list[np.ndarray]:
    """The named records as finite float arrays of one length (ValueError naming them)."""
    out = [finite_array(v, k) for k, v in arrays.items()]
    if len({a.shape for a in out}) != 1:
        raise ValueError(f"{', '.join(arrays)} must have one length, got "
                         f"{', '.join(str(a.size) for a in out)}")
    return out


def impedance_windows(t, angle, torque, windows: Sequence[tuple[float, float, float]], *,
                      label: str = "", drift: bool = True) -> ImpedanceMeasurement:
    """The impedance in each window ``(frequency Hz, start s, stop s)`` of one record.

    A hand that moves at one frequency, then at the next (the handout's low, medium and high
    frequency inputs), leaves one window per frequency in the record.
    """
    t, angle, torque = _records(t=t, angle=angle, torque=torque)
    found = [impedance_at(t[sel], angle[sel], torque[sel], f, drift=drift)
             for f, sel in _selections(t, windows)]
    return ImpedanceMeasurement(tuple(found), label)


def reading_impedance_windows(t, pulley_angle, deflection, windows, *, stiffness: float,
                              reading_response=None, label: str = "", drift: bool = True
                              ) -> ImpedanceMeasurement:
    """:func:`impedance_from_readings` in each window ``(frequency Hz, start s, stop s)``.

    ``reading_response`` is a function of the frequency (Hz) giving the reading's filter
    response there (complex), or None for an unfiltered reading.
    """
    t, pulley_angle, deflection = _records(t=t, pulley_angle=pulley_angle, deflection=deflection)
    if reading_response is not None and not callable(reading_response):
        raise ValueError("reading_response must be a function of the frequency (Hz) or None")
    found = []
    for f, sel in _selections(t, windows):
        h = 1.0 if reading_response is None else reading_response(f)
        found.append(impedance_from_readings(t[sel], pulley_angle[sel], deflection[sel], f,
                                             stiffness, reading_response=h, drift=drift))
    return ImpedanceMeasurement(tuple(found), label)


def _selections(t, windows):
    """``(frequency, boolean mask)`` for each window ``(frequency, start, stop)``."""
    for k, window in enumerate(windows):
        try:
            f, start, stop = (float(x) for x in window)
        except (TypeError, ValueError):
            raise ValueError(f"windows[{k}] must be (frequency, start, stop), "
                             f"got {window!r}") from None
        if not stop > start:
            raise ValueError(f"windows[{k}]: stop ({stop}) must be after start ({start})")
        yield f, (t >= start) & (t < stop)


def ripple_ratio_at(t, sensor, commanded, frequency: float, *, drift: bool = True) -> complex:
    """The sensor's ripple over the commanded ripple at ``frequency`` (complex, -).

    ``sensor`` and ``commanded`` in one unit (N*m at the pulley, say); the magnitude is the
    ratio of their amplitudes, the angle the sensor's lag (rad).
    """
    c = phasor(t, commanded, frequency, drift=drift)
    if c == 0:
        raise ValueError(f"the commanded signal has no ripple at {frequency:g} Hz")
    return phasor(t, sensor, frequency, drift=drift) / c
