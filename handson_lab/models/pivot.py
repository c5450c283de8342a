"""Module 3's compliant cross-flexure pivot: its stiffness as drawn, as two beams, and as built.

Three ways to the pivot's torsional stiffness, each checking the others: the handout's formula
(1) (:func:`pivot_stiffness`), a beam model that assumes no formula (:func:`pivot_beam_stiffness`),
and the pivot as made, its leaves off the drawing's thickness by a seeded draw within the
strip's tolerance (:func:`as_built_pivot`), so that Module 3's virtual lab measures a stiffness
nobody typed in. The tolerance itself is a sourced value of the device
(:data:`handson_lab.device.LEAF_THICKNESS_TOLERANCE`).

>>> round(pivot_stiffness(), 3)          # N*m/rad, formula (1) times Lh, Table 2's drawing
2.207
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..device import LEAF_THICKNESS_TOLERANCE
from ..params import TABLE2, ParameterSet

__all__ = ["pivot_stiffness", "pivot_beam_stiffness", "AsBuiltPivot", "as_built_pivot"]


def pivot_stiffness(geometry: ParameterSet = TABLE2, *, thickness: float | None = None) -> float:
    """Torsional stiffness of the cross-flexure pivot by the handout's formula (1), N*m/rad.

    ``k_fc * L_h = 8 E I (1 - 3 lam + 3 lam^2) cos(alpha) / l`` with ``I = w t^3 / 12`` (the
    handout prints ``w t^3``; see ``reading-notes.md``): formula (1) is a force at the handle
    per radian, times ``L_h`` a torque per radian, the unit of Table 1's ``kf``.

    Parameters
    ----------
    geometry : ParameterSet
        Needs ``t, w, l, lam, alpha, E`` (SI), as :data:`~handson_lab.params.TABLE2`.
    thickness : float, optional
        The leaves' thickness (m); default ``geometry.t``.

    Returns
    -------
    float
        N*m/rad (divide by ``geometry.Lh`` for the handout's N/rad).

    See Also
    --------
    pivot_beam_stiffness : the same pivot as two beams, without formula (1).
    as_built_pivot : a pivot whose leaves carry a manufacturing tolerance.
    """
    g = geometry
    t = g.t if thickness is None else thickness
    if not (isinstance(t, (int, float)) and math.isfinite(t) and t > 0):
        raise ValueError(f"thickness must be a positive length (m), got {thickness!r}")
    I = g.w * t ** 3 / 12
    return 8 * g.E * I * (1 - 3 * g.lam + 3 * g.lam ** 2) * math.cos(g.alpha) / g.l


def _frame_element(E: float, A: float, I: float, L: float) -> np.ndarray:
    """Stiffness of a plane Euler-Bernoulli frame element in its own axes (u, v, phi) x 2."""
    a, b, c, d = E * A / L, 12 * E * I / L ** 3, 6 * E * I / L ** 2, 4 * E * I / L
    return np.array([[a, 0, 0, -a, 0, 0], [0, b, c, 0, -b, c], [0, c, d, 0, -c, d / 2],
                     [-a, 0, 0, a, 0, 0], [0, -b, -c, 0, b, -c], [0, c, d / 2, 0, -c, d]])


def pivot_beam_stiffness(geometry: ParameterSet = TABLE2, *, elements: int = 4
                         ) -> tuple[float, np.ndarray]:
    """Torsional stiffness of the cross-flexure pivot from a beam model, N*m/rad.

    Two leaves of length ``l`` at +-``alpha`` cross where each is divided ``lam : 1 - lam``;
    each is clamped to the ground at one end and to a rigid moving body at the other, and is
    modelled as ``elements`` plane Euler-Bernoulli frame elements (bending ``E w t^3/12``,
    axial ``E w t``). A moment on the body turns it; the stiffness is moment over turn, with
    the body free to translate. Linear (small rotations), so it checks formula (1) and the
    paper's ``8 (3 lam^2 - 3 lam + 1) E I / l`` without assuming either.

    Returns
    -------
    (stiffness, drift)
        N*m/rad, and the body's translation per radian of turn at the crossing point (m/rad):
        how far the centre of rotation sits from the crossing.

    See Also
    --------
    pivot_stiffness : formula (1).
    """
    g = geometry
    n = int(elements)
    if n < 1:
        raise ValueError(f"elements must be a positive integer, got {elements!r}")
    A, I = g.w * g.t, g.w * g.t ** 3 / 12
    interior = n - 1
    ndof = 3 + 2 * interior * 3          # body (x, y, turn) at the crossing, interior nodes
    K = np.zeros((ndof, ndof))
    for leaf, angle in enumerate((g.alpha, -g.alpha)):
        c, s = math.cos(angle), math.sin(angle)
        end = (1 - g.lam) * g.l * np.array([c, s])    # the leaf's end on the moving body
        R = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
        T = np.kron(np.eye(2), R)
        ke = T.T @ _frame_element(g.E, A, I, g.l / n) @ T
        # the body's end of the leaf moves with the body: (x - turn*end_y, y + turn*end_x, turn)
        rigid = np.array([[1, 0, -end[1]], [0, 1, end[0]], [0, 0, 1]])
        for e in range(n):
            G = np.zeros((6, ndof))
            for k, j in enumerate((e, e + 1)):
                if j == n:
                    G[3 * k:3 * k + 3, 0:3] = rigid
                elif j > 0:                                   # node 0 is clamped
                    base = 3 + (leaf * interior + j - 1) * 3
                    G[3 * k:3 * k + 3, base:base + 3] = np.eye(3)
            K += G.T @ ke @ G
    load = np.zeros(ndof)
    load[2] = 1.0                                             # 1 N*m on the body
    x = np.linalg.solve(K, load)
    return float(1.0 / x[2]), x[:2] / x[2]


@dataclass(frozen=True)
class AsBuiltPivot:
    """One compliant pivot off the production line (see :func:`as_built_pivot`).

    Attributes
    ----------
    seed : int
        Which pivot: the seed of its leaves' thickness draw.
    thickness : float
        Its leaves' thickness (m).
    nominal_thickness, tolerance : float
        The drawing's thickness and its tolerance each side (m).
    stiffness, nominal_stiffness : float
        Formula (1) times ``Lh`` at the as-built and at the drawn thickness (N*m/rad).
    """

    seed: int
    thickness: float
    nominal_thickness: float
    tolerance: float
    stiffness: float
    nominal_stiffness: float

    @property
    def deviation(self) -> float:
        """Stiffness over the drawing's, minus 1."""
        return self.stiffness / self.nominal_stiffness - 1.0


def as_built_pivot(seed: int = 0, *, tolerance: float = LEAF_THICKNESS_TOLERANCE.value,
                   geometry: ParameterSet = TABLE2) -> AsBuiltPivot:
    """The compliant pivot as made: its leaves' thickness off the drawing's by a seeded draw.

    The thickness is ``t`` plus a normal deviation of standard deviation ``tolerance/2``,
    drawn again while it falls outside ``+-tolerance`` (strip outside its tolerance is
    rejected); both leaves share it (one strip). The stiffness follows formula (1) at that
    thickness (:func:`pivot_stiffness`), so it goes as the thickness cubed. Module 3's virtual
    lab measures this pivot: a student does not know its stiffness in advance.

    Parameters
    ----------
    seed : int
        Which pivot (>= 0); the same seed is always the same pivot.
    tolerance : float
        Thickness tolerance each side (m), 0 <= tolerance < t; default
        :data:`handson_lab.device.LEAF_THICKNESS_TOLERANCE`.
    geometry : ParameterSet
        The drawing, as :data:`~handson_lab.params.TABLE2`.

    Returns
    -------
    AsBuiltPivot
    """
    if not (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0):
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    if not (isinstance(tolerance, (int, float)) and math.isfinite(tolerance)
            and 0 <= tolerance < geometry.t):
        raise ValueError(f"tolerance must be a thickness (m) from 0 to below t = {geometry.t} "
                         f"m, got {tolerance!r}")
    rng = np.random.default_rng(int(seed))
    dt = math.inf
    while not abs(dt) <= tolerance:
        dt = float(rng.normal(0.0, tolerance / 2)) if tolerance > 0 else 0.0
    t = geometry.t + dt
    return AsBuiltPivot(int(seed), t, float(geometry.t), float(tolerance),
                        pivot_stiffness(geometry, thickness=t), pivot_stiffness(geometry))
