"""The package's one phase-wrapping convention and the winding number of a ring."""

from __future__ import annotations

import math

import numpy as np
import pytest

from metachron.angles import winding_number, wrap_phase
from metachron.errors import ParameterError
from metachron.observables import delays
from metachron.phase import phase_model
from metachron.phase.coupling_function import CouplingFunction


def _other_convention(x: np.ndarray) -> np.ndarray:
    """The ``[-pi, pi)`` wrap that phase/validation.py used before the one convention."""
    return np.mod(x + np.pi, 2.0 * np.pi) - np.pi


def test_wrap_phase_interval_is_half_open_at_minus_pi() -> None:
    assert wrap_phase(math.pi) == math.pi
    assert wrap_phase(-math.pi) == math.pi
    assert wrap_phase(3.0 * math.pi) == math.pi
    assert wrap_phase(0.0) == 0.0
    assert wrap_phase(2.0 * math.pi) == 0.0
    x = np.random.default_rng(1).uniform(-50.0, 50.0, 10_000)
    w = wrap_phase(x)
    assert np.all(w > -math.pi)
    assert np.all(w <= math.pi)
    # the same angle: x - w is a multiple of 2 pi to round-off
    np.testing.assert_allclose(np.cos(x - w), 1.0, atol=1e-12)


def test_both_conventions_agree_away_from_minus_pi() -> None:
    """Only an exact odd multiple of pi separates (-pi, pi] from [-pi, pi)."""
    x = np.random.default_rng(2).uniform(-20.0, 20.0, 100_000)
    np.testing.assert_allclose(wrap_phase(x), _other_convention(x), rtol=0, atol=1e-13)
    assert _other_convention(np.array(math.pi)) == -math.pi


@pytest.mark.parametrize("n_flagella", range(5, 31))
@pytest.mark.parametrize("n", range(-3, 4))
def test_winding_number_of_twisted_states(n_flagella: int, n: int) -> None:
    if 2 * abs(n) == n_flagella:  # psi_0 = +-pi exactly: one state, counted as +N_c/2
        for psi0 in (math.pi, -math.pi):
            assert int(winding_number(np.full(n_flagella, psi0))) == n_flagella // 2
        return
    theta = phase_model.twisted_state(n_flagella, n) + 0.7  # any common offset
    psi = phase_model.links_from_theta(theta, "periodic")
    # beyond half a turn per pair the state is the twisted state n -+ N_c
    expected = n if 2 * abs(n) < n_flagella else n - n_flagella if n > 0 else n + n_flagella
    assert int(winding_number(psi)) == expected
    # delays on the same ring: omega tau_j = psi_j, unwrapped by whole turns (+-2 pi)
    omega = 1.3
    shifted = psi + 2.0 * np.pi * np.resize([1, -2, 0], psi.size)
    assert delays.winding_number(shifted / omega, omega) == expected
    # a small non-uniform perturbation (sum zero) keeps the winding number
    bump = 0.2 * np.sin(2.0 * np.pi * np.arange(n_flagella) / n_flagella)
    if 2 * abs(n) < n_flagella - 1:
        assert int(winding_number(psi + bump)) == n


def test_winding_number_is_vectorised_along_the_last_axis() -> None:
    psi = np.stack([phase_model.links_from_theta(phase_model.twisted_state(12, q), "periodic")
                    for q in (-2, 0, 1, 5)]).reshape(2, 2, 12)
    q = winding_number(psi)
    assert q.dtype == np.int64
    assert q.tolist() == [[-2, 0], [1, 5]]


def test_winding_number_refuses_undefined_pairs() -> None:
    with pytest.raises(ParameterError, match="psi"):
        winding_number([0.1, math.nan, -0.1])


def test_phase_model_ensemble_never_hits_minus_pi() -> None:
    """Final states from random phases have no psi_j at exactly +-pi: either convention gives
    the same windings, so the choice of (-pi, pi] changes no result."""
    gamma = CouplingFunction.sinusoidal(1.0, -0.3 * math.pi)
    ds = phase_model.run_phase_model_ensemble(12, 8, gamma, seed=3, t_max=500.0)
    psi = ds["psi"].values
    assert not np.any(np.abs(psi) == math.pi)
    other = np.rint(_other_convention(psi).sum(axis=-1) / (2 * math.pi)).astype(np.int64)
    np.testing.assert_array_equal(ds["winding"].values, other)
