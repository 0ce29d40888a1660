"""Arrays solved inside a ring (capacitance-matrix correction) and SBDF2 on that path."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest

from metachron import transforms
from metachron.coupling import adjacency
from metachron.io import read_checkpoint
from metachron.model import ArrayModel
from metachron.params import ModelParams
from metachron.schemes import embedding
from metachron.schemes.embedding import RingEmbedding, link_corrections, ring_length
from metachron.schemes.imex import SBDF2
from metachron.schemes.kernels import banded_lu, embedded_solve, interleave_bands
from metachron.simulate import simulate

DT = 2e-3


def chain_model(n: int, **kw: float) -> ArrayModel:
    return ArrayModel(ModelParams(n_flagella=n, bc="open", **kw))  # type: ignore[arg-type]


def test_ring_length_is_the_smallest_7_smooth_length() -> None:
    for n in range(2, 500):
        m = ring_length(n)
        assert transforms.largest_prime_factor(m) <= 7
        assert all(transforms.largest_prime_factor(k) > 7 for k in range(n, m))
    assert [ring_length(n) for n in (100, 101, 128, 200, 401)] == [100, 105, 128, 200, 405]


def test_link_corrections() -> None:
    assert link_corrections(100, 100, "open") == [(99, 0, 1.0)]
    assert link_corrections(13, 14, "open") == [(12, 13, 1.0), (13, 0, 1.0)]
    assert link_corrections(101, 105, "open") == [(100, 101, 1.0), (104, 0, 1.0)]
    assert link_corrections(100, 100, "periodic") == []
    assert link_corrections(101, 105, "periodic") == [(100, 101, 1.0), (104, 0, 1.0),
                                                      (100, 0, -1.0)]
    for n, ring in ((13, 14), (37, 40)):  # E = A_ring - (A_array padded by a decoupled chain)
        for bc in ("open", "periodic"):
            E = np.zeros((ring, ring))
            for i, j, w in link_corrections(n, ring, bc):
                E[i, j] += w
                E[j, i] += w
            padded = np.zeros((ring, ring))
            padded[:n, :n] = adjacency(n, bc)
            padded[n:, n:] = adjacency(ring - n, "open")
            np.testing.assert_array_equal(adjacency(ring, "periodic") - padded, E)


@pytest.mark.parametrize(
    ("bc", "n", "ring", "touched"),
    [("open", 20, 20, 2), ("open", 13, 14, 3), ("open", 37, 40, 4), ("open", 25, 25, 2),
     ("periodic", 20, 20, 0), ("periodic", 13, 14, 3), ("periodic", 37, 40, 4),
     ("periodic", 21, 21, 0)],
)
@pytest.mark.parametrize("eps", [0.0, 0.4, 0.45])
def test_embedded_solve_equals_the_dense_solve(bc: str, n: int, ring: int, touched: int,
                                               eps: float) -> None:
    model = chain_model(n)
    L = model.linear
    size = L.shape[0]
    a, b = 3.0, 2 * DT
    emb = RingEmbedding.build(n, bc, L, eps, a, b)
    assert (emb.ring, len(emb.cut)) == (ring, touched)
    chain = a * np.kron(np.eye(n) - eps * adjacency(n, bc), np.eye(size)) - b * np.kron(
        np.eye(n), L)
    r = np.random.default_rng(n).standard_normal((n, size))
    expected = np.linalg.solve(chain, r.ravel()).reshape(n, size)
    x = np.zeros((size, ring))
    x[:, :n] = r.T
    work = [np.empty_like(x) for _ in range(2)]
    embedded_solve(emb.bands_t, emb.cas_cut, emb.correction, x, *work)
    scale = np.abs(expected).max()
    np.testing.assert_allclose(x[:, :n].T, expected, rtol=0, atol=1e-13 * scale,
                               equal_nan=False)
    assert np.abs(x[:, n:]).max(initial=0.0) <= 1e-13 * scale  # the padding stays empty


@pytest.mark.parametrize(("bc", "n_c", "ring"), [("periodic", 14, 14), ("periodic", 15, 15),
                                                 ("open", 13, 14)])
def test_ring_factors_kept_once_per_mirror_pair_give_the_same_solve(
    bc: str, n_c: int, ring: int, monkeypatch: pytest.MonkeyPatch,
) -> None:
    # modes k and M - k share lambda_k: factors of modes 0..M//2 only (large rings), the same
    # values as every mode's (small rings), and so a bit-identical solve
    model = chain_model(n_c)
    n = model.grid.n
    full = RingEmbedding.build(n_c, bc, model.linear, 0.4, 3.0, 2 * DT)
    monkeypatch.setattr(embedding, "MIRRORED_FROM", 8)
    half = RingEmbedding.build(n_c, bc, model.linear, 0.4, 3.0, 2 * DT)
    assert full.bands_t.shape == (n, 5, ring)
    assert half.bands_t.shape == (n, 5, ring // 2 + 1)
    for k in range(1, ring):
        np.testing.assert_array_equal(full.bands_t[:, :, k], half.bands_t[:, :, min(k, ring - k)])
    for k in (1, ring // 2):
        lam = 2.0 * np.cos(2.0 * np.pi * k / ring)
        system = 3.0 * (1.0 - 0.4 * lam) * np.eye(n) - 2 * DT * model.linear
        np.testing.assert_allclose(half.bands_t[:, :, k], banded_lu(system), rtol=1e-14,
                                   atol=1e-14)
    np.testing.assert_array_equal(full.correction, half.correction)
    r = np.zeros((n, ring))
    r[:, :n_c] = np.random.default_rng(1).standard_normal((n, n_c))
    solutions = []
    for emb in (full, half):
        x = r.copy()
        embedded_solve(emb.bands_t, emb.cas_cut, emb.correction, x, np.empty_like(x),
                       np.empty_like(x))
        solutions.append(x)
    np.testing.assert_array_equal(solutions[0], solutions[1])


def test_capacitance_matrix_equals_the_dense_inverse_whatever_the_chunk(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # G = U^T B^{-1} U from the ring's dense operator B = a (I - eps A_M) x I - b I x L
    n_c, eps, a, b = 13, 0.4, 3.0, 2 * DT
    L = chain_model(n_c).linear
    size = L.shape[0]
    emb = RingEmbedding.build(n_c, "open", L, eps, a, b)
    B = a * np.kron(np.eye(emb.ring) - eps * adjacency(emb.ring, "periodic"), np.eye(size))
    B -= b * np.kron(np.eye(emb.ring), L)
    rows = np.concatenate([f * size + np.arange(size) for f in emb.cut])
    expected = np.linalg.inv(B)[np.ix_(rows, rows)]
    half = emb.ring // 2 + 1
    lam = 2.0 * np.cos(2.0 * np.pi * np.arange(half) / emb.ring)
    diag, index = np.unique(np.round(a * (1.0 - eps * lam), 14), return_inverse=True)
    factors = interleave_bands(np.stack([banded_lu(d * np.eye(size) - b * L) for d in diag]))
    for chunk in (1, 3, embedding.CAPACITANCE_CHUNK):
        monkeypatch.setattr(embedding, "CAPACITANCE_CHUNK", chunk)
        G = embedding.capacitance(emb.cas_cut, factors, index)
        np.testing.assert_allclose(G, expected, rtol=0, atol=1e-13 * np.abs(expected).max())


def test_the_embedded_path_frees_the_mode_basis_state(small_chains: None) -> None:
    # after the start-up step only h, h_prev, cubic_prev and the ring's factors are held
    model, h0 = saturated_chain(30, "periodic")
    stepper = SBDF2(model, DT, h0)
    assert stepper._solver is None
    stepper.advance(2)
    assert stepper._start is None
    assert stepper.u_prev is None
    assert stepper._u.size == 0
    ring = stepper._ring
    assert ring is not None
    assert sum(v.nbytes for v in ring._arrays.values()) == 3 * h0.nbytes
    assert ring.embedding.bands_t.nbytes == model.grid.n * 5 * 30 * 8  # below MIRRORED_FROM
    np.testing.assert_array_equal(stepper.u, model.basis.to_modes(stepper.h))


def test_embedding_refuses_a_chain_with_eps_near_the_ring_limit() -> None:
    with pytest.raises(ValueError, match=r"eps <= 0\.45"):
        RingEmbedding.build(200, "open", chain_model(200).linear, 0.46, 3.0, 2 * DT)
    ring = RingEmbedding.build(201, "periodic", chain_model(201).linear, 0.49, 3.0, 2 * DT)
    assert ring.ring == 210


@pytest.mark.parametrize(
    ("params", "expected"),
    [
        ({"n_flagella": 128, "bc": "open"}, True),
        ({"n_flagella": 127, "bc": "open"}, False),
        ({"n_flagella": 64, "bc": "periodic"}, True),
        ({"n_flagella": 63, "bc": "periodic"}, False),
        ({"n_flagella": 199, "bc": "periodic"}, False),
        ({"n_flagella": 200, "bc": "periodic"}, True),
        ({"n_flagella": 201, "bc": "periodic"}, True),
        ({"n_flagella": 128, "bc": "periodic", "coupling_range": 2, "eps": 0.3}, False),
        ({"n_flagella": 128, "bc": "periodic", "eps": 0.49}, True),
        ({"n_flagella": 128, "bc": "open", "eps": 0.46}, False),
        ({"n_flagella": 128, "bc": "open", "coupling_range": 2, "eps": 0.3}, False),
    ],
)
def test_which_runs_take_the_embedded_path(params: dict[str, object], expected: bool) -> None:
    model = ArrayModel(ModelParams(**params))  # type: ignore[arg-type]
    assert embedding.applies(model) is expected
    assert (SBDF2(model, DT, model.initial_condition())._ring is not None) is expected


@pytest.fixture
def small_chains(monkeypatch: pytest.MonkeyPatch) -> None:
    """Send arrays from 8 flagella through the embedded path (fast tests)."""
    for name in ("MIN_CHAIN", "MIN_RING", "MIN_RING_CORRECTED"):
        monkeypatch.setattr(embedding, name, 8)


@functools.lru_cache(maxsize=1)
def beating_frames() -> np.ndarray:
    """Frames of one flagellum's saturated beat (t = 30 to 31.5, one frame per 0.05)."""
    one = chain_model(1)
    stepper = SBDF2(one, DT, one.initial_condition())
    stepper.advance(15000)
    frames = []
    for _ in range(30):
        stepper.advance(25)
        frames.append(stepper.h[0])
    return np.array(frames)


