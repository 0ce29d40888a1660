"""Compiled real orthonormal transforms along the flagellum axis: Hartley (ring), DST-I (chain).

Both are FFT-based (pocketfft inside numba, through ``rocket-fft``), so they cost
``O(N_c log N_c)`` per grid point against ``O(N_c^2)`` for a dense product, and they can be
called from inside a compiled time-stepping loop (:mod:`metachron.schemes.kernels`) as well as
from Python (:mod:`metachron.coupling`): both paths run the same machine code, so the fused
and the step-by-step schemes stay bit-identical.

Both transforms are orthonormal and their own inverse. This module is a leaf.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import rocket_fft  # noqa: F401  (registers numpy.fft and scipy.fft with numba)
import scipy.fft
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Codes of the mode transform used by the fused kernels.
DENSE = 0
HARTLEY = 1
DST1 = 2

#: Smallest arrays for which an FFT beats the dense product, by transform, when the FFT length
#: has only prime factors pocketfft has fast passes for. Measured per fused sbdf2 step on the
#: paper's grid: the Hartley FFT breaks even at N_c = 64 and is 1.3x faster at 100, 3x at 400;
#: the DST-I (an FFT of twice the length) breaks even at about 127 and is 1.7x faster at 199.
FFT_MIN_SMOOTH = {HARTLEY: 64, DST1: 128}
#: Smallest arrays for which an FFT of any length beats the dense product: a length with a
#: large prime factor goes through Bluestein's algorithm, ~5x slower (break-even at N_c = 509
#: for the Hartley FFT, between 400 and 600 for the DST-I).
FFT_MIN_ANY = {HARTLEY: 512, DST1: 600}
#: Largest prime factor of a "smooth" FFT length (pocketfft has passes for 2, 3, 4, 5, 7, 11).
SMOOTH_PRIME = 11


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
def hartley_rows(x: FloatArray, out: FloatArray) -> None:
    """``out[k] = sum_j x[j] cas(2 pi j k / K) / sqrt(K)`` for ``x, out`` of shape ``(K, n)``.

    From one real FFT: ``H_k = Re X_k - Im X_k``, and ``X_k = conj(X_{K-k})`` above ``K/2``.
    """
    K, n = x.shape
    X = np.fft.rfft(x, axis=0)
    scale = 1.0 / math.sqrt(K)
    half = X.shape[0]
    for k in range(half):
        for i in range(n):
            out[k, i] = (X[k, i].real - X[k, i].imag) * scale
    for k in range(half, K):
        m = K - k
        for i in range(n):
            out[k, i] = (X[m, i].real + X[m, i].imag) * scale


@numba.njit(cache=True, nogil=True)
def dst1_rows(x: FloatArray, out: FloatArray) -> None:
    """Orthonormal DST-I along axis 0: ``sqrt(2/(K+1)) sum_j x[j] sin(pi (j+1)(k+1)/(K+1))``."""
    out[:, :] = scipy.fft.dst(x, type=1, axis=0, norm="ortho")


@numba.njit(cache=True, nogil=True)
def transform_rows(kind: int, matrix: FloatArray, x: FloatArray, out: FloatArray) -> None:
    """Transform ``kind`` of ``x`` (shape ``(K, n)``) into ``out``; ``DENSE``: ``matrix @ x``."""
    if kind == HARTLEY:
        hartley_rows(x, out)
    elif kind == DST1:
        dst1_rows(x, out)
    else:
        np.dot(matrix, x, out)


def apply(kind: int, x: FloatArray) -> FloatArray:
    """Transform ``kind`` (:data:`HARTLEY` or :data:`DST1`) of ``x`` (shape ``(..., K, n)``)
    along axis -2."""
    if kind not in (HARTLEY, DST1):
        raise ValueError(f"unknown FFT transform code {kind!r}")
    arr = np.asarray(x, dtype=np.float64)
    flat = np.ascontiguousarray(arr.reshape(-1, *arr.shape[-2:]))
    out = np.empty_like(flat)
    fn = hartley_rows if kind == HARTLEY else dst1_rows
    for s in range(flat.shape[0]):
        fn(flat[s], out[s])
    return out.reshape(arr.shape)
