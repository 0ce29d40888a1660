"""Carpet observables on synthetic phase fields: plane waves, defect pairs, states."""

from __future__ import annotations

import math

import numpy as np
import pytest

from metachron.errors import ParameterError
from metachron.lattice import Lattice
from metachron.observables.carpet import (
    analyze_phase_field,
    axis_windings,
    carpet_delays,
    classify_carpet,
    defect_charges,
    find_defects,
    phase_differences,
    plaquettes,
    wave_vector,
)
from metachron.observables.delays import winding_number as tau_winding_number
from metachron.phase.carpet import twisted_carpet, wave_vectors
from metachron.phase.phase_model import psi_from_theta, twisted_state
from metachron.phase.phase_model import winding_number as psi_winding_number

SHAPES = [(8, 8), (6, 10)]


@pytest.mark.parametrize("shape", SHAPES, ids=["8x8", "6x10"])
@pytest.mark.parametrize("kind", ["square", "hex"])
def test_every_plane_wave_has_its_wave_vector(kind: str, shape: tuple[int, int]) -> None:
    """Every (m, n) except those with an anti-phase step (a phase difference of exactly pi
    along a direction, whose sign round-off decides: module docstring)."""
    lat = Lattice(kind, shape)
    rng = np.random.default_rng(0)
    rows, cols = shape
    steps = [lambda m, n: m / rows, lambda m, n: n / cols]
    if kind == "hex":
        steps.append(lambda m, n: m / rows - n / cols)
    tested = staggered = 0
    for m, n in wave_vectors(lat):
        if any(math.isclose((step(m, n) * 2) % 2, 1.0) for step in steps):
            continue
        tested += 1
        theta = twisted_carpet(lat, m, n) + rng.uniform(0, 2 * np.pi)  # any global phase
        assert wave_vector(theta, lat) == (m, n)
        charges = defect_charges(theta, lat)
        wrapped = [((2 * x + 1) % 2) - 1 for x in (m / rows, n / cols)]  # a, b in units of pi
        outside = kind == "hex" and abs(wrapped[0] - wrapped[1]) > 1  # |a - b| > pi
        if outside:  # every triangle winds, up and down triangles oppositely
            half = charges.size // 2
            assert set(np.abs(charges).tolist()) == {1}
            np.testing.assert_array_equal(charges[:half], -charges[half:])
            staggered += 1
        else:
            np.testing.assert_array_equal(charges, 0)
        state = classify_carpet(theta, lat)
        assert state.state == ("in-phase" if (m, n) == (0, 0) else "plane-wave")
        assert state.wave_vector == (m, n)
        assert state.n_defects == 0
    # R x C minus the anti-phase rows/columns (and, on the hex lattice, diagonals)
    expected = {("square", 8): 49, ("square", 6): 45, ("hex", 8): 43, ("hex", 6): 45}
    assert tested == expected[(kind, rows)]
    assert (staggered > 0) == (kind == "hex")


def test_phase_differences_and_delays_of_a_plane_wave() -> None:
    lat = Lattice("hex", (6, 10))
    theta = twisted_carpet(lat, 1, -2)
    psi = phase_differences(theta, lat)
    assert set(psi) == {"row", "col", "diag"}
    np.testing.assert_allclose(psi["row"], 2 * np.pi / 6, atol=1e-12)
    np.testing.assert_allclose(psi["col"], -4 * np.pi / 10, atol=1e-12)
    np.testing.assert_allclose(psi["diag"], 2 * np.pi * (1 / 6 + 2 / 10), atol=1e-12)
    tau = carpet_delays(theta, lat, omega=2.0)
    np.testing.assert_allclose(tau["col"], -np.pi / 5, atol=1e-12)


