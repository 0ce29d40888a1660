"""Compiled kernels (numba) for the hot loop: banded LU solves and the fused SBDF2 steps.

The SBDF2 rule (its coefficients and the explicit term's extrapolation) is written once, as
inline functions (:func:`sbdf2_value`) that every SBDF2 path compiles in, and the explicit
term comes from :mod:`metachron.explicit_term`. Every implicit system ``M_k = a I - b dt g_k L``
is pentadiagonal (the bending stencil and its ghost-point closures reach two points either
side), so it is factorised once per mode as ``M_k = L_k U_k`` without pivoting and solved in
``O(n)`` per mode and step, all modes side by side (:func:`solve_modes`).
:func:`sbdf2_advance` runs SBDF2 in the coupling's mode basis; :func:`sbdf2_physical_advance`
runs it in physical space, each solve done inside a periodic ring of FFT-friendly length
(:mod:`metachron.schemes.embedding`).
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import ArrayLike

from metachron.explicit_term import cubic_rows, curvature_cubed, curvature_cubed_at_hinge
from metachron.transforms import DENSE, hartley_last, transform_rows
from metachron.types import FloatArray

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
    _check_pentadiagonal(A)
    bands = np.zeros((A.shape[0], 5))
    if not _eliminate(A, bands):
        raise ValueError("zero pivot in banded LU")
    return bands


def _check_pentadiagonal(matrix: FloatArray) -> None:
    """Refuse a matrix with a non-zero entry beyond :data:`BANDWIDTH` of the diagonal."""
    i, j = np.indices(matrix.shape)
    if np.any(matrix[np.abs(i - j) > BANDWIDTH] != 0.0):
        raise ValueError("matrix is not pentadiagonal")


def banded_factors(diag: ArrayLike, scale: ArrayLike, linear: FloatArray) -> FloatArray:
    """:func:`banded_lu` of ``d_g I - s_g L`` for every ``g``, in one compiled loop.

    The same arithmetic, entry by entry, as ``np.stack([banded_lu(d * np.eye(n) - s *
    linear) for d, s in zip(diag, scale)])``, so the factors are bit-identical to it; the
    per-matrix numpy work (about 30 us for ``n = 80``, a tenth of a small ensemble sample's
    CPU before its loop) is gone.

    Parameters
    ----------
    diag, scale
        ``d_g`` and ``s_g``, shape ``(G,)`` (broadcast against each other).
    linear
        ``L``, a pentadiagonal ``(n, n)`` matrix.

    Returns
    -------
    ndarray, shape (G, n, 5)
        The packed factors of each matrix (:func:`banded_lu`).

    Raises
    ------
    ValueError
        If a matrix is not pentadiagonal or a pivot vanishes.
    """
    d, s = np.broadcast_arrays(np.asarray(diag, dtype=float), np.asarray(scale, dtype=float))
    d, s = np.ascontiguousarray(d.reshape(-1)), np.ascontiguousarray(s.reshape(-1))
    L = np.ascontiguousarray(linear, dtype=float)
    if np.any(s != 0.0):  # an off-band entry of L is one of d I - s L unless s = 0
        _check_pentadiagonal(L)
    bands = np.zeros((d.size, L.shape[0], 5))
    if _factor_each(d, s, L, bands) >= 0:
        raise ValueError("zero pivot in banded LU")
    return bands


@numba.njit(cache=True, nogil=True)
def _factor_each(diag: FloatArray, scale: FloatArray, linear: FloatArray,
                 bands: FloatArray) -> int:
    """:func:`_eliminate` of ``diag[g] * I - scale[g] * linear`` into ``bands[g]`` for every
    ``g``, each band entry formed as numpy forms it (``d * eye - s * L``, ``eye`` holding 1.0
    and 0.0); the first ``g`` with a zero pivot, or -1. (The elimination reads only the
    band, so only the band is formed.)"""
    n = linear.shape[0]
    A = np.zeros((n, n))
    for g in range(diag.size):
        d, s = diag[g], scale[g]
        for r in range(n):
            for c in range(max(0, r - BANDWIDTH), min(n, r + BANDWIDTH + 1)):
                A[r, c] = d * (1.0 if r == c else 0.0) - s * linear[r, c]
        if not _eliminate(A, bands[g]):
            return g
    return -1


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
def interleave_bands(bands: FloatArray) -> FloatArray:
    """Bands ``(K, n, 5)`` of :func:`banded_lu` rearranged as ``(n, 5, K)`` for
    :func:`solve_modes`."""
    K, n, w = bands.shape
    out = np.empty((n, w, K))
    for k in range(K):
        for i in range(n):
            for c in range(w):
                out[i, c, k] = bands[k, i, c]
    return out


@numba.njit(cache=True, nogil=True)
def solve_modes(bands_h: FloatArray, r_t: FloatArray, out_t: FloatArray) -> None:
    """Solve ``M_k x_k = r_k`` for all modes at once: ``r_t, out_t`` of shape ``(n, M)``.

    ``bands_h`` comes from :func:`interleave_bands`, shape ``(n, 5, H)``: the factors of every
    mode (``H = M``), or, for the Hartley modes of a ring, whose systems come in mirror pairs
    (mode ``k`` and mode ``M - k`` share ``lambda_k``), of modes ``0..M//2`` only
    (``H = M//2 + 1``), mode ``k >= H`` reading column ``M - k``: half the factors to stream.
    Each substitution is a chain of dependent multiply-adds along ``xi``; running the ``M``
    independent chains side by side (innermost, contiguous) lets the CPU overlap and vectorise
    them, about 3.5x faster than one mode after another, with the same operations in the same
    order for every element. ``r_t`` may be ``out_t`` (each element is read before it is
    written).
    """
    n, M = r_t.shape
    H = bands_h.shape[2]
    for k in range(M):  # forward substitution with the unit lower factor
        j = k if k < H else M - k
        out_t[0, k] = r_t[0, k]
        out_t[1, k] = r_t[1, k] - bands_h[1, 1, j] * out_t[0, k]
    for i in range(2, n):
        for k in range(H):
            out_t[i, k] = (r_t[i, k] - bands_h[i, 1, k] * out_t[i - 1, k]
                           - bands_h[i, 0, k] * out_t[i - 2, k])
        for k in range(H, M):
            j = M - k
            out_t[i, k] = (r_t[i, k] - bands_h[i, 1, j] * out_t[i - 1, k]
                           - bands_h[i, 0, j] * out_t[i - 2, k])
    for k in range(M):  # back substitution
        j = k if k < H else M - k
        out_t[n - 1, k] = out_t[n - 1, k] * bands_h[n - 1, 2, j]
        out_t[n - 2, k] = (out_t[n - 2, k] - bands_h[n - 2, 3, j] * out_t[n - 1, k]
                           ) * bands_h[n - 2, 2, j]
    for i in range(n - 3, -1, -1):
        for k in range(H):
            out_t[i, k] = (out_t[i, k] - bands_h[i, 3, k] * out_t[i + 1, k]
                           - bands_h[i, 4, k] * out_t[i + 2, k]) * bands_h[i, 2, k]
        for k in range(H, M):
            j = M - k
            out_t[i, k] = (out_t[i, k] - bands_h[i, 3, j] * out_t[i + 1, k]
                           - bands_h[i, 4, j] * out_t[i + 2, k]) * bands_h[i, 2, j]


@numba.njit(cache=True, nogil=True)
def inverse_modes(bands_t: FloatArray, out: FloatArray) -> None:
    """``out[k] = M_k^{-1}`` (shape ``(K, n, n)``) from the factors of every mode
    (:func:`interleave_bands`, ``(n, 5, K)``): :func:`solve_modes` on each column of ``I``."""
    n, _, K = bands_t.shape
    rhs = np.zeros((n, K))
    x = np.empty((n, K))
    for col in range(n):
        rhs[col, :] = 1.0
        solve_modes(bands_t, rhs, x)
        rhs[col, :] = 0.0
        for k in range(K):
            for i in range(n):
                out[k, i, col] = x[i, k]


@numba.njit(cache=True, nogil=True)
def banded_solve(bands_t: FloatArray, r: FloatArray, out: FloatArray) -> None:
    """Solve ``M_k x = r`` for every batch member and mode; ``r, out``: ``(S, K, n)``.

    ``bands_t``: the factors of every mode (:func:`banded_lu`) interleaved by
    :func:`interleave_bands`, shape ``(n, 5, K)``.
    """
    S, K, n = r.shape
    r_t = np.empty((n, K))
    out_t = np.empty((n, K))
    for s in range(S):
        for k in range(K):
            for i in range(n):
                r_t[i, k] = r[s, k, i]
        solve_modes(bands_t, r_t, out_t)
        for k in range(K):
            for i in range(n):
                out[s, k, i] = out_t[i, k]


@numba.njit(cache=True, nogil=True)
def cubic_of_second_derivative(h: FloatArray, inv_dx2: float, out: FloatArray) -> None:
    """``out = (h_xixi)^3`` for ``h`` of shape ``(S, N, n)``: :func:`metachron.explicit_term.
    cubic_rows` on every batch member (kept for callers of the batched form)."""
    for s in range(h.shape[0]):
        cubic_rows(h[s], inv_dx2, out[s])


# -- the SBDF2 rule: its coefficients live here only --------------------------------------
#: ``a`` of the SBDF2 implicit system ``(a I - b dt g L) u^{n+1} = ...``, and ``b``.
SBDF2_A = 3.0
SBDF2_B = 2.0


@numba.njit(inline="always")
def bdf2_history(x: float, x_prev: float) -> float:
    """The BDF2 history ``4 x^n - x^{n-1}`` (the right-hand side of ``3 x^{n+1}``)."""
    return 4.0 * x - x_prev


@numba.njit(inline="always")
def ab2_extrapolation(n: float, n_prev: float) -> float:
    """The explicit term extrapolated to ``t^{n+1}``: ``2 N^n - N^{n-1}``."""
    return 2.0 * n - n_prev


@numba.njit(inline="always")
def sbdf2_value(u: float, u_prev: float, n: float, n_prev: float, g2: float) -> float:
    """One entry of the SBDF2 right-hand side ``4 u^n - u^{n-1} + 2 dt g (2 N^n - N^{n-1})``,
    ``g2 = 2 dt g``."""
    return bdf2_history(u, u_prev) + g2 * ab2_extrapolation(n, n_prev)


@numba.njit(cache=True, nogil=True)
def sbdf2_rhs(u: FloatArray, u_prev: FloatArray, n_hat: FloatArray, n_prev: FloatArray,
              gains: FloatArray, dt: float, out: FloatArray) -> None:
    """The SBDF2 right-hand side (:func:`sbdf2_value`) of every mode, arrays ``(S, K, n)``."""
    S, K, n = u.shape
    for s in range(S):
        for k in range(K):
            g2 = SBDF2_B * dt * gains[k]
            for i in range(n):
                out[s, k, i] = sbdf2_value(u[s, k, i], u_prev[s, k, i], n_hat[s, k, i],
                                           n_prev[s, k, i], g2)


@numba.njit(inline="always")
def physical_rows(transform: int, first: FloatArray, second: FloatArray, u: FloatArray,
                  h: FloatArray) -> None:
    """``h = P^{-1} u`` for one state ``u`` of shape ``(K, n)``: the basis's transform by its
    code (:func:`metachron.transforms.transform_rows`), or for ``DENSE`` the product with
    ``second = Q``, as :meth:`metachron.coupling.ModeBasis.from_modes` computes it."""
    if transform == DENSE:  # a general dense basis (chains with R > 1, short chains)
        np.dot(second, u, h)
    else:
        transform_rows(transform, first, second, u, h)


@numba.njit(inline="always")
def modal_explicit_term(transform: int, first: FloatArray, second: FloatArray, u: FloatArray,
                        h: FloatArray, fresh: bool, inv_dx2: float, cubic: FloatArray,
                        n_hat: FloatArray) -> None:
    """``n_hat = P (h_xixi)^3`` of one modal state ``u`` (``(K, n)``) through its frame
    ``h = P^{-1} u`` (:func:`physical_rows`), computed into ``h`` if ``fresh`` (else ``h``
    holds it already): the mode-basis kernels' explicit term, as
    :meth:`metachron.model.ArrayModel.modal_nonlinear` computes it."""
    if fresh:
        physical_rows(transform, first, second, u, h)
    cubic_rows(h, inv_dx2, cubic)
    if transform == DENSE:
        np.dot(first, cubic, n_hat)
    else:
        transform_rows(transform, first, second, cubic, n_hat)


@numba.njit(cache=True, nogil=True)
def sbdf2_advance(
    u: FloatArray,
    u_prev: FloatArray,
    n_prev: FloatArray,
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
    """Advance SBDF2 by ``n_steps`` steps in place, fused into one compiled loop.

    Same arithmetic as :class:`metachron.schemes.imex.SBDF2` step by step:
    ``(3 u^{n+1} - 4 u^n + u^{n-1}) = 2 dt g (L u^{n+1} + 2 N^n - N^{n-1})``. ``u, u_prev,
    n_prev`` have shape ``(S, K, n)``. ``transform`` is a code of :mod:`metachron.transforms`
    and ``first, second`` its matrices
    (:attr:`metachron.coupling.MatrixBasis.transform_matrices`): for ``DENSE`` the ``K x K``
    ``P`` and ``P^{-1}``; for the folded and FFT transforms, which are their own inverse, the
    folded halves or nothing.
    ``bands_t`` holds the LU factors of ``3 I - 2 dt g_k L``, interleaved
    (:func:`interleave_bands`).

    ``h_out`` (shape ``(S, K, n)``) hands out the physical state ``h = P^{-1} u`` that every
    step computes for its cubic term: on return it holds ``h`` of the final ``u``, the same
    transform on the same ``u`` as the next step's (and as
    :meth:`metachron.coupling.ModeBasis.from_modes`). With ``h_ready`` it already holds ``h``
    of ``u`` on entry (the previous call's), and the first step reuses it: the transforms per
    step stay one, and a recorded frame costs no transform of its own.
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
                g2 = SBDF2_B * dt * gains[k]
                for i in range(n):
                    rhs_t[i, k] = sbdf2_value(u[s, k, i], u_prev[s, k, i], n_hat[k, i],
                                              n_prev[s, k, i], g2)
            solve_modes(bands_t, rhs_t, new_t)
            for k in range(K):
                for i in range(n):
                    u_prev[s, k, i] = u[s, k, i]
                    u[s, k, i] = new_t[i, k]
                    n_prev[s, k, i] = n_hat[k, i]
    if n_steps > 0 or not h_ready:  # the final state's h, for the caller and the next call
        for s in range(S):
            physical_rows(transform, first, second, u[s], h_out[s])


@numba.njit(cache=True, nogil=True)
def embedded_solve(
    bands_h: FloatArray,
    cas_cut: FloatArray,
    correction: FloatArray,
    x: FloatArray,
    work: FloatArray,
    y: FloatArray,
) -> None:
    """Solve the array's system inside its ring in place: ``x`` (shape ``(n, M)``, flagella
    last, zero on the padding columns) becomes the solution; see
    :class:`metachron.schemes.embedding.RingEmbedding`.

    ``bands_h``: the ring's factors of modes ``0..M//2`` (:func:`solve_modes`);
    ``cas_cut`` (``F x M``) and ``correction`` (``F n x F n``) from the embedding; ``work``
    is a work array shaped like ``x``, and so is ``y`` where ``F > 0`` (unused, any shape, for
    a ring with nothing to correct).
    """
    n, M = x.shape
    F = cas_cut.shape[0]
    hartley_last(x, work)
    if F == 0:  # the ring is the array
        solve_modes(bands_h, work, work)
        hartley_last(work, x)
        return
    solve_modes(bands_h, work, y)  # y = B^{-1} r, in the ring's modes
    w = np.dot(y, cas_cut.T)  # w = U^T y, the solution on the cut flagella, as (n, F)
    z = np.dot(correction, w.T.copy().reshape(F * n)).reshape(F, n)
    np.dot(z.T.copy(), cas_cut, work)  # U z, in the ring's modes
    solve_modes(bands_h, work, work)
    for i in range(n):  # x = y - B^{-1} U z
        for k in range(M):
            y[i, k] -= work[i, k]
    hartley_last(y, x)


@numba.njit(inline="always")
def cubic_row(ht: FloatArray, i: int, inv_dx2: float, cubic: FloatArray) -> None:
    """Row ``xi_i`` of the explicit term ``cubic = (h_xixi)^3`` of a flagella-last state
    ``ht`` (``(n, N)``)."""
    n, N = ht.shape
    if i == 0:
        for j in range(N):
            cubic[j] = curvature_cubed_at_hinge(ht[0, j], ht[1, j], inv_dx2)
    elif i == n - 1:
        for j in range(N):
            cubic[j] = 0.0
    else:
        for j in range(N):
            cubic[j] = curvature_cubed(ht[i - 1, j], ht[i, j], ht[i + 1, j], inv_dx2)


@numba.njit(inline="always")
def cubic_and_history_row(ht: FloatArray, hpt: FloatArray, i: int, inv_dx2: float,
                          cubic: FloatArray, g: FloatArray) -> None:
    """Row ``xi_i`` of a flagella-last state ``ht`` (``(n, N)``): the explicit term
    ``cubic = (h_xixi)^3`` (:func:`cubic_row`) and the BDF2 history ``g = 4 h - h_prev``;
    ``hpt`` (``h_prev``) then takes ``h``'s row (the physical paths' shared first stage of a
    step)."""
    N = ht.shape[1]
    cubic_row(ht, i, inv_dx2, cubic)
    for j in range(N):
        g[j] = bdf2_history(ht[i, j], hpt[i, j])
        hpt[i, j] = ht[i, j]


@numba.njit(inline="always")
def take_solution(x: FloatArray, ht: FloatArray) -> None:
    """Copy the array's columns of the ring solve ``x`` (``(n, M)``) into the state ``ht``
    (``(n, N_c)``) and zero the padding columns, so that ``x`` is the next right-hand side's
    buffer (the physical paths' last stage of a step)."""
    n, N = ht.shape
    for i in range(n):
        for j in range(N):
            ht[i, j] = x[i, j]
        for j in range(N, x.shape[1]):
            x[i, j] = 0.0


@numba.njit(cache=True, nogil=True)
def sbdf2_physical_advance(
    h: FloatArray,
    h_prev: FloatArray,
    c_prev: FloatArray,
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
    """Advance SBDF2 on a chain or ring by ``n_steps`` steps in physical space, in place.

    ``[3 (I - eps A) - 2 dt L] h^{n+1} = (I - eps A)(4 h^n - h^{n-1}) + 2 dt (2 N^n - N^{n-1})``
    (the mode form of :func:`sbdf2_advance` multiplied by ``1 / g_k``), solved by
    :func:`embedded_solve` in a ring of ``ring`` flagella. ``h, h_prev`` and the cubic term
    ``c_prev`` of the previous step are held flagella-last, shape ``(S, n, N_c)``, so that
    every stencil and substitution runs along contiguous flagella, and are updated in place (no
    copies: the state, two work arrays of the ring's size, a third only for a corrected ring,
    and the factors are all the memory).
    """
    S, n, N = h.shape
    M = ring
    F = cas_cut.shape[0]
    x = np.zeros((n, M))
    work = np.empty((n, M))
    y = np.empty((n, M) if F > 0 else (0, 0))
    cubic = np.empty(N)  # one row at a time: fewer arrays to keep in cache
    g = np.empty(N)
    two_dt = SBDF2_B * dt
    for s in range(S):
        ht = h[s]
        hpt = h_prev[s]
        cpt = c_prev[s]
        for _ in range(n_steps):
            for i in range(n):
                cubic_and_history_row(ht, hpt, i, inv_dx2, cubic, g)
                wrap_first = g[N - 1] if periodic else 0.0
                wrap_last = g[0] if periodic else 0.0
                x[i, 0] = g[0] - eps * (g[1] + wrap_first) + two_dt * ab2_extrapolation(
                    cubic[0], cpt[i, 0])
                for j in range(1, N - 1):
                    x[i, j] = g[j] - eps * (g[j - 1] + g[j + 1]) + two_dt * ab2_extrapolation(
                        cubic[j], cpt[i, j])
                x[i, N - 1] = g[N - 1] - eps * (g[N - 2] + wrap_last) + two_dt * (
                    ab2_extrapolation(cubic[N - 1], cpt[i, N - 1]))
                for j in range(N):
                    cpt[i, j] = cubic[j]
            embedded_solve(bands_h, cas_cut, correction, x, work, y)
            take_solution(x, ht)
