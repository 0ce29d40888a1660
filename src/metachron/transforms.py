"""Compiled real orthonormal transforms along the flagellum axis: Hartley (ring), DST-I (chain).

Both are FFT-based (pocketfft inside numba, through ``rocket-fft``), so they cost
``O(N_c log N_c)`` per grid point against ``O(N_c^2)`` for a dense product, and they can be
called from inside a compiled time-stepping loop (:mod:`metachron.schemes.kernels`) as well as
from Python (:mod:`metachron.coupling`): both paths run the same machine code, so the fused
and the step-by-step schemes stay bit-identical.

Both transforms are orthonormal and their own inverse. This module is a leaf.
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np
import rocket_fft  # noqa: F401  (registers numpy.fft and scipy.fft with numba)
import scipy.fft

from metachron.types import FloatArray

#: Codes of the mode transform used by the fused kernels: a dense product, the FFTs, and the
#: dense products folded by the transforms' symmetry (half the multiply-adds).
DENSE = 0
HARTLEY = 1
DST1 = 2
HARTLEY_FOLDED = 3
DST1_FOLDED = 4

#: Smallest arrays for which an FFT beats the dense product, by transform, when the FFT length
#: has only prime factors pocketfft has fast passes for. Remeasured on today's kernels
#: (benchmarks/bench_fft_threshold.py, docs/benchmarks.md) per flagellum-step of imex-euler,
#: sbdf3 and sbdf2 in the mode basis, against the product the rule uses otherwise (plain
#: below :data:`FOLD_MIN`, folded from it): the Hartley FFT ties at N_c = 48 (0.8-1.0x the
#: product's time), is 0.87-0.95x at 64-80 and 0.5-0.9x from 128; the DST-I (an FFT of twice
#: the length) costs 1.1-1.7x at 63, 0.6-1.0x at 99 and 127, 0.5-0.9x from 159.
FFT_MIN_SMOOTH = {HARTLEY: 64, DST1: 128}
#: Smallest arrays for which an FFT of any length beats the dense product: a length with a
#: large prime factor goes through Bluestein's algorithm. Against the folded product the
#: worst (prime) lengths lose at N_c = 509-601 (1.2-1.6x its time, both transforms) and win
#: or tie from 797 (0.58-1.02x), so the switch is at 700 (it was 512 and 600, measured against the
#: plain product before the folded one existed).
FFT_MIN_ANY = {HARTLEY: 700, DST1: 700}
#: Largest prime factor of a "smooth" FFT length (pocketfft has passes for 2, 3, 4, 5, 7, 11).
SMOOTH_PRIME = 11


#: Smallest array whose dense transform is folded by symmetry (below it the plain product is
#: faster: folded / plain = 1.35 at N_c = 10, 1.1 at 50; 0.9 at 100, 0.65 at 200).
FOLD_MIN = 64
_FOLDED = {HARTLEY: HARTLEY_FOLDED, DST1: DST1_FOLDED}


def transform_for(kind: int, n: int) -> int:
    """The code to use for transform ``kind`` (``HARTLEY`` or ``DST1``) of ``n`` points: the
    FFT where :func:`prefers_fft`, else the folded product from :data:`FOLD_MIN` points, else
    ``DENSE``."""
    if prefers_fft(kind, n):
        return kind
    return _FOLDED[kind] if n >= FOLD_MIN else DENSE


def largest_prime_factor(n: int) -> int:
    """Largest prime factor of ``n >= 1`` (1 for ``n = 1``)."""
    largest, p = 1, 2
    while p * p <= n:
        while n % p == 0:
            largest, n = p, n // p
        p += 1
    return max(largest, n) if n > 1 else largest


def fft_length(kind: int, n: int) -> int:
    """Length of the complex FFT behind transform ``kind`` of ``n`` points: ``n`` for the
    Hartley transform, ``2 (n + 1)`` for the DST-I."""
    return n if kind == HARTLEY else 2 * (n + 1)


def prefers_fft(kind: int, n: int) -> bool:
    """Whether transform ``kind`` of ``n`` flagella is faster as an FFT than as a dense product.

    Yes from :data:`FFT_MIN_SMOOTH` flagella when the FFT length is :data:`SMOOTH_PRIME`-smooth,
    and from :data:`FFT_MIN_ANY` whatever the length. The rule depends only on ``kind`` and
    ``n`` (never on timings), so results are reproducible across runs and machines.
    """
    if n >= FFT_MIN_ANY[kind]:
        return True
    return n >= FFT_MIN_SMOOTH[kind] and largest_prime_factor(fft_length(kind, n)) <= SMOOTH_PRIME


@numba.njit(cache=True, nogil=True)
def hartley_last(x: FloatArray, out: FloatArray) -> None:
    """``out[i, k] = sum_j x[i, j] cas(2 pi j k / K) / sqrt(K)``: the orthonormal Hartley
    transform along the last axis of ``x, out`` (shape ``(n, K)``).

    From one real FFT: ``H_k = Re X_k - Im X_k``, and ``X_k = conj(X_{K-k})`` above ``K/2``.
    """
    n, K = x.shape
    X = np.fft.rfft(x, axis=1)
    scale = 1.0 / math.sqrt(K)
    half = X.shape[1]
    for i in range(n):
        for k in range(half):
            out[i, k] = (X[i, k].real - X[i, k].imag) * scale
        for k in range(half, K):
            m = K - k
            out[i, k] = (X[i, m].real + X[i, m].imag) * scale


@numba.njit(cache=True, nogil=True)
def hartley_rows(x: FloatArray, out: FloatArray) -> None:
    """The orthonormal Hartley transform along axis 0 of ``x, out`` (shape ``(K, n)``)."""
    hartley_last(x.T, out.T)


@numba.njit(cache=True, nogil=True)
def dst1_rows(x: FloatArray, out: FloatArray) -> None:
    """Orthonormal DST-I along axis 0: ``sqrt(2/(K+1)) sum_j x[j] sin(pi (j+1)(k+1)/(K+1))``."""
    out[:, :] = scipy.fft.dst(x, type=1, axis=0, norm="ortho")


def folded_matrices(kind: int, n: int) -> tuple[FloatArray, FloatArray]:
    """The two half-size matrices of the folded transform ``kind`` of ``n`` points.

    Hartley (:data:`HARTLEY_FOLDED`): with ``s_j = x_j + x_{n-j}`` and ``d_j = x_j - x_{n-j}``,
    ``C = cos`` part on ``s`` (rows ``k = 0..n//2``) and ``S = sin`` part on ``d`` (rows
    ``k = 1..(n-1)//2``); ``H_k = C_k + S_k``, ``H_{n-k} = C_k - S_k``.
    DST-I (:data:`DST1_FOLDED`): ``Q[n-1-j, k] = (-1)^k Q[j, k]``, so the even outputs come
    from ``s_j = x_j + x_{n-1-j}`` (and the middle point of an odd ``n``), the odd ones from
    ``d_j = x_j - x_{n-1-j}``.
    """
    if kind == HARTLEY_FOLDED:
        half, pairs = n // 2, (n - 1) // 2
        theta = 2.0 * np.pi / n
        k = np.arange(half + 1)[:, None]
        j = np.arange(half + 1)[None, :]
        cos_part = np.cos(theta * k * j) / math.sqrt(n)
        kk = np.arange(1, pairs + 1)[:, None]
        jj = np.arange(1, pairs + 1)[None, :]
        sin_part = np.sin(theta * kk * jj) / math.sqrt(n)
        return np.ascontiguousarray(cos_part), np.ascontiguousarray(sin_part)
    if kind == DST1_FOLDED:
        half = n // 2
        even = n - half
        j = np.arange(even)[None, :]  # j < half, and the middle point j = half if n is odd
        k = 2 * np.arange(even)[:, None]
        scale = math.sqrt(2.0 / (n + 1))
        even_part = scale * np.sin(np.pi * (j + 1) * (k + 1) / (n + 1))
        jo = np.arange(half)[None, :]
        ko = 2 * np.arange(half)[:, None] + 1
        odd_part = scale * np.sin(np.pi * (jo + 1) * (ko + 1) / (n + 1))
        return np.ascontiguousarray(even_part), np.ascontiguousarray(odd_part)
    raise ValueError(f"no folded form of transform code {kind!r}")


@functools.lru_cache(maxsize=64)
def folded_matrices_cached(kind: int, n: int) -> tuple[FloatArray, FloatArray]:
    """:func:`folded_matrices`, computed once per ``(kind, n)`` (read-only arrays)."""
    pair = folded_matrices(kind, n)
    for m in pair:
        m.setflags(write=False)
    return pair


@numba.njit(cache=True, nogil=True)
def folded_hartley_rows(cos_part: FloatArray, sin_part: FloatArray, x: FloatArray,
                        out: FloatArray) -> None:
    """The orthonormal Hartley transform of ``x`` (shape ``(K, n)``) from its folded halves."""
    K, n = x.shape
    half = K // 2
    pairs = (K - 1) // 2
    s = np.empty((half + 1, n))
    d = np.empty((pairs, n))
    s[0] = x[0]
    for j in range(1, pairs + 1):
        for i in range(n):
            s[j, i] = x[j, i] + x[K - j, i]
            d[j - 1, i] = x[j, i] - x[K - j, i]
    if K % 2 == 0 and K > 0:
        s[half] = x[half]
    c = np.dot(cos_part, s)
    out[0] = c[0]
    if pairs > 0:
        sn = np.dot(sin_part, d)
        for k in range(1, pairs + 1):
            for i in range(n):
                out[k, i] = c[k, i] + sn[k - 1, i]
                out[K - k, i] = c[k, i] - sn[k - 1, i]
    if K % 2 == 0 and K > 1:
        out[half] = c[half]


@numba.njit(cache=True, nogil=True)
def folded_dst1_rows(even_part: FloatArray, odd_part: FloatArray, x: FloatArray,
                     out: FloatArray) -> None:
    """The orthonormal DST-I of ``x`` (shape ``(K, n)``) from its folded halves."""
    K, n = x.shape
    half = K // 2
    even = K - half
    s = np.empty((even, n))
    d = np.empty((half, n))
    for j in range(half):
        for i in range(n):
            s[j, i] = x[j, i] + x[K - 1 - j, i]
            d[j, i] = x[j, i] - x[K - 1 - j, i]
    if K % 2 == 1:
        s[half] = x[half]
    ye = np.dot(even_part, s)
    for k in range(even):
        out[2 * k] = ye[k]
    if half > 0:
        yo = np.dot(odd_part, d)
        for k in range(half):
            out[2 * k + 1] = yo[k]


@numba.njit(cache=True, nogil=True)
def transform_rows(kind: int, first: FloatArray, second: FloatArray, x: FloatArray,
                   out: FloatArray) -> None:
    """Transform ``kind`` of ``x`` (shape ``(K, n)``) into ``out``.

    The folded kinds take ``first, second`` from :func:`folded_matrices`; the FFTs use
    neither. ``DENSE`` is not handled here: callers apply their own matrix product.
    """
    if kind == HARTLEY:
        hartley_rows(x, out)
    elif kind == DST1:
        dst1_rows(x, out)
    elif kind == HARTLEY_FOLDED:
        folded_hartley_rows(first, second, x, out)
    elif kind == DST1_FOLDED:
        folded_dst1_rows(first, second, x, out)
    else:
        raise ValueError("transform_rows: not an FFT or folded transform code")


#: Placeholder for a matrix argument a transform does not use.
NO_MATRIX: FloatArray = np.empty((0, 0))


def apply(kind: int, x: FloatArray, first: FloatArray = NO_MATRIX,
          second: FloatArray = NO_MATRIX) -> FloatArray:
    """Transform ``kind`` of ``x`` (shape ``(..., K, n)``) along axis -2 (not ``DENSE``)."""
    if kind not in (HARTLEY, DST1, HARTLEY_FOLDED, DST1_FOLDED):
        raise ValueError(f"unknown transform code {kind!r}")
    arr = np.asarray(x, dtype=np.float64)
    flat = np.ascontiguousarray(arr.reshape(-1, *arr.shape[-2:]))
    out = np.empty_like(flat)
    for s in range(flat.shape[0]):
        transform_rows(kind, first, second, flat[s], out[s])
    return out.reshape(arr.shape)
