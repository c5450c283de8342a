"""Checks the notebooks run on their own results, so that a wrong derivation fails CI.

Each check compares two independently computed objects and raises ``AssertionError`` with a
message that says what differs and by how much.
"""

from __future__ import annotations

import numpy as np

from .analysis import frequency_grid, poles, response

__all__ = ["assert_same_tf", "assert_close"]


def assert_same_tf(G1, G2, *, rtol: float = 1e-6, what: str = "transfer functions") -> None:
    """Assert that two SISO systems have the same frequency response (relative to |G1|).

    Comparing G(jw) on a grid that spans every pole and zero is insensitive to how the two are
    represented (scaling of coefficients, round-off terms that ss-to-tf conversions leave).
    """
    w = frequency_grid(G1, G2)
    h1, h2 = response(G1, w), response(G2, w)
    err = np.abs(h1 - h2) / np.maximum(np.abs(h1), 1e-300)
    worst = int(np.argmax(err))
    if err[worst] > rtol:
        raise AssertionError(
            f"{what} differ: relative error {err[worst]:.3g} at {w[worst]:.4g} rad/s "
            f"(|G1| = {abs(h1[worst]):.4g}, |G2| = {abs(h2[worst]):.4g}); "
            f"poles {np.sort_complex(poles(G1))} vs {np.sort_complex(poles(G2))}")


def assert_close(actual, expected, *, rtol: float = 1e-6, atol: float = 0.0,
                 what: str = "value") -> None:
    """Assert that two numbers (or arrays) agree, with a message naming ``what``."""
    a = np.asarray(actual, dtype=complex)
    e = np.asarray(expected, dtype=complex)
    if a.shape != e.shape:
        raise AssertionError(f"{what}: shapes differ, {a.shape} vs {e.shape}")
    both_inf = np.isinf(a) & np.isinf(e) & (np.sign(a.real) == np.sign(e.real))
    ok = both_inf | (np.abs(a - e) <= atol + rtol * np.abs(e))
    if not np.all(ok):
        raise AssertionError(f"{what}: {actual} is not within rtol={rtol}, atol={atol} of "
                             f"{expected}")
