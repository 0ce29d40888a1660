"""Noise, frequency disorder and asymmetric coupling in the simulation of Eq. 1: exact checks."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from metachron.coupling import asymmetric_adjacency, asymmetric_basis
from metachron.errors import ParameterError
from metachron.io import read_checkpoint
from metachron.model import ArrayModel
from metachron.params import ModelParams
from metachron.phase.disorder import frequency_deviates
from metachron.schemes import get_scheme
from metachron.simulate import simulate
from test_checkpoint import Interrupt


# ------------------------------------------------------------------ parameters
@pytest.mark.parametrize(("fields", "message"), [
    ({"noise": -0.1}, "noise = -0.1 is not allowed: the noise intensity D must be in [0, 1000]"),
    ({"noise": 1e308}, "noise = 1e+308 is not allowed: the noise intensity D must be in [0,"),
    ({"freq_spread": 1.0}, "freq_spread = 1.0 is not allowed: the frequency spread s must"),
    ({"noise": math.nan}, "noise = nan is not allowed: must be finite"),
    ({"freq_spread": -1.0}, "freq_spread = -1.0 is not allowed: the frequency spread s"),
    ({"asymmetry": 1.0}, "asymmetry = 1.0 is not allowed: the asymmetry a must satisfy -1 < a"),
    ({"asymmetry": -1.0}, "asymmetry = -1.0 is not allowed: the asymmetry a must satisfy"),
    ({"asymmetry": 0.2, "coupling_range": 2, "n_flagella": 10},
     "asymmetry = 0.2 is not allowed: needs coupling_range = 1"),
    ({"asymmetry": 0.9, "bc": "open", "n_flagella": 30},
     "asymmetry = 0.9 is not allowed: an open chain's mode transform has condition number"),
    ({"freq_spread": 0.9, "n_flagella": 30},
     "freq_spread = 0.9 is not allowed: every advection speed c (1 + s eta_j) must be > 0"),
    ({"asymmetry": 0.6, "bc": "open", "n_flagella": 10, "eps": 0.66},
     "eps = 0.66 is not allowed: must satisfy 0 <= eps < 0.65"),
])
def test_bad_extension_parameters_are_refused_in_one_line(fields: dict[str, object],
                                                          message: str) -> None:
    with pytest.raises(ParameterError) as err:
        ModelParams(**fields)  # type: ignore[arg-type]
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_asymmetry_moves_the_singular_coupling_of_a_chain() -> None:
    # mu_k = 2 sqrt(1 - a^2) cos(pi k / (N + 1)): I - eps A_a is singular at eps = 1/mu_1
    n, a = 10, 0.6
    bound = 1 / (2 * math.sqrt(1 - a * a) * math.cos(math.pi / (n + 1)))
    assert np.linalg.det(np.eye(n) - bound * asymmetric_adjacency(n, "open", a)) == \
        pytest.approx(0.0, abs=1e-12)
    assert ModelParams(n_flagella=n, bc="open", eps=0.55, asymmetry=a).eps == 0.55
    with pytest.raises(ParameterError, match=r"eps = 0\.55 is not allowed"):
        ModelParams(n_flagella=n, bc="open", eps=0.55)  # symmetric bound 1/(2 cos(pi/11))
    with pytest.raises(ParameterError, match=re.escape(f"eps < {bound:.6g}")):
        ModelParams(n_flagella=n, bc="open", eps=bound, asymmetry=a)


# ------------------------------------------------------------------ coupling solve
@pytest.mark.parametrize(("bc", "n"), [("periodic", 1), ("periodic", 2), ("periodic", 3),
                                       ("periodic", 8), ("periodic", 9), ("open", 2),
                                       ("open", 7), ("open", 16)])
def test_asymmetric_coupling_solve_is_exact_and_real(bc: str, n: int) -> None:
    a, eps = 0.37, 0.3
    matrix = np.eye(n) - eps * asymmetric_adjacency(n, bc, a)
    basis = asymmetric_basis(n, bc, a)
    rhs = np.random.default_rng(n).standard_normal((2, n, 6))
    y = basis.solve(eps, rhs)
    assert y.dtype == np.float64
    np.testing.assert_allclose(y, np.linalg.solve(matrix, rhs), rtol=0, atol=1e-12)
    np.testing.assert_allclose(basis.from_modes(basis.to_modes(rhs)), rhs, atol=1e-12)
    # eigenvalues: each mu_k is one of A_a's (complex on a ring)
    exact = np.linalg.eigvals(asymmetric_adjacency(n, bc, a))
    mine = np.asarray(basis.eigenvalues, dtype=complex)
    assert np.max(np.min(np.abs(mine[:, None] - exact[None, :]), axis=1)) < 1e-10


@pytest.mark.parametrize("bc", ["periodic", "open"])
@pytest.mark.parametrize("scheme", ["sbdf2", "imex-euler"])
def test_tiny_asymmetry_continues_the_symmetric_run(bc: str, scheme: str) -> None:
    """The asymmetric solvers (ring pairs, scaled chain modes) at a = 1e-12 give a = 0's run."""
    base = ModelParams(n_flagella=6, bc=bc, amplitude=1e-6, seed=4)
    sym = simulate(base, 0.4, scheme=scheme, dt=2e-3)
    asym = simulate(base.replace(asymmetry=1e-12), 0.4, scheme=scheme, dt=2e-3)
    scale = np.max(np.abs(sym.h))
    assert scale > 0.01
    np.testing.assert_allclose(asym.h, sym.h, rtol=0, atol=1e-9 * scale)


