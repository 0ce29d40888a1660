"""The compiled convergence criterion equals the numpy code it replaced, to the bit.

The reference below is the former numpy implementation of ``period_average`` and of the band
widths in ``convergence`` (as of d2ed7a9), kept here verbatim in substance.
"""

from __future__ import annotations

import numpy as np
import pytest

from metachron.errors import ParameterError
from metachron.observables import convergence, period_average
from metachron.observables.states import AVERAGE_PASSES


def _moving_average_ref(data: np.ndarray, frames: int) -> np.ndarray:
    valid = np.isfinite(data)
    zero = np.zeros((1, *data.shape[1:]))
    total = np.cumsum(np.concatenate([zero, np.where(valid, data, 0.0)]), axis=0)
    count = np.cumsum(np.concatenate([zero, valid.astype(float)]), axis=0)
    window_sum = total[frames:] - total[:-frames]
    complete = (count[frames:] - count[:-frames]) == frames
    out = np.full_like(data, np.nan)
    lead = frames // 2
    out[lead : lead + window_sum.shape[0]] = np.where(complete, window_sum / frames, np.nan)
    return out


@np.errstate(over="ignore", invalid="ignore")
def period_average_ref(tau: np.ndarray, frames: int, passes: int = 1) -> np.ndarray:
    data = np.asarray(tau, dtype=float)
    if frames <= 1 or data.shape[0] < frames:
        return data.copy() if frames <= 1 else np.full_like(data, np.nan)
    for _ in range(passes):
        data = _moving_average_ref(data, frames)
    return data


