"""handson_lab: the shared library of the HandsOn-SEA course pack.

Submodules, one concept each (imported on first use, so ``import handson_lab`` stays fast):

- ``params``: the handout's parameter tables, in SI units, with sources.
- ``models``: linear state-space models built from matrices (the independent checks).
- ``drivetrain``: Figure 3 (drive-train mode and force sensor): equations of motion and matrices.
- ``symbolic``: SymPy expression -> python-control transfer function, Routh array, display.
- ``analysis``: numbers read off linear systems: stability, bandwidth, step metrics, gain limits.
- ``plots``: Bode, step and root-locus figures with their key numbers marked.
- ``widgets``: gain-slider panels that redraw figures.
- ``answers``: ``record()`` a result and build the instructors' answer key.
- ``device``: the extra parameters of the virtual robot (drive mode, friction, sensors), sourced.
- ``robot``: the virtual HandsOn-SEA, a sampled-data simulation with switchable non-idealities.
- ``controllers``: PD, PI, impedance and cascades the robot runs at its sample rate.
- ``experiments``: step tests, the original lab's sine-sweep Bode protocol, gain-limit search.
- ``matlog``: the original lab's MATLAB logs (``BW_<A>_<bias>.mat``), read and written.
- ``calibration``: the virtual robot against the paper's published specifications.
"""

import importlib

__version__ = "0.1.0"

_SUBMODULES = {
    "params", "models", "symbolic", "analysis", "plots", "widgets", "answers", "checks",
    "robot", "controllers", "experiments", "matlog", "device", "drivetrain", "calibration",
}


def __getattr__(name):
    if name in _SUBMODULES:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_SUBMODULES])
