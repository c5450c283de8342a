"""Figures of Modules 4 to 6, one file a module: what :mod:`handson_lab.plots` holds for
Modules 1 to 3 (static figures), for output impedance, impedance control and force bandwidth.

Import a figure from its file: ``from handson_lab.figures.bandwidth import amplitude_plot``.
"""

from .._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "bandwidth": ("BOUND", "amplitude_plot", "bound_plot", "real_virtual_plot", "ln_db_plot",
                  "remedy_plot"),
})
