"""Carpets in the model: parameters carry the lattice, the schemes step its modes exactly."""

from __future__ import annotations

import numpy as np
import pytest

from metachron.coupling import HartleyBasis, SineBasis
from metachron.errors import ParameterError
from metachron.lattice import LatticeBasis
from metachron.model import ArrayModel
from metachron.observables import beat_frequency
from metachron.params import ModelParams
from metachron.seeding import initial_phases
from metachron.simulate import simulate


def test_a_chain_is_the_1d_array_and_its_basis_is_the_1d_basis() -> None:
    ring, chain = ModelParams(n_flagella=12), ModelParams(n_flagella=12, bc="open")
    assert type(ArrayModel(ring).basis) is HartleyBasis
    assert type(ArrayModel(chain).basis) is SineBasis
    assert ring.geometry.describe() == "chain 12 periodic"
    assert not {"lattice", "shape"} & set(ring.to_dict())
    assert ModelParams(n_flagella=12, shape=(1, 12)) == ring  # a chain's shape is 1xN


def test_carpet_params_carry_the_lattice_and_round_trip() -> None:
    p = ModelParams.carpet("square", "4x6", bc="periodic,open", eps=0.2, seed=3)
    assert (p.n_flagella, p.shape, p.bc, p.lattice) == (24, (4, 6), "periodic,open", "square")
    assert p.geometry.bc == ("periodic", "open")
    assert p.to_dict()["shape"] == "4x6"
    assert ModelParams.from_dict(p.to_dict()) == p
    assert type(ArrayModel(p).basis) is LatticeBasis
    both = ModelParams.carpet("hex", (3, 5), bc="periodic", eps=0.1)
    assert (both.bc, both.geometry.max_coupling) == ("periodic", pytest.approx(1 / 6))


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"lattice": "square", "shape": "0x4"}, r"shape rows = 0 .*\[1, 100000\]"),
    ({"lattice": "square", "shape": (4, 4), "eps": 0.25},
     r"eps = 0\.25 .*eps < 0\.25 = 1/lambda_max\(A\) \(square 4x4"),
    ({"lattice": "hex", "shape": (4, 4), "eps": 1 / 6}, r"eps < 0\.166667 = 1/lambda_max"),
    ({"lattice": "hex", "shape": (4, 4), "bc": "periodic,open", "eps": 0.1},
     r"bc = 'periodic,open' .*hexagonal lattice needs periodic"),
    ({"lattice": "triangle", "shape": (4, 4)}, r"lattice = 'triangle' .*chain, square, hex"),
    ({"lattice": "square", "eps": 0.1}, r"shape = None .*required"),
    ({"lattice": "square", "shape": (4, 4), "n_flagella": 30, "eps": 0.1},
     r"n_flagella = 30 .*rows \* cols = 16"),
    ({"shape": (2, 15), "n_flagella": 30}, r"shape = \(2, 15\) .*chain of N_c = 30 is 1x30"),
])
def test_bad_carpets_are_refused_in_one_line(kwargs: dict, match: str) -> None:
    kwargs = {"n_flagella": 16, **kwargs}
    with pytest.raises(ParameterError, match=match) as err:
        ModelParams(**kwargs)
    assert "\n" not in str(err.value)


def test_carpet_phases_are_drawn_for_the_flat_site_index() -> None:
    p = ModelParams.carpet("square", (3, 4), eps=0.1, seed=9)
    run = simulate(p, 0.01, dt=1e-3, record_every=0.01)
    assert run.theta0 is not None
    np.testing.assert_array_equal(run.theta0, initial_phases(9, 12))
    h0 = ArrayModel(p).initial_condition(initial_phases(9, 12))
    # recorded after the round trip through the modes: equal to round-off
    np.testing.assert_allclose(run.h[0], h0, rtol=0, atol=1e-14 * np.abs(h0).max())


@pytest.mark.parametrize(("kind", "shape", "z", "asymmetry"), [
    ("square", (3, 4), 4, 0.0), ("hex", (3, 4), 6, 0.0),
    ("square", (8, 8), 4, 0.0),  # 64 sites: the physical torus path (schemes/torus.py)
    ("square", (3, 4), 4, 0.5),  # tilted: the pairwise modal solve (the physical torus
    # path's tilted in-phase run equals the symmetric one: tests/test_torus.py)
])
def test_in_phase_carpet_beats_at_the_rescaled_isolated_frequency(
    kind: str, shape: tuple[int, int], z: int, asymmetry: float
) -> None:
    """In phase on a periodic carpet ``(1 - z eps) dh/dt = N(h)`` (``z`` neighbours), so it
    beats at ``omega_iso / (1 - z eps)``: the isolated flagellum run with the step
    ``dt / (1 - z eps)`` is the same discrete map in rescaled time, as for the longer-range
    ring of tests/test_ensemble_coupling.py. Asserted to 1e-9 relative (measured 2e-12 for the
    square); the chain's 1 / (1 - 2 eps) would be off by 30 %. A tilt leaves every row sum,
    so the in-phase mode's ``mu = z``, unchanged: the same frequency.
    """
    eps = 0.1
    gain = 1.0 / (1.0 - z * eps)
    dt, record, t_end, frames = 1e-3, 0.02, 24.0, 301
    iso = ModelParams(n_flagella=1, bc="open", eps=0.0)
    isolated = simulate(iso, t_end * gain, dt=dt * gain, record_every=record * gain,
                        initial_state=ArrayModel(iso).initial_condition(np.zeros(1)))
    expected = beat_frequency(isolated.h[-frames:], record * gain) * gain
    p = ModelParams.carpet(kind, shape, eps=eps, asymmetry=asymmetry)
    assert ArrayModel(p).paired_gains == (asymmetry != 0)
    run = simulate(p, t_end, dt=dt, record_every=record,
                   initial_state=ArrayModel(p).initial_condition(np.zeros(p.n_flagella)))
    omega = beat_frequency(run.h[-frames:], record)
    assert abs(omega / expected - 1.0) < 1e-9
    assert np.ptp(run.h[-1], axis=0).max() < 1e-12 * np.abs(run.h[-1]).max()  # still in phase


@pytest.mark.parametrize("bc", ["periodic", "open"])
def test_one_row_square_lattice_gives_the_1d_h(bc: str) -> None:
    """A 1xN square lattice has no coupling across its row: the same ``h`` as ``N_c = N``
    with the same seed, to round-off (its 2D transform is the 1D one by another route)."""
    n, eps = 8, 0.3
    carpet = simulate(ModelParams.carpet("square", (1, n), bc=f"periodic,{bc}", eps=eps,
                                         seed=4, amplitude=1e-5), 20.0, record_every=0.5)
    chain = simulate(ModelParams(n_flagella=n, bc=bc, eps=eps, seed=4, amplitude=1e-5), 20.0,
                     record_every=0.5)
    scale = np.abs(chain.h).max()
    assert scale > 1e-2  # beating, not the initial amplitude
    np.testing.assert_allclose(carpet.h, chain.h, rtol=0, atol=1e-11 * scale)
