"""Beat frequency omega from the Fourier transform, with sub-bin refinement."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from _synthetic_runs import make_run
from metachron.errors import MetachronError, ParameterError
from metachron.observables import beat_frequency, coarse_frequency, frequency


@pytest.mark.parametrize("omega", [1.1, 4.8, 5.4])
@pytest.mark.parametrize("dt", [0.01, 0.05])
@pytest.mark.parametrize("periods", [3.0, 4.3])
def test_pure_sinusoid(omega: float, dt: float, periods: float) -> None:
    # a few periods only: the FFT bin is omega / periods wide; demanded 1e-6 relative
    t = np.arange(0.0, periods * 2 * np.pi / omega, dt)
    x = 0.7 * np.sin(omega * t + 0.9) + 0.2
    assert beat_frequency(x, dt) == pytest.approx(omega, rel=1e-6)


def test_periodic_signal_with_harmonics_several_signals() -> None:
    omega, dt = 5.4, 0.03
    t = np.arange(0.0, 5 * 2 * np.pi / omega, dt)
    x = np.stack(
        [np.sin(omega * t) + 0.4 * np.cos(2 * omega * t + 1.0),
         np.cos(omega * t + 2.0) - 0.2 * np.sin(3 * omega * t)],
        axis=1,
    )
    assert beat_frequency(x, dt) == pytest.approx(omega, rel=1e-6)


def test_waveforms_of_a_metachronal_run() -> None:
    # h_j(xi, t) = f(xi, t + j tau0): every flagellum beats at omega = 5.4 (three harmonics)
    ds = make_run(0.05 * np.arange(10), t_end=6.0, record_every=0.04)
    assert beat_frequency(ds["h"].values, 0.04) == pytest.approx(5.4, rel=1e-6)


def test_coarse_frequency_within_a_padded_bin() -> None:
    dt, n = 0.05, 400
    t = dt * np.arange(n)
    bin_width = 2 * np.pi / (8 * n * dt)
    assert abs(coarse_frequency(np.sin(1.234 * t), dt) - 1.234) <= bin_width


def test_constant_signal_has_no_peak() -> None:
    with pytest.raises(MetachronError, match="no spectral peak"):
        beat_frequency(np.ones(200), 0.05)


def _drifting_signals(seed: int) -> tuple[np.ndarray, float]:
    """32 signals of three harmonics of omega, growing in time and with noise: not periodic."""
    rng = np.random.default_rng(seed)
    omega, dt = 5.4 + 0.1 * rng.standard_normal(), 0.02
    t = dt * np.arange(300)[:, None]
    phase, amp = rng.uniform(0, 6.3, 32), rng.uniform(0.2, 1.0, (3, 32))
    x = sum(amp[k] * 0.5**k * np.cos((k + 1) * (omega * t + phase)) for k in range(3))
    return x * (1 + 0.01 * t) + 1e-3 * rng.standard_normal(x.shape), omega


@pytest.mark.parametrize("seed", range(6))
def test_warm_start_finds_the_least_squares_optimum(seed: int) -> None:
    """From a start 1e-4 away, the secant steps reach the objective's stationary point.

    The reference is a root of the exact slope bracketed to 1e-15 (``brentq``); the bounded
    Brent search stops once its bracket is below sqrt(eps) relative, so it is within 1e-8 of
    that root, and its objective is not below the warm result's (to round-off).
    """
    x, omega = _drifting_signals(seed)
    brent = beat_frequency(x, 0.02)
    warm = beat_frequency(x, 0.02, start=brent * (1 + 1e-4))
    xc = x - x.mean(axis=0)
    t = 0.02 * (np.arange(300) - 149.5)
    root = brentq(frequency._slope, brent * (1 - 1e-6), brent * (1 + 1e-6), args=(t, xc, 3),
                  xtol=1e-15, rtol=1e-15)
    assert warm == pytest.approx(root, rel=1e-12, abs=0)
    assert warm == pytest.approx(brent, rel=1e-8, abs=0)
    assert warm == pytest.approx(omega, rel=1e-2)
    unexplained = frequency._unexplained
    # the objective is flat there: equal to its round-off (1e-14 of the signals' energy)
    assert unexplained(warm, t, xc, 3) <= unexplained(brent, t, xc, 3) + 1e-14 * np.sum(xc**2)


def test_warm_start_on_a_periodic_signal_is_exact() -> None:
    omega, dt = 5.4, 0.03
    t = np.arange(0.0, 5 * 2 * np.pi / omega, dt)
    x = np.stack([np.sin(omega * t) + 0.4 * np.cos(2 * omega * t + 1.0),
                  np.cos(omega * t + 2.0) - 0.2 * np.sin(3 * omega * t)], axis=1)
    assert beat_frequency(x, dt, start=5.41) == pytest.approx(omega, rel=1e-13)


def test_warm_start_outside_the_peak_bin_is_the_brent_search() -> None:
    x, _ = _drifting_signals(0)
    brent = beat_frequency(x, 0.02)
    assert beat_frequency(x, 0.02, start=2.0 * brent) == brent
    assert beat_frequency(x, 0.02, start=None) == brent


@pytest.mark.parametrize("start", [0.0, -5.4, float("nan"), float("inf")])
def test_warm_start_must_be_a_positive_finite_frequency(start: float) -> None:
    x, _ = _drifting_signals(0)
    with pytest.raises(ParameterError, match="start"):
        beat_frequency(x, 0.02, start=start)