def test_asymmetry_changes_the_run() -> None:
    base = ModelParams(n_flagella=6, amplitude=1e-6, seed=4)
    sym = simulate(base, 0.4, dt=2e-3).final_state
    tilted = simulate(base.replace(asymmetry=0.3), 0.4, dt=2e-3).final_state
    assert np.max(np.abs(tilted - sym)) > 1e-3 * np.max(np.abs(sym))


# ------------------------------------------------------------------ the paper's model
def test_zero_extensions_are_the_paper_bit_for_bit() -> None:
    paper = ModelParams(n_flagella=5, bc="open", seed=2)
    zeros = ModelParams(n_flagella=5, bc="open", seed=2, noise=0.0, freq_spread=0.0,
                        asymmetry=0.0)
    assert not zeros.extended
    assert zeros.to_dict() == paper.to_dict()
    assert not {"noise", "freq_spread", "asymmetry"} & set(paper.to_dict())
    a, b = simulate(paper, 0.5, dt=2e-3), simulate(zeros, 0.5, dt=2e-3)
    assert np.array_equal(a.h, b.h)
    assert a.to_dataset().identical(b.to_dataset())
    # the paper's run keeps the fused kernel (the extensions take the step-by-step path)
    stepper = get_scheme("sbdf2")(ArrayModel(zeros), 2e-3, np.zeros((5, 80)))
    assert stepper._transform is not None


# ------------------------------------------------------------------ frequency disorder
def test_eta_is_drawn_from_the_seed_and_stored() -> None:
    params = ModelParams(n_flagella=4, bc="open", seed=9, freq_spread=0.2)
    np.testing.assert_array_equal(params.eta, frequency_deviates(9, 4))
    ds = simulate(params, 0.02, dt=2e-3).to_dataset()
    np.testing.assert_array_equal(ds["eta"].values, frequency_deviates(9, 4))
    assert ds.attrs["freq_spread"] == 0.2
    assert "eta" not in simulate(params.replace(freq_spread=0.0), 0.02, dt=2e-3).to_dataset()


def test_frequency_disorder_is_advection_at_c_times_one_plus_s_eta() -> None:
    # one flagellum with s eta: the same as the paper's model with c (1 + s eta_0)
    params = ModelParams(n_flagella=1, bc="open", seed=5, freq_spread=0.3, amplitude=1e-6)
    speed = params.c * (1 + 0.3 * params.eta[0])
    model, plain = ArrayModel(params), ArrayModel(params.replace(freq_spread=0.0, c=speed))
    h = model.initial_condition()
    # equal up to the round-off of the stiff terms' cancellation (|D4 h| ~ 1e3 |N(h)| here)
    np.testing.assert_allclose(model.single_rhs(h), plain.single_rhs(h), rtol=0,
                               atol=1e-10 * np.max(np.abs(plain.single_rhs(h))))


