"""Compiled search of the minimum of ``I_j`` (Eq. 5) over shifts, for the online analysis.

:func:`band_minima` evaluates, for every output frame and neighbour pair, from the ring buffer
of frames (read where they are, modulo its capacity),

.. math:: I(s) = |h_{j+1}(t)|^2 - 2 \\langle h_{j+1}(t), h_j(t + s c\\,dt) \\rangle
          + |h_j(t + s c\\,dt)|^2

at the shifts ``lo .. lo + span - 1`` (a range per pair), takes the discrete minimum among
them (the first one, as ``np.argmin``) and returns the ``2 q + 1`` values around it
(evaluating only those of the stencil beyond the searched shifts, not a fixed ``q`` on each
side); optionally (a search over the whole period window) whether ``I`` has a rival minimum
there.
:func:`refine_stencils` is the polynomial sub-frame refinement of
:func:`metachron.observables.delays.refine_minimum` in one compiled loop; :func:`store_frame`
(or :func:`store_frame_flagella_last`, from a frame held transposed) puts a frame, its norms
and the beat frequency's columns into the buffers. The frames are
the quadrature-weighted ones, so the inner product is a plain dot product over the grid
points.

Arithmetic: each dot product is summed in the order the compiler vectorises it (reassociation
allowed in that one loop, about twice as fast as a strict left-to-right sum), not in the
blocked order of the BLAS products the observables use, and the refinement's polynomial
coefficients are summed in index order; so the delays agree with
:func:`~metachron.observables.time_delays` to round-off (within ``1e-12`` time units in the
tests), not to the bit.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from metachron.types import FloatArray

IntArray = NDArray[np.intp]

#: Newton iterations of the sub-frame refinement (those of the observables' refinement).
NEWTON_STEPS = 8


@numba.njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def vector_dot(a: FloatArray, b: FloatArray) -> float:
    """``a . b`` summed in the order the compiler vectorises (reassociation allowed in this
    one loop: about twice as fast as a strict left-to-right sum, equal to round-off)."""
    s = 0.0
    for k in range(a.size):
        s += a[k] * b[k]
    return s


@numba.njit(cache=True, nogil=True)
def _objective(scaled: FloatArray, norms: FloatArray, a: FloatArray, norm_a: float, f: int,
               p: int) -> float:
    """``I = |a|^2 - 2 a . b + |b|^2`` with ``b`` row ``p`` of frame ``f``."""
    return (norm_a - 2.0 * vector_dot(a, scaled[f, p])) + norms[f, p]


@numba.njit(cache=True, nogil=True)
def band_minima(scaled: FloatArray, norms: FloatArray, rows: IntArray, pairs: IntArray,
                lo: IntArray, span: IntArray, c: int, q: int, rival_depth: float,
                shifts: IntArray, stencil: FloatArray, rival: NDArray[np.bool_]) -> int:
    """Discrete minima of ``I`` among shifts ``lo[p] .. lo[p] + span[p] - 1``, in place.

    Parameters
    ----------
    scaled, norms
        The frames: weighted frames ``(slot, rows 0 .. n_pairs, xi)`` (pair ``p`` compares
        row ``p + 1`` with row ``p``) and their squared norms ``(slot, rows)``, a ring
        buffer: frame ``f`` is in slot ``f % scaled.shape[0]`` (a stretch that holds every
        frame needed, indexed from 0, is the same thing).
    rows
        Output frames (non-negative); every frame their shifts reach must be in the ring.
    pairs
        The pairs searched, in increasing order (the other columns of the outputs are left
        as they are).
    lo, span
        First searched shift and the number searched, per pair; where the minimum is within
        ``q`` of an end, ``I`` is evaluated beyond it for the refinement stencil (every
        shift it reaches must be in the ring).
    c, q
        Frames per shift; half-width of the refinement stencil.
    rival_depth
        If positive (a search over the whole window), ``rival[t, p]`` is set where ``I`` has
        a second discrete local minimum less than ``rival_depth`` of its range over the
        searched shifts above the deepest one.
    shifts, stencil, rival
        Outputs ``(rows, pairs)``, ``(rows, pairs, 2 q + 1)`` and ``(rows, pairs)``.

    Returns
    -------
    int
        The number of inner products evaluated (the cost of the call).
    """
    n_t, n_slots = rows.size, scaled.shape[0]
    width = 2 * q
    for p in pairs:
        width = max(width, span[p] + 2 * q)
    values = np.empty(width)
    products = 0
    for p in pairs:
        n_s = span[p]
        for t in range(n_t):
            r = rows[t]
            a = scaled[r % n_slots, p + 1]
            norm_a = norms[r % n_slots, p + 1]
            # the slot of stencil index 0 (shift lo - q); index k is c k frames on
            first = (r + c * (lo[p] - q)) % n_slots
            for k in range(q, q + n_s):
                values[k] = _objective(scaled, norms, a, norm_a, _slot(first, c * k, n_slots), p)
            best_k = q
            best = values[q]
            for k in range(q + 1, q + n_s):
                v = values[k]
                if v < best or (v != v and best == best):  # np.argmin: the first NaN wins
                    best, best_k = v, k
            # the stencil's shifts beyond the searched ones
            for k in range(best_k - q, q):
                values[k] = _objective(scaled, norms, a, norm_a, _slot(first, c * k, n_slots), p)
            for k in range(q + n_s, best_k + q + 1):
                values[k] = _objective(scaled, norms, a, norm_a, _slot(first, c * k, n_slots), p)
            products += n_s + max(0, 2 * q - best_k) + max(0, best_k + 1 - n_s)
            shifts[t, p] = best_k - q + lo[p]
            for i in range(2 * q + 1):
                stencil[t, p, i] = values[best_k - q + i]
            if rival_depth > 0.0:
                rival[t, p] = _has_rival(values[q : q + n_s], best_k - q, rival_depth)
    return products


@numba.njit(cache=True, nogil=True, inline="always")
def _slot(first: int, offset: int, n_slots: int) -> int:
    """Slot ``(first + offset) % n_slots`` of a ring for ``0 <= first, offset < n_slots``."""
    slot = first + offset
    return slot - n_slots if slot >= n_slots else slot


@numba.njit(cache=True, nogil=True, inline="always")
def _has_rival(inner: FloatArray, chosen: int, depth: float) -> bool:
    """A second local minimum of ``inner`` within ``depth`` of its range above the deepest."""
    n = inner.size
    best, top, second = inner[0], inner[0], np.inf
    for i in range(n):
        v = inner[i]
        best = min(best, v)
        top = max(top, v)
        left = inner[i - 1] if i > 0 else np.inf
        right = inner[i + 1] if i + 1 < n else np.inf
        if i != chosen and v < left and v <= right:
            second = min(second, v)
    return (second - best) < depth * (top - best)


@numba.njit(cache=True, nogil=True)
def refine_stencils(stencil: FloatArray, to_coefficients: FloatArray, out: FloatArray) -> None:
    """Sub-frame minimiser ``u`` in ``[-1, 1]`` of the polynomial through each stencil, in place.

    ``stencil`` is ``(items, 2 q + 1)``: ``I`` at shifts ``-q .. q`` around a discrete
    minimum; ``to_coefficients`` the transposed inverse Vandermonde matrix of the nodes
    ``-q .. q`` (coefficients of powers ``0 .. 2 q``). The start is the parabola's vertex
    through the three middle values (0 where it curves down), then :data:`NEWTON_STEPS`
    Newton steps on the polynomial's derivative (no step where its second derivative is not
    positive), each clipped to ``[-1, 1]``: the rule of
    :func:`metachron.observables.delays.refine_minimum` (stopped early where a step leaves
    ``u`` unchanged, which the remaining steps would too).
    """
    n_items, size = stencil.shape
    q = (size - 1) // 2
    coef = np.empty(size)
    for item in range(n_items):
        row = stencil[item]
        for j in range(size):
            s = 0.0
            for i in range(size):
                s += row[i] * to_coefficients[i, j]
            coef[j] = s
        left, centre, right = row[q - 1], row[q], row[q + 1]
        curv = left - 2.0 * centre + right
        u = 0.5 * (left - right) / curv if curv > 0 else 0.0
        u = _clip(u)
        for _ in range(NEWTON_STEPS):
            g = coef[size - 1] * (size - 1)  # derivative, Horner from the top power
            for k in range(size - 2, 0, -1):
                g = coef[k] * k + g * u
            gg = coef[size - 1] * (size - 1) * (size - 2)
            for k in range(size - 2, 1, -1):
                gg = coef[k] * k * (k - 1) + gg * u
            step = g / gg if gg > 0 else 0.0
            moved = _clip(u - step)
            if moved == u:  # a fixed point: the remaining steps would not move it either
                break
            u = moved
        out[item] = u


@numba.njit(cache=True, nogil=True, inline="always")
def _clip(u: float) -> float:
    """``np.clip(u, -1, 1)`` (NaN stays NaN)."""
    if u < -1.0:
        return -1.0
    if u > 1.0:
        return 1.0
    return u


def inverse_vandermonde(q: int) -> FloatArray:
    """The transposed inverse Vandermonde matrix of the nodes ``-q .. q`` (increasing powers)."""
    nodes = np.arange(-q, q + 1, dtype=float)
    return np.ascontiguousarray(np.linalg.inv(np.vander(nodes, increasing=True)).T)


@numba.njit(cache=True, nogil=True)
def store_frame(h: FloatArray, sqrt_weights: FloatArray, frame: FloatArray, norms: FloatArray,
                signals: FloatArray, signal_index: IntArray) -> None:
    """One frame into the buffers, in place.

    ``frame[j] = h[j] sqrt(w)`` and ``norms[j] = |frame[j]|^2`` for the ``N_c`` rows of
    ``frame``, or ``N_c + 1`` (a ring: the first flagellum repeated last), and the omega
    columns ``signals[i] = h.flat[signal_index[i]]``.
    """
    n_fl, n_xi = h.shape
    for j in range(frame.shape[0]):
        src = h[j % n_fl]
        dst = frame[j]
        for x in range(n_xi):
            dst[x] = src[x] * sqrt_weights[x]
        norms[j] = vector_dot(dst, dst)
    for i in range(signal_index.size):
        k = signal_index[i]
        signals[i] = h[k // n_xi, k % n_xi]


def store_frame_flagella_last(h_t: FloatArray, sqrt_weights: FloatArray, frame: FloatArray,
                              norms: FloatArray, signals: FloatArray,
                              signal_index: IntArray) -> None:
    """:func:`store_frame` of a frame held flagella last, ``h_t = h.T`` (shape ``(n, N_c)``).

    The physical SBDF2 path stores its state so
    (:meth:`metachron.schemes.embedding.PhysicalSBDF2.flagella_last`); :func:`store_frame`
    reads it through the transposed view, so no transposed copy is made and the buffers are
    bit for bit the ones it fills from ``h``.
    """
    store_frame(h_t.T, sqrt_weights, frame, norms, signals, signal_index)
