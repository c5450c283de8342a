"""Figures of Modules 4 to 6, one file a module: what :mod:`handson_lab.plots` holds for
Modules 1 to 3 (static figures), for output impedance, impedance control and force bandwidth.

Import a figure from its file: ``from handson_lab.figures.bandwidth import bandwidth_plot``.
"""
