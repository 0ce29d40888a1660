"""Phase-field snapshot of a carpet: one cell per flagellum, coloured by its phase.

Each site is drawn as its cell on the lattice's true geometry (unit squares for the square
lattice and the chain, regular hexagons -- the Voronoi cells of the triangular lattice -- for the
hexagonal one; rows go down), coloured by ``theta mod 2 pi`` on a cyclic colour map
(``twilight``), so a plane wave shows as stripes and a defect as a point around which every
colour appears once. Defects (:func:`metachron.observables.carpet.find_defects`) are marked at
their plaquette centres: ``o`` for charge ``+1``, ``x`` for ``-1``.

:func:`plot_lattice_field` draws any real field on the same cells (a displacement
``h_j(xi, t)`` at one ``xi``, the waveform seen from above; a delay per link) on a diverging
map centred on zero, and :func:`carpet_movie_frames` renders a movie's frames: the phase field
beside the free end seen from above.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from numpy.typing import ArrayLike, NDArray

from metachron.errors import ParameterError
from metachron.io import atomic_path
from metachron.lattice import Lattice
from metachron.observables.carpet import Defect, find_defects
from metachron.types import FloatArray

CYCLIC_CMAP = "twilight"
#: Colour map of real fields (displacements, delays), centred on zero.
DIVERGING_CMAP = "RdBu_r"
#: Markers of the defects by charge: ``o`` for +1, ``x`` for -1.
_DEFECT_STYLES: tuple[tuple[int, dict[str, Any]], ...] = (
    (1, {"marker": "o", "facecolors": "none", "edgecolors": "white"}),
    (-1, {"marker": "x", "c": "black"}),
)


def cell_polygons(lattice: Lattice) -> np.ndarray:
    """Vertices of every site's cell, shape ``(n_sites, k, 2)`` (``k = 4`` or 6)."""
    centres = lattice.positions()
    if lattice.kind == "hex":
        angles = np.pi / 6 + np.arange(6) * np.pi / 3
        corners = np.stack([np.cos(angles), np.sin(angles)], axis=1) / math.sqrt(3.0)
    else:
        corners = 0.5 * np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    return centres[:, None, :] + corners[None, :, :]


def _draw_cells(ax: Axes, values: FloatArray, lattice: Lattice, cmap: str,
                clim: tuple[float, float]) -> PolyCollection:
    """One cell per site coloured by ``values`` (the shared drawing of the field plots)."""
    cells = PolyCollection(list(cell_polygons(lattice)), array=values, cmap=cmap,
                           edgecolors="face", linewidths=0.2)
    cells.set_clim(*clim)
    ax.add_collection(cells)
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.set_axis_off()
    return cells


def plot_lattice_field(ax: Axes, values: ArrayLike, lattice: Lattice, *,
                       cmap: str = DIVERGING_CMAP, limit: float | None = None,
                       label: str = "", colorbar: bool = True) -> PolyCollection:
    """Draw a real field over the lattice (one value per site, e.g. the displacement
    ``h_j(xi, t)`` at one ``xi`` seen from above, or a delay per link's first site).

    Parameters
    ----------
    ax
        Axes to draw into.
    values
        One value per site on the flat site index (NaN cells are left blank).
    lattice
        The carpet.
    cmap
        Colour map (default a diverging one, centred on 0).
    limit
        Colour range ``[-limit, limit]`` (default ``max |values|``).
    label
        Colour-bar label.
    colorbar
        Add a colour bar.

    Returns
    -------
    PolyCollection
        The drawn cells (``set_array`` redraws them, as a movie does).
    """
    v = np.asarray(values, dtype=float).ravel()
    if v.size != lattice.n_sites:
        raise ParameterError("values", f"{v.size} values", f"one per site ({lattice.n_sites})")
    if limit is None:
        finite = np.abs(v[np.isfinite(v)])
        limit = float(finite.max()) if finite.size and finite.max() > 0 else 1.0
    cells = _draw_cells(ax, v, lattice, cmap, (-limit, limit))
    if colorbar:
        bar = ax.get_figure().colorbar(cells, ax=ax)  # type: ignore[union-attr]
        bar.set_label(label)
    return cells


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
    cells = _draw_cells(ax, phase, lattice, CYCLIC_CMAP, (0.0, 2.0 * np.pi))
    marks = find_defects(theta, lattice) if defects is None else defects
    for charge, style in _DEFECT_STYLES:
        chosen = [d for d in marks if d.charge == charge]
        if chosen:
            xy = lattice.cartesian([d.row for d in chosen], [d.col for d in chosen])
            ax.scatter(xy[:, 0], xy[:, 1], s=40, linewidths=1.5, label=f"charge {charge:+d}",
                       zorder=3, **style)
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
    fig = phase_field_figure(theta, lattice, width=width, height=height)
    with atomic_path(out) as tmp:  # format from the final name: the temporary one ends .tmp
        fig.savefig(tmp, format=out.suffix.lstrip(".").lower() or "png", dpi=dpi)
    return out


