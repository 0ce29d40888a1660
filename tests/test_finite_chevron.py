"""Chevrons of open chains as periodic orbits (metachron.finite.chevron)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from metachron.errors import ParameterError
from metachron.finite.chevron import (
    ChevronOrbit,
    FlowMap,
    dense_monodromy,
    floquet_modes,
    floquet_multipliers,
    interface_guess,
    mode_profile,
    shoot,
    simulated_start,
)
from metachron.params import ModelParams
from metachron.types import FloatArray

PARAMS = ModelParams(n_flagella=6, bc="open", dx=0.3, seed=1)


@pytest.fixture(scope="module")
def start() -> tuple[FloatArray, float]:
    return simulated_start(PARAMS, t_end=40.0)


@pytest.fixture(scope="module")
def flow() -> FlowMap:
    return FlowMap(PARAMS, steps=200)


@pytest.fixture(scope="module")
def orbit(flow: FlowMap, start: tuple[FloatArray, float]) -> ChevronOrbit:
    return shoot(flow, *start, tol=1e-10)


def test_newton_converges_quadratically(orbit: ChevronOrbit) -> None:
    """Residuals 3.0e-3, 8.7e-6, 4.6e-11: each at most 3 x the square of the one before."""
    r = np.asarray(orbit.residuals)
    assert r[0] > 1e-3  # the simulated start is not yet on the orbit
    assert r[-1] < 1e-10
    assert len(r) <= 4
    for before, after in itertools.pairwise(r):
        assert after < 3.0 * before**2


def test_the_orbit_is_a_symmetric_chevron(orbit: ChevronOrbit) -> None:
    """N_c = 6: the interface is the central pair (tau_3 = 0) and the delays are antisymmetric
    about it to 3 % (Eq. 5 compares unequal waveforms near the ends, so the delay of a pair and
    of its mirror image differ slightly: 0.02254 against 0.02315 at the ends)."""
    assert orbit.state == "chevron"
    assert orbit.chevron_index == 4
    assert abs(orbit.tau[2]) < 1e-6
    np.testing.assert_allclose(orbit.tau, -orbit.tau[::-1], atol=3e-2 * abs(orbit.tau).max())
    assert abs(orbit.omega - 3.94532) < 1e-4


def test_trivial_multiplier_is_one_to_the_schemes_order(
    flow: FlowMap, orbit: ChevronOrbit, start: tuple[FloatArray, float]
) -> None:
    """The largest multiplier is the time shift's 1, off by O(dt^2) for sbdf2: 1.1e-4 at 200
    steps per period, 2.7e-5 at 400 (a factor 4.0)."""
    mu = floquet_multipliers(flow, orbit, 4)
    err_200 = abs(mu[0] - 1.0)
    assert err_200 < 2e-4
    assert abs(mu[0].imag) < 1e-12
    fine = FlowMap(PARAMS, steps=400)
    mu_fine = floquet_multipliers(fine, shoot(fine, *start), 4)
    ratio = err_200 / abs(mu_fine[0] - 1.0)
    assert 3.5 < ratio < 4.5
    assert np.all(np.abs(mu[1:]) < 0.9)  # the chevron is stable


def test_arnoldi_equals_the_dense_monodromy(flow: FlowMap, orbit: ChevronOrbit) -> None:
    """Brute force: all 240 columns of the monodromy; its 7 largest eigenvalues equal the
    Arnoldi multipliers to the forward difference's accuracy (1e-5): 1 and three complex
    pairs (the 8th is half of the next pair)."""
    mono = dense_monodromy(flow, orbit)
    full = np.linalg.eigvals(mono)
    full = full[np.argsort(-np.abs(full))][:7]
    arnoldi = floquet_multipliers(flow, orbit, 8)[:7]
    for mu in arnoldi:
        assert np.min(np.abs(full - mu)) < 1e-5
    np.testing.assert_allclose(np.abs(arnoldi), np.abs(full), atol=1e-5)


def test_interface_guess_keeps_the_interface(flow: FlowMap, orbit: ChevronOrbit) -> None:
    """A guess re-timed to the interface the orbit already has converges back to the orbit:
    the same omega up to the discrete map's dependence on the section point (O(dt^2), here
    1.0e-6, like the trivial multiplier's offset from 1)."""
    h, period = interface_guess(flow, orbit, 4, relax_periods=1.0)
    again = shoot(flow, h, period)
    assert again.chevron_index == 4
    assert abs(again.omega - orbit.omega) < 1e-5


def test_bad_input_is_refused(flow: FlowMap, orbit: ChevronOrbit) -> None:
    with pytest.raises(ParameterError, match="steps"):
        FlowMap(PARAMS, steps=4)
    with pytest.raises(ParameterError, match="h0"):
        shoot(flow, np.zeros((3, 3)), 1.0)
    with pytest.raises(ParameterError, match="period0"):
        shoot(flow, orbit.h0, -1.0)
    with pytest.raises(ParameterError, match="index"):
        interface_guess(flow, orbit, 6)


