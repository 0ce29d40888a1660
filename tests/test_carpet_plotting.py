"""Phase-field snapshots of carpets."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from metachron.lattice import Lattice
from metachron.phase.carpet import twisted_carpet
from metachron.plotting.carpet import cell_polygons, phase_field_figure, save_phase_field


def _vortex_pair(lat: Lattice) -> np.ndarray:
    xy = lat.positions()
    z = xy[:, 0] + 1j * xy[:, 1]
    p, q = complex(*lat.cartesian(3.5, 3.5)), complex(*lat.cartesian(6.5, 8.5))
    return np.angle(z - p) - np.angle(z - q)


@pytest.mark.parametrize("kind", ["square", "hex"])
def test_snapshot_png_has_the_expected_size(tmp_path: Path, kind: str) -> None:
    lat = Lattice(kind, (10, 12))
    out = save_phase_field(tmp_path / "field.png", _vortex_pair(lat), lat, width=5.0,
                           height=4.0, dpi=80)
    image = matplotlib.image.imread(out)
    assert image.shape[:2] == (320, 400)
    assert float(np.std(image[..., :3])) > 0.05  # not blank


def test_defects_are_marked_and_cells_tile_the_plane() -> None:
    lat = Lattice("square", (10, 12))
    fig = phase_field_figure(_vortex_pair(lat), lat)
    ax = fig.axes[0]
    cells, plus, minus = ax.collections
    assert len(cells.get_paths()) == lat.n_sites
    np.testing.assert_allclose(plus.get_offsets(), [[3.5, -3.5]])
    np.testing.assert_allclose(minus.get_offsets(), [[8.5, -6.5]])
    assert ax.get_title() == "square 10x12 periodic,periodic: 2 defects"


def test_hex_cells_are_regular_hexagons_of_unit_spacing() -> None:
    lat = Lattice("hex", (4, 5))
    poly = cell_polygons(lat)
    assert poly.shape == (20, 6, 2)
    side = np.hypot(*(poly[:, 1] - poly[:, 0]).T)
    np.testing.assert_allclose(side, 1 / math.sqrt(3), rtol=1e-12)
    # the area of a Voronoi cell of the unit triangular lattice is sqrt(3)/2
    x, y = poly[0, :, 0], poly[0, :, 1]
    area = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
    assert area == pytest.approx(math.sqrt(3) / 2, rel=1e-12)


def test_a_plane_wave_has_no_marks() -> None:
    lat = Lattice("hex", (6, 6))
    fig = phase_field_figure(twisted_carpet(lat, 1, 1), lat)
    assert len(fig.axes[0].collections) == 1
