"""Compiled kernels (numba) of the fused SBDF3 steps, in the mode basis and in physical space.

The SBDF3 rule

    (11 u^{n+1} - 18 u^n + 9 u^{n-1} - 2 u^{n-2}) / (6 dt)
        = g L u^{n+1} + g (3 N^n - 3 N^{n-1} + N^{n-2})

is written once, as inline functions (:func:`sbdf3_value`), which
:class:`metachron.schemes.imex.SBDF3`'s step (:func:`sbdf3_rhs`), its fused mode-basis loop
(:func:`sbdf3_advance`) and its physical-space loop inside a ring
(:func:`sbdf3_physical_advance`) all compile in, so the three run the same arithmetic. The
mode transforms, banded solves and the ring solve are SBDF2's
(:mod:`metachron.schemes.kernels`).
"""

from __future__ import annotations

import numba
import numpy as np

from metachron.schemes.kernels import (
    cubic_row,
    embedded_solve,
    modal_explicit_term,
    physical_rows,
    solve_modes,
    take_solution,
)
from metachron.types import FloatArray

# -- the SBDF3 rule: its coefficients live here only --------------------------------------
#: ``a`` of the SBDF3 implicit system ``(a I - b dt g L) u^{n+1} = ...``, and ``b``.
SBDF3_A = 11.0
SBDF3_B = 6.0


@numba.njit(inline="always")
def bdf3_history(x: float, x_prev: float, x_prev2: float) -> float:
    """The BDF3 history ``18 x^n - 9 x^{n-1} + 2 x^{n-2}`` (the right-hand side of
    ``11 x^{n+1}``)."""
    return 18.0 * x - 9.0 * x_prev + 2.0 * x_prev2


@numba.njit(inline="always")
def ab3_extrapolation(n: float, n_prev: float, n_prev2: float) -> float:
    """The explicit term extrapolated to ``t^{n+1}``: ``3 N^n - 3 N^{n-1} + N^{n-2}``."""
    return 3.0 * n - 3.0 * n_prev + n_prev2


@numba.njit(inline="always")
def sbdf3_gain(dt: float, gain: float) -> float:
    """``6 dt g`` of one mode, rounded as ``6 * (dt * g)``."""
    return SBDF3_B * (dt * gain)


@numba.njit(inline="always")
def sbdf3_value(u: float, u_prev: float, u_prev2: float, n: float, n_prev: float,
                n_prev2: float, g6: float) -> float:
    """One entry of the SBDF3 right-hand side
    ``18 u^n - 9 u^{n-1} + 2 u^{n-2} + 6 dt g (3 N^n - 3 N^{n-1} + N^{n-2})``,
    ``g6 = 6 dt g`` (:func:`sbdf3_gain`)."""
    return bdf3_history(u, u_prev, u_prev2) + g6 * ab3_extrapolation(n, n_prev, n_prev2)


@numba.njit(cache=True, nogil=True)
def sbdf3_rhs(u: FloatArray, u_prev: FloatArray, u_prev2: FloatArray, n_hat: FloatArray,
              n_prev: FloatArray, n_prev2: FloatArray, gains: FloatArray, dt: float,
              out: FloatArray) -> None:
    """The SBDF3 right-hand side (:func:`sbdf3_value`) of every mode, arrays ``(S, K, n)``."""
    S, K, n = u.shape
    for s in range(S):
        for k in range(K):
            g6 = sbdf3_gain(dt, gains[k])
            for i in range(n):
                out[s, k, i] = sbdf3_value(u[s, k, i], u_prev[s, k, i], u_prev2[s, k, i],
                                           n_hat[s, k, i], n_prev[s, k, i], n_prev2[s, k, i],
                                           g6)


