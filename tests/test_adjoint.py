"""Adjoint zero mode U0* (Appendix A, Eq. 17) on Stuart-Landau and the flagellum."""

from __future__ import annotations

import math

import numpy as np
import pytest

from metachron.model import ArrayModel
from metachron.phase.adjoint import adjoint_zero_mode, propagate_adjoint_backward
from metachron.phase.limit_cycle import find_limit_cycle
from metachron.phase.reduction import approach_cycle, flagellum_system, isolated_flagellum
from metachron.phase.stuart_landau import exact_sensitivity, stuart_landau_system


@pytest.mark.parametrize("weights", [(1.0, 1.0), (0.5, 2.0)])
@pytest.mark.parametrize("b", [0.5, -1.2])
def test_stuart_landau_phase_sensitivity_matches_closed_form(weights: tuple, b: float) -> None:
    """Z = (-sin - b cos, cos - b sin) (Nakao 2016), W^{-1} Z in a weighted inner product."""
    system = stuart_landau_system(2.0, b, weights)
    cycle = find_limit_cycle(system, np.array([1.1, 0.2]), 2 * math.pi / (2.0 - b), n_steps=128)
    adj = adjoint_zero_mode(system, cycle)
    phase0 = math.atan2(cycle.states[0, 1], cycle.states[0, 0])
    exact = exact_sensitivity(cycle.theta, b, phase0, weights)
    np.testing.assert_allclose(adj.u0_star, exact, atol=1e-6)
    assert adj.residual < 1e-6
    assert adj.normalization_deviation < 1e-9


@pytest.fixture(scope="module")
def flagellum() -> tuple:
    model = ArrayModel(isolated_flagellum())
    x, period, _ = approach_cycle(model)
    system = flagellum_system(model)
    cycle = find_limit_cycle(system, x, period, n_steps=256)
    return system, cycle, adjoint_zero_mode(system, cycle)


def test_flagellum_normalization_is_constant_along_the_cycle(flagellum: tuple) -> None:
    system, _, adj = flagellum
    assert adj.normalization_deviation < 1e-9
    np.testing.assert_allclose(system.inner(adj.u0_star, adj.u0), 1.0, atol=1e-13)


def test_flagellum_adjoint_solves_the_adjoint_equation(flagellum: tuple) -> None:
    """omega dU0*/dtheta + J* U0* = 0 (Appendix A), relative residual."""
    _, _, adj = flagellum
    assert adj.residual < 1e-4
    assert adj.periodicity_error < 1e-9
    assert adj.multiplier_error < 1e-9


def test_backward_integration_from_any_start_converges_to_u0_star(flagellum: tuple) -> None:
    """Other adjoint Floquet modes decay backward (|mu_2| ~ 0.05 per cycle, with some
    non-normal transient growth): 12 backward sweeps reach round-off."""
    system, cycle, adj = flagellum
    rng = np.random.default_rng(3)
    v = propagate_adjoint_backward(cycle.step_jacobians, rng.standard_normal(system.dim), 12)
    z = v[:-1] / system.weights
    z = z / system.inner(z, adj.u0)[:, None]
    np.testing.assert_allclose(z, adj.u0_star, atol=1e-9 * np.max(np.abs(adj.u0_star)))
