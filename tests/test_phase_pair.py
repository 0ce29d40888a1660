"""Phase reduction against direct simulation of two weakly coupled flagella (Eq. 1, N_c = 2).

Theory (Eq. 24 with one neighbour): d psi/dt = eps omega
[Gamma(psi) - Gamma(-psi)], psi = theta_2 - theta_1. The reduction is first order in eps: the
simulated rate differs by O(eps^2), i.e. the *relative* error is c eps with an O(1) constant c
(not known a priori; it comes from the O(eps) deformation of the waveform, which relaxes only
with the second Floquet multiplier ~0.05 per period, and from (I - eps A)^{-1} = I + eps A +
O(eps^2)). The tests therefore check (i) that the error scales linearly in eps, (ii) that its
Richardson extrapolation to eps -> 0 vanishes (a 1 % error in Gamma would leave ~1 %), and
(iii) the stability of in-phase and instability of anti-phase synchrony (Sec. IV B).
"""

from __future__ import annotations

import numpy as np
import pytest

from metachron.phase.reduction import PhaseReduction, phase_reduce
from metachron.phase.validation import PairDrift, default_psi0, pair_drift


@pytest.fixture(scope="module")
def red() -> PhaseReduction:
    return phase_reduce(n_theta=128, check_closure=False)


@pytest.fixture(scope="module")
def first_period(red: PhaseReduction) -> dict[float, PairDrift]:
    """One period from psi_0 itself (no skip), so every eps samples the same psi."""
    return {
        eps: pair_drift(red, eps, default_psi0(12), n_periods=1, skip=0) for eps in (0.005, 0.01)
    }


def test_uncoupled_pair_keeps_its_phase_difference(red: PhaseReduction) -> None:
    """Only the sbdf2 start-up step (first order) and time error remain: ~1e-7 per unit time,
    below 1e-4 of the coupled drift at eps = 0.005."""
    d = pair_drift(red, 0.0, default_psi0(6), n_periods=1, skip=0)
    assert np.max(np.abs(d.measured)) < 1e-6


def test_simulated_drift_agrees_to_first_order(first_period: dict[float, PairDrift]) -> None:
    e1, e2 = first_period[0.005].relative_error, first_period[0.01].relative_error
    assert e2 < 5.0 * 0.01  # O(eps) relative error with an O(1) constant
    assert 1.7 < e2 / e1 < 2.3  # linear in eps: the remainder is O(eps^2) in the rate


def test_richardson_extrapolated_error_vanishes(
    red: PhaseReduction, first_period: dict[float, PairDrift]
) -> None:
    d1, d2 = first_period[0.005], first_period[0.01]
    err1 = (d1.measured - d1.predicted)[:, 0] / 0.005
    err2 = (d2.measured - d2.predicted)[:, 0] / 0.01
    scale = np.max(np.abs(red.pair_rate(default_psi0(12), 1.0)))
    assert np.max(np.abs(2.0 * err1 - err2)) / scale < 3e-3


def test_only_in_phase_synchrony_is_stable(first_period: dict[float, PairDrift]) -> None:
    d = first_period[0.01]
    psi0 = default_psi0(12)  # +-pi/12 near 0 and +-11 pi/12 near +-pi
    rate = d.measured[:, 0]
    near_zero = np.abs(psi0) < 0.3
    near_pi = np.abs(psi0) > np.pi - 0.3
    assert np.all(np.sign(rate[near_zero]) == -np.sign(psi0[near_zero]))  # attracted to 0
    away_from_pi = np.sign(np.mod(psi0[near_pi], 2 * np.pi) - np.pi)  # side of psi = pi
    assert np.all(np.sign(rate[near_pi]) == away_from_pi)  # repelled from anti-phase
    assert np.all(rate[psi0 < 0] > 0)
    assert np.all(rate[psi0 > 0] < 0)


@pytest.mark.slow
def test_error_is_linear_in_eps_over_the_sweep(red: PhaseReduction) -> None:
    errs = {
        eps: pair_drift(red, eps, default_psi0(12), n_periods=3, skip=1).relative_error
        for eps in (0.01, 0.02, 0.05)
    }
    ratios = np.array([errs[e] / e for e in errs])
    assert np.all(ratios < 7.0)
    assert ratios.max() / ratios.min() < 1.3