def spread_ref(smooth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``spread_from`` and ``valid`` of the former ``convergence``."""
    suffix_max = np.fmax.accumulate(smooth[::-1], axis=0)[::-1]
    suffix_min = np.fmin.accumulate(smooth[::-1], axis=0)[::-1]
    with np.errstate(invalid="ignore"):
        spread_from = np.max(suffix_max - suffix_min, axis=1)
    return spread_from, np.isfinite(smooth).any(axis=1)


def _history(rng: np.random.Generator, n: int, m: int) -> np.ndarray:
    """Relaxing delays with a beat wobble, NaN rows, NaN gaps, an all-NaN column, inf."""
    t = np.arange(n)[:, None]
    tau = 0.05 * np.exp(-t / 40.0) * rng.standard_normal(m) + 0.003 * np.sin(0.37 * t + m)
    tau += 1e-9 * rng.standard_normal((n, m))
    tau[rng.random((n, m)) < 0.02] = np.nan
    tau[rng.integers(0, n, size=3)] = np.nan  # whole rows missing
    if m > 2:
        tau[:, 1] = np.nan  # an all-NaN column
        tau[rng.integers(0, n), 2] = np.inf
    gap = rng.integers(0, n)
    tau[gap : gap + rng.integers(1, 30)] = np.nan  # a stretch of missing rows
    return tau


def _bitwise_equal(a: np.ndarray, b: np.ndarray) -> None:
    assert a.shape == b.shape
    assert a.dtype == b.dtype
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))  # NaN positions
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(np.signbit(a), np.signbit(b))  # no -0.0 against 0.0


@pytest.mark.parametrize("frames", [1, 2, 3, 7, 58, 59])
@pytest.mark.parametrize("passes", [1, 2, 3])
def test_period_average_is_the_numpy_one_to_the_bit(frames: int, passes: int) -> None:
    rng = np.random.default_rng([frames, passes])
    for n, m in [(400, 9), (97, 1), (60, 3)]:
        tau = _history(rng, n, m)
        got = period_average(tau, frames, passes)
        _bitwise_equal(got, period_average_ref(tau, frames, passes))
        # a 1-D series and a 3-D one average along axis 0 in the same way
        _bitwise_equal(period_average(tau[:, 0], frames, passes),
                       period_average_ref(tau[:, 0], frames, passes))
        cube = tau[:, : m - m % 3].reshape(n, 3, -1) if m >= 3 else tau[:, :, None]
        _bitwise_equal(period_average(cube, frames, passes),
                       period_average_ref(cube, frames, passes))


def test_period_average_edge_cases() -> None:
    rng = np.random.default_rng(5)
    tau = _history(rng, 30, 4)
    # fewer rows than frames, exactly frames rows, one row, no column, signed zeros
    for data, frames in [(tau, 31), (tau, 30), (tau[:1], 1), (tau[:1], 2),
                         (np.zeros((12, 0)), 3), (np.array([[0.0, -0.0], [-0.0, 0.0]] * 5), 4),
                         (np.full((20, 3), np.nan), 5), (np.full((20, 3), 1e308), 3)]:
        for passes in (1, 2):
            _bitwise_equal(period_average(data, frames, passes),
                           period_average_ref(data, frames, passes))
    # a non-contiguous view, a read-only and a big-endian array, and no pass at all (the
    # input back, as before)
    view = tau[::-1, ::2]
    _bitwise_equal(period_average(view, 6, 2), period_average_ref(view, 6, 2))
    frozen = tau.copy()
    frozen.flags.writeable = False
    _bitwise_equal(period_average(frozen, 6, 2), period_average_ref(tau, 6, 2))
    _bitwise_equal(period_average(tau.astype(">f8"), 6, 2), period_average_ref(tau, 6, 2))
    assert period_average(tau, 5, passes=0) is tau


@pytest.mark.parametrize("frames", [1, 2, 5, 58])
def test_band_widths_are_the_numpy_ones_to_the_bit(frames: int,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    from metachron.observables import _convergence_kernel

    seen: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    kernel = _convergence_kernel.suffix_spread

    def spy(smooth: np.ndarray, spread: np.ndarray, valid: np.ndarray) -> None:
        kernel(smooth, spread, valid)
        seen.append((smooth.copy(), spread.copy(), valid.copy()))

    monkeypatch.setattr(_convergence_kernel, "suffix_spread", spy)
    rng = np.random.default_rng(frames)
    signed_zeros = rng.choice([0.0, -0.0, np.nan, 1e-3], size=(50, 6), p=[0.4, 0.4, 0.1, 0.1])
    signed_zeros[25:][signed_zeros[25:] == 1e-3] = -0.0  # suffixes of zeros only
    for tau in (_history(rng, 300, 7), _history(rng, 80, 1), signed_zeros,
                np.full((40, 2), np.nan), _history(rng, 1, 3)):
        t = np.arange(tau.shape[0]) * 0.1
        convergence(t, tau, window=2.0, tol=1e-3, average_frames=frames, average_passes=2)
        smooth, spread, valid = seen[-1]
        _bitwise_equal(smooth, period_average_ref(tau, frames, 2))
        want_spread, want_valid = spread_ref(smooth)
        _bitwise_equal(spread, want_spread)
        np.testing.assert_array_equal(valid, want_valid)
    assert len(seen) == 5


def _convergence_ref(t: np.ndarray, tau: np.ndarray, window: float, tol: float,
                     frames: int) -> tuple[bool, float | None, float]:
    smooth = period_average_ref(tau, frames, AVERAGE_PASSES).reshape(t.size, -1)
    spread_from, valid = spread_ref(smooth)
    last = t[valid][-1] if valid.any() else t[-1]
    in_window = valid & (t >= last - window)
    enough = valid.any() and t[valid][0] <= last - window
    spread = float(spread_from[np.argmax(in_window)]) if enough else float("nan")
    if not (enough and spread < tol):
        return False, None, spread
    return True, float(t[int(np.argmax(valid & (spread_from < tol)))]), spread


def test_convergence_and_steady_state_match_the_former_code() -> None:
    """Converging, not converging and gapped histories: the same verdict, the same numbers."""
    rng = np.random.default_rng(21)
    t = np.arange(900) * 0.02
    verdicts = []
    for _ in range(12):
        tau = 0.03 + 0.02 * np.exp(-t[:, None] / rng.uniform(1, 8)) * rng.standard_normal(5)
        tau += 0.002 * np.sin(2 * np.pi * t[:, None] / 1.16)
        tau[rng.integers(0, 900, size=2)] = np.nan
        for tol in (1e-4, 2.3e-3):
            got = convergence(t, tau, window=4.0, tol=tol, average_frames=58,
                              average_passes=AVERAGE_PASSES)
            want = _convergence_ref(t, tau, 4.0, tol, 58)
            assert (got.converged, got.t_converged) == want[:2]
            assert np.array_equal(got.spread, want[2], equal_nan=True)
            verdicts.append(got.converged)
    assert 0 < sum(verdicts) < len(verdicts)  # both outcomes were compared


def test_no_pair_is_refused() -> None:
    with pytest.raises(ParameterError, match="shape of tau"):
        convergence(np.arange(5.0), np.zeros((5, 0)), window=1.0, tol=1e-3)
