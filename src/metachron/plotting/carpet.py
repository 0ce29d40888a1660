"""Phase-field snapshot of a carpet: one cell per flagellum, coloured by its phase.

Each site is drawn as its cell on the lattice's true geometry (unit squares for the square
lattice and the chain, regular hexagons -- the Voronoi cells of the triangular lattice -- for the
hexagonal one; rows go down), coloured by ``theta mod 2 pi`` on a cyclic colour map
(``twilight``), so a plane wave shows as stripes and a defect as a point around which every
colour appears once. Defects (:func:`metachron.observables.carpet.find_defects`) are marked at
their plaquette centres: ``o`` for charge ``+1``, ``x`` for ``-1``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from metachron.lattice import Lattice
from metachron.observables.carpet import Defect, find_defects

CYCLIC_CMAP = "twilight"


def cell_polygons(lattice: Lattice) -> np.ndarray:
    """Vertices of every site's cell, shape ``(n_sites, k, 2)`` (``k = 4`` or 6)."""
    centres = lattice.positions()
    if lattice.kind == "hex":
        angles = np.pi / 6 + np.arange(6) * np.pi / 3
        corners = np.stack([np.cos(angles), np.sin(angles)], axis=1) / math.sqrt(3.0)
    else:
        corners = 0.5 * np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    return centres[:, None, :] + corners[None, :, :]


def plot_phase_field(ax: Axes, theta: ArrayLike, lattice: Lattice, *,
                     defects: list[Defect] | None = None, colorbar: bool = True) -> None:
    """Draw one frame ``theta`` (``(n_sites,)``) of a carpet's phase field into ``ax``.

    Parameters
    ----------
    ax
        Axes to draw into.
    theta
        Phases on the flat site index.
    lattice
        The carpet.
    defects
        Defects to mark (default: those of ``theta``).
    colorbar
        Add a colour bar of the phase.
    """
    phase = np.mod(np.asarray(theta, dtype=float), 2.0 * np.pi)
    cells = PolyCollection(list(cell_polygons(lattice)), array=phase, cmap=CYCLIC_CMAP,
                           edgecolors="face", linewidths=0.2)
    cells.set_clim(0.0, 2.0 * np.pi)
    ax.add_collection(cells)
    marks = find_defects(theta, lattice) if defects is None else defects
    styles: tuple[tuple[int, dict[str, Any]], ...] = (
        (1, {"marker": "o", "facecolors": "none", "edgecolors": "white"}),
        (-1, {"marker": "x", "c": "black"}),
    )
    for charge, style in styles:
        chosen = [d for d in marks if d.charge == charge]
        if chosen:
            xy = lattice.cartesian([d.row for d in chosen], [d.col for d in chosen])
            ax.scatter(xy[:, 0], xy[:, 1], s=40, linewidths=1.5, label=f"charge {charge:+d}",
                       zorder=3, **style)
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.set_axis_off()
    ax.set_title(f"{lattice.describe()}: {len(marks)} defects")
    if colorbar:
        bar = ax.get_figure().colorbar(cells, ax=ax, ticks=[0, np.pi, 2 * np.pi])  # type: ignore[union-attr]
        bar.ax.set_yticklabels(["0", r"$\pi$", r"$2\pi$"])
        bar.set_label(r"phase $\theta$ mod $2\pi$")


def phase_field_figure(theta: ArrayLike, lattice: Lattice, *, width: float = 5.0,
                       height: float = 4.0) -> Figure:
    """A figure holding :func:`plot_phase_field` of one frame (size in inches)."""
    fig = Figure(figsize=(width, height), layout="constrained")
    plot_phase_field(fig.add_subplot(), theta, lattice)
    return fig


def save_phase_field(path: str | Path, theta: ArrayLike, lattice: Lattice, *,
                     width: float = 5.0, height: float = 4.0, dpi: int = 100) -> Path:
    """Write the snapshot as an image (format from the suffix); returns the path."""
    out = Path(path)
    phase_field_figure(theta, lattice, width=width, height=height).savefig(out, dpi=dpi)
    return out
