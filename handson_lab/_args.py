"""Argument checks shared by the modules that take measured arrays and protocol numbers.

Each raises ``ValueError`` naming the argument, so that bad input fails with a message that
says which number was wrong.
"""

from __future__ import annotations

import inspect
import math

import numpy as np


def finite_array(x, name: str, ndim: int | None = 1) -> np.ndarray:
    """``x`` as a float array of ``ndim`` dimensions with finite values."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers") from None
    if ndim is not None and a.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-D, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} has non-finite values")
    return a


def positive(x, name: str) -> float:
    """``x`` as a float, if it is a finite number > 0."""
    if not (isinstance(x, (int, float, np.integer, np.floating)) and math.isfinite(x) and x > 0):
        raise ValueError(f"{name} must be a positive number, got {x!r}")
    return float(x)


def defaults(fn, *names: str) -> dict:
    """The default values of ``fn``'s parameters ``names``: stated choices read from the code
    that runs them, for prose that quotes them."""
    params = inspect.signature(fn).parameters
    return {name: params[name].default for name in names}