@numba.njit(cache=True, nogil=True)
def sbdf3_advance(
    u: FloatArray,
    u_prev: FloatArray,
    u_prev2: FloatArray,
    n_prev: FloatArray,
    n_prev2: FloatArray,
    transform: int,
    first: FloatArray,
    second: FloatArray,
    bands_t: FloatArray,
    gains: FloatArray,
    dt: float,
    inv_dx2: float,
    n_steps: int,
    h_out: FloatArray,
    h_ready: bool,
) -> None:
    """Advance SBDF3 by ``n_steps`` steps in place, fused into one compiled loop.

    Same arithmetic as :meth:`metachron.schemes.imex.SBDF3.step`, step by step. The state
    ``u^n, u^{n-1}, u^{n-2}`` and the explicit terms ``N^{n-1}, N^{n-2}`` have shape
    ``(S, K, n)``; ``transform, first, second`` are the basis's mode transform, ``bands_t``
    the LU factors of ``11 I - 6 dt g_k L`` (interleaved), and ``h_out, h_ready`` hand out
    the physical frame ``h = P^{-1} u``, all as for
    :func:`metachron.schemes.kernels.sbdf2_advance`.
    """
    S, K, n = u.shape
    cubic = np.empty((K, n))
    n_hat = np.empty((K, n))
    rhs_t = np.empty((n, K))
    new_t = np.empty((n, K))
    for step in range(n_steps):
        for s in range(S):
            modal_explicit_term(transform, first, second, u[s], h_out[s],
                                step > 0 or not h_ready, inv_dx2, cubic, n_hat)
            for k in range(K):
                g6 = sbdf3_gain(dt, gains[k])
                for i in range(n):
                    rhs_t[i, k] = sbdf3_value(u[s, k, i], u_prev[s, k, i], u_prev2[s, k, i],
                                              n_hat[k, i], n_prev[s, k, i], n_prev2[s, k, i],
                                              g6)
            solve_modes(bands_t, rhs_t, new_t)
            for k in range(K):
                for i in range(n):
                    u_prev2[s, k, i] = u_prev[s, k, i]
                    u_prev[s, k, i] = u[s, k, i]
                    u[s, k, i] = new_t[i, k]
                    n_prev2[s, k, i] = n_prev[s, k, i]
                    n_prev[s, k, i] = n_hat[k, i]
    if n_steps > 0 or not h_ready:  # the final state's h, for the caller and the next call
        for s in range(S):
            physical_rows(transform, first, second, u[s], h_out[s])


@numba.njit(cache=True, nogil=True)
def sbdf3_physical_advance(
    h: FloatArray,
    h_prev: FloatArray,
    h_prev2: FloatArray,
    c_prev: FloatArray,
    c_prev2: FloatArray,
    eps: float,
    periodic: bool,
    ring: int,
    bands_h: FloatArray,
    cas_cut: FloatArray,
    correction: FloatArray,
    dt: float,
    inv_dx2: float,
    n_steps: int,
) -> None:
    """Advance SBDF3 on a chain or ring by ``n_steps`` steps in physical space, in place.

    ``[11 (I - eps A) - 6 dt L] h^{n+1} = (I - eps A)(18 h^n - 9 h^{n-1} + 2 h^{n-2})
    + 6 dt (3 N^n - 3 N^{n-1} + N^{n-2})`` (the mode form of :func:`sbdf3_advance`
    multiplied by ``1 / g_k``), solved by :func:`metachron.schemes.kernels.embedded_solve`
    in a ring of ``ring`` flagella whose factors are those of ``11 (1 - eps lambda_k) I
    - 6 dt L``. The state ``h^n, h^{n-1}, h^{n-2}`` and the cubic terms ``N^{n-1}, N^{n-2}``
    are held flagella-last, shape ``(S, n, N_c)``, and updated in place, as in
    :func:`metachron.schemes.kernels.sbdf2_physical_advance`.
    """
    S, n, N = h.shape
    M = ring
    F = cas_cut.shape[0]
    x = np.zeros((n, M))
    work = np.empty((n, M))
    y = np.empty((n, M) if F > 0 else (0, 0))
    cubic = np.empty(N)  # one row at a time: fewer arrays to keep in cache
    g = np.empty(N)  # the BDF3 history of the row
    e = np.empty(N)  # 6 dt times the extrapolated explicit term of the row
    six_dt = SBDF3_B * dt
    for s in range(S):
        ht, h1, h2 = h[s], h_prev[s], h_prev2[s]
        c1, c2 = c_prev[s], c_prev2[s]
        for _ in range(n_steps):
            for i in range(n):
                cubic_row(ht, i, inv_dx2, cubic)
                for j in range(N):
                    g[j] = bdf3_history(ht[i, j], h1[i, j], h2[i, j])
                    h2[i, j] = h1[i, j]
                    h1[i, j] = ht[i, j]
                    e[j] = six_dt * ab3_extrapolation(cubic[j], c1[i, j], c2[i, j])
                    c2[i, j] = c1[i, j]
                    c1[i, j] = cubic[j]
                wrap_first = g[N - 1] if periodic else 0.0
                wrap_last = g[0] if periodic else 0.0
                x[i, 0] = g[0] - eps * (g[1] + wrap_first) + e[0]
                for j in range(1, N - 1):
                    x[i, j] = g[j] - eps * (g[j - 1] + g[j + 1]) + e[j]
                x[i, N - 1] = g[N - 1] - eps * (g[N - 2] + wrap_last) + e[N - 1]
            embedded_solve(bands_h, cas_cut, correction, x, work, y)
            take_solution(x, ht)
