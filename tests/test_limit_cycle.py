"""Limit cycle by Radau IIA shooting (metachron.phase.limit_cycle), Eq. 13."""

from __future__ import annotations

import math

import numpy as np
import pytest

from metachron.errors import NotConvergedError
from metachron.model import ArrayModel
from metachron.phase.limit_cycle import (
    FourierInterpolant,
    crossing_times,
    find_limit_cycle,
    integrate_orbit,
    radau_step,
    spectral_derivative,
)
from metachron.phase.reduction import approach_cycle, flagellum_system, isolated_flagellum
from metachron.phase.stuart_landau import (
    exact_cycle,
    exact_floquet_multiplier,
    exact_omega,
    stuart_landau_system,
)


def test_radau_step_is_fifth_order_on_a_linear_ode() -> None:
    """x' = -x: one step's error ~ dt^6 (local), so halving dt divides it by ~64."""
    from metachron.phase.limit_cycle import OscillatorSystem

    sys1 = OscillatorSystem(lambda x: -x, lambda x: -np.eye(1), np.ones(1))
    errs = [abs(radau_step(sys1, np.ones(1), dt).x_new[0] - math.exp(-dt)) for dt in (0.4, 0.2)]
    assert 40.0 < errs[0] / errs[1] < 90.0


def test_step_jacobian_matches_finite_differences() -> None:
    system = stuart_landau_system(2.0, 0.5)
    x = np.array([0.7, 0.4])
    st = radau_step(system, x, 0.05, sensitivities=True)
    assert st.phi is not None
    fd = np.empty((2, 2))
    for j in range(2):
        e = np.zeros(2)
        e[j] = 1e-6
        fd[:, j] = (
            radau_step(system, x + e, 0.05).x_new - radau_step(system, x - e, 0.05).x_new
        ) / 2e-6
    np.testing.assert_allclose(st.phi, fd, atol=1e-8)


def test_stuart_landau_cycle_matches_closed_form() -> None:
    """r = 1, omega = w0 - b, Floquet multipliers {1, exp(-2 T)}."""
    system = stuart_landau_system(2.0, 0.5)
    cycle = find_limit_cycle(system, np.array([1.2, 0.1]), 4.0, n_steps=128)
    assert cycle.omega == pytest.approx(exact_omega(2.0, 0.5), abs=1e-9)
    phase0 = math.atan2(cycle.states[0, 1], cycle.states[0, 0])
    np.testing.assert_allclose(cycle.states, exact_cycle(cycle.theta, phase0), atol=1e-9)
    mu = np.abs(cycle.floquet_multipliers())
    assert mu[0] == pytest.approx(1.0, abs=1e-10)
    assert mu[1] == pytest.approx(exact_floquet_multiplier(2.0, 0.5), rel=1e-6)


def test_period_converges_at_fifth_order() -> None:
    system = stuart_landau_system(2.0, 0.5)
    errors = [
        abs(find_limit_cycle(system, np.array([1.0, 0.0]), 4.0, n_steps=m).omega - 1.5)
        for m in (32, 64)
    ]
    assert errors[0] / errors[1] > 20.0  # 2^5 = 32 for order 5


def test_crossing_times_and_spectral_tools_are_exact_on_trigonometric_data() -> None:
    t = np.arange(2000) * (5 * 2.0 * math.pi / 1.3) / 2000  # 5 whole periods: zero mean
    ct = crossing_times(t, np.sin(1.3 * t - 0.2))
    expected = (0.2 + 2.0 * math.pi * np.arange(1, ct.size + 1) - 2.0 * math.pi) / 1.3
    np.testing.assert_allclose(ct, expected, atol=1e-7)
    theta = 2.0 * np.pi * np.arange(64) / 64
    f = np.stack([np.sin(3 * theta), np.cos(theta) ** 2], axis=1)
    df = np.stack([3 * np.cos(3 * theta), -2 * np.cos(theta) * np.sin(theta)], axis=1)
    np.testing.assert_allclose(spectral_derivative(f), df, atol=1e-12)
    interp = FourierInterpolant(f)
    x = np.array([0.1, 2.5, 6.0])
    np.testing.assert_allclose(
        interp(x), np.stack([np.sin(3 * x), np.cos(x) ** 2], axis=1), atol=1e-12
    )
    np.testing.assert_allclose(interp(x, 1)[:, 0], 3 * np.cos(3 * x), atol=1e-11)


@pytest.fixture(scope="module")
def flagellum() -> tuple:
    model = ArrayModel(isolated_flagellum())
    x, period, _ = approach_cycle(model)
    system = flagellum_system(model)
    return system, x, period, find_limit_cycle(system, x, period, n_steps=256)


def test_flagellum_cycle_beats_at_paper_frequency(flagellum: tuple) -> None:
    """The paper quotes omega = 1.1 for the isolated flagellum (Sec. III A)."""
    _, _, period, cycle = flagellum
    assert cycle.omega == pytest.approx(1.1, abs=0.05)
    assert cycle.period == pytest.approx(period, rel=2e-3)  # sbdf2 estimate, dt = 4e-3
    assert cycle.shooting_residual < 1e-11


def test_flagellum_cycle_is_closed_and_stable(flagellum: tuple) -> None:
    system, _, _, cycle = flagellum
    orbit = integrate_orbit(system, cycle.states[0], cycle.period, 512, sensitivities=False)
    closure = np.linalg.norm(orbit.states[-1] - cycle.states[0]) / np.linalg.norm(cycle.states[0])
    assert closure < 1e-8  # independent: twice as many steps
    mu = np.abs(cycle.floquet_multipliers())
    assert mu[0] == pytest.approx(1.0, abs=1e-9)
    assert mu[1] < 0.5  # every other mode decays: the cycle is stable


def test_flagellum_period_is_converged_in_the_step_count(flagellum: tuple) -> None:
    system, _, _, cycle = flagellum
    coarse = find_limit_cycle(system, cycle.states[0], cycle.period, n_steps=128)
    assert coarse.period == pytest.approx(cycle.period, rel=1e-8)


def test_shooting_refuses_the_trivial_state() -> None:
    model = ArrayModel(isolated_flagellum(6.0))
    with pytest.raises(NotConvergedError):
        find_limit_cycle(flagellum_system(model), np.zeros(model.grid.n), 5.0, n_steps=32)


def test_limit_cycle_module_keeps_every_name_of_its_split() -> None:
    """metachron.phase.limit_cycle is the face of system/radau/shooting/fourier: the old names
    import from it and are the very objects of the modules that own them."""
    from metachron.phase import fourier, limit_cycle, radau, shooting, system

    owners = {"OscillatorSystem": system, "RADAU_A": radau, "RADAU_C": radau, "Orbit": radau,
              "RadauStep": radau, "radau_step": radau, "integrate_orbit": radau,
              "integrate": radau, "LimitCycle": shooting, "find_limit_cycle": shooting,
              "crossing_times": shooting, "spectral_derivative": fourier,
              "FourierInterpolant": fourier}
    assert sorted(limit_cycle.__all__) == sorted(owners)
    for name, module in owners.items():
        assert getattr(limit_cycle, name) is getattr(module, name), name