def saturated_chain(n: int, bc: str = "open") -> tuple[ArrayModel, np.ndarray]:
    """An array whose flagella beat at saturation with random phases (curvature of order 1)."""
    frames = beating_frames()
    pick = np.random.default_rng(n).integers(0, len(frames), n)
    return ArrayModel(ModelParams(n_flagella=n, bc=bc)), frames[pick]


@pytest.mark.parametrize(("bc", "n"), [("open", 37), ("open", 128), ("open", 201),
                                       ("periodic", 37), ("periodic", 40), ("periodic", 199)])
def test_embedded_sbdf2_agrees_with_the_mode_basis_path(bc: str, n: int,
                                                        small_chains: None) -> None:
    model, h0 = saturated_chain(n, bc)
    ring = SBDF2(model, DT, h0)
    modal = SBDF2(model, DT, h0, embed=False)
    assert ring._ring is not None
    assert modal._ring is None
    scale = np.abs(h0).max()
    for steps, tol in ((3, 1e-12), (397, 1e-9)):  # a few solves to roundoff; 400 steps of beating
        ring.advance(steps)
        modal.advance(steps)
        np.testing.assert_allclose(ring.h, modal.h, rtol=0, atol=tol * scale, equal_nan=False)
        np.testing.assert_allclose(ring.u, modal.u, rtol=0, atol=tol * scale, equal_nan=False)


