"""Noise, frequency disorder and tilted coupling on carpets: exact checks on both carpet paths
(the modal one and the torus's physical one, schemes/torus.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from metachron.coupling import asymmetric_adjacency
from metachron.errors import ParameterError
from metachron.lattice import AsymmetricLatticeBasis, Lattice, run_lattice
from metachron.model import ArrayModel
from metachron.noise import NOISE_CHUNK, NoiseSource, standard_increments, stream_key
from metachron.params import ModelParams
from metachron.schemes import get_scheme
from metachron.schemes.torus import PhysicalTorusSBDF2
from metachron.seeding import frequency_deviates, initial_phases
from metachron.simulate import simulate
from test_phase_robust_simulation import stationary_covariances


def _stepper(params: ModelParams, scheme: str = "sbdf2", *, embed: bool = True,
             zero: bool = False):  # type: ignore[no-untyped-def]
    model = ArrayModel(params)
    h0 = (np.zeros(model.shape) if zero
          else model.initial_condition(initial_phases(params.seed, params.n_flagella)))
    if scheme == "sbdf2":
        return get_scheme(scheme)(model, 2e-3, h0, embed=embed)
    return get_scheme(scheme)(model, 2e-3, h0)


# ------------------------------------------------------------------ a one-row lattice is 1D
@pytest.mark.parametrize(("bc", "asymmetry"), [("periodic", 0.0), ("periodic", 0.3),
                                               ("open", 0.0)])
@pytest.mark.parametrize("scheme", ["sbdf2", "imex-euler"])
def test_one_row_noisy_disordered_carpet_is_the_1d_array(bc: str, asymmetry: float,
                                                         scheme: str) -> None:
    """A 1xN square lattice draws the 1D array's eta_j and noise (keyed on the flat site
    index) and gives its h to round-off: measured 3e-15 relative (the 2D transforms of one
    row are the 1D ones by another route)."""
    n, fields = 8, {"eps": 0.3, "seed": 4, "amplitude": 1e-5, "noise": 1e-4,
                    "freq_spread": 0.2, "asymmetry": asymmetry}
    carpet_p = ModelParams.carpet("square", (1, n), bc=f"periodic,{bc}", **fields)
    chain_p = ModelParams(n_flagella=n, bc=bc, **fields)  # type: ignore[arg-type]
    np.testing.assert_array_equal(carpet_p.eta, chain_p.eta)
    np.testing.assert_array_equal(carpet_p.eta, frequency_deviates(4, n))
    carpet = simulate(carpet_p, 6.0, scheme=scheme, record_every=0.5)
    chain = simulate(chain_p, 6.0, scheme=scheme, record_every=0.5)
    scale = np.abs(chain.h).max()
    assert scale > 1e-2  # beating, not the initial amplitude
    np.testing.assert_allclose(carpet.h, chain.h, rtol=0, atol=1e-11 * scale)
    # the noise matters at this tolerance: another seed's noise is another run
    other = simulate(carpet_p.replace(seed=5), 6.0, scheme=scheme, record_every=0.5)
    assert np.abs(other.h - carpet.h).max() > 1e-3 * scale


# ------------------------------------------------------------------ resuming
def test_physical_torus_state_carries_the_noise_step() -> None:
    params = ModelParams.carpet("square", (8, 8), eps=0.2, noise=1e-4, amplitude=1e-5)
    whole, first = _stepper(params), _stepper(params)
    whole.advance(300)
    first.advance(120)
    state = first.get_state()
    assert set(state) == {"h", "h_prev", "cubic_prev", "noise_step"}
    assert state["noise_step"].flat[0] == 120.0
    second = _stepper(params)
    second.set_state(state)
    second.advance(180)
    np.testing.assert_array_equal(second.h, whole.h)


# ------------------------------------------------------------------ the OU variance
def _carpet_variances(params: ModelParams, dt: float,
                      scheme: str) -> tuple[np.ndarray, np.ndarray]:
    """Diagonals of :func:`stationary_covariances` of a carpet, shape ``(N_c, n)``: dense for
    a tilted one; mode by mode for a symmetric one (its orthonormal modes ``Q`` decouple, each
    with its gain ``g_k``: ``var[j, i] = sum_k Q[j, k]^2 cov_k[i, i]``)."""
    model = ArrayModel(params)
    s2 = 2 * params.noise / model.grid.dx
    if params.asymmetry != 0:
        adjacency = params.geometry.adjacency().toarray()
        gain = np.linalg.inv(np.eye(params.n_flagella) - params.eps * adjacency)
        pair = stationary_covariances(gain, model.linear, s2, dt, scheme)
        cont, disc = (np.diag(c).reshape(model.shape) for c in pair)
        return cont, disc
    unique, index = np.unique(np.round(model.gains, 12), return_inverse=True)
    per_gain = [stationary_covariances(np.array([[g]]), model.linear, s2, dt, scheme)
                for g in unique]
    weights = np.asarray(params.geometry.basis.vectors) ** 2  # type: ignore[attr-defined]
    cont = weights @ np.array([np.diag(per_gain[i][0]) for i in index])
    disc = weights @ np.array([np.diag(per_gain[i][1]) for i in index])
    return cont, disc


#: A short damped flagellum (slowest linear rate 1.75) with weak noise: the linear, damped part
#: of Eq. 1 driven by white noise, an Ornstein-Uhlenbeck process (as tests/
#: test_phase_robust_simulation.py's ring). A tilted 4x4 torus exercises the pairwise solve.
OU_FIELDS = {"length": 2.4, "dx": 0.3, "noise": 1e-6, "seed": 3}
OU_TILTED = ModelParams.carpet("square", (4, 4), eps=0.1, asymmetry=0.3, **OU_FIELDS)
OU_TORUS = ModelParams.carpet("square", (8, 8), eps=0.1, **OU_FIELDS)


@pytest.mark.parametrize("scheme", ["sbdf2", "imex-euler"])
def test_carpet_recursion_variance_converges_to_the_ou_value(scheme: str) -> None:
    small = ModelParams.carpet("square", (2, 3), eps=0.15, asymmetry=0.3, **OU_FIELDS)
    rel = []
    for dt in (2e-3, 1e-3, 5e-4):
        continuous, discrete = _carpet_variances(small, dt, scheme)
        rel.append(discrete.sum() / continuous.sum() - 1)
    orders = np.log2(np.abs(rel[:-1]) / np.abs(rel[1:]))
    # order 1 in the stationary variance, as on the ring
    assert np.all(orders > 0.8)
    assert abs(rel[0]) < (1e-3 if scheme == "sbdf2" else 1e-2)


@pytest.mark.parametrize(("params", "scheme"), [
    (OU_TORUS, "sbdf2"),  # the physical torus path: 8 s
    # the modal path's pairwise solve: 20-25 s each on the shared 2-core machine
    pytest.param(OU_TILTED, "sbdf2", marks=pytest.mark.slow),
    pytest.param(OU_TILTED, "imex-euler", marks=pytest.mark.slow),
])
def test_noisy_carpet_has_the_ou_stationary_variance(params: ModelParams, scheme: str) -> None:
    """Sampled ``h^2`` against the diagonal of the scheme's exact stationary covariance,
    element by element (as the 1D ring's test): 8 batch means of 4000 steps after a burn-in
    of 1500 steps (3 slowest relaxation times)."""
    dt = 2e-3
    stepper = _stepper(params, scheme, zero=True)
    if params.n_flagella == 64:
        assert isinstance(stepper._ring, PhysicalTorusSBDF2)
    _, variance = _carpet_variances(params, dt, scheme)
    blocks, per = 8, 4000
    sums = np.zeros((blocks, *variance.shape))
    stepper.advance(1500)
    for b in range(blocks):
        for _ in range(per):
            stepper.step()
            sums[b] += stepper.h**2
    ratios = (sums / per / variance).reshape(blocks, -1).mean(axis=1)
    ratio, sem = float(ratios.mean()), float(ratios.std(ddof=1) / math.sqrt(blocks))
    # measured: torus 0.996 (sem 0.018), tilted 4x4 sbdf2 1.004 (sem 0.031)
    assert sem < 0.04
    assert abs(ratio - 1.0) < 4 * sem


# ------------------------------------------------------------------ tilted coupling
TILTED = [Lattice("square", (3, 4), "periodic", asymmetry=0.37),
          Lattice("square", (4, 5), "open,periodic", asymmetry=-0.6),
          Lattice("square", (1, 7), "periodic", asymmetry=0.37),
          Lattice("square", (3, 2), "periodic", asymmetry=0.37),
          Lattice("square", (2, 3), "periodic", asymmetry=0.37),
          Lattice("square", (5, 1), "periodic", asymmetry=0.37),
          Lattice("square", (4, 6), "periodic", asymmetry=0.9)]


@pytest.mark.parametrize("lat", TILTED, ids=lambda lat: lat.describe())
def test_tilted_coupling_solve_equals_a_dense_solve(lat: Lattice) -> None:
    a = lat.asymmetry
    matrix = lat.adjacency().toarray()
    row, col = lat.row_col(np.arange(lat.n_sites))
    if lat.cols > 2:  # (A_a h)_(r,c) = (1 + a) h_(r,c+1) + (1 - a) h_(r,c-1) + rows' terms
        right = lat.site(row, (col + 1) % lat.cols)
        assert np.allclose(matrix[np.arange(lat.n_sites), right], 1 + a, atol=0)
    # the row sums, hence the in-phase mode's eigenvalue, are those of a = 0
    sym = Lattice("square", lat.shape, lat.bc).adjacency().toarray()
    np.testing.assert_array_equal(matrix.sum(axis=1), sym.sum(axis=1))
    eps = 0.8 * lat.max_coupling
    rhs = np.random.default_rng(lat.n_sites).standard_normal((2, lat.n_sites, 5))
    y = lat.solve(eps, rhs)
    assert y.dtype == np.float64
    np.testing.assert_allclose(y, np.linalg.solve(np.eye(lat.n_sites) - eps * matrix, rhs),
                               rtol=0, atol=1e-12)
    exact = np.linalg.eigvals(matrix)
    mine = np.asarray(lat.eigenvalues, dtype=complex)
    assert np.max(np.min(np.abs(mine[:, None] - exact[None, :]), axis=1)) < 1e-10
    # the largest eps: I - eps A_a singular there
    assert lat.max_coupling == pytest.approx(1 / np.max(exact.real), rel=1e-12)
    assert abs(np.linalg.det(np.eye(lat.n_sites) - lat.max_coupling * matrix)) < 1e-9


def test_one_row_tilted_lattice_is_the_tilted_ring() -> None:
    lat = Lattice("square", (1, 9), "periodic", asymmetry=0.4)
    assert isinstance(lat.basis, AsymmetricLatticeBasis)
    np.testing.assert_array_equal(lat.adjacency().toarray(),
                                  asymmetric_adjacency(9, "periodic", 0.4))
    chain = Lattice.from_1d(9, "periodic", asymmetry=0.4)
    np.testing.assert_allclose(lat.eigenvalues, chain.eigenvalues, rtol=0, atol=1e-15)


def test_tilted_max_coupling() -> None:
    assert Lattice("square", (6, 6), "periodic", asymmetry=0.5).max_coupling == 0.25
    open_rows = Lattice("square", (5, 6), "open,periodic", asymmetry=0.5)
    assert open_rows.max_coupling == pytest.approx(1 / (2 + 2 * math.cos(math.pi / 6)),
                                                   rel=1e-14)
    with pytest.raises(ParameterError, match=r"^eps = 0\.25 is not allowed: must satisfy "
                       r"0 <= eps < 0\.25 = 1/max Re mu\(A_a\) \(square 6x6 periodic,periodic "
                       r"asymmetry 0\.5\)$"):
        ModelParams.carpet("square", (6, 6), eps=0.25, asymmetry=0.5)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"kind": "hex", "shape": (4, 4)}, "not on a hexagonal one"),
    ({"kind": "square", "shape": (4, 4), "bc": "periodic,open"},
     r"needs a periodic column axis \(square 4x4 periodic,open"),
    ({"kind": "square", "shape": (6, 6), "coupling_range": 2}, "needs coupling_range = 1"),
])
def test_unsupported_tilts_are_refused_in_one_line(kwargs: dict, match: str) -> None:
    with pytest.raises(ParameterError, match=f"^asymmetry = 0.2 is not allowed: .*{match}"
                       ) as err:
        Lattice(asymmetry=0.2, **kwargs)
    assert "\n" not in str(err.value)


def test_schemes_without_the_paired_solve_refuse_a_tilted_carpet() -> None:
    params = ModelParams.carpet("square", (3, 4), eps=0.1, asymmetry=0.2)
    with pytest.raises(ParameterError, match="asymmetry on a carpet needs scheme imex-euler"):
        simulate(params, 0.01, scheme="sbdf3", dt=1e-3)


def test_tilt_changes_a_carpet_run_and_its_file_keeps_the_lattice() -> None:
    base = ModelParams.carpet("square", (3, 4), eps=0.15, amplitude=1e-6, seed=4)
    sym = simulate(base, 0.4, dt=2e-3).final_state
    run = simulate(base.replace(asymmetry=0.3), 0.4, dt=2e-3)
    assert np.max(np.abs(run.final_state - sym)) > 1e-3 * np.max(np.abs(sym))
    ds = run.to_dataset()
    assert run_lattice(ds.attrs) == base.replace(asymmetry=0.3).geometry
    assert run_lattice(ds.attrs).asymmetry == 0.3
    ring = simulate(ModelParams(n_flagella=5, asymmetry=-0.2), 0.01, dt=2e-3).to_dataset()
    assert run_lattice(ring.attrs) == Lattice.from_1d(5, "periodic", asymmetry=-0.2)


# ------------------------------------------------------------------ the noise draws
def test_noise_source_draws_the_streams_in_chunks_in_any_order() -> None:
    """The simulation's source holds two chunks of steps, not a block of 256 (2.7 GB for a
    128 x 128 carpet): its draws equal :func:`standard_increments` (the streams' definition)
    at every step, asked for in order, backwards, across blocks and at random."""
    keys = np.stack([stream_key(5, 2, j) for j in range(3)])
    reference = standard_increments(keys, 0, 800, 7)
    source = NoiseSource(keys, 7)
    rng = np.random.default_rng(1)
    order = [*range(800), 3, 700, 699, 255, 256, 0, 511, 512, 513, *range(600, 0, -7),
             *rng.integers(0, 800, 300)]
    for step in order:
        np.testing.assert_array_equal(source.at(int(step)), reference[step])
    assert len(source._chunks) <= 2
    assert 256 % NOISE_CHUNK == 0
