"""TEMPORARY(issue 8): the notebooks' old names for :mod:`handson_lab.models.drivetrain`.

Removed once the notebooks use ``TwoInertiaDrive`` and its methods.
"""

from .models.drivetrain import (HANDLES, K2_READINGS, SYMBOLS, TwoInertiaDrive,  # noqa: F401
                                equations_of_motion, s, symbolic_transfer_function)

Figure3 = TwoInertiaDrive
crude_parameters = TwoInertiaDrive.from_table1


def mode_frequency(f):
    return f.mode_frequency()


def state_space(f, **kw):
    return f.state_space(**kw)


def transfer_function(f, **kw):
    return f.transfer_function(**kw)
