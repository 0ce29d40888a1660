"""The phase model on lattices and the stability of twisted carpet states."""

from __future__ import annotations

import math

import numpy as np
import pytest

from metachron.errors import ParameterError
from metachron.lattice import Lattice
from metachron.phase.carpet import (
    carpet_growth_rates,
    carpet_jacobian,
    carpet_rates,
    carpet_stability,
    carpet_time_step,
    hex_stability_condition,
    integrate_carpet,
    twisted_carpet,
    twisted_frequency,
    wave_vectors,
)
from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.phase_model import default_time_step, integrate_phase_model, phase_rates
from metachron.phase.stability import twisted_state_stability

ALPHA = -0.3 * math.pi
GAMMA = CouplingFunction.sinusoidal(1.0, ALPHA)
#: A Gamma with a second harmonic (a stand-in for the reduced one).
GAMMA2 = CouplingFunction((0.1, 0.8, -0.25), (0.0, -0.6, 0.2), name="two harmonics")
EPS, OMEGA = 0.2, 1.1


@pytest.mark.parametrize("bc", ["periodic", "open"])
def test_chain_phase_model_equals_the_1d_model_bit_for_bit(bc: str) -> None:
    n = 11
    lat = Lattice.from_1d(n, bc)
    theta = np.random.default_rng(3).uniform(0, 2 * np.pi, size=(4, n))
    np.testing.assert_array_equal(carpet_rates(theta, lat, GAMMA2, EPS, OMEGA),
                                  phase_rates(theta, GAMMA2, EPS, OMEGA, bc))
    assert carpet_time_step(lat, GAMMA2, EPS, OMEGA) == default_time_step(GAMMA2, EPS, OMEGA)
    ours, _ = integrate_carpet(theta, lat, GAMMA2, eps=EPS, omega=OMEGA, t_max=200.0)
    ref = integrate_phase_model(theta, GAMMA2, eps=EPS, omega=OMEGA, bc=bc, t_max=200.0)
    np.testing.assert_array_equal(ours.phi, ref.phi)
    np.testing.assert_array_equal(ours.t, ref.t)
    np.testing.assert_array_equal(ours.converged, ref.converged)


def test_square_sinusoidal_stability_is_the_1d_condition_per_axis() -> None:
    rows, cols = 8, 12
    res = carpet_stability(Lattice("square", (rows, cols)), GAMMA, EPS, OMEGA)
    stable_rows = set(twisted_state_stability(GAMMA, rows, EPS, OMEGA).stable)
    stable_cols = set(twisted_state_stability(GAMMA, cols, EPS, OMEGA).stable)
    expected = sorted([m, n] for m, n in wave_vectors(Lattice("square", (rows, cols)))
                      if m in stable_rows and n in stable_cols)
    assert sorted(res.stable_wave_vectors) == expected
    # |m| < R/4 and |n| < C/4: m in {-1, 0, 1}, n in {-2, ..., 2}
    assert len(expected) == 15
    assert len(res.states) == rows * cols
    # cos(2 pi m / R) = 0 exactly at m = 2 on R = 8: marginal, not stable
    assert [2, 0] in res.marginal_wave_vectors


def test_square_grid_of_wave_vectors_matches_cos_condition() -> None:
    lat = Lattice("square", (10, 14))
    res = carpet_stability(lat, GAMMA, EPS, OMEGA)
    for s in res.states:
        cos_r, cos_c = math.cos(2 * math.pi * s.m / 10), math.cos(2 * math.pi * s.n / 14)
        assert (s.status == "stable") == (cos_r > 1e-12 and cos_c > 1e-12), (s.m, s.n)


@pytest.mark.parametrize("lat", [Lattice("square", (4, 6)), Lattice("hex", (4, 5)),
                                 Lattice("square", (5, 6), coupling_range=2),
                                 Lattice("hex", (6, 6), coupling_range=2)],
                         ids=["square", "hex", "square R=2", "hex R=2"])
def test_growth_rates_are_the_jacobian_eigenvalues(lat: Lattice) -> None:
    for m, n in [(0, 0), (1, 2), (-1, 1)]:
        theta = twisted_carpet(lat, m, n)
        jac = carpet_jacobian(theta, lat, GAMMA2, EPS, OMEGA)
        eig = np.linalg.eigvals(jac)
        rates = carpet_growth_rates(lat, GAMMA2, m, n, EPS, OMEGA).ravel()
        assert abs(rates[0]) < 1e-15  # the neutral phase shift
        assert np.max(np.abs(rates)) > 0.1
        # the same multiset: every eigenvalue is a rate and every rate an eigenvalue
        gap = np.abs(eig[:, None] - rates[None, :])
        assert gap.min(axis=1).max() < 1e-10
        assert gap.min(axis=0).max() < 1e-10
        np.testing.assert_allclose(np.sort(eig.real), np.sort(rates.real), rtol=0, atol=1e-12)


