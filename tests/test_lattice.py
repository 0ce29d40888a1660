"""The Lattice geometry object: adjacency, exact eigenbasis, max_coupling, coupling solve."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from metachron import coupling, params
from metachron.errors import ParameterError
from metachron.lattice import Lattice, parse_bc, parse_shape

BCS = ("periodic", "open")


def small_lattices() -> list[Lattice]:
    """Every kind and boundary on small lattices, nearest-neighbour and longer range."""
    out = [Lattice.from_1d(n, bc, r) for n, bc, r in
           [(7, "periodic", 1), (7, "open", 1), (8, "periodic", 3), (9, "open", 2)]]
    for bc in itertools.product(BCS, BCS):
        out.append(Lattice("square", (4, 5), bc))
        out.append(Lattice("square", (5, 6), bc, coupling_range=2, coupling_decay=1.5))
    out += [Lattice("hex", (4, 5)), Lattice("hex", (6, 6), coupling_range=2),
            Lattice("hex", (3, 7), coupling_range=1)]
    return out


LATTICES = small_lattices()
IDS = [lat.describe() + f" R={lat.coupling_range}" for lat in LATTICES]


@pytest.mark.parametrize(("n", "bc", "r", "p"), [
    (10, "periodic", 1, 1.0), (10, "open", 1, 1.0), (30, "periodic", 3, 1.0),
    (12, "open", 4, 2.0), (2, "periodic", 1, 1.0), (1, "periodic", 1, 1.0),
    (5, "open", 2, 0.5),
])
def test_chain_equals_the_1d_coupling_bit_for_bit(n: int, bc: str, r: int, p: float) -> None:
    lat = Lattice.from_1d(n, bc, r, p)
    np.testing.assert_array_equal(lat.adjacency().toarray(), coupling.adjacency(n, bc, r, p))
    np.testing.assert_array_equal(lat.eigenvalues, coupling.coupling_eigenvalues(n, bc, r, p))
    assert lat.max_coupling == params.max_coupling(n, bc, r, p)
    _, weights = lat.displacements()
    np.testing.assert_array_equal(weights, coupling.kernel_weights(r, p))


@pytest.mark.parametrize(("n", "bc", "r"), [(10, "periodic", 1), (9, "open", 1),
                                             (12, "periodic", 3), (11, "open", 2)])
def test_one_row_square_lattice_is_the_1d_array(n: int, bc: str, r: int) -> None:
    square = Lattice("square", (1, n), ("periodic", bc), coupling_range=r)
    chain = Lattice.from_1d(n, bc, r)
    np.testing.assert_array_equal(square.adjacency().toarray(), chain.adjacency().toarray())
    assert square.directions == ("col",)  # no coupling across the single row
    np.testing.assert_allclose(np.sort(square.eigenvalues), np.sort(chain.eigenvalues),
                               rtol=0, atol=1e-13)
    rhs = np.random.default_rng(1).normal(size=(n, 3))
    eps = 0.8 * chain.max_coupling
    assert square.max_coupling == pytest.approx(chain.max_coupling, rel=1e-14)
    np.testing.assert_allclose(square.solve(eps, rhs), chain.solve(eps, rhs), rtol=0,
                               atol=1e-12)


@pytest.mark.parametrize("lat", LATTICES, ids=IDS)
def test_eigenbasis_is_orthonormal_and_diagonalises_the_adjacency(lat: Lattice) -> None:
    basis = lat.basis
    q = basis.vectors  # type: ignore[attr-defined]
    n = lat.n_sites
    np.testing.assert_allclose(q.T @ q, np.eye(n), rtol=0, atol=1e-12)
    a = lat.adjacency().toarray()
    np.testing.assert_allclose(q.T @ a @ q, np.diag(lat.eigenvalues), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.sort(lat.eigenvalues), np.linalg.eigvalsh(a), rtol=0,
                               atol=1e-12)


@pytest.mark.parametrize("lat", LATTICES, ids=IDS)
def test_coupling_solve_equals_a_dense_solve(lat: Lattice) -> None:
    eps = 0.9 * lat.max_coupling
    rhs = np.random.default_rng(7).normal(size=(2, lat.n_sites, 4))
    dense = np.eye(lat.n_sites) - eps * lat.adjacency().toarray()
    expected = np.linalg.solve(dense, rhs)
    np.testing.assert_allclose(lat.solve(eps, rhs), expected, rtol=0, atol=1e-12)


def test_adjacency_is_symmetric_with_the_coordination_number() -> None:
    for lat, z in [(Lattice("square", (6, 8)), 4), (Lattice("hex", (6, 8)), 6),
                   (Lattice("square", (6, 8), coupling_range=2, coupling_decay=2.0),
                    4 + 4 * 0.5 + 4 * 0.25)]:
        a = lat.adjacency().toarray()
        np.testing.assert_array_equal(a, a.T)
        np.testing.assert_allclose(a.sum(axis=1), z, rtol=1e-15)
        assert lat.coordination == pytest.approx(z, rel=1e-15)


def test_hex_neighbours_and_eigenvalues() -> None:
    lat = Lattice("hex", (5, 7))
    a = lat.adjacency().toarray()
    i = lat.site(2, 3)
    expected = {int(lat.site(r % 5, c % 7)) for r, c in
                [(2, 4), (2, 2), (3, 3), (1, 3), (3, 2), (1, 4)]}
    assert set(np.flatnonzero(a[i])) == expected
    k1, k2 = np.meshgrid(np.arange(5) / 5, np.arange(7) / 7, indexing="ij")
    x, y = 2 * np.pi * k1, 2 * np.pi * k2
    np.testing.assert_allclose(lat.eigenvalues,
                               (2 * (np.cos(x) + np.cos(y) + np.cos(x - y))).ravel(),
                               rtol=0, atol=1e-14)
    # nearest neighbours lie at unit distance in the true geometry
    pos = lat.positions()
    for r, c in [(2, 4), (3, 3), (3, 2)]:
        assert np.hypot(*(pos[lat.site(r, c)] - pos[i])) == pytest.approx(1.0, abs=1e-15)


def test_max_coupling_values() -> None:
    assert Lattice("square", (8, 8)).max_coupling == 0.25
    assert Lattice("square", (3, 5)).max_coupling == 0.25
    assert Lattice("hex", (6, 9)).max_coupling == pytest.approx(1 / 6, rel=1e-15)
    assert Lattice("hex", (6, 9)).max_coupling == 1 / 6
    open_sq = Lattice("square", (4, 6), "open")
    assert open_sq.max_coupling == pytest.approx(
        1 / (2 * math.cos(math.pi / 5) + 2 * math.cos(math.pi / 7)), rel=1e-14)
    assert Lattice.from_1d(30, "periodic").max_coupling == 0.5
    assert Lattice("square", (1, 1)).max_coupling == math.inf


def test_site_index_is_row_major() -> None:
    lat = Lattice("square", (3, 4), ("open", "periodic"))
    assert lat.site(2, 1) == 9
    row, col = lat.row_col(np.arange(12))
    np.testing.assert_array_equal(row, np.repeat(np.arange(3), 4))
    np.testing.assert_array_equal(col, np.tile(np.arange(4), 3))
    low, up = lat.neighbour_pairs("row")  # open rows: no wrap
    assert low.size == 8
    assert np.all(up == low + 4)
    low, up = lat.neighbour_pairs("col")  # periodic cols: 4 pairs per row, last wraps
    assert low.size == 12
    assert up[3] == 0


def test_parsers() -> None:
    assert parse_shape("8x16") == (8, 16)
    assert parse_shape(" 3X1 ") == (3, 1)
    assert parse_bc("periodic,open") == ("periodic", "open")
    assert parse_bc("open") == ("open", "open")
    for bad in ("8", "0x4", "4x", "ax2", "-1x3"):
        with pytest.raises(ParameterError, match="shape"):
            parse_shape(bad)
    for bad in ("closed", "periodic,open,open", ""):
        with pytest.raises(ParameterError, match="bc"):
            parse_bc(bad)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"kind": "cubic", "shape": (2, 2)}, "lattice = 'cubic'"),
    ({"kind": "square", "shape": (0, 4)}, r"shape rows = 0 .*\[1, 100000\]"),
    ({"kind": "chain", "shape": (2, 4)}, "a chain has one row"),
    ({"kind": "hex", "shape": (6, 6), "bc": ("periodic", "open")}, "hexagonal lattice needs"),
    ({"kind": "hex", "shape": (2, 6)}, "needs >= 3"),
    ({"kind": "square", "shape": (8, 8), "coupling_range": 5}, r"coupling_range = 5 .*\[1, 4\]"),
    ({"kind": "square", "shape": (8, 8), "coupling_decay": -1.0}, "coupling_decay"),
    ({"kind": "square", "shape": (40, 40), "bc": "open", "coupling_range": 2}, "<= 1000 sites"),
])
def test_bad_lattices_are_refused_in_one_line(kwargs: dict, match: str) -> None:
    with pytest.raises(ParameterError, match=match) as info:
        Lattice(**kwargs)
    assert "\n" not in str(info.value)


def test_eps_at_the_limit_is_refused() -> None:
    lat = Lattice("square", (8, 8))
    assert lat.check_eps(0.2) == 0.2
    with pytest.raises(ParameterError, match=r"eps = 0.25 .*< 0.25 .*square 8x8 periodic"):
        lat.check_eps(0.25)


@pytest.mark.parametrize(("lat", "z"), [(Lattice("square", (6, 8)), 4),
                                        (Lattice("hex", (6, 9)), 6),
                                        (Lattice.from_1d(10, "periodic"), 2)])
def test_in_phase_mode_gain_is_one_over_one_minus_z_eps(lat: Lattice, z: int) -> None:
    """The uniform field is the k = 0 mode with eigenvalue z, so Eq. 1's in-phase state obeys
    (1 - z eps) dh/dt = N(h) and beats at omega_iso / (1 - z eps)."""
    eps = 0.15
    rhs = np.ones((lat.n_sites, 3)) * np.array([1.0, -2.0, 0.5])
    np.testing.assert_allclose(lat.solve(eps, rhs), rhs / (1 - z * eps), rtol=1e-13, atol=0)
    assert lat.eigenvalues[0] == pytest.approx(z, rel=1e-15)


def test_attrs_round_trip() -> None:
    for lat in LATTICES:
        assert Lattice.from_attrs(lat.to_attrs()) == lat
    with pytest.raises(ParameterError, match="missing bc_cols"):
        Lattice.from_attrs({"lattice": "square", "shape": "2x2", "bc_rows": "open"})


@pytest.mark.parametrize("bc", BCS)
def test_chain_pairs_are_the_1d_delay_pairs(bc: str) -> None:
    from metachron.observables.delays import pair_indices

    low, up = Lattice.from_1d(9, bc).neighbour_pairs("col")
    ref_low, ref_up = pair_indices(9, bc)
    np.testing.assert_array_equal(low, ref_low)
    np.testing.assert_array_equal(up, ref_up)
