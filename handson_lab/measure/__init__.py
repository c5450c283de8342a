"""What turns logged arrays into results, the same for a simulated run and a real log.

- ``sine``: MATLAB's ``fit(t, y, 'sin1')`` and the original lab's ``Bode_fit.m`` (sine fits and
  Bode gains of a log);
- ``sweep``: one result type for a sine sweep (:class:`SweepResult`: gains, phases,
  bandwidth, ``plot()``), from the virtual robot or from a real ``BW_*.mat`` log, and the
  bandwidth of measured gains;
- ``step``: step figures of a recorded response (overshoot, rise, settling within a band that
  respects the sensor's resolution);
- ``verdict``: stable, chattering, saturated or diverged, from a run's voltage
  (``classify_run``); stable, oscillating or diverged from its physical output, a sustained
  tone told from noise (``oscillation_verdict``).

Nothing here runs a robot or needs a system: plain arrays in, numbers out (numpy and, for the
fit, SciPy). The protocols that produce the arrays are in :mod:`handson_lab.experiments`; the
numbers read off linear systems are in :mod:`handson_lab.analysis`.
"""

from .._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "sine": ("SineFit", "fit_sine", "bode_gains"),
    "sweep": ("HALF_POWER_DB", "LAB_FREQUENCIES", "Bandwidth", "measured_bandwidth",
              "SweepResult"),
    "step": ("StepMetrics", "response_metrics"),
    "verdict": ("RunVerdict", "classify_run", "classify_trials", "voltage_ripple",
                "CHATTER_CRITERION", "OscillationVerdict", "oscillation_verdict",
                "trace_oscillations", "OSCILLATION_CRITERION"),
    "impedance": ("ImpedanceEstimate", "ImpedanceMeasurement", "impedance_at",
                  "impedance_from_readings", "impedance_windows", "phasor",
                  "reading_impedance_windows", "ripple_ratio_at"),
})
