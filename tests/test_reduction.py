"""Gamma(psi) from the phase reduction (Sec. IV A): invariants, closed forms, file layout."""

from __future__ import annotations

import math

import numpy as np
import pytest

from metachron.errors import NotConvergedError
from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.reduction import (
    NoLimitCycleError,
    PhaseReduction,
    coupling_spectrum,
    interaction_matrix,
    phase_reduce,
    real_coefficients,
    reduce_system,
)
from metachron.phase.stuart_landau import stuart_landau_system


def test_cross_spectrum_is_the_circular_cross_correlation() -> None:
    """Gamma(psi) = mean_lambda <Z(lambda + psi), U(lambda)> for random periodic data."""
    rng = np.random.default_rng(0)
    m, dim = 32, 3
    z, u, w = rng.standard_normal((m, dim)), rng.standard_normal((m, dim)), rng.random(dim) + 0.5
    a, b = real_coefficients(coupling_spectrum(z, u, w), m)
    psi = 2.0 * np.pi * np.arange(m) / m
    series = (
        np.cos(np.outer(psi, np.arange(a.size))) @ a + np.sin(np.outer(psi, np.arange(a.size))) @ b
    )
    direct = np.array([np.mean(np.sum(np.roll(z, -p, axis=0) * u * w, axis=1)) for p in range(m)])
    np.testing.assert_allclose(series, direct, atol=1e-12)


def test_stuart_landau_gamma_is_cos_minus_b_sin() -> None:
    """With U0 = dX0/dtheta and Z = grad Theta: H = cos(tj - tk) - b sin(tj - tk), so
    Gamma = cos psi - b sin psi, A = sqrt(1 + b^2), alpha = atan2(-1, b)."""
    b = 0.7
    red = reduce_system(
        stuart_landau_system(2.0, b), np.array([1.1, 0.0]), 4.8, n_theta=64, order=4, n_steps=128
    )
    np.testing.assert_allclose(red.coupling.cos_coeffs, [0, 1, 0, 0, 0], atol=1e-7)
    np.testing.assert_allclose(red.coupling.sin_coeffs, [0, -b, 0, 0, 0], atol=1e-7)
    amplitude = red.A
    assert amplitude == pytest.approx(math.hypot(1.0, b), abs=1e-7)
    assert red.alpha == pytest.approx(math.atan2(-1.0, b), abs=1e-7)
    assert red.gamma0 == pytest.approx(1.0, abs=1e-12)
    assert red.omega == pytest.approx(2.0 - b, abs=1e-9)


@pytest.fixture(scope="module")
def red() -> PhaseReduction:
    return phase_reduce(n_theta=128, order=8)


def test_gamma_at_zero_is_one(red: PhaseReduction) -> None:
    """H(theta, theta) = 1 (Eq. 17) => Gamma(0) = 1 exactly."""
    assert red.gamma0 == pytest.approx(1.0, abs=1e-10)
    assert float(red.gamma(np.array(0.0))) == pytest.approx(1.0, abs=1e-10)
    weights = np.full(red.xi.size, 0.15)
    weights[-1] = 0.075  # trapezoid weights of FlagellumGrid(12, 0.15)
    H = interaction_matrix(red.u0_star, red.u0, weights)
    np.testing.assert_allclose(np.diag(H), 1.0, atol=1e-12)


def test_diagnostics_are_small(red: PhaseReduction) -> None:
    assert red.closure_error < 1e-9  # independent solve_ivp (Radau, rtol 1e-11)
    assert red.shooting_residual < 1e-11
    assert red.steady_state_residual < 1e-7
    assert red.normalization_deviation < 1e-9
    assert red.adjoint_residual < 1e-4
    mu = np.abs(red.floquet_multipliers)
    assert mu[0] == pytest.approx(1.0, abs=1e-9)
    assert np.all(mu[1:] < 0.5)


