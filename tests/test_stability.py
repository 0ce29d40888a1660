"""Tests of the linear stability of twisted states (Eq. 32)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.phase_model import phase_rates, twisted_state
from metachron.phase.stability import (
    growth_rate,
    growth_rate_sinusoidal,
    pair_fixed_points,
    phase_model_jacobian,
    stable_counts,
    twisted_state_stability,
    winding_numbers,
)

EPS, OMEGA = 0.4, 1.1
ALPHA = -0.3 * math.pi
SIN = CouplingFunction.sinusoidal(1.0, ALPHA)
GENERAL = CouplingFunction((0.3, -0.5, 0.12, 0.03), (0.0, -0.7, 0.2, -0.05))


@pytest.mark.parametrize(("A", "alpha"), [(1.0, ALPHA), (0.37, -0.1), (2.0, 0.4), (1.0, 2.5)])
def test_general_growth_rate_equals_paper_closed_form(A: float, alpha: float) -> None:
    g = CouplingFunction.sinusoidal(A, alpha)
    n = 17
    psi0 = (2 * np.pi * np.arange(-8, 9) / n)[:, None]
    k = np.arange(n)[None, :]
    np.testing.assert_allclose(growth_rate(g, psi0, 2 * np.pi * k / n, EPS, OMEGA),
                               growth_rate_sinusoidal(A, alpha, psi0, k, n, EPS, OMEGA),
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize("gamma", [SIN, GENERAL])
@pytest.mark.parametrize(("n", "q"), [(7, 1), (12, 3), (16, -5), (9, 0)])
def test_jacobian_eigenvalues_equal_formula(gamma: CouplingFunction, n: int, q: int) -> None:
    theta = twisted_state(n, q)
    jac = phase_model_jacobian(theta, gamma, EPS, OMEGA)
    # the analytic Jacobian agrees with finite differences of the phase model
    h = 1e-6
    fd = np.stack([(phase_rates(theta + h * e, gamma, EPS, OMEGA, "periodic")
                    - phase_rates(theta - h * e, gamma, EPS, OMEGA, "periodic")) / (2 * h)
                   for e in np.eye(n)], axis=1)
    np.testing.assert_allclose(jac, fd, atol=1e-8)
    eig = np.linalg.eigvals(jac)
    formula = growth_rate(gamma, 2 * np.pi * q / n, 2 * np.pi * np.arange(n) / n, EPS, OMEGA)
    cost = np.abs(eig[:, None] - formula[None, :])
    rows, cols = linear_sum_assignment(cost)
    assert float(cost[rows, cols].max()) < 1e-12


@pytest.mark.parametrize("n", range(5, 41))
def test_stable_set_is_quarter_band(n: int) -> None:
    res = twisted_state_stability(SIN, n, EPS, OMEGA)
    expected = [m for m in winding_numbers(n) if 4 * abs(m) < n]
    assert res.stable == expected
    assert res.marginal == ([-n // 4, n // 4] if n % 4 == 0 else [])
    # every winding number is classified exactly once
    assert sorted(res.stable + res.marginal + res.unstable) == list(winding_numbers(n))
    assert res.has_stable_state


def test_winding_numbers_range() -> None:
    assert list(winding_numbers(6)) == [-2, -1, 0, 1, 2, 3]
    assert list(winding_numbers(5)) == [-2, -1, 0, 1, 2]


def test_stable_counts() -> None:
    ns = np.arange(2, 30)
    stable, marginal = stable_counts(SIN, ns, EPS, OMEGA)
    # -N/4 < n < N/4: 2 * ceil(N/4) - 1 integers
    np.testing.assert_array_equal(stable, 2 * np.ceil(ns / 4).astype(int) - 1)
    np.testing.assert_array_equal(marginal, np.where(ns % 4 == 0, 2, 0))


@pytest.mark.parametrize("alpha", [0.7 * math.pi, -0.8 * math.pi])
def test_cos_alpha_negative_flips_the_stable_band(alpha: float) -> None:
    # Re Lambda ~ -cos(alpha) cos(psi0): with cos(alpha) < 0 the in-phase state is unstable
    # and exactly the states with |n| > N/4 are stable
    res = twisted_state_stability(CouplingFunction.sinusoidal(1.0, alpha), 12, EPS, OMEGA)
    assert res.stable == [-5, -4, 4, 5, 6]
    assert res.marginal == [-3, 3]


def test_no_stable_state_flag() -> None:
    # only the odd part of Gamma matters (Re Lambda ~ Gamma'(psi0) + Gamma'(-psi0)):
    # an even Gamma leaves every twisted state marginal
    even = CouplingFunction((0.5, 0.2, -0.1), (0.0, 0.0, 0.0))
    res = twisted_state_stability(even, 8, EPS, OMEGA)
    assert not res.has_stable_state
    assert res.marginal == list(winding_numbers(8))
    cos_zero = twisted_state_stability(CouplingFunction.sinusoidal(1.0, -0.5 * math.pi), 9)
    assert cos_zero.stable == []
    assert cos_zero.marginal == list(winding_numbers(9))
    # Gamma = 0.3 sin(2 psi) on a ring of 2: Re Lambda = 4 eps omega 0.3 (1 - cos q) > 0
    second = CouplingFunction((0.0, 0.0, 0.0), (0.0, 0.0, 0.3))
    res2 = twisted_state_stability(second, 2, EPS, OMEGA)
    assert res2.unstable == [0, 1]
    assert not res2.has_stable_state


def test_some_state_stable_or_all_marginal_when_n_exceeds_order() -> None:
    # sum_n [Gamma'(psi_n) + Gamma'(-psi_n)] = 0 over psi_n = 2 pi n / N when N > M
    rng = np.random.default_rng(8)
    for _ in range(50):
        m = int(rng.integers(1, 5))
        g = CouplingFunction(tuple(rng.normal(size=m + 1)), tuple(rng.normal(size=m + 1)))
        n = int(rng.integers(m + 1, 30))
        res = twisted_state_stability(g, n, EPS, OMEGA)
        assert res.has_stable_state
        assert res.unstable


def test_pair_only_in_phase_stable() -> None:
    for alpha in np.linspace(-0.49 * math.pi, -0.01 * math.pi, 9):
        g = CouplingFunction.sinusoidal(1.0, float(alpha))
        points = pair_fixed_points(g, EPS, OMEGA)
        assert [p[0] for p in points] == [0.0, math.pi]
        assert [p[2] for p in points] == ["stable", "unstable"]
        assert points[0][1] == pytest.approx(-2 * EPS * OMEGA * math.cos(alpha), rel=1e-12)


def test_to_dict_is_compact_and_consistent() -> None:
    d = twisted_state_stability(SIN, 8, EPS, OMEGA).to_dict()
    assert d["stable_winding_numbers"] == [-1, 0, 1]
    assert d["marginal_winding_numbers"] == [-2, 2]
    assert d["n_stable"] == 3
    entry = next(e for e in d["growth_rates"] if e["n"] == 1)
    assert len(entry["real"]) == 7
    assert entry["max_real"] == pytest.approx(
        -2 * EPS * OMEGA * math.cos(ALPHA) * math.cos(math.pi / 4) * (1 - math.cos(math.pi / 4)),
        rel=1e-12)
