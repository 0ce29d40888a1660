"""The explicit term of Eq. 1, the cubic saturation ``(h_xixi)^3``: its one definition.

Every scheme treats ``(h_xixi)^3`` explicitly, and the phase reduction differentiates it. Its
stencil is the second-order central second derivative with the hinged/free closures of
:mod:`metachron.operators` (``h_0 = 0`` and ``h_xixi(0) = 0`` at the hinge, ``h_xixi(L) = 0``
at the free end), cubed point by point. The two scalar rules below are compiled inline into
every kernel that needs the term (:mod:`metachron.schemes.kernels`), and :func:`cubic_rows`
applies them to whole fields for the Python paths (:meth:`metachron.model.ArrayModel.nonlinear`),
so the fused and the step-by-step schemes run the same arithmetic. This module is a leaf.
"""

from __future__ import annotations

import numba

from metachron.types import FloatArray


@numba.njit(inline="always")
def curvature_cubed(left: float, mid: float, right: float, inv_dx2: float) -> float:
    """``(h_xixi)^3`` at an interior point from its neighbours ``left, mid, right``."""
    d = (right - 2.0 * mid + left) * inv_dx2
    return d * d * d


@numba.njit(inline="always")
def curvature_cubed_at_hinge(mid: float, right: float, inv_dx2: float) -> float:
    """``(h_xixi)^3`` at the first unknown ``h_1``, next to the hinge (``h_0 = 0``)."""
    d = (right - 2.0 * mid) * inv_dx2
    return d * d * d


@numba.njit(cache=True, nogil=True)
def cubic_rows(h: FloatArray, inv_dx2: float, out: FloatArray) -> None:
    """``out = (h_xixi)^3`` row by row, ``h, out`` of shape ``(rows, n)``.

    The free end's value is exactly 0 (``h_xixi(L) = 0`` by the ghost closure).
    """
    n = h.shape[1]
    for r in range(h.shape[0]):
        out[r, 0] = curvature_cubed_at_hinge(h[r, 0], h[r, 1], inv_dx2)
        for i in range(1, n - 1):
            out[r, i] = curvature_cubed(h[r, i - 1], h[r, i], h[r, i + 1], inv_dx2)
        out[r, n - 1] = 0.0
