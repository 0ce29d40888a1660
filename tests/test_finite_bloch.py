"""Floquet-Bloch stability of twisted states by Hill's method (metachron.finite.bloch)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from metachron.coupling import adjacency
from metachron.finite.bloch import bloch_spectrum, leading_exponents
from metachron.finite.twisted import TwistedState, twisted_state
from metachron.model import ArrayModel
from metachron.phase.limit_cycle import OscillatorSystem, integrate_orbit
from metachron.phase.reduction import phase_reduce
from metachron.phase.stability import growth_rate
from metachron.types import FloatArray

N_C, DX = 6, 0.3


@pytest.fixture(scope="module")
def state() -> TwistedState:
    return twisted_state(N_C, 1, eps=0.4, dx=DX)


def test_exactly_one_neutral_exponent(state: TwistedState) -> None:
    spec = bloch_spectrum(state)
    assert spec.n_neutral == 1
    assert abs(spec.neutral) < 1e-9 * state.omega
    assert spec.k.tolist() == list(range(N_C))
    assert np.all(np.abs(spec.exponents.imag) <= 0.5 * state.omega * (1 + 1e-9))


def test_block_n_minus_k_is_the_conjugate_of_block_k(state: TwistedState) -> None:
    """Block k was solved directly here (bloch_spectrum uses the symmetry for k > N_c/2)."""
    a = leading_exponents(state, 1)
    b = leading_exponents(state, N_C - 1)
    np.testing.assert_allclose(np.sort_complex(a), np.sort_complex(np.conj(b)), atol=1e-9)


def _array_monodromy(state: TwistedState, n_steps: int) -> tuple[FloatArray, FloatArray]:
    """Brute force: the whole ring's variational equations, Radau IIA, along the state."""
    p = state.params
    model = ArrayModel(p)
    n = model.grid.n
    minv = np.linalg.inv(np.eye(p.n_flagella) - p.eps * adjacency(p.n_flagella, "periodic"))
    lin, d2 = model.linear, model.grid.d2

    def rhs(x: FloatArray) -> FloatArray:
        result: FloatArray = model.time_derivative(x.reshape(p.n_flagella, n)).ravel()
        return result

    def jac(x: FloatArray) -> FloatArray:
        h = x.reshape(p.n_flagella, n)
        blocks = lin[None] + (3.0 * (h @ d2.T) ** 2)[:, :, None] * d2[None]
        full = minv[:, None, :, None] * blocks.transpose(1, 0, 2)[None]
        result: FloatArray = full.reshape(p.n_flagella * n, p.n_flagella * n)
        return result

    system = OscillatorSystem(rhs=rhs, jacobian=jac, weights=np.ones(p.n_flagella * n))
    x0 = state.array_state(0.0).ravel()
    orbit = integrate_orbit(system, x0, state.period, n_steps)
    assert orbit.monodromy is not None
    return orbit.monodromy, orbit.states[-1] - x0


def test_bloch_spectrum_equals_the_full_arrays_floquet_spectrum(state: TwistedState) -> None:
    """N_c = 6: the union of the blocks' multipliers exp(lambda T) is the spectrum of the
    6-flagellum monodromy matrix (240 x 240) integrated by brute force."""
    mono, closure = _array_monodromy(state, 120)
    assert np.max(np.abs(closure)) < 1e-8 * np.max(np.abs(state.coefficients))
    mu_full = np.linalg.eigvals(mono)
    mu_full = mu_full[np.argsort(-np.abs(mu_full))][:11]  # 1 and five conjugate pairs
    lam = np.concatenate([
        leading_exponents(state, k, 16) if k <= N_C // 2
        else np.conj(leading_exponents(state, N_C - k, 16))
        for k in range(N_C)
    ])
    mu_bloch = np.exp(lam * state.period)
    mu_bloch = mu_bloch[np.argsort(-np.abs(mu_bloch))]
    assert abs(mu_full[0] - 1.0) < 1e-9
    for mu in mu_full:  # each brute-force multiplier is one of the Bloch multipliers
        assert np.min(np.abs(mu_bloch - mu)) < 1e-7
    np.testing.assert_allclose(np.abs(mu_bloch[:11]), np.abs(mu_full), atol=1e-7)


def test_weak_coupling_limit_is_the_phase_model() -> None:
    """eps -> 0: growth rate / eps of the phase mode of block k tends to the phase model's
    Re Lambda(q) / eps (reduced Gamma), with an error shrinking about linearly in eps."""
    red = phase_reduce((12.0, 1.5, DX), n_theta=256, check_closure=False)
    q = 2.0 * math.pi * np.arange(1, N_C) / N_C
    errors = []
    for eps in (0.005, 0.01, 0.02):
        spec = bloch_spectrum(twisted_state(N_C, 1, eps=eps, dx=DX))
        phase = growth_rate(red.coupling, 2.0 * math.pi / N_C, q, eps, red.omega).real
        errors.append(float(np.max(np.abs(spec.growth_rates[1:] - phase))) / eps)
    assert errors[0] < 0.1 * float(np.max(np.abs(phase))) / 0.02
    assert 1.7 < errors[1] / errors[0] < 2.4
    assert 1.7 < errors[2] / errors[1] < 2.4


def test_an_unstable_state_grows_at_its_bloch_rate_in_the_simulator() -> None:
    """N_c = 10, n = 1 at eps = 0.4 is unstable (a complex pair in block k = 2): kicked by 1e-4
    in the simulator (sbdf2), its distance from the orbit grows at the Bloch rate within 15 %
    (the fit window still holds decaying components of the kick)."""
    from metachron.finite.validation import perturbed_growth

    st = twisted_state(10, 1, eps=0.4, dx=DX)
    spec = bloch_spectrum(st)
    assert not spec.stable
    assert spec.critical_k in (2, 8)
    run = perturbed_growth(st, t_end=40.0)
    assert run.growth_rate == pytest.approx(spec.max_growth_rate, rel=0.15)
