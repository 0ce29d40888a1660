"""Locking test, phase-model window frequencies and threshold bisection (metachron.locking).

Known answers: linear phases (the window frequencies are their slopes), one phase slip per
window (the spread is 2 pi / W), a step function (bisection brackets its edge), and the
Strogatz-Mirollo chain, whose threshold is exact realisation by realisation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from metachron.errors import ParameterError
from metachron.locking import bisect_threshold, locked, phase_model_frequencies, window_frequencies
from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.disorder import intrinsic_frequencies, locking_threshold
from metachron.seeding import derive_seed, initial_phases

W = 50.0


def test_window_frequencies_of_linear_phases_are_their_slopes() -> None:
    t = np.linspace(0.0, 123.4, 3001)  # the window start falls between two samples
    slopes = np.array([1.1, 1.25, 0.9])
    theta = t[:, None] * slopes + np.array([0.3, -2.0, 5.0])
    got = window_frequencies(t, theta, W)
    np.testing.assert_allclose(got, slopes, rtol=0, atol=1e-12)


def test_locked_array_passes_and_one_slip_per_window_fails() -> None:
    t = np.linspace(0.0, 200.0, 8001)
    omega = 5.0
    # locked: a common frequency, bounded (oscillating) phase differences
    wobble = 0.4 * np.sin(omega * t)[:, None] * np.array([0.0, 1.0, -1.0, 0.5])
    theta = omega * t[:, None] + wobble
    f = window_frequencies(t, theta, W)
    assert np.ptp(f) < 0.8 / W + 1e-12  # at most the wobble's 2 x 0.4 rad over the window
    assert locked(f, W)
    # flagellum 3 slips once per window against the others
    slipping = theta + np.array([0.0, 0.0, 0.0, 2.0 * math.pi / W]) * t[:, None]
    f = window_frequencies(t, slipping, W)
    assert np.ptp(f) == pytest.approx(2.0 * math.pi / W, abs=0.8 / W)
    assert not locked(f, W)
    # the default tolerance is pi / W, either side
    assert locked([1.0, 1.0 + 0.99 * math.pi / W], W)
    assert not locked([1.0, 1.0 + 1.01 * math.pi / W], W)
    assert locked([1.0, 1.5], W, tol=0.6)


def test_bad_windows_and_frequencies_are_refused() -> None:
    t = np.linspace(0.0, 10.0, 11)
    with pytest.raises(ParameterError, match="window"):
        window_frequencies(t, np.zeros((11, 2)), 10.5)
    with pytest.raises(ParameterError, match="theta"):
        window_frequencies(t, np.zeros((10, 2)), 5.0)
    with pytest.raises(ParameterError, match="frequencies"):
        locked([1.0, math.nan], 5.0)


def test_bisection_brackets_the_edge_of_a_step() -> None:
    edge = 0.1234
    seen: list[float] = []

    def is_locked(eps: float) -> bool:
        seen.append(eps)
        return eps >= edge

    b = bisect_threshold(is_locked, 0.01, 0.4, 6)
    assert len(seen) == 6
    assert seen[0] == pytest.approx(math.sqrt(0.01 * 0.4), rel=1e-15)
    assert b.low < edge <= b.high
    assert b.high / b.low == pytest.approx(40.0 ** (2.0 ** -6), rel=1e-12)
    assert b.censored == ""
    assert b.estimate == pytest.approx(math.sqrt(b.low * b.high), rel=1e-15)
    assert bisect_threshold(lambda e: True, 0.01, 0.4, 3).censored == "below"
    top = bisect_threshold(lambda e: False, 0.01, 0.4, 3)
    assert top.censored == "above"
    assert top.high == 0.4
    with pytest.raises(ParameterError, match="low, high"):
        bisect_threshold(is_locked, 0.4, 0.1, 3)
    with pytest.raises(ParameterError, match="steps"):
        bisect_threshold(is_locked, 0.1, 0.4, 0)


# Strogatz & Mirollo: with Gamma = -sin psi an open chain locks iff eps omega >= max_i
# |sum_{j <= i} (omega_j - mean)|. Three realisations of N_c = 6, s = 0.05.
N, OMEGA, SPREAD = 6, 1.1, 0.05
SINE = CouplingFunction.sinusoidal(1.0, 0.0)


def _frequencies(seed: int, eps: float) -> np.ndarray:
    detuning = intrinsic_frequencies(seed, N, OMEGA, SPREAD) - OMEGA
    return phase_model_frequencies(initial_phases(seed, N), SINE, eps=eps, omega=OMEGA,
                                   detuning=detuning, t_run=1500.0, window=500.0)


@pytest.mark.parametrize("k", [0, 1, 2])
def test_strogatz_mirollo_chain_locks_just_above_its_exact_threshold(k: int) -> None:
    seed = derive_seed(0, N, "open", k)
    exact = float(locking_threshold(intrinsic_frequencies(seed, N, OMEGA, SPREAD))) / OMEGA
    above = _frequencies(seed, 1.05 * exact)
    below = _frequencies(seed, 0.95 * exact)
    assert locked(above, 500.0)
    assert np.ptp(above) < 1e-5  # one frequency, up to the transient (a slip: 2 pi / 500)
    # the locked frequency of an odd Gamma is the mean intrinsic frequency
    mean = float(np.mean(intrinsic_frequencies(seed, N, OMEGA, SPREAD)))
    assert above.mean() == pytest.approx(mean, abs=1e-5)
    assert not locked(below, 500.0)


def test_bisection_on_the_phase_model_finds_the_exact_threshold() -> None:
    seed = derive_seed(0, N, "open", 0)
    exact = float(locking_threshold(intrinsic_frequencies(seed, N, OMEGA, SPREAD))) / OMEGA
    b = bisect_threshold(lambda e: locked(_frequencies(seed, e), 500.0), 0.005, 0.2, 6)
    assert b.censored == ""
    # the bracket (ratio 40 ** (1/64) = 1.059) holds the exact threshold, up to the
    # finite window, which passes slips slower than one per 500 time units (a 3 % bias at most)
    assert b.low / 1.03 < exact <= b.high
