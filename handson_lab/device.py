"""The virtual HandsOn-SEA: every number the simulated robot needs, each with its reasoning.

The handout's Table 1 (:data:`handson_lab.params.TABLE1`) describes the motor, the gearing and
the flexure. A simulation of the real device needs more: the first vibration mode of the drive
train, the damping of the flexure, friction, the amplifier's voltage limit, the sample time, the
sensors' resolutions and noise. This module collects those numbers into one
:class:`~handson_lab.params.ParameterSet`, :data:`DEVICE`, in SI units, each with a ``source``
(where the number comes from) and, where a choice was made, a ``reading`` (why).

Only tables and sourced values belong here (and :data:`LEAF_THICKNESS_TOLERANCE`, the strip
tolerance that Module 3's pivot as built draws from); what is computed from them lives in
:mod:`handson_lab.models`.

Calibrated values are marked "calibrated" in their source and were chosen so that the virtual
robot reproduces the paper's published specifications (``device-facts.md``) under controllers
built like the original lab's; ``tests/test_calibration.py`` checks that it still does.

Coordinates. ``N = rg*rc`` is the total reduction from the motor shaft to the pulley. Quantities
marked *motor side* are expressed in radians of the motor shaft (divide an angle by ``N`` to get the
pulley's); *pulley side* quantities are physical angles of the pulley and the handle.

>>> from handson_lab.device import DEVICE
>>> round(DEVICE.kg, 4)            # N*m/rad, motor side
0.0476
>>> DEVICE["kg"].reading[:40]
'Module 2 ex. 2 gives k2 = 4000/rg next t'
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from .params import TABLE1, TABLE2, Parameter, ParameterSet

__all__ = ["DEVICE", "PAPER_DEVICE", "IDENTIFIED_DEVICE", "IDENTIFIED", "EXTRA_SYMBOLS",
           "LEAF_THICKNESS_TOLERANCE", "HUMAN_ARM"]

_FACTS = "device-facts.md"
_LAB = "original lab files (github.com/HMILab/HandsOnSEA)"

# -- exact ratio and the re-read motor damping replace two Table 1 entries ----------------------
_RG_EXACT = 185193.0 / 2197.0

_rg = Parameter(
    "rg", "gearhead reduction ratio", _RG_EXACT, "-", 84.0, "-",
    source=f"{_FACTS}: the exact ratio 185193/2197 used in the {_LAB}; handout Table 1 says 84:1",
    reading="the virtual device uses the gearhead's exact ratio (0.35 % above the nominal 84); "
            "the handout's analytical exercises keep 84")

_bm = Parameter(
    "bm", "viscous damping at the rotor (motor, gearhead and friction drive; motor side)",
    6.5e-6, "N*m*s/rad",
    source="calibrated (with tau_c) so that the published speed and force bandwidths hold "
           "together; see reading",
    reading="Table 1's bm = 0.025 N-mm-s/rad equals Km*ke/R = 0.0245 N-mm-s/rad (and "
            "Ja/tau_m) to within 3 %: it is the back-EMF damping, which the motor model already "
            "contains through R, Km and ke; counted again as mechanical damping it would cap the "
            "speed at 24 V at 83 rpm at the gear output, far below the published 145 rpm. The "
            "virtual device's value, 6.5e-6 N*m*s/rad, is the viscous loss of the drive: with "
            "tau_c it puts the top speed at 24 V at 131 rpm (-10 % of the published 145 rpm), "
            "which the published large-force bandwidth (7 Hz at 4 N, limited by speed saturation) "
            "needs. It is more loss than a small Maxon motor and gearhead alone would show "
            "(about 0.45 A of no-load current at top speed instead of ~0.1 A); a virtual device "
            "with the likelier ~160 rpm top speed would show a large-force bandwidth near 9 Hz.")

# -- parameters the handout does not give ----------------------------------------------------
_N_NOMINAL = TABLE1.rg * TABLE1.rc
_J2 = TABLE1.Jg + TABLE1.Jp / (_RG_EXACT * TABLE1.rc) ** 2   # gear node inertia, motor side
_MU = TABLE1.Ja * _J2 / (TABLE1.Ja + _J2)                      # modal (reduced) inertia
_KG = 4000.0 / TABLE1.rg * 1e-3                                # N*m/rad, motor side
_ZETA_G = 0.05
_BG = 2.0 * _ZETA_G * math.sqrt(_KG * _MU)
_ZETA_F = 0.02
_BF = 2.0 * _ZETA_F * math.sqrt(TABLE1.kf * TABLE1.Jh)
_LH = TABLE2.Lh
_F_RES = 0.05                                                   # N, paper Table II
_Q_DEFL = _F_RES * _LH / TABLE1.kf                              # rad at kf = 5 N*m/rad
_TAU_C = 0.5e-3

_EXTRA = (
    Parameter(
        "kg", "stiffness of the drive train's first vibration mode (motor side)", _KG,
        "N*m/rad", 4000.0 / TABLE1.rg, "N-mm/rad",
        source="handout Module 2 ex. 2 (k2 = 4000/rg)",
        reading="Module 2 ex. 2 gives k2 = 4000/rg next to the unit Nm/rad in an N-mm table. Read "
                "as N-mm/rad, k2 = 0.0476 N*m/rad and the mode between Ja and Jg + Jp/(rg*rc)^2 "
                "sits near 500 Hz, below the 5 kHz Nyquist frequency of the 10 kHz controller, "
                "where it can limit force-control gains as Module 2 intends; read as N*m/rad it "
                "would sit near 16 kHz, above Nyquist, and could not. The virtual device uses "
                "the N-mm reading."),
    Parameter(
        "bg", "damping of the drive train's first vibration mode (motor side)", _BG,
        "N*m*s/rad",
        source=f"chosen: damping ratio {_ZETA_G} of the kg mode",
        reading="no source gives it; a planetary gear train with a friction drive is lightly "
                "damped; zeta = 0.05 is a middle value for such drive trains (0.02-0.1)"),
    Parameter(
        "bf", "damping of the cross-flexure pivot (pulley side)", _BF, "N*m*s/rad",
        source=f"chosen: damping ratio {_ZETA_F} of the handle-on-flexure mode at kf = 5 N*m/rad",
        reading="spring-steel leaves dissipate little; zeta = 0.02 of the Jh-kf mode (810 Hz)"),
    Parameter(
        "tau_c", "Coulomb friction of the drive, lumped at the rotor (motor side)", _TAU_C, "N*m",
        source="chosen; with bm it sets the top speed",
        reading="0.5 mN*m is the torque of about 31 mA of motor current: the motor's own brush "
                "and bearing friction plus the low-speed losses of the planetary gearhead and "
                "the preloaded friction drive, kept small. The model has no stiction: inside "
                "the creep band it is a viscous term (tau_c/omega_s), so a PD loop settles "
                "without a friction dead band; the steady error a student sees comes from the "
                "encoder's counts. Lumped at the rotor rather than the gearhead node because the "
                "rotor's inertia is 26 times the gear node's, so the explicit per-step friction "
                "update stays stable with a 26 times narrower creep band (see omega_s)"),
    Parameter(
        "omega_s", "creep band of the Coulomb friction model (motor side)", 5.0, "rad/s",
        source="numerical choice",
        reading="below |omega| = omega_s the friction torque grows linearly with speed "
                "(tau_c*omega/omega_s) instead of switching sign; the band must exceed "
                "2*tau_c*Ts/Ja = 0.8 rad/s for the per-step friction update to be stable. 5 rad/s "
                "of the motor is 0.06 rad/s at the gear output"),
    Parameter(
        "Lh", "lever arm from the handle's pivot to where the hand pushes", _LH, "m", 62.0, "mm",
        source="handout Table 2 (Lh = 62 mm)",
        reading="force at the handle = flexure torque / Lh"),
    Parameter(
        "v_max", "amplifier voltage limit", 24.0, "V", 24.0, "V",
        source=f"{_FACTS}: DRV8801 on 24 V; the original lab files saturate at +-2250 PWM counts"),
    Parameter(
        "ts", "controller sample time", 1e-4, "s", 0.1, "ms",
        source=f"{_FACTS}: C2000 LaunchPad at 10 kHz"),
    Parameter(
        "counts_per_rev", "encoder counts per motor revolution", 64.0, "counts/rev", 64.0,
        "counts/rev", source=f"{_FACTS}: 16 lines, quadrature"),
    Parameter(
        "q_defl", "resolution of the flexure-deflection reading (Hall sensor)", _Q_DEFL, "rad",
        source=f"{_FACTS}: force sensing resolution 0.05 N at kf = 5 N*m/rad",
        reading="the published force resolution 0.05 N at the handle is 0.05 N * Lh / kf = "
                "6.2e-4 rad of deflection; the Hall sensor resolves deflection, so with a softer "
                "pivot the same sensor resolves force more finely. (The paper's other figure, "
                "0.2 mm of deflection, would be 0.26 N at kf = 5 N*m/rad and Lh = 62 mm; this "
                "course pack uses the force figure.)"),
    Parameter(
        "sigma_defl", "standard deviation of the deflection reading's noise", 0.4 * _Q_DEFL,
        "rad", source="chosen: 0.4 of the resolution (0.02 N at kf = 5 N*m/rad)",
        reading="a 12-bit ADC reading a ratiometric Hall sensor flickers by about one count; "
                "0.4 of a step makes the reading flicker occasionally, as a real one does"),
    Parameter(
        "filter_pole", "pole of the original velocity filter b/(z - a)", 0.995, "-",
        source=f"{_FACTS}: 0.004988/(z - 0.995) at 10 kHz"),
    Parameter(
        "filter_gain", "gain of the original velocity filter b/(z - a)", 0.004988, "-",
        source=f"{_FACTS}: 0.004988/(z - 0.995) at 10 kHz",
        reading="its DC gain is 0.004988/0.005 = 0.9976, not exactly 1; kept as published"),
    Parameter(
        "i_cont", "maximum continuous motor current (the continuous-force limit)", 0.084, "A",
        source="calibrated against the 15 N continuous force",
        reading="holding 15 N at the handle takes 15 N * Lh / (rg*rc) = 1.36 mN*m at the motor, "
                "0.084 A; so the 15 N figure is reproduced by construction, not predicted. "
                "0.084 A heats the winding by only 0.08 W, far inside a 13 mm motor's thermal "
                "limit; the real limit is more likely the gearhead's output rating (15 N is "
                "0.115 N*m at the gear output, about a 13 mm planetary gearhead's continuous "
                "torque). The virtual device expresses it as a motor current"),
    Parameter(
        "workspace", "handle workspace, each side of centre", math.radians(40.0), "rad", 40.0,
        "deg", source=f"{_FACTS}: workspace +-40 deg",
        reading="the simulation reports 'diverged' when the handle leaves it (the real one would "
                "hit its end stop)"),
)

#: Symbols of :data:`DEVICE` that are not in handout Table 1.
EXTRA_SYMBOLS: tuple[str, ...] = tuple(p.symbol for p in _EXTRA)


def _device_set() -> ParameterSet:
    replaced = {"rg": _rg, "bm": _bm}
    base = tuple(replaced.get(p.symbol, p) for p in TABLE1.parameters)
    return ParameterSet("HandsOn-SEA virtual device", base + _EXTRA)


#: The virtual HandsOn-SEA: handout Table 1 (with the exact gear ratio and a re-read motor
#: damping, see their ``reading``) plus the parameters the handout does not give.
DEVICE: ParameterSet = _device_set()

#: The device as the paper measured it: :data:`DEVICE` with the paper's flexure stiffness
#: kf = 4000 N-mm/rad instead of the handout's 5000. The published force bandwidths belong to
#: this device (the large-force bandwidth scales with kf times the top speed; with kf = 5 N*m/rad
#: it comes out near 9 Hz instead of 7 Hz). Everything else is shared.
PAPER_DEVICE: ParameterSet = ParameterSet("HandsOn-SEA virtual device, paper's flexure", tuple(
    Parameter("kf", "stiffness of the cross flexure pivot", 4.0, "N*m/rad", 4000.0, "N-mm/rad",
              source=f"the paper's parameter table ({_FACTS})",
              reading="the handout's Table 1 says 5000 N-mm/rad; the paper's specs were "
                      "measured on the 4000 N-mm/rad device")
    if p.symbol == "kf" else p for p in DEVICE.parameters))


# -- identified on the real robot's force sweeps ---------------------------------------------
#: The fits ``tools/identify_robot.py --write`` stores: on both logs (``"both"``, the robot the
#: labs run on) and on each alone (``"1 N"``, ``"2 N"``, the cross-validation), each with its
#: values (SI), relative 1-sigma spread and covariance (log-parameters).
IDENTIFICATION: dict = json.loads(Path(__file__).with_name("identified.json").read_text())
_FIT = IDENTIFICATION["both"]
_IDENT_SRC = ("identified from the real robot's force sweeps BW_1_-1.5.mat and BW_2_-3.mat "
              "(original Module 6 protocol and preset, every block of forcesin.slx; "
              "tools/identify_robot.py, least squares of simulated against measured gain, "
              "phase and mean force of every trial)")


def _correlation(a: str, b: str) -> float:
    names = list(_FIT["values"])
    i, j = names.index(a), names.index(b)
    c = _FIT["covariance"]
    return c[i][j] / math.sqrt(c[i][i] * c[j][j])


_RIDGE = ("force logs alone cannot separate the flexure's stiffness from the drive's damping: "
          "the loop gain goes with kf/(Km*ke/R + bm), so a stiffer flexure with a more damped "
          f"drive fits nearly as well (in the fit their log-errors correlate at "
          f"{_correlation('kf', 'bm'):+.2f}); a Hall calibration off by a few per cent would "
          "read as a different kf too")

#: The identified values (SI), as :data:`IDENTIFIED_DEVICE` holds them with their readings.
IDENTIFIED: dict[str, float] = {k: float(v) for k, v in _FIT["values"].items()}
_IDENTIFIED_PARAMS = {
    "kf": Parameter(
        "kf", "effective stiffness of the cross flexure pivot, as the force loop sees it",
        IDENTIFIED["kf"], "N*m/rad", IDENTIFIED["kf"] * 1e3, "N-mm/rad", source=_IDENT_SRC,
        reading="the stiffness times the Hall sensor's calibration (85/4096 N per count): "
                f"{100 * (IDENTIFIED['kf'] / TABLE1.kf - 1):+.0f} % from the handout's "
                f"{TABLE1.kf * 1e3:.0f} N-mm/rad; 1 sigma {100 * _FIT['sigma']['kf']:.0f} % in "
                "the fit; " + _RIDGE),
    "bm": Parameter(
        "bm", "viscous damping of the drive at the rotor (motor side)", IDENTIFIED["bm"],
        "N*m*s/rad", source=_IDENT_SRC,
        reading=f"{IDENTIFIED['bm'] / _bm.value:.2f} times DEVICE's calibrated "
                f"{_bm.value:.2g} (fitted to the published bandwidths, not to a measured "
                f"curve); 1 sigma {100 * _FIT['sigma']['bm']:.0f} % in the fit; " + _RIDGE),
    "tau_c": Parameter(
        "tau_c", "Coulomb friction of the drive, lumped at the rotor (motor side)",
        IDENTIFIED["tau_c"], "N*m", source=_IDENT_SRC,
        reading="set mostly by the phase lag and the gain lost at the lowest frequencies, which "
                "shrink as the amplitude grows, as a Coulomb friction's do; 1 sigma "
                f"{100 * _FIT['sigma']['tau_c']:.0f} % in the fit"),
}

#: The virtual robot identified on the real robot's logs: :data:`DEVICE` with the flexure's
#: effective stiffness and the drive's damping and friction identified from the two force
#: sweeps (their ``source`` says so). The original presets run on it
#: (:meth:`handson_lab.presets.Preset.robot`); Modules 1 to 3 keep :data:`DEVICE`.
IDENTIFIED_DEVICE: ParameterSet = ParameterSet("HandsOn-SEA virtual device, identified", tuple(
    _IDENTIFIED_PARAMS.get(p.symbol, p) for p in DEVICE.parameters))


# -- Module 3's compliant cross-flexure pivot, as drawn and as built ---------------------------
#: How far the compliant pivot's leaves may be from the drawing's thickness (handout Table 2's
#: t = 1 mm), each side. A leaf is as thick as the strip it is cut from: cutting the outline
#: (laser, wire EDM) sets the width and the length, not the thickness.
LEAF_THICKNESS_TOLERANCE = Parameter(
    "t_tol", "thickness tolerance of the compliant pivot's leaves (each side)", 0.035e-3, "m",
    0.035, "mm",
    source="BS EN 10258, cold-rolled narrow stainless strip 1.00-1.20 mm thick and under "
           "125 mm wide: normal class +-0.035 mm (fine +-0.030, precision +-0.020), the class "
           "that applies when an order names none; as summarised by the British Stainless Steel "
           "Association (bssa.org.uk), which notes that ISO 9445, its successor, keeps its "
           "tolerances in most respects",
    reading="a low-cost educational device has no reason to order a tighter class. The spread "
            "is modelled as normal with the tolerance at 2 standard deviations, truncated at "
            "the tolerance (strip outside it is rejected); both leaves of a pivot are cut from "
            "the same strip, so they share one thickness. Width, length and Young's modulus "
            "keep their nominal values: the thickness enters the stiffness cubed, the width "
            "and the length only linearly")


# -- a human arm holding the handle ------------------------------------------------------------
_ARM_SRC = ("F. E. van Beek, W. M. Bergmann Tiest, W. Mugge, A. M. L. Kappers, \"Haptic "
            "perception of force magnitude and its relation to postural arm dynamics in 3D\", "
            "Scientific Reports 5, 18004 (2015), doi:10.1038/srep18004, Fig. 3: a "
            "mass-damper-spring model fitted to the postural arm dynamics of one trial of one "
            "participant, measured at the hand with stochastic position perturbations from a "
            "haptic device")
_ARM_READING = ("one trial of one participant, not a population's mean: the course pack takes "
                "it as one plausible arm (Module 4's hand on the handle), along the handle's "
                "path at the lever Lh (models.hand_parameters turns it into the pivot's "
                "inertia, stiffness and damping)")

#: A human arm at the hand, along one direction, as a mass-damper-spring: Module 4's hand on
#: the handle (:class:`~handson_lab.models.Hand`; ``M``, ``B``, ``K`` as the source names them).
HUMAN_ARM: ParameterSet = ParameterSet("a human arm at the hand (van Beek et al. 2015)", (
    Parameter("M", "effective mass of the arm at the hand", 0.554, "kg", 0.554, "kg",
              source=_ARM_SRC, reading=_ARM_READING),
    Parameter("B", "damping of the arm at the hand", 6.45, "N*s/m", 6.45, "N*s/m",
              source=_ARM_SRC, reading=_ARM_READING),
    Parameter("K", "stiffness of the arm at the hand", 135.0, "N/m", 135.0, "N/m",
              source=_ARM_SRC, reading=_ARM_READING),
))