def test_cli_chevron_json(capsys: pytest.CaptureFixture[str]) -> None:
    """``metachron chevron``: the same orbit as the Python API at the same settings (the
    simulated start differs in length, the orbit does not beyond O(dt^2))."""
    import json

    from metachron.cli.main import main

    rc = main(["chevron", "--n-flagella", "6", "--dx", "0.3", "--seed", "1", "--t-start", "40",
               "--steps", "200", "--multipliers", "5", "--interface", "3", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["state"] == "chevron"
    assert out["chevron_index"] == 4
    assert abs(out["omega"] - 3.94532) < 1e-4
    assert out["residual"] < 1e-9
    assert out["stable"] is True
    assert 0.88 < out["leading_multiplier_abs"] < 0.90
    assert [r["target"] for r in out["interfaces"]] == [3]
    assert out["interfaces"][0]["chevron_index"] == 4


@pytest.mark.parametrize(("option", "value"), [("--n-flagella", "2"), ("--interface", "6"),
                                               ("--steps", "8"), ("--t-start", "-1"),
                                               ("--multipliers", "0"), ("--eps", "0.7")])
def test_cli_chevron_refuses_bad_input(option: str, value: str,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    from metachron.cli.main import main

    args = {"--n-flagella": "6", "--dx": "0.3", option: value}
    rc = main(["chevron", *[x for kv in args.items() for x in kv]])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1
    assert option.lstrip("-").split("-")[0] in err[0]


def test_mirror_shooting_stays_symmetric(flow: FlowMap, orbit: ChevronOrbit,
                                         start: tuple[FloatArray, float]) -> None:
    """The N_c = 6 chevron is mirror-symmetric: Newton in the symmetric subspace finds it
    (same omega to the section's O(dt^2) effect), and its state is exactly symmetric."""
    sym = shoot(flow, *start, mirror=True)
    assert np.array_equal(sym.h0, sym.h0[::-1])
    assert sym.residual < 1e-9
    assert abs(sym.omega - orbit.omega) < 1e-5
    assert sym.chevron_index == 4


def test_interface_position_is_mirror_invariant(orbit: ChevronOrbit) -> None:
    """tau = (+2, +1, -1, -2, -3): the sign change sits at pair 2.5 from the left end, 2.5 from
    the right of the mirror image (-tau reversed: +3, +2, +1, -1, -2 gives 3.5 from the left,
    so 2.5 from the nearer end)."""
    import dataclasses

    left = dataclasses.replace(orbit, tau=np.array([2.0, 1.0, -1.0, -2.0, -3.0]))
    right = dataclasses.replace(orbit, tau=-left.tau[::-1])
    assert left.interface == pytest.approx(2.5)
    assert right.interface == pytest.approx(2.5)
    assert abs(orbit.interface - 3.0) < 1e-6  # the N_c = 6 chevron: tau_3 = 0


def test_parity_split_spectrum_is_the_whole_spectrum(flow: FlowMap,
                                                     start: tuple[FloatArray, float]) -> None:
    """On the mirror-symmetric N_c = 6 chevron the monodromy commutes with the mirror: the
    leading multipliers of the symmetric and antisymmetric subspaces together are the leading
    multipliers of the whole space (to 1e-5), and the trivial 1 is symmetric."""
    sym = shoot(flow, *start, mirror=True)
    full = floquet_multipliers(flow, sym, 7)
    even = floquet_multipliers(flow, sym, 4, parity=1)
    odd = floquet_multipliers(flow, sym, 4, parity=-1)
    union = np.concatenate([even, odd])
    for mu in full[:5]:
        assert np.min(np.abs(union - mu)) < 1e-5
    assert abs(even[0] - 1.0) < 2e-4
    assert np.min(np.abs(odd - 1.0)) > 0.05


@pytest.fixture(scope="module")
def symmetric(flow: FlowMap, start: tuple[FloatArray, float]) -> ChevronOrbit:
    return shoot(flow, *start, mirror=True)


def test_floquet_modes_are_eigenvectors_of_the_monodromy(flow: FlowMap,
                                                         symmetric: ChevronOrbit) -> None:
    """Each antisymmetric mode v satisfies (d_h Phi) v = mu v to the forward difference's
    accuracy (1e-5 of |v| = 1), is exactly antisymmetric, and its multiplier is the one
    :func:`floquet_multipliers` gives (a conjugate pair may come in either order)."""
    values, modes = floquet_modes(flow, symmetric, 4, parity=-1)
    plain = floquet_multipliers(flow, symmetric, 4, parity=-1)
    assert max(np.min(np.abs(plain - mu)) for mu in values) < 1e-10
    base = flow(symmetric.h0, symmetric.period)
    for mu, v in zip(values, modes.T, strict=True):
        vv = v.reshape(flow.shape)
        assert np.array_equal(vv, -vv[::-1])
        image = (flow.jvp(symmetric.h0, symmetric.period, base, vv.real)
                 + 1j * flow.jvp(symmetric.h0, symmetric.period, base, vv.imag))
        assert np.linalg.norm(image - mu * vv) < 1e-5


def test_mode_profile_of_an_antisymmetric_mode(flow: FlowMap, symmetric: ChevronOrbit) -> None:
    """On the mirror-symmetric N_c = 6 chevron the leading antisymmetric mode (a complex pair,
    |mu| = 0.866; its real part) re-times the flagella antisymmetrically, s_j = -s_(7-j), to
    1e-8 (measured 4e-10), so its delay change is mirror-symmetric, delta tau_j =
    delta tau_(6-j), to 1e-8: it does not change sign across the interface."""
    values, modes = floquet_modes(flow, symmetric, 2, parity=-1)
    assert abs(abs(values[0]) - 0.866) < 1e-3
    prof = mode_profile(flow, symmetric, modes[:, 0].real, values[0])
    assert np.max(np.abs(prof.shift)) == pytest.approx(1.0)
    np.testing.assert_allclose(prof.shift, -prof.shift[::-1], rtol=0, atol=1e-8)
    np.testing.assert_allclose(prof.delay, prof.delay[::-1], rtol=0, atol=1e-8)
    np.testing.assert_allclose(prof.delay, np.diff(prof.shift) * np.sign(prof.delay[0]
                                                                         / np.diff(prof.shift)[0]))
    assert 0.0 < prof.timing_fraction < 0.2  # mostly a change of shape (measured 0.072)


def test_mode_profile_of_the_trivial_mode_is_a_uniform_time_shift(
        flow: FlowMap, symmetric: ChevronOrbit) -> None:
    """The trivial multiplier's mode is the orbit's velocity: every flagellum shifted by the
    same time (s_j = 1 to 1e-4), no delay changes, and the shifts explain it all (to 1e-5)."""
    values, modes = floquet_modes(flow, symmetric, 1, parity=1)
    assert abs(values[0] - 1.0) < 2e-4
    prof = mode_profile(flow, symmetric, modes[:, 0].real, values[0])
    np.testing.assert_allclose(np.abs(prof.shift), 1.0, atol=1e-4)
    assert np.max(np.abs(np.diff(prof.shift))) < 1e-4
    assert prof.timing_fraction > 1 - 1e-5


def test_looser_arnoldi_gives_the_same_multipliers(flow: FlowMap, orbit: ChevronOrbit) -> None:
    """ARPACK tolerance 1e-6 with 40 vectors (the benchmark's positions runs): the 8 leading
    moduli equal those of the default (1e-10, 20 vectors) to 1e-6."""
    tight = floquet_multipliers(flow, orbit, 8)
    loose = floquet_multipliers(flow, orbit, 8, ncv=40, tol=1e-6)
    np.testing.assert_allclose(np.abs(loose), np.abs(tight), rtol=0, atol=1e-6)


def test_mode_inputs_are_refused(flow: FlowMap, symmetric: ChevronOrbit) -> None:
    with pytest.raises(ParameterError, match="tol"):
        floquet_modes(flow, symmetric, 2, tol=0.5)
    with pytest.raises(ParameterError, match="parity"):
        floquet_modes(flow, symmetric, 2, parity=2)
    with pytest.raises(ParameterError, match="count"):
        floquet_modes(flow, symmetric, 0)
    with pytest.raises(ParameterError, match="mode"):
        mode_profile(flow, symmetric, np.zeros(flow.shape), 1.0)


def test_a_diverged_newton_step_returns_the_last_iterate(
        flow: FlowMap, start: tuple[FloatArray, float], monkeypatch: pytest.MonkeyPatch) -> None:
    """A linear solve that returns NaN (as a far guess once did at N_c = 50) ends Newton with
    the residual inf and the last finite iterate, instead of a NaN period downstream."""
    import scipy.sparse.linalg

    def bad(op: object, rhs: FloatArray, **_: object) -> tuple[FloatArray, int]:
        return np.full(rhs.shape, np.nan), 0

    monkeypatch.setattr(scipy.sparse.linalg, "gmres", bad)
    out = shoot(flow, *start)
    assert out.residuals[-1] == np.inf
    assert len(out.residuals) == 2
    assert out.residuals[0] > 1e-3
    assert np.array_equal(out.h0, start[0])
    assert out.period == start[1]
