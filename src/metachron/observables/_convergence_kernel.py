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
def _feed(first: int, frames: int, received: NDArray[np.int64], sums: FloatArray,
          last_gap: NDArray[np.int64], rows: FloatArray, out: FloatArray) -> None:
    """Give pass ``first`` its next input, ``rows[first]``, and each later pass what that completes.

    Pass ``p`` keeps the running sums of its finite inputs, ``sums[p, k % (frames + 1)]``
    after ``k`` of them, and the last input in which each column was not finite,
    ``last_gap[p]``. Its ``k``-th input completes the window of inputs ``k - frames + 1 ..
    k``, whose mean (NaN if the window holds a gap) is its output ``frames // 2 + k - frames
    + 1``: the next pass's input ``rows[p + 1]``, or, from the last pass, that row of ``out``.
    """
    passes, ring, m = sums.shape
    lead = frames // 2
    for p in range(first, passes):
        k = received[p]
        received[p] = k + 1
        old, new = k % ring, (k + 1) % ring
        for j in range(m):
            v = rows[p, j]
            finite = v - v == 0.0
            sums[p, new, j] = sums[p, old, j] + (v if finite else 0.0)
            if not finite:
                last_gap[p, j] = k
        start = k + 1 - frames
        if start < 0:
            return
        f = start % ring
        if p == passes - 1:
            r = lead + start
            for j in range(m):
                out[r, j] = ((sums[p, new, j] - sums[p, f, j]) / frames
                             if last_gap[p, j] < start else np.nan)
        else:
            for j in range(m):
                rows[p + 1, j] = ((sums[p, new, j] - sums[p, f, j]) / frames
                                  if last_gap[p, j] < start else np.nan)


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
    rows = np.empty((passes, m))
    out[:lead] = np.nan
    for p in range(1, passes):
        for _ in range(lead):
            rows[p] = np.nan
            _feed(p, frames, received, sums, last_gap, rows, out)
    for i in range(n):
        for j in range(m):
            rows[0, j] = data[i, j]
        _feed(0, frames, received, sums, last_gap, rows, out)
    for p in range(1, passes):
        for _ in range(tail):
            rows[p] = np.nan
            _feed(p, frames, received, sums, last_gap, rows, out)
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

