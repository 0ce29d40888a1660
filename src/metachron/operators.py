"""Finite-difference operators along one flagellum with the hinged/free closures.

The grid is ``xi_i = i dx``, ``i = 0..n`` with ``n = L/dx``. The hinged end ``xi = 0`` has
``h = 0`` and ``h_xixi = 0``; the free end ``xi = L`` has ``h_xixi = 0`` and ``h_xixixi = 0``
(Eqs. 2-3). The unknowns are ``h_1..h_n`` (``h_0 = 0`` is eliminated). Two ghost points at
each end are filled from the boundary conditions with second-order central stencils::

    h_{-1}  = -h_1                               (h_xixi(0) = 0, with h_0 = 0)
    h_{n+1} = 2 h_n - h_{n-1}                    (h_xixi(L) = 0)
    h_{n+2} = 4 h_n - 4 h_{n-1} + h_{n-2}        (h_xixixi(L) = 0)

The derivatives are then the usual central stencils on the extended vector, except the
advection, which is first-order upwind (backward: the waves travel towards ``+xi``), as in the
paper. Every operator is an ``n x n`` matrix acting on the unknowns.
"""

from __future__ import annotations

import dataclasses
from functools import cached_property

import numpy as np

from metachron.types import FloatArray

#: Offset of unknown ``h_1`` in the extended vector ``[h_-1, h_0, h_1, ..., h_n, h_n+1, h_n+2]``.
_OFFSET = 2


@dataclasses.dataclass(frozen=True)
class FlagellumGrid:
    """Uniform grid on one flagellum with the ghost-point closures of Eqs. (2)-(3).

    Parameters
    ----------
    length
        Flagellum length ``L``.
    dx
        Grid spacing; ``L/dx`` must be an integer (checked by
        :class:`~metachron.params.ModelParams`).
    """

    length: float
    dx: float

    @property
    def n(self) -> int:
        """Number of unknowns ``h_1..h_n`` (equal to the number of intervals)."""
        return round(self.length / self.dx)

    @cached_property
    def xi(self) -> FloatArray:
        """Positions of the unknowns, ``xi_i = i dx`` for ``i = 1..n``."""
        return self.dx * np.arange(1, self.n + 1, dtype=float)

    @cached_property
    def xi_full(self) -> FloatArray:
        """All grid positions including the hinged end, ``xi_i`` for ``i = 0..n``."""
        return self.dx * np.arange(0, self.n + 1, dtype=float)

    @cached_property
    def ghost_map(self) -> FloatArray:
        """Matrix ``G`` of shape ``(n + 4, n)`` mapping unknowns to the extended vector."""
        n = self.n
        G = np.zeros((n + 4, n))
        G[_OFFSET : _OFFSET + n] = np.eye(n)
        G[0, 0] = -1.0  # h_-1 = -h_1 ; row 1 (h_0) stays zero
        G[n + 2, n - 1] = 2.0  # h_{n+1} = 2 h_n - h_{n-1}
        G[n + 2, n - 2] = -1.0
        G[n + 3, n - 1] = 4.0  # h_{n+2} = 4 h_n - 4 h_{n-1} + h_{n-2}
        G[n + 3, n - 2] = -4.0
        G[n + 3, n - 3] = 1.0
        return G

    def _stencil(self, weights: dict[int, float], scale: float) -> FloatArray:
        n = self.n
        S = np.zeros((n, n + 4))
        rows = np.arange(n)
        for shift, w in weights.items():
            S[rows, rows + _OFFSET + shift] = w
        result: FloatArray = (S @ self.ghost_map) / scale
        return result

    @cached_property
    def d1_upwind(self) -> FloatArray:
        """First derivative, first-order backward (upwind for ``c > 0``)."""
        return self._stencil({0: 1.0, -1: -1.0}, self.dx)

    @cached_property
    def d1_central(self) -> FloatArray:
        """First derivative, second-order central (for diagnostics and tests)."""
        return self._stencil({1: 0.5, -1: -0.5}, self.dx)

    @cached_property
    def d2(self) -> FloatArray:
        """Second derivative, second-order central."""
        return self._stencil({-1: 1.0, 0: -2.0, 1: 1.0}, self.dx**2)

    @cached_property
    def d3(self) -> FloatArray:
        """Third derivative, second-order central."""
        return self._stencil({-2: -0.5, -1: 1.0, 1: -1.0, 2: 0.5}, self.dx**3)

    @cached_property
    def d4(self) -> FloatArray:
        """Fourth derivative, second-order central."""
        return self._stencil({-2: 1.0, -1: -4.0, 0: 6.0, 1: -4.0, 2: 1.0}, self.dx**4)

    def linear_operator(self, c: float) -> FloatArray:
        """Matrix of the linear part of Eq. (1): ``-c d/dxi - 2 d^2/dxi^2 - d^4/dxi^4``."""
        return -c * self.d1_upwind - 2.0 * self.d2 - self.d4

    def second_derivative(self, h: FloatArray) -> FloatArray:
        """Apply :attr:`d2` along the last axis of ``h`` (any leading shape), by slicing.

        Equivalent to ``h @ d2.T`` but O(n) per flagellum.
        """
        out = np.empty_like(h)
        inv = 1.0 / self.dx**2
        out[..., 1:-1] = (h[..., 2:] - 2.0 * h[..., 1:-1] + h[..., :-2]) * inv
        out[..., 0] = (h[..., 1] - 2.0 * h[..., 0]) * inv  # h_0 = 0
        out[..., -1] = 0.0  # h_xixi(L) = 0 exactly by the ghost closure
        return out

    def integrate(self, f: FloatArray) -> FloatArray:
        """Trapezoidal integral over ``xi`` in ``[0, L]`` along the last axis.

        ``f`` holds values at the unknowns ``xi_1..xi_n``; the hinged end contributes
        ``f(0)``, taken as zero (true for ``h`` and for products with ``h``).
        """
        result: FloatArray = self.dx * (f[..., :-1].sum(axis=-1) + 0.5 * f[..., -1])
        return result

    def quadrature_weights(self) -> FloatArray:
        """Weights ``w`` with ``integrate(f) = f @ w`` (the discrete inner product in ``xi``)."""
        w = np.full(self.n, self.dx)
        w[-1] = 0.5 * self.dx
        return w
