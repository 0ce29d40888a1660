"""Compiled loops of the convergence criterion (:mod:`metachron.observables.states`).

:func:`moving_averages` is the centred period average of
:func:`~metachron.observables.states.period_average`, :func:`suffix_spread` the band width
``max_j [max_{t' >= t} tau_bar_j(t') - min_{t' >= t} tau_bar_j(t')]`` of
:func:`~metachron.observables.states.convergence` for every ``t``, each one sweep over the
rows instead of a dozen numpy passes and temporaries.

Arithmetic: the numpy code they replace, operation for operation, so the results are the same
to the bit. The running sum of a column is the strictly sequential sum that ``np.cumsum``
along axis 0 computes (from ``0.0``, a missing sample adding ``0.0``), a window's sum is the
difference of two running sums ``S[i + frames] - S[i]`` and its mean that over ``frames``; a
window is complete where it holds no non-finite sample (the former count of its finite samples
equal to ``frames``, decided by the column's last gap). The suffix
maximum and minimum are ``np.fmax.accumulate`` and ``np.fmin.accumulate`` of the reversed
rows (NaN ignored, a tie taking the newer element, as numpy's does); their difference never
is ``-0.0`` (both take the same element of a zero-only suffix), so the row maximum, NaN
wherever one difference is (as ``np.max``), does not depend on the order it is taken in. No
``fastmath``: nothing is reassociated.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from metachron.types import FloatArray


@numba.njit(cache=True, nogil=True)
def _feed(first: int, row: FloatArray, frames: int, received: NDArray[np.int64],
          sums: FloatArray, last_gap: NDArray[np.int64], means: FloatArray,
          out: FloatArray) -> None:
    """Give pass ``first`` its next input row, and each pass after it the row it completes.

    Pass ``p`` keeps the running sums of its finite inputs, ``sums[p, k % (frames + 1)]``
    after ``k`` rows, and the last row in which each column was not finite,
    ``last_gap[p]``; its ``k``-th input completes the window of rows ``k - frames + 1 ..
    k``, whose mean (NaN if that holds a gap) is its output row ``frames // 2 + k - frames +
    1``: the next pass's input, or, from the last pass, a row of ``out``.
    """
    passes, ring, m = sums.shape
    p = first
    while True:
        k = received[p]
        received[p] = k + 1
        before, after, gap = sums[p, k % ring], sums[p, (k + 1) % ring], last_gap[p]
        for j in range(m):
            v = row[j]
            finite = v - v == 0.0
            after[j] = before[j] + (v if finite else 0.0)
            gap[j] = gap[j] if finite else k
        start = k + 1 - frames
        if start < 0:
            return
        first_sum = sums[p, start % ring]
        mean = out[frames // 2 + start] if p == passes - 1 else means[p]
        for j in range(m):
            mean[j] = (after[j] - first_sum[j]) / frames if gap[j] < start else np.nan
        if p == passes - 1:
            return
        row = means[p]
        p += 1


@numba.njit(cache=True, nogil=True)
def moving_averages(data: FloatArray, frames: int, passes: int, out: FloatArray) -> None:
    """``passes`` successive centred averages over ``frames`` rows of ``data``, into ``out``.

    ``data`` and ``out`` are ``(n_time, columns)`` with ``2 <= frames <= n_time`` and
    ``passes >= 1``; NaN where a window is incomplete or holds a non-finite sample. One sweep
    over the rows: each row goes through every pass as soon as its window is complete (the
    ``frames // 2`` NaN rows that lead each pass's output, and the ``frames - 1 - frames //
    2`` that end it, are fed to the next pass in their places).
    """
    n, m = data.shape
    lead, tail = frames // 2, frames - 1 - frames // 2
    sums = np.zeros((passes, frames + 1, m))
    last_gap = np.full((passes, m), -1, dtype=np.int64)
    received = np.zeros(passes, dtype=np.int64)
    means = np.empty((passes, m))
    missing = np.full(m, np.nan)
    out[:lead] = np.nan
    for p in range(1, passes):
        for _ in range(lead):
            _feed(p, missing, frames, received, sums, last_gap, means, out)
    for i in range(n):
        _feed(0, data[i], frames, received, sums, last_gap, means, out)
    for p in range(1, passes):
        for _ in range(tail):
            _feed(p, missing, frames, received, sums, last_gap, means, out)
    out[n - tail :] = np.nan


@numba.njit(cache=True, nogil=True)
def suffix_spread(smooth: FloatArray, spread: FloatArray, valid: NDArray[np.bool_]) -> None:
    """Band widths of every suffix of ``smooth`` and where it has a finite value, in place.

    ``spread[i]`` is ``max_j (max(smooth[i:, j]) - min(smooth[i:, j]))`` with NaN ignored
    within a column (NaN where a column has no value from row ``i`` on, or any difference is
    NaN); ``valid[i]`` whether row ``i`` holds a finite value. ``smooth`` is ``(n_time,
    columns)`` with at least one column.
    """
    n, m = smooth.shape
    if n == 0:
        return
    high = smooth[n - 1].copy()
    low = smooth[n - 1].copy()
    for i in range(n - 1, -1, -1):
        row = smooth[i]
        if i < n - 1:
            for j in range(m):
                v = row[j]
                h, lo = high[j], low[j]
                # np.fmax / np.fmin accumulated: a NaN sample loses, a tie takes the newer one
                high[j] = v if v == v and (h != h or not h > v) else h
                low[j] = v if v == v and (lo != lo or not lo < v) else lo
        width = -np.inf
        nan = False
        finite = False
        for j in range(m):
            d = high[j] - low[j]
            nan |= d != d  # np.max: a NaN difference makes the row's NaN
            width = d if d > width else width
            finite |= row[j] - row[j] == 0.0
        spread[i] = np.nan if nan else width
        valid[i] = finite

