"""Tests of the phase model Eq. 24 and its ensembles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from metachron.errors import ParameterError
from metachron.phase.continuum import collective_frequency
from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.phase_model import (
    classify_chain,
    integrate_phase_model,
    phase_rates,
    psi_from_theta,
    psi_rates,
    run_phase_model_ensemble,
    twisted_state,
    winding_number,
    wrap_phase,
)
from metachron.seeding import derive_seed, initial_phases

EPS, OMEGA = 0.4, 1.1
SIN = CouplingFunction.sinusoidal(1.0, -0.3 * math.pi)
GENERAL = CouplingFunction((0.3, -0.5, 0.12), (0.0, -0.7, 0.2))


@pytest.mark.parametrize("gamma", [SIN, GENERAL])
@pytest.mark.parametrize(("n", "q"), [(5, 1), (12, -3), (40, 7), (9, 4)])
def test_twisted_states_are_fixed_points(gamma: CouplingFunction, n: int, q: int) -> None:
    theta = twisted_state(n, q)
    rates = phase_rates(theta, gamma, EPS, OMEGA, "periodic")
    # every oscillator rotates at the same Omega - omega: psi_dot = 0
    np.testing.assert_allclose(np.diff(rates), 0.0, atol=1e-12)
    psi0 = 2 * math.pi * q / n
    np.testing.assert_allclose(rates, collective_frequency(gamma, psi0, EPS, OMEGA) - OMEGA,
                               atol=1e-12)
    np.testing.assert_allclose(psi_rates(np.full(n, psi0), gamma, EPS, OMEGA, "periodic"),
                               0.0, atol=1e-12)


def test_psi_rates_equal_difference_of_theta_rates() -> None:
    rng = np.random.default_rng(3)
    for bc in ("periodic", "open"):
        theta = rng.uniform(0, 2 * np.pi, size=(4, 11))
        th_dot = phase_rates(theta, GENERAL, EPS, OMEGA, bc)
        expected = np.roll(th_dot, -1, axis=-1) - th_dot if bc == "periodic" \
            else np.diff(th_dot, axis=-1)
        psi = psi_from_theta(theta, bc)
        np.testing.assert_allclose(psi_rates(psi, GENERAL, EPS, OMEGA, bc), expected,
                                   atol=1e-12)


def test_open_pair_obeys_two_oscillator_equation() -> None:
    # d psi/dt = eps omega [Gamma(psi) - Gamma(-psi)] (Eq. 24 for two oscillators)
    psi = np.linspace(-3, 3, 13)
    theta = np.stack([np.zeros_like(psi), psi], axis=1)
    rates = phase_rates(theta, GENERAL, EPS, OMEGA, "open")
    np.testing.assert_allclose(rates[:, 1] - rates[:, 0],
                               EPS * OMEGA * (GENERAL(psi) - GENERAL(-psi)), atol=1e-14)


def test_open_pair_ends_in_phase_for_sinusoidal_gamma() -> None:
    ds = run_phase_model_ensemble(2, 16, SIN, bc="open", seed=5, t_max=400.0, tol=1e-9)
    assert bool(ds["converged"].all())
    np.testing.assert_allclose(ds["psi"].values, 0.0, atol=1e-8)
    assert set(ds["state"].values) == {"in-phase"}


def test_measured_frequency_equals_collective_frequency() -> None:
    n, q = 20, 3
    rng = np.random.default_rng(0)
    theta0 = twisted_state(n, q) + 0.05 * rng.standard_normal(n)
    relaxed = integrate_phase_model(theta0, SIN, eps=EPS, omega=OMEGA, t_max=400.0, tol=0.0)
    t_extra = 50.0
    later = integrate_phase_model(relaxed.phi, SIN, eps=EPS, omega=OMEGA, t_max=t_extra,
                                  tol=0.0)
    measured = OMEGA + float(np.mean(later.phi - relaxed.phi)) / later.t[0]
    expected = OMEGA - 2 * EPS * OMEGA * math.sin(-0.3 * math.pi) * math.cos(2 * math.pi * q / n)
    assert later.t[0] == pytest.approx(t_extra, rel=1e-12)
    assert measured == pytest.approx(expected, abs=1e-9)
    assert int(winding_number(psi_from_theta(later.phi, "periodic"))[0]) == q


def test_ensemble_reproducible_and_batch_independent() -> None:
    kw = {"bc": "periodic", "seed": 11, "t_max": 3000.0}
    full = run_phase_model_ensemble(12, 6, SIN, **kw)
    again = run_phase_model_ensemble(12, 6, SIN, **kw)
    part_a = run_phase_model_ensemble(12, 0, SIN, samples=[0, 1, 2], **kw)
    part_b = run_phase_model_ensemble(12, 0, SIN, samples=[5, 3, 4], **kw)
    np.testing.assert_array_equal(full["psi"].values, again["psi"].values)
    for part in (part_a, part_b):
        sub = full.sel(sample=part["sample"].values)
        np.testing.assert_array_equal(part["psi"].values, sub["psi"].values)
        np.testing.assert_array_equal(part["winding"].values, sub["winding"].values)
        np.testing.assert_array_equal(part["t_final"].values, sub["t_final"].values)
    assert int(full["seed"].values[4]) == derive_seed(11, 12, "periodic", 4)


def test_ensemble_states_are_twisted_and_consistent() -> None:
    ds = run_phase_model_ensemble(10, 20, SIN, seed=2, t_max=5000.0)
    assert set(ds["state"].values) == {"twisted"}
    q = ds["winding"].values
    # only linearly stable states (|q| < N/4 = 2.5) can be reached
    assert np.all(np.abs(q) <= 2)
    psi0 = 2 * np.pi * q / 10
    np.testing.assert_allclose(wrap_phase(ds["psi"].values - psi0[:, None]), 0.0, atol=1e-3)


def test_initial_phases_come_from_seeding() -> None:
    ds = run_phase_model_ensemble(6, 1, SIN, seed=4, t_max=0.0, tol=0.0)
    theta0 = initial_phases(derive_seed(4, 6, "periodic", 0), 6)
    np.testing.assert_allclose(ds["psi"].values[0], psi_from_theta(theta0, "periodic"))


def test_classify_chain() -> None:
    assert classify_chain(np.array([0.9, 0.9, -0.9, -0.9]))[:2] == ("chevron", 2.0)
    state, pos, left = classify_chain(np.array([0.9, 0.0, -0.9]))
    assert (state, pos, left) == ("chevron", 1.5, 1)
    assert classify_chain(np.zeros(5))[0] == "in-phase"
    assert classify_chain(np.full(4, -0.3))[0] == "uniform-sign"
    assert classify_chain(np.array([0.5, -0.5, 0.5]))[0] == "other"


def test_open_chain_ends_in_chevron() -> None:
    ds = run_phase_model_ensemble(40, 4, SIN, bc="open", seed=1, t_max=3000.0)
    assert set(ds["state"].values) == {"chevron"}
    assert np.all(ds["left_sign"].values == 1)
    # far from the apex the end oscillators lock only if Gamma(psi) = 0 (left end) and
    # Gamma(-psi) = 0 (right end): psi -> -alpha = 0.3 pi on the left, alpha on the right
    np.testing.assert_allclose(ds["psi"].values[:, 0], 0.3 * np.pi, atol=1e-2)
    np.testing.assert_allclose(ds["psi"].values[:, -1], -0.3 * np.pi, atol=1e-2)


def test_bad_parameters() -> None:
    with pytest.raises(ParameterError, match="n_flagella"):
        run_phase_model_ensemble(1, 3, SIN)
    with pytest.raises(ParameterError, match="bc"):
        run_phase_model_ensemble(4, 3, SIN, bc="closed")
    with pytest.raises(ParameterError, match="eps"):
        run_phase_model_ensemble(4, 3, SIN, eps=-0.1)
    with pytest.raises(ParameterError, match="n_samples"):
        run_phase_model_ensemble(4, 0, SIN)


def test_states_map_onto_the_simulation_vocabulary() -> None:
    from metachron.observables.states import STATES
    from metachron.phase.phase_model import PHASE_MODEL_STATES, simulation_state

    assert simulation_state("twisted", 2) == "metachronal"
    assert simulation_state("twisted", -1) == "metachronal"
    assert simulation_state("twisted", 0) == "in-phase"
    assert simulation_state("in-phase") == "in-phase"
    assert simulation_state("chevron") == "chevron"
    assert simulation_state("uniform-sign") == "metachronal"
    for extra in ("nonuniform", "other", "not-converged"):
        assert simulation_state(extra) == "unsynchronized"
    # the shared names mean the same state; every simulation state is reached
    assert {simulation_state(s, q) for s in PHASE_MODEL_STATES for q in (0, 1)} == set(STATES)
    with pytest.raises(ParameterError, match="state"):
        simulation_state("metachronal")


def test_the_package_has_one_run_ensemble() -> None:
    import metachron.phase.phase_model as pm

    assert not hasattr(pm, "run_ensemble")