def test_jacobian_matches_finite_differences_of_the_rates() -> None:
    lat = Lattice("hex", (3, 4))
    theta = np.random.default_rng(5).uniform(0, 2 * np.pi, size=lat.n_sites)
    jac = carpet_jacobian(theta, lat, GAMMA2, EPS, OMEGA)
    h = 1e-6
    fd = np.stack([(carpet_rates(theta + h * e, lat, GAMMA2, EPS, OMEGA)
                    - carpet_rates(theta - h * e, lat, GAMMA2, EPS, OMEGA)) / (2 * h)
                   for e in np.eye(lat.n_sites)], axis=1)
    np.testing.assert_allclose(jac, fd, rtol=0, atol=1e-8)


@pytest.mark.parametrize(("kind", "z"), [("square", 4), ("hex", 6)])
def test_in_phase_frequency_and_simulated_twisted_frequency(kind: str, z: int) -> None:
    lat = Lattice(kind, (6, 6))
    assert twisted_frequency(lat, GAMMA2, 0, 0, EPS, OMEGA) == pytest.approx(
        OMEGA * (1 + EPS * z * GAMMA2(0.0)), rel=1e-14)
    m, n = 1, -1
    theta0 = twisted_carpet(lat, m, n)
    t_max = 50.0
    run, _ = integrate_carpet(theta0, lat, GAMMA2, eps=EPS, omega=OMEGA, t_max=t_max, tol=0)
    measured = OMEGA + float(np.mean(run.phi[0] - theta0)) / run.t[0]
    assert measured == pytest.approx(twisted_frequency(lat, GAMMA2, m, n, EPS, OMEGA),
                                     rel=1e-10)


@pytest.mark.parametrize(("kind", "m", "n", "k"), [
    ("square", 1, 0, (1, 2)), ("square", 0, 3, (0, 1)), ("hex", 1, 1, (1, 0)),
    ("hex", 0, 2, (2, 1)),
])
def test_growth_rate_matches_simulated_perturbation(kind: str, m: int, n: int,
                                                    k: tuple[int, int]) -> None:
    """A small Bloch-mode perturbation of a twisted state grows or decays at Re lambda."""
    lat = Lattice(kind, (8, 8))
    rate = carpet_growth_rates(lat, GAMMA, m, n, EPS, OMEGA)[k].real
    row, col = lat.row_col(np.arange(lat.n_sites))
    arg = 2 * np.pi * (k[0] * row / 8 + k[1] * col / 8)
    base = twisted_carpet(lat, m, n)
    theta0 = base + 1e-6 * np.cos(arg)
    dt = 0.05
    every = 4
    t_max = 3.0 / abs(rate)  # three e-folds: the perturbation stays far above round-off
    _, frames = integrate_carpet(theta0, lat, GAMMA, eps=EPS, omega=OMEGA, t_max=t_max,
                                 tol=0, dt=dt, record_every=every)
    freq = twisted_frequency(lat, GAMMA, m, n, EPS, OMEGA)
    t = np.arange(frames.shape[0]) * every * dt
    dev = frames[:, 0, :] - base - (freq - OMEGA) * t[:, None]
    dev -= dev.mean(axis=1, keepdims=True)
    amp = np.abs(dev @ np.exp(-1j * arg))
    slope = np.polyfit(t, np.log(amp), 1)[0]
    assert abs(rate) > 0.01
    assert slope == pytest.approx(rate, rel=0.01)


@pytest.mark.parametrize("side", [12, 24])
@pytest.mark.parametrize("gamma", [GAMMA, GAMMA2], ids=["sin", "two harmonics"])
def test_hex_stability_condition_agrees_with_the_growth_rates(gamma: CouplingFunction,
                                                              side: int) -> None:
    """The derived condition (trace > 0 and D > 0) decides every twisted state exactly;
    where one is 0 to round-off the state is not stable."""
    lat = Lattice("hex", (side, side))
    boundary = 0
    res = carpet_stability(lat, gamma, EPS, OMEGA)
    for s in res.states:
        stable, trace, det = hex_stability_condition(gamma, lat, s.m, s.n)
        if min(trace, det) < -1e-12:
            assert not stable
            assert s.status == "unstable", (s.m, s.n)
        elif min(trace, det) < 1e-12:  # on the boundary: marginal, or unstable another way
            assert not stable
            assert s.status != "stable", (s.m, s.n)
            boundary += 1
        else:
            assert stable
            assert s.status == "stable", (s.m, s.n)
    assert len(res.stable_wave_vectors) > 30
    assert boundary < 0.25 * len(res.states)  # most states are decided strictly


