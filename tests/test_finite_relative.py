"""Relative periodic orbits of a ring by shooting on the rotated flow map
(metachron.finite.relative), checked on a twisted state, which is one with s = 1, T = tau."""

from __future__ import annotations

import math

import numpy as np
import pytest

from metachron.errors import ParameterError
from metachron.finite.bloch import BlochSpectrum, bloch_spectrum
from metachron.finite.relative import (
    ShiftedFlowMap,
    near_returns,
    relative_multipliers,
    shoot_relative,
)
from metachron.finite.twisted import TwistedState, twisted_state
from metachron.params import ModelParams


@pytest.fixture(scope="module")
def state() -> tuple[TwistedState, BlochSpectrum]:
    st = twisted_state(10, 1, eps=0.4, dx=0.3)
    return st, bloch_spectrum(st)


def _guess(st: TwistedState, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    h0 = st.array_state(0.0)
    return h0 + 1e-3 * np.max(np.abs(h0)) * rng.standard_normal(h0.shape)


def test_shooting_finds_the_twisted_state_as_an_rpo(
        state: tuple[TwistedState, BlochSpectrum]) -> None:
    """From a kicked twisted state (1e-3) and T = 1.002 tau, Newton-Krylov shooting with s = 1
    converges (closure 1e-11) to T with psi_0 / T = the harmonic-balance omega to the
    scheme's error: 3e-8 for sbdf3 at 100 steps per tau (measured 8.7e-9)."""
    st, _ = state
    flow = ShiftedFlowMap(st.params, 1, steps=100, scheme="sbdf3")
    orbit, found = shoot_relative(flow, _guess(st), 1.002 * st.tau, tol=1e-11)
    assert orbit.residual < 1e-11
    assert len(found.residuals) <= 6  # quadratic: 4e-3, 5e-5, 1e-8, 1e-13
    assert abs(st.psi0 / orbit.period / st.omega - 1.0) < 3e-8
    assert orbit.full_period == pytest.approx(10 * orbit.period, rel=1e-15)
    scale = np.max(np.abs(st.array_state(0.0)))
    # the orbit is the twisted state: h0 is H(t0 + j tau) for some t0
    t = np.linspace(0.0, st.period, 2001)
    dist = [np.max(np.abs(orbit.h0 - st.array_state(float(s)))) for s in t]
    assert float(np.min(dist)) / scale < 5e-3  # the time grid's spacing T/2000


def test_sbdf2_orbit_converges_at_second_order(state: tuple[TwistedState, BlochSpectrum]) -> None:
    """The discrete map's orbit is O(dt^2) off for sbdf2: twice the steps, 4x smaller error."""
    st, _ = state
    err = []
    for steps in (100, 200):
        flow = ShiftedFlowMap(st.params, 1, steps=steps, scheme="sbdf2")
        orbit, _ = shoot_relative(flow, _guess(st), 1.002 * st.tau, tol=1e-11)
        err.append(abs(st.psi0 / orbit.period / st.omega - 1.0))
    assert err[0] < 1e-4
    assert 3.5 < err[0] / err[1] < 4.5


def test_multipliers_are_the_bloch_exponents(state: tuple[TwistedState, BlochSpectrum]) -> None:
    """|mu| = exp(Re lambda tau) for the rotated map: the leading pair against the Bloch
    spectrum's largest growth rate to 1e-6, and one trivial multiplier 1."""
    st, spec = state
    flow = ShiftedFlowMap(st.params, 1, steps=100, scheme="sbdf3")
    _, found = shoot_relative(flow, _guess(st), 1.002 * st.tau, tol=1e-11)
    mu = relative_multipliers(flow, found, 6)
    expected = math.exp(spec.max_growth_rate * st.tau)
    assert abs(abs(mu[0]) - expected) < 1e-6
    assert abs(abs(mu[1]) - expected) < 1e-6
    assert np.min(np.abs(mu - 1.0)) < 1e-6


def test_near_returns_see_the_twisted_symmetry(state: tuple[TwistedState, BlochSpectrum]) -> None:
    """Sampled along the exact orbit, shift s = 1 returns at T = tau (to the sampling step)
    with distance ~ the sampling error, while s = 0 within [tau/2, 2 tau] does not return."""
    st, _ = state
    dt = st.tau / 40
    frames = np.stack([st.array_state(i * dt) for i in range(200)])
    found = near_returns(frames, dt, 0.5 * st.tau, 2.0 * st.tau)
    assert found[1].lag == pytest.approx(st.tau, abs=0.51 * dt)
    assert found[1].distance < 1e-10
    assert found[0].distance > 0.1


def test_refusals() -> None:
    chain = ModelParams(n_flagella=6, bc="open", eps=0.4, dx=0.3)
    with pytest.raises(ParameterError):
        ShiftedFlowMap(chain, 1)
    ring = ModelParams(n_flagella=6, bc="periodic", eps=0.4, dx=0.3)
    with pytest.raises(ParameterError):
        ShiftedFlowMap(ring, 1.5)  # type: ignore[arg-type]
    with pytest.raises(ParameterError):
        near_returns(np.zeros((10, 6, 3)), 0.1, 0.2, 5.0)