@pytest.mark.parametrize("n_flagella", [7, 10, 30])
def test_single_row_wave_vector_is_the_1d_winding_number(n_flagella: int) -> None:
    lat = Lattice.from_1d(n_flagella, "periodic")
    omega = 1.3
    for q in range(-((n_flagella - 1) // 2), (n_flagella + 1) // 2):  # q = N/2 is ambiguous
        theta = twisted_state(n_flagella, q)
        assert wave_vector(theta, lat) == (0, q)
        assert psi_winding_number(psi_from_theta(theta, "periodic")) == q
        assert tau_winding_number(carpet_delays(theta, lat, omega)["col"], omega) == q
    square = Lattice("square", (1, n_flagella), ("open", "periodic"))  # the row axis is idle
    assert square.periodic
    assert wave_vector(twisted_state(n_flagella, 2), square) == (0, 2)


def _defect_pair(lat: Lattice, plus: tuple[float, float], minus: tuple[float, float]):
    xy = lat.positions()
    z = xy[:, 0] + 1j * xy[:, 1]
    p = complex(*lat.cartesian(*plus))
    q = complex(*lat.cartesian(*minus))
    return np.angle(z - p) - np.angle(z - q)


@pytest.mark.parametrize(("lat", "plus", "minus"), [
    (Lattice("square", (12, 12), "open"), (3.5, 4.5), (8.5, 7.5)),
    (Lattice("square", (12, 14)), (4.5, 3.5), (6.5, 9.5)),
    (Lattice("square", (10, 12), ("periodic", "open")), (2.5, 2.5), (7.5, 8.5)),
    (Lattice("hex", (12, 12)), (4 + 1 / 3, 3 + 1 / 3), (7 + 2 / 3, 8 + 2 / 3)),
], ids=["square open", "square periodic", "square mixed", "hex"])
def test_a_defect_pair_is_found_with_exact_positions_and_charges(lat, plus, minus) -> None:
    theta = _defect_pair(lat, plus, minus)
    defects = find_defects(theta, lat)
    found = sorted((d.charge, round(d.row, 12), round(d.col, 12)) for d in defects)
    expected = sorted([(1, round(plus[0], 12), round(plus[1], 12)),
                       (-1, round(minus[0], 12), round(minus[1], 12))])
    assert found == expected
    state = classify_carpet(theta, lat)
    assert state.state == "defects"
    assert state.n_defects == 2
    assert state.wave_vector is None


def test_charges_on_a_torus_sum_to_zero_and_random_fields_have_defects() -> None:
    rng = np.random.default_rng(4)
    for lat in (Lattice("square", (16, 16)), Lattice("hex", (12, 15))):
        charges = defect_charges(rng.uniform(0, 2 * np.pi, size=(5, lat.n_sites)), lat)
        assert charges.shape == (5, plaquettes(lat).corners.shape[0])
        np.testing.assert_array_equal(charges.sum(axis=1), 0)
        assert np.all(np.count_nonzero(charges, axis=1) > 4)
        assert set(np.unique(charges)) <= {-1, 0, 1}


def test_plaquette_counts() -> None:
    assert plaquettes(Lattice("square", (4, 5))).corners.shape == (20, 4)
    assert plaquettes(Lattice("square", (4, 5), "open")).corners.shape == (12, 4)
    assert plaquettes(Lattice("hex", (4, 5))).corners.shape == (40, 3)
    assert plaquettes(Lattice.from_1d(8, "periodic")).corners.shape[0] == 0


def test_windings_per_column_differ_around_a_defect() -> None:
    lat = Lattice("square", (12, 14))
    m, n = axis_windings(_defect_pair(lat, (4.5, 3.5), (6.5, 9.5)), lat)
    # rows 5, 6 pass between the +1 (row 4.5) and the -1 (row 6.5) and wind once along the
    # row; columns 4..9 pass between them (cols 3.5 and 9.5) and wind -1 down the column
    np.testing.assert_array_equal(n, [0, 0, 0, 0, 0, 1, 1, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(m, [0, 0, 0, 0, -1, -1, -1, -1, -1, -1, 0, 0, 0, 0])
    assert wave_vector(_defect_pair(lat, (4.5, 3.5), (6.5, 9.5)), lat) is None


def test_open_carpet_states() -> None:
    lat = Lattice("square", (6, 8), "open")
    row, col = lat.row_col(np.arange(lat.n_sites))
    assert classify_carpet(np.full(lat.n_sites, 0.3), lat).state == "in-phase"
    gradient = classify_carpet(0.4 * row - 0.25 * col, lat)
    assert gradient.state == "plane-wave"
    assert gradient.wave_vector is None
    bent = 0.4 * np.abs(col - 3.5)  # a chevron along each row
    assert classify_carpet(bent, lat).state == "unsynchronized"


def test_analyze_a_converging_plane_wave() -> None:
    lat = Lattice("square", (6, 8))
    times = np.linspace(0, 100, 2001)
    omega = 1.7
    base = twisted_carpet(lat, 1, 2)
    noise = np.random.default_rng(1).normal(size=lat.n_sites)
    theta = omega * times[:, None] + base + 0.2 * noise * np.exp(-times[:, None] / 5.0)
    res = analyze_phase_field(times, theta, lat, window=20.0, tol=1e-3)
    out = res.to_dict()
    assert out["omega"] == pytest.approx(omega, rel=1e-9)
    assert out["state"] == "plane-wave"
    assert out["wave_vector"] == [1, 2]
    assert out["n_defects"] == 0
    assert out["converged"] is True
    # |0.2 * noise * exp(-t/5)| differences fall below the band 1e-3 * omega near t ~ 35
    assert 25.0 < out["t_converged"] < 45.0
    assert out["tau_s_row"] == pytest.approx(2 * math.pi / 6 / omega, rel=1e-6)
    assert out["tau_s_col"] == pytest.approx(2 * math.pi * 2 / 8 / omega, rel=1e-6)


def test_bad_phase_field_shapes_are_refused() -> None:
    lat = Lattice("square", (4, 4))
    with pytest.raises(ParameterError, match="16 phases"):
        wave_vector(np.zeros(15), lat)
    with pytest.raises(ParameterError, match="one frame"):
        find_defects(np.zeros((2, 16)), lat)
