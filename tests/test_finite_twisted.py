"""Twisted states of a ring by harmonic balance (metachron.finite.twisted): exact checks."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from metachron.coupling import coupling_eigenvalues
from metachron.errors import ParameterError
from metachron.finite.equations import TwistedEquations
from metachron.finite.harmonic import gains
from metachron.finite.twisted import closure_error, isolated_cycle, twisted_state
from metachron.operators import FlagellumGrid

FREQUENCIES = Path(__file__).resolve().parents[1] / "docs" / "theory_data" / "frequencies.csv"


def _simulated(source: str, n_flagella: int, n: int) -> float:
    with FREQUENCIES.open() as fh:
        for row in csv.DictReader(fh):
            if (row["source"], int(row["n_flagella"]), int(row["n"])) == (source, n_flagella, n):
                return float(row["omega"])
    raise KeyError((source, n_flagella, n))


@pytest.mark.parametrize(("n_flagella", "rng", "decay"), [(12, 1, 1.0), (12, 3, 1.0), (9, 2, 0.5)])
def test_gains_are_the_coupling_eigenvalues(n_flagella: int, rng: int, decay: float) -> None:
    """Harmonic m of a winding-n state sees the ring's array mode m n: g_m = 1 - eps lambda_mn."""
    eps, n = 0.1, 2
    lam = coupling_eigenvalues(n_flagella, "periodic", rng, decay)
    m = np.arange(-7, 8)
    expected = 1.0 - eps * lam[(m * n) % n_flagella]
    got = gains(m, 2.0 * math.pi * n / n_flagella, eps, 0.0, rng, decay)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-14)


def test_jacobian_matches_finite_differences() -> None:
    eqs = TwistedEquations(FlagellumGrid(3.0, 0.3), 1.5, 0.7, 3, coupling_range=2)
    x = np.random.default_rng(1).normal(size=eqs.size) * 0.3
    jac = eqs.jacobian(x, 1.3, 0.3).toarray()
    h = 1e-6
    fd = np.empty_like(jac)
    for j in range(eqs.size):
        e = np.zeros(eqs.size)
        e[j] = h
        fd[:, j] = (eqs.residual(x + e, 1.3, 0.3) - eqs.residual(x - e, 1.3, 0.3)) / (2 * h)
    assert np.max(np.abs(jac - fd)) < 1e-8 * np.max(np.abs(jac))
    h = 1e-2  # R is linear in omega and in eps: central differences are exact up to round-off
    d_om = (eqs.residual(x, 1.3 + h, 0.3) - eqs.residual(x, 1.3 - h, 0.3)) / (2 * h)
    np.testing.assert_allclose(eqs.d_omega(x, 0.3), d_om, atol=1e-9 * np.max(np.abs(d_om)))
    d_eps = (eqs.residual(x, 1.3, 0.3 + h) - eqs.residual(x, 1.3, 0.3 - h)) / (2 * h)
    np.testing.assert_allclose(eqs.d_eps(x, 1.3), d_eps, atol=1e-9 * np.max(np.abs(d_eps)))


def test_uncoupled_state_is_the_isolated_cycle() -> None:
    """eps = 0: the harmonic balance reproduces phase-reduce's Radau shooting frequency."""
    _, omega_iso = isolated_cycle(12.0, 1.5, 0.15)
    state = twisted_state(30, 0, eps=0.0)
    assert state.omega == pytest.approx(omega_iso, rel=1e-10)
    assert state.tail < 1e-12
    amp = state.harmonic_amplitudes()
    assert np.max(amp[0::2]) < 1e-12 * amp[1]  # the beat is odd: H(s + T/2) = -H(s)
    assert state.half_wave_symmetric


def test_in_phase_frequency_is_eq8() -> None:
    """n = 0: every gain is 1 - 2 eps, so omega = omega(eps = 0) / (1 - 2 eps) exactly (Eq. 8)."""
    free = twisted_state(30, 0, eps=0.0, dx=0.3)
    for eps in (0.1, 0.4, 0.45):
        state = twisted_state(30, 0, eps=eps, dx=0.3)
        assert state.omega == pytest.approx(free.omega / (1.0 - 2.0 * eps), rel=1e-11)