@pytest.mark.parametrize("params", [
    ModelParams(n_flagella=3, bc="open", seed=1, freq_spread=0.3, amplitude=1e-6),
    # carpets (tests/test_carpet_extensions.py), symmetric and tilted (the pairwise solve)
    ModelParams.carpet("square", (2, 3), eps=0.15, seed=1, freq_spread=0.3, amplitude=1e-6),
    ModelParams.carpet("square", (2, 3), eps=0.15, seed=1, freq_spread=0.3, amplitude=1e-6,
                       asymmetry=0.3),
], ids=["chain", "carpet", "tilted-carpet"])
def test_sbdf2_keeps_second_order_with_frequency_spread(params: ModelParams) -> None:
    t_end = 1.0
    ref = simulate(params, t_end, dt=1.25e-4).final_state
    errors = [np.max(np.abs(simulate(params, t_end, dt=dt).final_state - ref))
              for dt in (2e-3, 1e-3, 5e-4)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.max(np.abs(ref)) > 0.1  # the cubic term matters
    # measured 2.02 and 2.07 (chain: errors 1.2e-5, 2.8e-6, 6.8e-7; both carpets 2.01, 2.07),
    # as without the spread
    np.testing.assert_allclose(orders, 2.0, atol=0.2)


# ------------------------------------------------------------------ noise
#: A short flagellum whose linear operator is damped (slowest rate 1.75, fastest 1.8e3), with
#: weak noise: the linear, damped part of Eq. 1 driven by white noise, an Ornstein-Uhlenbeck
#: process. Ring of 16 with asymmetry, so the pairwise coupling solve is exercised too.
OU = ModelParams(n_flagella=16, bc="periodic", length=2.4, dx=0.3, eps=0.3, asymmetry=0.3,
                 noise=1e-6, seed=3)


def stationary_covariances(gain: np.ndarray, linear: np.ndarray, s2: float, dt: float,
                           scheme: str) -> tuple[np.ndarray, np.ndarray]:
    """Exact stationary covariances of ``dh = G L h dt + G sqrt(s2) dW``, for the coupling
    inverse ``G`` (sites x sites) and ``L`` along the flagellum: continuous (Lyapunov) and of
    the scheme's recursion (discrete Lyapunov)."""
    size, n = gain.shape[0], linear.shape[0]
    gf, lf, eye = np.kron(gain, np.eye(n)), np.kron(np.eye(size), linear), np.eye(size * n)
    continuous = sla.solve_continuous_lyapunov(gf @ lf, -s2 * gf @ gf.T)
    if scheme == "imex-euler":
        a = np.linalg.inv(eye - dt * gf @ lf)
        q = a @ gf * math.sqrt(s2 * dt)
        return continuous, sla.solve_discrete_lyapunov(a, q @ q.T)
    # SBDF2 with the Buckwar-Winkler increments on the state (h_n, h_{n-1}, xi_{n-1})
    mi, zero = np.linalg.inv(3 * eye - 2 * dt * gf @ lf), np.zeros_like(eye)
    f = np.block([[4 * mi, -mi, -mi @ gf], [eye, zero, zero], [zero, zero, zero]])
    hh = np.vstack([3 * mi @ gf, zero, eye]) * math.sqrt(s2 * dt)
    return continuous, sla.solve_discrete_lyapunov(f, hh @ hh.T)[:size * n, :size * n]


def _ou_covariances(params: ModelParams, dt: float, scheme: str) -> tuple[np.ndarray, ...]:
    """:func:`stationary_covariances` of ``dh = G L h dt + G sqrt(2D/dx) dW`` on a 1D array."""
    model = ArrayModel(params)
    size = params.n_flagella
    g = np.linalg.inv(np.eye(size) - params.eps * asymmetric_adjacency(size, params.bc,
                                                                        params.asymmetry))
    return stationary_covariances(g, model.linear, 2 * params.noise / model.grid.dx, dt, scheme)


@pytest.mark.parametrize("scheme", ["sbdf2", "imex-euler"])
def test_scheme_stationary_variance_converges_to_the_ou_value(scheme: str) -> None:
    small = OU.replace(n_flagella=4)
    rel = []
    for dt in (2e-3, 1e-3, 5e-4):
        continuous, discrete = _ou_covariances(small, dt, scheme)
        rel.append(np.trace(discrete) / np.trace(continuous) - 1)
    orders = np.log2(np.abs(rel[:-1]) / np.abs(rel[1:]))
    # order 1 in the stationary variance (measured: imex-euler 0.87, 0.89; sbdf2 1.05, 1.22)
    assert np.all(orders > 0.8)
    assert abs(rel[0]) < (1e-3 if scheme == "sbdf2" else 1e-2)


def _sampled_variance_ratio(scheme: str) -> tuple[float, float]:
    dt = 2e-3
    model = ArrayModel(OU)
    stepper = get_scheme(scheme)(model, dt, np.zeros(model.shape))
    _, discrete = _ou_covariances(OU, dt, scheme)
    blocks, per = 8, 4000
    sums = np.zeros((blocks, *model.shape))
    stepper.advance(1000)  # burn-in: 1000 dt = 3.5 slowest relaxation times
    for b in range(blocks):
        for _ in range(per):
            stepper.step()
            sums[b] += stepper.h**2
    ratios = (sums.reshape(blocks, -1) / per / np.diag(discrete)).mean(axis=1)
    return float(ratios.mean()), float(ratios.std(ddof=1) / math.sqrt(blocks))


@pytest.mark.parametrize("scheme", [
    "sbdf2", pytest.param("imex-euler", marks=pytest.mark.slow)])
def test_noisy_run_has_the_ou_stationary_variance(scheme: str) -> None:
    ratio, sem = _sampled_variance_ratio(scheme)
    assert sem < 0.04  # measured 0.023 (8 batch means of 4000 steps)
    assert abs(ratio - 1.0) < 4 * sem  # measured 1.026 for both schemes


EXTENDED = {"noise": 1e-4, "freq_spread": 0.1, "seed": 6}
#: A tilted ring, a tilted carpet (modal, pairwise solve) and carpets on the physical torus
#: path, symmetric and tilted (schemes/torus.py, its noise step in the state).
RESUMED = {"ring": ModelParams(n_flagella=3, bc="periodic", asymmetry=0.2, **EXTENDED),
           "tilted-carpet": ModelParams.carpet("square", (3, 4), eps=0.15, asymmetry=0.3,
                                               amplitude=1e-5, **EXTENDED),
           "torus-carpet": ModelParams.carpet("square", (8, 8), eps=0.15, amplitude=1e-5,
                                              **EXTENDED),
           "tilted-torus-carpet": ModelParams.carpet("square", (8, 8), eps=0.15,
                                                     asymmetry=0.3, amplitude=1e-5,
                                                     **EXTENDED)}


@pytest.mark.parametrize(("geometry", "scheme"), [
    ("ring", "sbdf2"), ("ring", "imex-euler"), ("tilted-carpet", "sbdf2"),
    ("tilted-carpet", "imex-euler"), ("torus-carpet", "sbdf2"),
    ("tilted-torus-carpet", "sbdf2")])
def test_noisy_run_resumes_bit_identically(geometry: str, scheme: str, tmp_path: Path) -> None:
    params = RESUMED[geometry]
    dt, kw = 2e-3, {"record_every": 0.02}
    whole = simulate(params, 1000 * dt, scheme=scheme, dt=dt, **kw)
    ckpt = tmp_path / "run.checkpoint.npz"
    with pytest.raises(KeyboardInterrupt):
        simulate(params, 1000 * dt, scheme=scheme, dt=dt, checkpoint=ckpt,
                 checkpoint_every=300 * dt, observers=[Interrupt(dt, 700)], **kw)
    assert read_checkpoint(ckpt)[0]["step"] == 600  # steps 512.. use the second noise block
    resumed = simulate(params, 1000 * dt, scheme=scheme, dt=dt, checkpoint=ckpt,
                       checkpoint_every=300 * dt, resume=True, **kw)
    assert resumed.diagnostics["resumed_from_step"] == 600
    assert np.array_equal(resumed.h, whole.h)
    # the noise is a function of (seed, flagellum, step): another seed, another run
    other = simulate(params.replace(seed=7), 1000 * dt, scheme=scheme, dt=dt, **kw)
    assert not np.array_equal(other.h, whole.h)


@pytest.mark.parametrize("scheme", ["sbdf3", "paper"])
def test_schemes_without_noise_refuse_it(scheme: str) -> None:
    with pytest.raises(ParameterError, match=f"scheme = '{scheme}' is not allowed: noise"):
        simulate(ModelParams(n_flagella=3, noise=1e-3), 0.01, scheme=scheme, dt=1e-5)
    with pytest.raises(ParameterError, match="asymmetry on a ring needs scheme"):
        simulate(ModelParams(n_flagella=3, asymmetry=0.1), 0.01, scheme=scheme, dt=1e-5)


# ------------------------------------------------------------------ command line
def test_cli_simulate_and_ensemble_take_the_flags(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    import xarray as xr

    from metachron.cli.ensemble import spec_from_args
    from metachron.cli.main import build_parser, main

    out = tmp_path / "run.nc"
    assert main(["simulate", "--n-flagella", "4", "--t-end", "0.05", "--noise", "1e-4",
                 "--freq-spread", "0.1", "--asymmetry", "0.2", "--out", str(out)]) == 0
    with xr.open_dataset(out) as ds:
        assert (ds.attrs["noise"], ds.attrs["freq_spread"], ds.attrs["asymmetry"]) == \
            (1e-4, 0.1, 0.2)
        np.testing.assert_array_equal(ds["eta"].values, frequency_deviates(0, 4))
    capsys.readouterr()
    assert main(["simulate", "--n-flagella", "4", "--t-end", "0.05", "--asymmetry", "1.5",
                 "--out", str(tmp_path / "bad.nc")]) == 2
    err = capsys.readouterr().err
    assert "asymmetry = 1.5 is not allowed" in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "bad.nc").exists()
    args = build_parser().parse_args(["ensemble", "--n-flagella", "6", "--samples", "2",
                                      "--out", str(tmp_path / "ens"), "--noise", "0.01",
                                      "--freq-spread", "0.05", "--asymmetry", "-0.2"])
    spec = spec_from_args(args)
    params = dict(spec.model.to_dict())
    assert (params["noise"], params["freq_spread"], params["asymmetry"]) == (0.01, 0.05, -0.2)