@pytest.mark.parametrize(("bc", "n"), [("open", 40), ("periodic", 37)])
def test_embedded_path_is_independent_of_chunking_and_resumes_bit_identically(
    bc: str, n: int, small_chains: None,
) -> None:
    model, h0 = saturated_chain(n, bc)
    whole = SBDF2(model, DT, h0)
    whole.advance(300)
    pieces = SBDF2(model, DT, h0)
    for _ in range(5):
        pieces.step()
    pieces.advance(101)
    state = pieces.get_state()
    assert sorted(state) == ["cubic_prev", "h", "h_prev"]
    resumed = SBDF2(model, DT, h0)
    resumed.set_state(state)
    pieces.advance(194)
    resumed.advance(194)
    assert np.array_equal(pieces.h, whole.h)
    assert np.array_equal(resumed.h, whole.h)
    assert resumed.is_finite()
    broken = resumed.get_state()
    broken["h"][3, 4] = np.nan
    resumed.set_state(broken)
    assert not resumed.is_finite()


def test_a_modal_two_step_state_enters_the_embedded_path(small_chains: None) -> None:
    model, h0 = saturated_chain(40)
    modal = SBDF2(model, DT, h0, embed=False)
    modal.advance(50)
    ring = SBDF2(model, DT, h0)
    ring.set_state(modal.get_state())
    assert ring._started_ring() is not None
    ring.advance(100)
    modal.advance(100)
    np.testing.assert_allclose(ring.h, modal.h, rtol=0, atol=1e-11 * np.abs(modal.h).max(),
                               equal_nan=False)
    with pytest.raises(ValueError, match="embedded path"):
        modal.set_state(ring.get_state())