def test_quarter_wave_frequency_is_the_isolated_one() -> None:
    """psi_0 = pi/2 (N_c = 4, n = 1): the beat has only odd harmonics (half-wave symmetry), and
    every odd gain 1 - 2 eps cos(m pi/2) is 1, so omega = omega_iso at any eps."""
    free = twisted_state(4, 0, eps=0.0, dx=0.3)
    for eps in (0.2, 0.45):
        state = twisted_state(4, 1, eps=eps, dx=0.3)
        assert state.half_wave_symmetric
        assert state.omega == pytest.approx(free.omega, rel=1e-11)


def test_longer_range_in_phase_frequency() -> None:
    """R = 2, w = (1, 1/2): lambda_0 = 3, so omega = omega(0) / (1 - 3 eps)."""
    free = twisted_state(12, 0, eps=0.0, dx=0.3)
    state = twisted_state(12, 0, eps=0.2, dx=0.3, coupling_range=2)
    assert state.omega == pytest.approx(free.omega / (1.0 - 0.6), rel=1e-11)


def test_n1_at_30_matches_the_simulated_metachronal_frequency() -> None:
    """N_c = 30, n = 1, eps = 0.4 against the committed ensemble (sbdf2, dt = 4e-3).

    The harmonic balance is exact in time; the ensemble's sbdf2 at dt = 4e-3 is not: it puts
    the in-phase state 1.75e-4 below Eq. 8. So the ensemble's 5.134 must lie within 3e-4 of the
    exact value, and after dividing out the in-phase state's time error within 5e-5.
    """
    state = twisted_state(30, 1, eps=0.4)
    sim = _simulated("ensemble", 30, 1)
    assert abs(sim / state.omega - 1.0) < 3e-4
    in_phase = twisted_state(30, 0, eps=0.4)
    offset = _simulated("ensemble", 30, 0) / in_phase.omega
    assert abs(sim / (state.omega * offset) - 1.0) < 5e-5
    assert state.tau == pytest.approx(2 * math.pi / 30 / state.omega, rel=1e-14)


def test_large_winding_matches_its_twisted_start_run() -> None:
    """N_c = 30, n = 7 (psi_0 = 1.466): the twisted-start simulation's omega to 2e-5."""
    state = twisted_state(30, 7, eps=0.4)
    assert state.omega == pytest.approx(_simulated("twisted start", 30, 7), rel=2e-5)


def test_closure_in_the_simulation_is_second_order_in_dt() -> None:
    """Integrating the ring from the state for one period with sbdf2 closes it up to the
    scheme's O(dt^2) error: 4x smaller dt gives about 16x smaller closure."""
    state = twisted_state(10, 1, eps=0.4, dx=0.3)
    coarse = closure_error(state, 512)
    fine = closure_error(state, 2048)
    assert fine < 1e-4
    assert 12.0 < coarse / fine < 20.0


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"winding": 16}, "winding"), ({"winding": -15}, "winding"), ({"winding": 1.5}, "winding"),
     ({"n_harmonics": 2}, "n_harmonics"), ({"eps": 0.5}, "eps"), ({"dx": 2.0}, "dx"),
     ({"dx": 0.7}, "length")],
)
def test_bad_parameters_are_refused(kwargs: dict[str, object], name: str) -> None:
    args: dict[str, object] = {"n_flagella": 30, "winding": 1, **kwargs}
    with pytest.raises(ParameterError) as info:
        twisted_state(**args)  # type: ignore[arg-type]
    assert info.value.name == name


@pytest.mark.slow
def test_continuation_lands_on_the_direct_solutions() -> None:
    """Pseudo-arclength from eps = 0.05 reaches the same orbits as Newton from the isolated
    cycle at each eps (the branch is the one the direct solve finds)."""
    from metachron.finite.continuation import branch

    br = branch(10, 1, np.array([0.05, 0.25, 0.4]), dx=0.3, n_harmonics=15)
    assert br.folds == ()
    for st in br.states:
        direct = twisted_state(10, 1, eps=st.params.eps, dx=0.3, n_harmonics=15)
        assert st.omega == pytest.approx(direct.omega, rel=1e-11)
        assert st.params.eps == direct.params.eps