def carpet_movie_frames(times: ArrayLike, theta: ArrayLike, h_end: ArrayLike,
                        lattice: Lattice, *, title: str = "", limit: float | None = None,
                        dpi: int = 80) -> list[NDArray[np.uint8]]:
    """RGB frames of a carpet movie: the phase field (defects marked) beside the free-end
    displacement ``h_j(L, t)`` seen from above, one frame per time.

    Parameters
    ----------
    times
        Frame times, shape ``(n_frames,)``.
    theta, h_end
        Phases and free-end displacements at those times, shapes ``(n_frames, n_sites)``.
    lattice
        The carpet.
    title
        Prefix of each frame's time stamp.
    limit
        Colour range of ``h_end`` (default its largest ``|h|`` in the last frame).
    dpi
        Resolution (the frames are 8 x 3.6 inches).

    Returns
    -------
    list of arrays
        ``(height, width, 3)`` uint8 images, for :func:`metachron.reproduce.movies.write_gif`
        or :func:`~metachron.reproduce.movies.write_mp4`.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    t = np.asarray(times, dtype=float)
    th = np.asarray(theta, dtype=float)
    h = np.asarray(h_end, dtype=float)
    if th.shape != (t.size, lattice.n_sites) or h.shape != th.shape:
        raise ParameterError("theta, h_end", f"shapes {th.shape}, {h.shape}",
                             f"both ({t.size}, {lattice.n_sites})")
    if limit is None:
        limit = float(np.max(np.abs(h[-1]))) or 1.0
    fig = Figure(figsize=(8.0, 3.6), dpi=dpi, layout="constrained")
    canvas = FigureCanvasAgg(fig)
    ax_phase, ax_h = fig.subplots(1, 2)
    plot_phase_field(ax_phase, th[0], lattice, defects=[])
    phase_cells = ax_phase.collections[0]
    h_cells = plot_lattice_field(ax_h, h[0], lattice, limit=limit, label=r"$h_j(L, t)$")
    ax_h.set_title("free end seen from above")
    stamp = fig.suptitle("")
    frames: list[NDArray[np.uint8]] = []
    for i in range(t.size):
        phase_cells.set_array(np.mod(th[i], 2.0 * np.pi))
        h_cells.set_array(h[i])
        for old in ax_phase.collections[1:]:
            old.remove()
        marks = find_defects(th[i], lattice)
        for charge, style in _DEFECT_STYLES:
            chosen = [d for d in marks if d.charge == charge]
            if chosen:
                xy = lattice.cartesian([d.row for d in chosen], [d.col for d in chosen])
                ax_phase.scatter(xy[:, 0], xy[:, 1], s=40, linewidths=1.5, zorder=3, **style)
        ax_phase.set_title(f"phase: {len(marks)} defects")
        stamp.set_text(f"{title}  t = {t[i]:.1f}".strip())
        canvas.draw()
        frames.append(np.asarray(canvas.buffer_rgba())[..., :3].copy())
    return frames