def test_hex_sinusoidal_stable_set_examples() -> None:
    lat = Lattice("hex", (12, 12))
    stable = carpet_stability(lat, GAMMA, EPS, OMEGA).stable_wave_vectors
    assert [0, 0] in stable
    assert [1, 1] in stable  # phi = (pi/6, pi/6, 0)
    # (3, 0): cos a = 0, cos b = 1, cos(a - b) = 0 -> D = 0 (marginal); (4, 0) unstable
    assert [4, 0] not in stable
    assert [3, -3] not in stable  # a - b = pi: the third direction is anti-phase
    assert [-3, -1] in stable  # cos a = 0, held by the other two directions
    assert len(stable) == 31
    # one direction anti-aligned, cosines (-0.259, 0.5, 0.707), and still stable
    big = carpet_stability(Lattice("hex", (24, 24)), GAMMA, EPS, OMEGA).stable_wave_vectors
    assert [-7, -4] in big
    assert len(big) == 133


def test_open_lattices_have_no_twisted_states() -> None:
    with pytest.raises(ParameterError, match="periodic lattice"):
        carpet_stability(Lattice("square", (4, 4), "open"), GAMMA)


def test_integration_converges_to_a_plane_wave_from_near_one() -> None:
    lat = Lattice("square", (8, 8))
    theta0 = twisted_carpet(lat, 1, 1) + 0.3 * np.random.default_rng(2).normal(size=64)
    run, _ = integrate_carpet(theta0, lat, GAMMA, eps=EPS, omega=OMEGA, t_max=5000.0)
    assert run.converged[0]
    links = np.angle(np.exp(1j * (run.phi[0].reshape(8, 8) - twisted_carpet(lat, 1, 1)
                                  .reshape(8, 8))))
    assert np.ptp(links) < 1e-4


def test_random_phases_are_drawn_for_the_flat_index_as_in_1d() -> None:
    from metachron.phase.carpet import random_carpet_phases
    from metachron.seeding import initial_phases

    square = Lattice("square", (4, 5))
    phases = random_carpet_phases(square, [11, 12])
    np.testing.assert_array_equal(phases[1], initial_phases(12, 20))
    row_lattice = Lattice("square", (1, 20))
    np.testing.assert_array_equal(random_carpet_phases(row_lattice, [11])[0], phases[0])


@pytest.mark.parametrize(("side", "stable_k", "unstable_k"), [
    (12, (-3, -1), (-4, 6)),  # cos a = 0, held by the other two directions
    (24, (-7, -4), (-8, -4)),  # cos a < 0 and still stable; one row further it is not
])
def test_hex_states_with_a_weak_direction_in_direct_simulation(side, stable_k, unstable_k) -> None:
    """The hexagonal condition in direct integration: perturbed states relax or run away."""
    lat = Lattice("hex", (side, side))
    noise = np.random.default_rng(8).normal(size=lat.n_sites)
    for (m, n), expect_stable in ((stable_k, True), (unstable_k, False)):
        assert hex_stability_condition(GAMMA, lat, m, n)[0] == expect_stable
        base = twisted_carpet(lat, m, n)
        amp = 1e-3 if expect_stable else 1e-6
        rate = carpet_stability(lat, GAMMA, EPS, OMEGA).state(m, n).max_real
        t_max = (3.0 if expect_stable else 10.0) / abs(rate)
        run, _ = integrate_carpet(base + amp * noise, lat, GAMMA, eps=EPS, omega=OMEGA,
                                  t_max=t_max, tol=0)
        dev = np.angle(np.exp(1j * (run.phi[0] - base)))
        dev -= np.angle(np.mean(np.exp(1j * dev)))
        spread = float(np.max(np.abs(dev)))
        if expect_stable:
            assert spread < 0.2 * amp * np.max(np.abs(noise))
        else:
            assert spread > 100 * amp * np.max(np.abs(noise))