def test_gamma_has_only_odd_harmonics(red: PhaseReduction) -> None:
    """N(-h) = -N(h), so h0(theta + pi) = -h0(theta), U0 and U0* flip sign too: H is odd under a
    half-period shift of one argument and Gamma(psi + pi) = -Gamma(psi)."""
    a, b = np.asarray(red.coupling.cos_coeffs), np.asarray(red.coupling.sin_coeffs)
    assert np.max(np.abs(a[::2])) < 1e-10
    assert np.max(np.abs(b[::2])) < 1e-10
    half = red.theta.size // 2
    np.testing.assert_allclose(red.states[half:], -red.states[:half], atol=1e-8)


def test_gamma_is_nearly_sinusoidal_with_paper_like_phase(red: PhaseReduction) -> None:
    """Paper: Gamma ~ -A sin(psi + alpha), alpha ~ -0.3 pi (Kawamura & Tsubaki's plot)."""
    assert red.first_harmonic_share > 0.99
    assert red.alpha / math.pi == pytest.approx(-0.3, abs=0.05)
    assert red.A > 0.0


def test_dataset_round_trips_through_coupling_function(red: PhaseReduction) -> None:
    ds = red.to_dataset()
    gamma = CouplingFunction.from_dataset(ds)
    np.testing.assert_allclose(gamma.cos_coeffs, red.coupling.cos_coeffs, atol=0)
    assert ds["h0"].dims == ("theta", "xi")
    assert ds["U0_star"].shape == (128, 80)
    assert float(ds["Gamma"].sel(psi=0.0)) == pytest.approx(1.0, abs=1e-10)
    assert ds.attrs["length"] == 12.0
    assert "metachron_version" in ds.attrs


def test_dictionary_has_the_documented_keys(red: PhaseReduction) -> None:
    d = red.to_dict()
    for key in (
        "omega",
        "period",
        "A",
        "alpha",
        "alpha_over_pi",
        "gamma0",
        "gamma_fourier",
        "first_harmonic_share",
        "closure_error",
        "adjoint_residual",
        "normalization_deviation",
        "floquet_multipliers",
        "wall_seconds",
    ):
        assert key in d
    assert d["period"] == pytest.approx(2 * math.pi / d["omega"], rel=1e-14)
    assert d["gamma_fourier"]["order"] == 8
    assert len(d["gamma_fourier"]["cos"]) == 9


def test_short_flagellum_does_not_beat() -> None:
    """L = 6: h = 0 is linearly stable (docs/guide/model.md), so there is no cycle to reduce."""
    with pytest.raises(NoLimitCycleError, match="does not beat"):
        phase_reduce((6.0, 1.5, 0.15))
    assert issubclass(NoLimitCycleError, NotConvergedError)


def test_flagellum_system_is_the_models_rhs_and_jacobian() -> None:
    """The reduction's ODE is the simulation's: the same N(h) and dN/dh, bit for bit."""
    from metachron.model import ArrayModel
    from metachron.phase.reduction import flagellum_system, isolated_flagellum

    model = ArrayModel(isolated_flagellum())
    system = flagellum_system(model)
    h = model.initial_condition(np.zeros(1))[0] * 1e7  # curvature of order 1
    np.testing.assert_array_equal(system.rhs(h), model.single_rhs(h))
    np.testing.assert_array_equal(system.jacobian(h), model.jacobian(h))
    assert system.bandwidth == 2  # pentadiagonal: the banded Radau solve applies


def test_approach_cycle_runs_on_the_time_loop() -> None:
    """The transient is the simulation's sbdf2 from Eq. 4 (theta = 0), stopped once saturated:
    its state equals simulate()'s at the same step, bit for bit."""
    from metachron.model import ArrayModel
    from metachron.phase.reduction import approach_cycle, isolated_flagellum
    from metachron.simulate import simulate

    params = isolated_flagellum()
    h, period, t = approach_cycle(ArrayModel(params))
    assert period == pytest.approx(2 * math.pi / 1.117935, rel=2e-3)  # omega of phase-reduce
    assert 30.0 <= t <= 600.0
    start = ArrayModel(params).initial_condition(np.zeros(1))
    run = simulate(params, t, dt=4e-3, record_every=4e-3, initial_state=start)
    matches = [k for k in range(run.h.shape[0]) if np.array_equal(run.h[k, 0], h)]
    assert len(matches) == 1
