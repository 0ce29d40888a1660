"""Compiled kernels (numba) for the hot loop: banded LU solves of the implicit mode systems.

Every implicit system ``M_k = a I - b dt g_k L`` is pentadiagonal (the bending stencil and
its ghost-point closures reach two points either side), so it is factorised once per mode as
``M_k = L_k U_k`` without pivoting and solved in ``O(n)`` per mode and step.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from metachron.transforms import DENSE, transform_rows

FloatArray = NDArray[np.float64]

#: Half bandwidth of the pentadiagonal systems.
BANDWIDTH = 2


def banded_lu(matrix: FloatArray) -> FloatArray:
    """LU factors (no pivoting) of a pentadiagonal matrix, packed as bands.

    Returns
    -------
    ndarray, shape (n, 5)
        Columns ``l2, l1, 1/d, u1, u2``: ``L[i, i-2], L[i, i-1]`` of the unit lower factor,
        the reciprocal diagonal of ``U`` and ``U[i, i+1], U[i, i+2]``.

    Raises
    ------
    ValueError
        If the matrix is not pentadiagonal or a pivot vanishes.
    """
    A = np.array(matrix, dtype=float)
    i, j = np.indices(A.shape)
    if np.any(A[np.abs(i - j) > BANDWIDTH] != 0.0):
        raise ValueError("matrix is not pentadiagonal")
    bands = np.zeros((A.shape[0], 5))
    if not _eliminate(A, bands):
        raise ValueError("zero pivot in banded LU")
    return bands


@numba.njit(cache=True, nogil=True)
def _eliminate(A: FloatArray, bands: FloatArray) -> bool:
    """Doolittle elimination restricted to the band, in place; False on a zero pivot."""
    n = A.shape[0]
    for k in range(n - 1):
        if A[k, k] == 0.0:
            return False
        for r in range(k + 1, min(k + BANDWIDTH + 1, n)):
            factor = A[r, k] / A[k, k]
            for c in range(k, min(k + BANDWIDTH + 1, n)):
                A[r, c] -= factor * A[k, c]
            bands[r, 2 - (r - k)] = factor
    for r in range(n):
        if A[r, r] == 0.0:
            return False
        bands[r, 2] = 1.0 / A[r, r]
        if r + 1 < n:
            bands[r, 3] = A[r, r + 1]
        if r + 2 < n:
            bands[r, 4] = A[r, r + 2]
    return True


@numba.njit(cache=True, nogil=True)
def _solve_one(bands: FloatArray, r: FloatArray, out: FloatArray) -> None:
    n = r.shape[0]
    y1 = 0.0
    y2 = 0.0
    for i in range(n):  # forward substitution with the unit lower factor
        yi = r[i] - bands[i, 1] * y1 - bands[i, 0] * y2
        out[i] = yi
        y2 = y1
        y1 = yi
    x1 = 0.0
    x2 = 0.0
    for i in range(n - 1, -1, -1):  # back substitution
        xi = (out[i] - bands[i, 3] * x1 - bands[i, 4] * x2) * bands[i, 2]
        out[i] = xi
        x2 = x1
        x1 = xi


@numba.njit(cache=True, nogil=True)
def banded_solve(bands: FloatArray, r: FloatArray, out: FloatArray) -> None:
    """Solve ``M_k x = r`` for every batch member and mode; ``r, out``: ``(S, K, n)``.

    ``bands`` has shape ``(K, n, 5)`` from :func:`banded_lu`, one factorisation per mode.
    """
    for s in range(r.shape[0]):
        for k in range(r.shape[1]):
            _solve_one(bands[k], r[s, k], out[s, k])


@numba.njit(cache=True, nogil=True)
def cubic_of_second_derivative(h: FloatArray, inv_dx2: float, out: FloatArray) -> None:
    """``out = (h_xixi)^3`` with the hinged/free closures, ``h`` of shape ``(S, N, n)``.

    Same stencil as :meth:`metachron.operators.FlagellumGrid.second_derivative`.
    """
    n = h.shape[2]
    for s in range(h.shape[0]):
        for j in range(h.shape[1]):
            row = h[s, j]
            d = (row[1] - 2.0 * row[0]) * inv_dx2
            out[s, j, 0] = d * d * d
            for i in range(1, n - 1):
                d = (row[i + 1] - 2.0 * row[i] + row[i - 1]) * inv_dx2
                out[s, j, i] = d * d * d
            out[s, j, n - 1] = 0.0


@numba.njit(cache=True, nogil=True)
def sbdf2_advance(
    u: FloatArray,
    u_prev: FloatArray,
    n_prev: FloatArray,
    transform: int,
    first: FloatArray,
    second: FloatArray,
    bands: FloatArray,
    gains: FloatArray,
    dt: float,
    inv_dx2: float,
    n_steps: int,
) -> None:
    """Advance SBDF2 by ``n_steps`` steps in place, fused into one compiled loop.

    Same arithmetic as :class:`metachron.schemes.imex.SBDF2` step by step:
    ``(3 u^{n+1} - 4 u^n + u^{n-1}) = 2 dt g (L u^{n+1} + 2 N^n - N^{n-1})``. ``u, u_prev,
    n_prev`` have shape ``(S, K, n)``. ``transform`` is a code of :mod:`metachron.transforms`
    and ``first, second`` its matrices
    (:attr:`metachron.coupling.MatrixBasis.transform_matrices`): for ``DENSE`` the ``K x K``
    ``P`` and ``P^{-1}``; for the folded and FFT transforms, which are their own inverse, the
    folded halves or nothing.
    ``bands`` holds the LU factors of ``3 I - 2 dt g_k L``.
    """
    S, K, n = u.shape
    h = np.empty((K, n))
    cubic = np.empty((K, n))
    n_hat = np.empty((K, n))
    rhs = np.empty(n)
    new = np.empty(n)
    for _ in range(n_steps):
        for s in range(S):
            if transform == DENSE:  # inline: a general dense basis (chains with R > 1)
                np.dot(second, u[s], h)
            else:
                transform_rows(transform, first, second, u[s], h)
            for j in range(K):
                row = h[j]
                d = (row[1] - 2.0 * row[0]) * inv_dx2
                cubic[j, 0] = d * d * d
                for i in range(1, n - 1):
                    d = (row[i + 1] - 2.0 * row[i] + row[i - 1]) * inv_dx2
                    cubic[j, i] = d * d * d
                cubic[j, n - 1] = 0.0
            if transform == DENSE:
                np.dot(first, cubic, n_hat)
            else:
                transform_rows(transform, first, second, cubic, n_hat)
            for k in range(K):
                g2 = 2.0 * dt * gains[k]
                for i in range(n):
                    rhs[i] = (
                        4.0 * u[s, k, i]
                        - u_prev[s, k, i]
                        + g2 * (2.0 * n_hat[k, i] - n_prev[s, k, i])
                    )
                _solve_one(bands[k], rhs, new)
                for i in range(n):
                    u_prev[s, k, i] = u[s, k, i]
                    u[s, k, i] = new[i]
                    n_prev[s, k, i] = n_hat[k, i]