def test_batched_samples_equal_single_runs(small_chains: None) -> None:
    model, h0 = saturated_chain(24)
    other = h0[::-1].copy()
    batch = SBDF2(model, DT, np.stack([h0, other]))
    batch.advance(120)
    for i, start in enumerate((h0, other)):
        one = SBDF2(model, DT, start)
        one.advance(120)
        assert np.array_equal(batch.h[i], one.h)
    assert batch.h.shape == (2, 24, model.grid.n)


def test_interrupted_embedded_run_resumes_bit_identically(small_chains: None,
                                                          tmp_path: Path) -> None:
    params = ModelParams(n_flagella=30, bc="open", seed=3)
    whole = simulate(params, 1.0, dt=DT, record_every=0.1)
    ckpt = tmp_path / "run.checkpoint.npz"
    simulate(params, 0.6, dt=DT, record_every=0.1, checkpoint=ckpt, checkpoint_every=0.2)
    _, arrays = read_checkpoint(ckpt)
    assert {k for k in arrays if k.startswith("stepper.")} == {
        "stepper.h", "stepper.h_prev", "stepper.cubic_prev"}
    resumed = simulate(params, 1.0, dt=DT, record_every=0.1, checkpoint=ckpt,
                       checkpoint_every=0.2, resume=True)
    assert resumed.diagnostics["resumed_from_step"] == 300
    assert np.array_equal(resumed.h, whole.h)


def test_uncoupled_chain_on_the_embedded_path_equals_single_flagella(small_chains: None) -> None:
    # eps = 0: no coupling, no correction; the ring's FFTs and padding must still be exact
    _, h0 = saturated_chain(21)
    model = chain_model(21, eps=0.0)
    chain = SBDF2(model, DT, h0)
    assert chain._ring is not None
    chain.advance(200)
    one = chain_model(1)
    for j in (0, 10, 20):
        single = SBDF2(one, DT, h0[j : j + 1])
        single.advance(200)
        np.testing.assert_allclose(chain.h[j], single.h[0], rtol=0,
                                   atol=1e-11 * np.abs(h0).max(), equal_nan=False)


def test_the_probe_and_the_run_share_one_embedding() -> None:
    model = chain_model(130)
    first = SBDF2(model, DT, model.initial_condition())._ring
    second = SBDF2(model, DT, model.initial_condition())._ring
    other_dt = SBDF2(model, 2 * DT, model.initial_condition())._ring
    assert first is not None
    assert second is not None
    assert other_dt is not None
    assert first.embedding is second.embedding
    assert other_dt.embedding is not first.embedding
    assert not first.embedding.correction.flags.writeable
