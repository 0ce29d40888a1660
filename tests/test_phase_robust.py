"""Noise, frequency disorder and asymmetric coupling in the phase model: exact checks."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from scipy.special import i0, i1

from metachron.errors import ParameterError
from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.disorder import (
    BRIDGE_SUP_MEAN,
    NOISE_BLOCK,
    check_robustness,
    frequency_deviates,
    intrinsic_frequencies,
    locking_threshold,
    noise_key,
    standard_increments,
)
from metachron.phase.phase_model import (
    integrate_phase_model,
    links_from_theta,
    phase_rates,
    run_phase_model_ensemble,
    twisted_state,
)
from metachron.phase.stochastic import (
    NoisyModel,
    advance,
    noisy_time_step,
    run_noisy_ensemble,
    start_state,
)
from metachron.phase.synchronization import scaling_exponent, synchronization_times
from metachron.seeding import derive_seed, initial_phases
from metachron.statistics import wilson_interval

EPS, OMEGA = 0.4, 1.1
PAPER = CouplingFunction.sinusoidal(1.0, -0.3 * math.pi)
PURE_SIN = CouplingFunction.sinusoidal(1.0, 0.0)  # Gamma = -sin(psi): alpha = 0
GENERAL = CouplingFunction((0.3, -0.5, 0.12), (0.0, -0.7, 0.2))


# ------------------------------------------------------------------ parameters
@pytest.mark.parametrize(("noise", "spread", "asym", "name"), [
    (-1e-3, 0.0, 0.0, "noise"), (math.inf, 0.0, 0.0, "noise"), (1e4, 0.0, 0.0, "noise"),
    (0.0, -0.1, 0.0, "freq_spread"), (0.0, 1.0, 0.0, "freq_spread"),
    (0.0, math.nan, 0.0, "freq_spread"), (0.0, 0.0, 1.0, "asymmetry"),
    (0.0, 0.0, -1.0, "asymmetry"), (0.0, 0.0, math.nan, "asymmetry"),
])
def test_out_of_range_parameters_are_refused(noise: float, spread: float, asym: float,
                                             name: str) -> None:
    with pytest.raises(ParameterError, match=f"^{name} = .* is not allowed: ") as err:
        check_robustness(noise, spread, asym)
    assert "\n" not in str(err.value)
    with pytest.raises(ParameterError, match=name):
        run_noisy_ensemble(4, 1, PAPER, noise=noise, freq_spread=spread, asymmetry=asym,
                           t_max=1.0)


# ------------------------------------------------------------------ a = s = D = 0
@pytest.mark.parametrize("bc", ["periodic", "open"])
def test_zero_asymmetry_is_eq_24_bit_for_bit(bc: str) -> None:
    rng = np.random.default_rng(8)
    theta = rng.uniform(0, 2 * np.pi, size=(5, 9))
    psi = links_from_theta(theta, bc)
    forward, backward = GENERAL(psi), GENERAL(-psi)
    if bc == "periodic":
        eq24 = np.roll(forward, 1, axis=-1) + backward
    else:
        eq24 = np.zeros_like(theta)
        eq24[:, :-1] += backward
        eq24[:, 1:] += forward
    expected = (EPS * OMEGA) * eq24
    assert np.array_equal(phase_rates(theta, GENERAL, EPS, OMEGA, bc), expected)
    assert np.array_equal(phase_rates(theta, GENERAL, EPS, OMEGA, bc, asymmetry=0.0,
                                      detuning=None), expected)
    # the asymmetric branch itself reduces to Eq. 24 exactly (weights 1 - 0 = 1 + 0 = 1)
    tiny = phase_rates(theta, GENERAL, EPS, OMEGA, bc, asymmetry=5e-324)
    assert np.array_equal(tiny, expected)


def test_zero_flags_give_todays_ensemble() -> None:
    kw = {"bc": "periodic", "seed": 4, "t_max": 2000.0}
    today = run_phase_model_ensemble(10, 6, PAPER, **kw)
    flagged = run_phase_model_ensemble(10, 6, PAPER, asymmetry=0.0, freq_spread=0.0, **kw)
    assert today.identical(flagged)
    assert "intrinsic_frequencies" not in today
    assert "asymmetry" not in today.attrs


# ------------------------------------------------------------------ asymmetric coupling
@pytest.mark.parametrize("a", [0.3, -0.7])
@pytest.mark.parametrize(("n", "q"), [(8, 1), (13, -3)])
def test_twisted_states_stay_fixed_points_with_asymmetry(a: float, n: int, q: int) -> None:
    psi0 = 2 * math.pi * q / n
    rates = phase_rates(twisted_state(n, q), GENERAL, EPS, OMEGA, "periodic", asymmetry=a)
    # Omega - omega = eps omega [(1 - a) Gamma(psi_0) + (1 + a) Gamma(-psi_0)] for every j
    expected = EPS * OMEGA * ((1 - a) * GENERAL(psi0) + (1 + a) * GENERAL(-psi0))
    np.testing.assert_allclose(rates, expected, rtol=0, atol=1e-13)


def test_asymmetric_pair_equation() -> None:
    a = 0.4
    psi = np.linspace(-3, 3, 11)
    theta = np.stack([np.zeros_like(psi), psi], axis=1)
    rates = phase_rates(theta, GENERAL, EPS, OMEGA, "open", asymmetry=a)
    # oscillator 1 feels its right neighbour (weight 1 + a), oscillator 2 its left (1 - a)
    np.testing.assert_allclose(rates[:, 0], EPS * OMEGA * (1 + a) * GENERAL(-psi), atol=1e-15)
    np.testing.assert_allclose(rates[:, 1], EPS * OMEGA * (1 - a) * GENERAL(psi), atol=1e-15)


@pytest.mark.parametrize("bc", ["periodic", "open"])
def test_mirror_image_flips_the_asymmetry(bc: str) -> None:
    # j -> N - 1 - j swaps the two neighbours: a run with a, mirrored, is the run with -a
    theta0 = np.stack([initial_phases(derive_seed(2, 9, bc, k), 9) for k in range(4)])
    right = integrate_phase_model(theta0, PAPER, bc=bc, asymmetry=0.35, t_max=300.0, tol=0.0)
    left = integrate_phase_model(theta0[:, ::-1], PAPER, bc=bc, asymmetry=-0.35, t_max=300.0,
                                 tol=0.0)
    np.testing.assert_allclose(left.phi[:, ::-1], right.phi, rtol=0, atol=1e-9)


def _share_positive(a: float) -> tuple[int, int]:
    ds = run_phase_model_ensemble(12, 200, PAPER, seed=7, asymmetry=a, t_max=5000.0)
    assert set(ds["state"].values) == {"twisted"}
    q = ds["winding"].values
    return int(np.sum(q > 0)), int(np.sum(q != 0))


def test_asymmetry_biases_the_wave_direction() -> None:
    """Share of n > 0 among metachronal (twisted, n != 0) states of a ring of 12, 200 samples."""
    shares = {a: _share_positive(a) for a in (0.0, 0.05, -0.05, 0.2, -0.2)}
    lo, hi = wilson_interval(*shares[0.0])
    assert lo < 0.5 < hi  # symmetric coupling: both directions equally likely
    for a in (0.05, 0.2):
        _lo_plus, hi_plus = wilson_interval(*shares[a])
        lo_minus, _hi_minus = wilson_interval(*shares[-a])
        assert hi_plus < 0.5 < lo_minus  # a > 0 favours n < 0, a < 0 favours n > 0
    # ... more so for a larger |a|
    assert shares[0.2][0] / shares[0.2][1] < shares[0.05][0] / shares[0.05][1]
    assert shares[-0.2][0] / shares[-0.2][1] > shares[-0.05][0] / shares[-0.05][1]


# ------------------------------------------------------------------ frequency disorder
def test_intrinsic_frequencies_come_from_the_seed() -> None:
    eta = frequency_deviates(123, 7)
    np.testing.assert_array_equal(intrinsic_frequencies(123, 7, 1.1, 0.2),
                                  1.1 * (1.0 + 0.2 * eta))
    np.testing.assert_array_equal(intrinsic_frequencies(123, 7, 1.1, 0.0), np.full(7, 1.1))
    # a stream of its own: not the initial phases' generator
    assert not np.allclose(eta, np.random.default_rng(123).standard_normal(7))
    ds = run_phase_model_ensemble(7, 3, PAPER, seed=5, freq_spread=0.2, t_max=10.0)
    for k in range(3):
        np.testing.assert_array_equal(
            ds["intrinsic_frequencies"].values[k],
            intrinsic_frequencies(derive_seed(5, 7, "periodic", k), 7, OMEGA, 0.2))


def test_locking_threshold_formula() -> None:
    w = np.array([1.0, 1.3, 0.8, 0.9])  # mean 1: partial sums 0, 0.3, 0.1
    assert locking_threshold(w) == pytest.approx(0.3, abs=1e-15)


@pytest.mark.parametrize("k", range(5))
def test_disordered_chain_locks_iff_coupling_exceeds_the_threshold(k: int) -> None:
    """Strogatz & Mirollo (1988), sample by sample, 2 % above and below the threshold."""
    n, eps, spread = 8, 0.4, 0.05
    seed_k = derive_seed(9, n, "open", k)
    threshold = locking_threshold(intrinsic_frequencies(seed_k, n, OMEGA, spread))
    coupling = eps * OMEGA  # K = eps omega A with A = 1
    locked = {}
    for factor in (1.02, 0.98):
        # omega_j - mean omega scales with s: K / threshold = factor when s = spread * ratio
        s = spread * coupling / (factor * threshold)
        ds = run_phase_model_ensemble(n, 0, PURE_SIN, samples=[k], bc="open", eps=eps,
                                      seed=9, freq_spread=float(s), t_max=1500.0)
        got = locking_threshold(ds["intrinsic_frequencies"].values[0])
        assert coupling / got == pytest.approx(factor, rel=1e-12)
        locked[factor] = bool(ds["converged"].values[0])
        t_final = float(ds["t_final"].values[0])
    # above threshold it locks by t ~ 400; below, it still drifts at t_max = 1500
    assert locked == {1.02: True, 0.98: False}
    assert t_final == pytest.approx(1500, abs=1)


def test_mean_locking_threshold_approaches_the_brownian_bridge() -> None:
    """mean threshold / (omega s sqrt(N_c)) -> E sup|bridge| = sqrt(pi/2) ln 2 = 0.8687."""
    assert pytest.approx(0.868731, abs=1e-6) == BRIDGE_SUP_MEAN
    sizes, spread, n_real = np.array([10, 40, 160, 640]), 0.05, 4000
    means, errors = [], []
    for n in sizes:
        w = np.stack([intrinsic_frequencies(derive_seed(3, int(n), "open", k), int(n), OMEGA,
                                            spread) for k in range(n_real)])
        ratio = locking_threshold(w) / (OMEGA * spread * math.sqrt(n))
        means.append(ratio.mean())
        errors.append(ratio.std(ddof=1) / math.sqrt(n_real))
    m, e = np.array(means), np.array(errors)
    assert np.all(np.diff(m) > 0)
    assert np.all(m < BRIDGE_SUP_MEAN)
    # weighted fit m = c0 + c1 / sqrt(N): the discrete walk misses the sup by O(N^-1/2)
    design = np.stack([np.ones(sizes.size), 1 / np.sqrt(sizes)], axis=1) / e[:, None]
    coef, *_ = np.linalg.lstsq(design, m / e, rcond=None)
    cov = np.linalg.inv(design.T @ design)
    c0_err = math.sqrt(cov[0, 0])
    assert c0_err < 0.01
    assert abs(coef[0] - BRIDGE_SUP_MEAN) < 3 * c0_err


def test_adler_slip_rate_of_a_detuned_pair() -> None:
    """d psi/dt = Delta - K sin psi slips at sqrt(Delta^2 - K^2) / 2 pi when |Delta| > K."""
    seed_k = derive_seed(1, 2, "open", 0)
    eta = frequency_deviates(seed_k, 2)
    spread = 0.5
    delta = OMEGA * spread * (eta[1] - eta[0])
    eps = abs(delta) / (2 * OMEGA) / 1.25  # K = 2 eps omega = |Delta| / 1.25
    res = run_noisy_ensemble(2, 1, PURE_SIN, bc="open", eps=eps, seed=1, freq_spread=spread,
                             t_max=1000.0, burn_in=50.0, dt=0.1)
    rate = math.sqrt(delta**2 - (2 * eps * OMEGA) ** 2) / (2 * math.pi)
    t_avg = 1000.0 - 50.0
    assert res.phase_slips[0] == pytest.approx(rate, abs=1.0 / t_avg)  # one slip in t_avg
    assert rate * t_avg > 20
    assert not res.locked[0]
    # 5 % above the locking threshold no slip happens and the pair locks
    locked = run_noisy_ensemble(2, 1, PURE_SIN, bc="open", eps=abs(delta) / (2 * OMEGA) * 1.05,
                                seed=1, freq_spread=spread, t_max=1000.0, dt=0.1)
    assert locked.phase_slips[0] == 0.0
    assert bool(locked.locked[0])


def test_heun_without_noise_is_second_order() -> None:
    """Noise-free pair, Gamma = -sin: tan(psi/2) = tan(psi_0/2) exp(-K t), K = 2 eps omega."""
    psi0, t_end, k_rate = 2.5, 3.0, 2 * EPS * OMEGA
    exact = 2 * math.atan(math.tan(psi0 / 2) * math.exp(-k_rate * t_end))
    errors = []
    for dt in (0.1, 0.05, 0.025):
        steps = round(t_end / dt)
        model = NoisyModel(gamma=PURE_SIN, eps=EPS, omega=OMEGA, bc="open", noise=0.0,
                           asymmetry=0.0, detuning=np.zeros((1, 2)),
                           keys=noise_key(0)[None], dt=dt, burn_steps=0, total_steps=steps)
        final = advance(model, start_state(np.array([[0.0, psi0]]), "open"), steps)
        errors.append(abs(float(final.phi[0, 1] - final.phi[0, 0]) - exact))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    np.testing.assert_allclose(orders, 2.0, atol=0.1)


# ------------------------------------------------------------------ noise
def test_noise_stream_depends_only_on_sample_and_step() -> None:
    keys = np.stack([noise_key(s) for s in (11, 22, 33)])
    whole = standard_increments(keys, 100, 700, 5)  # spans blocks 0 .. 3
    split = np.concatenate([standard_increments(keys, 100, 413, 5),
                            standard_increments(keys, 513, 287, 5)])
    assert np.array_equal(whole, split)
    alone = standard_increments(keys[1:2], 100, 700, 5)
    assert np.array_equal(alone[:, 0], whole[:, 1])
    assert not np.array_equal(whole[:, 0], whole[:, 1])
    assert NOISE_BLOCK == 256
    # standard normals: 10500 draws, mean and variance within 4 standard errors
    assert abs(whole.mean()) < 4 / math.sqrt(whole.size)
    assert abs(whole.var() - 1.0) < 4 * math.sqrt(2 / whole.size)


def test_noisy_run_resumes_bit_identically() -> None:
    n, bc = 6, "periodic"
    seeds = [derive_seed(3, n, bc, k) for k in range(3)]
    model = NoisyModel(gamma=PAPER, eps=EPS, omega=OMEGA, bc=bc, noise=0.05, asymmetry=0.2,
                       detuning=np.stack([intrinsic_frequencies(s, n, OMEGA, 0.1) - OMEGA
                                          for s in seeds]),
                       keys=np.stack([noise_key(s) for s in seeds]), dt=0.05, burn_steps=300,
                       total_steps=1500)
    start = start_state(np.stack([initial_phases(s, n) for s in seeds]), bc)
    once = advance(model, start, 1500)
    pieces = start
    for chunk in (1, 299, 131, 500, 569):
        pieces = advance(model, pieces, chunk)
    assert pieces.step == once.step == 1500
    for field in ("phi", "cos_sum", "order_sum", "slip_ref", "slips", "window_slips"):
        assert np.array_equal(getattr(pieces, field), getattr(once, field)), field


def test_noisy_ensemble_is_batch_independent() -> None:
    kw = {"bc": "open", "seed": 2, "noise": 0.1, "freq_spread": 0.05, "t_max": 60.0}
    full = run_noisy_ensemble(5, 4, PAPER, **kw)
    part = run_noisy_ensemble(5, 0, PAPER, samples=[3, 1], **kw)
    for name in ("mean_cos_psi", "order_parameter", "phase_slips", "psi",
                 "intrinsic_frequencies"):
        assert np.array_equal(getattr(part, name), getattr(full, name)[[3, 1]]), name
    assert list(part.seeds) == [derive_seed(2, 5, "open", k) for k in (3, 1)]


def test_noisy_pair_mean_cos_psi_is_the_bessel_ratio() -> None:
    """d psi = -K sin psi dt + sqrt(4 D) dW: <cos psi> = I_1(K/2D) / I_0(K/2D) (K/2D = 2)."""
    k_rate = 2 * EPS * OMEGA  # K = 2 A eps omega, A = 1, alpha = 0
    noise = k_rate / 4  # K / 2D = 2
    assert i1(2.0) / i0(2.0) == pytest.approx(0.6978, abs=1e-4)
    res = run_noisy_ensemble(2, 512, PURE_SIN, bc="open", eps=EPS, omega=OMEGA, seed=1,
                             noise=noise, t_max=400.0, burn_in=20.0)
    assert res.params["dt"] == pytest.approx(noisy_time_step(PURE_SIN, EPS, OMEGA, noise))
    # 512 independent samples: the standard error of their mean is measured, not assumed
    sem = res.mean_cos_psi.std(ddof=1) / math.sqrt(512)
    assert sem < 0.002
    assert abs(res.mean_cos_psi.mean() - i1(2.0) / i0(2.0)) < 4 * sem
    # the pair diffuses through psi = pi now and then: slips are counted, none lock
    assert 0.0 < res.phase_slips.mean() < 0.05


# ------------------------------------------------------------------ command line
def _cli(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[int, str, str]:
    from metachron.cli.main import main

    rc = main(["phase-model", *argv])
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def test_cli_zero_flags_are_the_paper_model(capsys: pytest.CaptureFixture[str],
                                            tmp_path: Path) -> None:
    base = ["--n-flagella", "6", "--samples", "4", "--seed", "2", "--t-max", "2000", "--json"]
    rc0, plain, _ = _cli(capsys, [*base, "--out", str(tmp_path / "a.nc")])
    rc1, flagged, _ = _cli(capsys, [*base, "--noise", "0", "--freq-spread", "0",
                                    "--asymmetry", "0", "--out", str(tmp_path / "b.nc")])
    assert rc0 == rc1 == 0
    assert plain == flagged
    with xr.open_dataset(tmp_path / "a.nc") as a, xr.open_dataset(tmp_path / "b.nc") as b:
        assert a.identical(b)


def test_cli_noisy_json(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "noisy.nc"
    rc, text, _ = _cli(capsys, ["--n-flagella", "4", "5", "--samples", "3", "--seed", "6",
                                "--bc", "open", "--noise", "0.02", "--freq-spread", "0.1",
                                "--asymmetry", "-0.3", "--t-max", "50", "--burn-in", "10",
                                "--json", "--out", str(out)])
    assert rc == 0
    d = json.loads(text)
    assert (d["noise"], d["freq_spread"], d["asymmetry"]) == (0.02, 0.1, -0.3)
    assert [r["n_flagella"] for r in d["results"]] == [4, 5]
    direct = run_noisy_ensemble(5, 3, PAPER, bc="open", seed=6, noise=0.02, freq_spread=0.1,
                                asymmetry=-0.3, t_max=50.0, burn_in=10.0)
    entry = d["results"][1]
    assert entry["mean_cos_psi"] == float(np.mean(direct.mean_cos_psi))
    assert entry["order_parameter"] == float(np.mean(direct.order_parameter))
    assert len(entry["samples"]) == 3
    for k, sample in enumerate(entry["samples"]):
        assert sample["seed"] == derive_seed(6, 5, "open", k)
        assert sample["intrinsic_frequencies"] == list(direct.intrinsic_frequencies[k])
        assert sample["mean_cos_psi"] == float(direct.mean_cos_psi[k])
        assert sample["phase_slips"] == float(direct.phase_slips[k])
        assert sample["locked"] == bool(direct.locked[k])
    with xr.open_dataset(out) as ds:
        assert ds.sizes["run"] == 6
        np.testing.assert_array_equal(ds["intrinsic_frequencies"].values[3:],
                                      direct.intrinsic_frequencies)
        assert np.isnan(ds["intrinsic_frequencies"].values[0, 4])
        assert ds.attrs["noise"] == 0.02


@pytest.mark.parametrize(("flags", "message"), [
    (["--noise", "-0.5"], "--noise = -0.5 is not allowed: must be a number D in [0, 1000]"),
    (["--freq-spread", "-1"], "--freq-spread = -1.0 is not allowed: must be a number s with"),
    (["--freq-spread", "1"], "--freq-spread = 1.0 is not allowed: must be a number s with"),
    (["--asymmetry", "1"], "--asymmetry = 1.0 is not allowed: must satisfy -1 < a < 1"),
    (["--asymmetry", "-1.5"], "--asymmetry = -1.5 is not allowed: must satisfy -1 < a < 1"),
    (["--noise", "0.1", "--burn-in", "100"], "--burn-in = 100.0 is not allowed: must satisfy"),
    (["--burn-in", "1"], "--burn-in = 1.0 is not allowed: only with --noise > 0"),
])
def test_cli_refuses_bad_robustness_flags(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                          flags: list[str], message: str) -> None:
    out = tmp_path / "x.nc"
    rc, text, err = _cli(capsys, ["--n-flagella", "4", "--t-max", "100", "--out", str(out),
                                  *flags])
    assert rc == 2
    assert message in err
    assert len(err.strip().splitlines()) == 1
    assert text == ""
    assert not out.exists()


# ------------------------------------------------------------------ synchronization time
def test_asymmetry_makes_chain_synchronization_linear_in_length() -> None:
    """Hickey, Golestanian & Vilfan (2023): time to R >= 0.9 ~ N_c^2 reciprocal, ~ N_c with a."""
    sizes = np.array([16, 32, 64])
    mean_times = {}
    for a in (0.0, 0.3):
        times = []
        for n in sizes:
            _, t = synchronization_times(int(n), 16, PURE_SIN, seed=1, asymmetry=a)
            assert not np.isnan(t).any()
            times.append(t.mean())
        mean_times[a] = np.array(times)
    symmetric = scaling_exponent(sizes, mean_times[0.0])
    asymmetric = scaling_exponent(sizes, mean_times[0.3])
    assert 1.8 < symmetric < 2.8  # measured 2.33 (16 samples per size)
    assert 0.9 < asymmetric < 1.5  # measured 1.32
    assert np.all(mean_times[0.3] < mean_times[0.0])


@pytest.mark.parametrize("q", [0, 1])
def test_weak_noise_around_a_twisted_ring_state(q: int) -> None:
    """Linear limit: <dpsi^2> = (N_c - 1)/N_c * D / (K cos psi_0), K = eps omega (alpha = 0),

    so <cos psi> = cos psi_0 exp(-<dpsi^2>/2) up to O(<dpsi^2>^2) (measured offsets 3e-4 for
    q = 0 and 6e-4 for q = 1, N_c = 10, D = 0.02).
    """
    n, samples, noise, k_rate = 10, 64, 0.02, EPS * OMEGA
    model = NoisyModel(gamma=PURE_SIN, eps=EPS, omega=OMEGA, bc="periodic", noise=noise,
                       asymmetry=0.0, detuning=np.zeros((samples, n)),
                       keys=np.stack([noise_key(1000 + s) for s in range(samples)]), dt=0.1,
                       burn_steps=200, total_steps=4000)
    final = advance(model, start_state(np.tile(twisted_state(n, q), (samples, 1)), "periodic"),
                    4000)
    mean_cos = final.cos_sum / (4000 - 200)
    psi0 = 2 * math.pi * q / n
    variance = (n - 1) / n * noise / (k_rate * math.cos(psi0))
    sem = mean_cos.std(ddof=1) / math.sqrt(samples)
    assert sem < 2e-4
    assert abs(mean_cos.mean() - math.cos(psi0) * math.exp(-variance / 2)) < 1.5e-3 + 4 * sem
    assert int(final.slips.sum()) == 0  # the twisted state is kept: no slip
