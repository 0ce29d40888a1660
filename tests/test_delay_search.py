"""The compiled delay search of the online analysis against the numpy expressions it replaces."""

from __future__ import annotations

import numpy as np
import pytest

from metachron.ensemble.delay_search import (
    band_minima,
    inverse_vandermonde,
    refine_stencils,
    store_frame,
)
from metachron.observables.delays import refine_minimum


def _stretch(seed: int, n_time: int = 90, n_rows: int = 6, n_xi: int = 81):
    rng = np.random.default_rng(seed)
    scaled = rng.standard_normal((n_time, n_rows, n_xi))
    return scaled, np.einsum("trx,trx->tr", scaled, scaled)


def _objective(scaled: np.ndarray, norms: np.ndarray, r: int, p: int, f: int) -> float:
    """``I`` of Eq. (5) for output frame ``r``, pair ``p`` and shifted frame ``f``."""
    return float(norms[r, p + 1] - 2.0 * scaled[r, p + 1] @ scaled[f, p] + norms[f, p])


@pytest.mark.parametrize(("c", "span", "rival_depth"),
                         [(1, 5, 0.0), (2, 4, 0.0), (1, 21, 0.5), (1, 21, 0.05)])
def test_band_minima_is_the_brute_force_minimum(c: int, span: int, rival_depth: float) -> None:
    scaled, norms = _stretch(c)
    q, n_p = 3, scaled.shape[1] - 1
    rows = np.arange(30, 60, 3, dtype=np.intp)
    lo = np.array([-2, 0, -3, 1, -1], dtype=np.intp)[:n_p] - (span // 2 if span > 5 else 0)
    shifts = np.empty((rows.size, n_p), dtype=np.intp)
    stencil = np.empty((rows.size, n_p, 2 * q + 1))
    rival = np.zeros((rows.size, n_p), dtype=np.bool_)
    spans = np.full(n_p, span, dtype=np.intp)
    spans[0] += 2  # a range of its own per pair
    products = band_minima(scaled, norms, rows, np.arange(n_p, dtype=np.intp), lo, spans, c,
                           q, rival_depth, shifts, stencil, rival)
    found_rival = False
    evaluated = 0
    for t, r in enumerate(rows):
        for p in range(n_p):
            values = np.array([_objective(scaled, norms, r, p, r + c * s)
                               for s in range(lo[p] - q, lo[p] + spans[p] + q)])
            k = int(np.argmin(values[q : q + spans[p]])) + q
            assert shifts[t, p] == k - q + lo[p]
            np.testing.assert_allclose(stencil[t, p], values[k - q : k + q + 1], rtol=1e-13,
                                       atol=1e-12 * norms.max())
            # the searched shifts and the stencil's beyond them
            evaluated += len(set(range(q, q + spans[p])) | set(range(k - q, k + q + 1)))
            if rival_depth > 0:
                inner = values[q : q + spans[p]]
                padded = np.pad(inner, 1, constant_values=np.inf)
                local = (inner < padded[:-2]) & (inner <= padded[2:])
                local[k - q] = False
                second = np.where(local, inner, np.inf).min()
                want = (second - inner.min()) < rival_depth * (inner.max() - inner.min())
                assert rival[t, p] == want
                found_rival |= bool(want)
            else:
                assert not rival[t, p]
    assert products == evaluated
    if rival_depth > 0:  # random data: many local minima, rivals at 0.5, not all at 0.05
        assert found_rival
        assert rival_depth > 0.1 or not rival.all()


def test_refine_stencils_is_refine_minimum() -> None:
    rng = np.random.default_rng(3)
    q = 3
    nodes = np.arange(-q, q + 1)
    vertex = rng.uniform(-0.9, 0.9, 200)
    stencil = ((nodes - vertex[:, None]) ** 2 * rng.uniform(0.5, 2.0, (200, 1))
               + 0.05 * (nodes - vertex[:, None]) ** 4 + 0.01 * rng.standard_normal((200, 7)))
    stencil[0] = 1.0  # flat: no curvature, u = 0
    stencil[1] = -((nodes - 0.2) ** 2)  # a maximum: u stays at 0 until clipped steps
    got = np.empty(200)
    refine_stencils(stencil, inverse_vandermonde(q), got)
    want = refine_minimum(stencil, q)
    assert np.max(np.abs(got - want)) < 1e-13
    assert got[0] == 0.0
    pure = (nodes - 0.3125) ** 2  # a parabola: the start is its vertex, exactly
    refine_stencils(pure[None, :], inverse_vandermonde(q), got[:1])
    assert got[0] == pytest.approx(0.3125, abs=1e-15)


@pytest.mark.parametrize("ring", [False, True])
def test_store_frame(ring: bool) -> None:
    rng = np.random.default_rng(4)
    h = rng.standard_normal((7, 81))
    sqrt_w = np.sqrt(rng.uniform(0.1, 0.2, 81))
    frame = np.empty((8 if ring else 7, 81))
    norms = np.empty(frame.shape[0])
    index = np.array([0, 80, 3 * 81 + 40, 6 * 81 + 80], dtype=np.intp)
    signals = np.empty(index.size)
    store_frame(h, sqrt_w, frame, norms, signals, index)
    np.testing.assert_array_equal(frame[:7], h * sqrt_w)  # one product each: to the bit
    if ring:
        np.testing.assert_array_equal(frame[7], frame[0])
    np.testing.assert_allclose(norms, np.einsum("fx,fx->f", frame, frame), rtol=1e-14)
    np.testing.assert_array_equal(signals, h.reshape(-1)[index])


def test_band_minima_searches_only_the_pairs_given() -> None:
    scaled, norms = _stretch(5)
    rows = np.arange(30, 40, dtype=np.intp)
    n_p = scaled.shape[1] - 1
    lo, spans = np.full(n_p, -3, dtype=np.intp), np.full(n_p, 7, dtype=np.intp)
    shifts = np.full((rows.size, n_p), 99, dtype=np.intp)
    stencil = np.full((rows.size, n_p, 7), 7.0)
    rival = np.zeros((rows.size, n_p), dtype=np.bool_)
    products = band_minima(scaled, norms, rows, np.array([1, 3], dtype=np.intp), lo, spans, 1,
                           3, 0.0, shifts, stencil, rival)
    assert np.all(shifts[:, [0, 2, 4]] == 99)
    assert np.all(stencil[:, [0, 2, 4]] == 7.0)
    assert np.all(np.abs(shifts[:, [1, 3]]) <= 3)
    assert 2 * rows.size * 7 <= products <= 2 * rows.size * (7 + 3)


@pytest.mark.parametrize("c", [1, 2])
def test_band_minima_reads_a_ring_buffer_as_the_stretch(c: int) -> None:
    """Frame ``f`` in slot ``f % capacity``: the results of the unwrapped stretch, to the bit."""
    scaled, norms = _stretch(6 + c)
    q, n_p, capacity, start = 3, scaled.shape[1] - 1, scaled.shape[0], 1000 - 37
    rows = np.arange(30, 60, 2, dtype=np.intp)
    lo, spans = np.array([-9, -4, -2, 0, 3], dtype=np.intp), np.array([13, 5, 9, 5, 6],
                                                                        dtype=np.intp)
    ring, ring_norms = np.empty_like(scaled), np.empty_like(norms)
    slots = (start + np.arange(capacity)) % capacity  # stretch frame i is global start + i
    ring[slots], ring_norms[slots] = scaled, norms
    outputs = []
    for frames, frame_norms, at in ((scaled, norms, rows), (ring, ring_norms, rows + start)):
        out = (np.empty((rows.size, n_p), dtype=np.intp), np.empty((rows.size, n_p, 2 * q + 1)),
               np.zeros((rows.size, n_p), dtype=np.bool_))
        count = band_minima(frames, frame_norms, at, np.arange(n_p, dtype=np.intp), lo, spans,
                            c, q, 0.5, *out)
        outputs.append((count, *out))
    (count, shifts, stencil, rival), (ring_count, ring_shifts, ring_stencil, ring_rival) = outputs
    assert ring_count == count
    np.testing.assert_array_equal(ring_shifts, shifts)
    np.testing.assert_array_equal(ring_stencil, stencil)
    np.testing.assert_array_equal(ring_rival, rival)
    assert (start + rows[0] + c * (lo.min() - q)) // capacity < (start + rows[-1]) // capacity
