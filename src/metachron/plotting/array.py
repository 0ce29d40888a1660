"""Figures of a flagellar array: waveform snapshot (Figs. 2a,b and 4a) and delay kymograph
(Figs. 2c,d and 4b).

The snapshot draws every flagellum ``j`` as the curve ``(nu, xi) = (j d + h_j(xi, t), xi)``,
from the hinged end ``xi = 0`` (``h = 0``) to the free end ``xi = L``, with the display
spacing ``d`` (2.8 by default: Fig. 4 puts ``j = 25`` at ``nu = 70``, see docs/guide/model.md). The
kymograph is the image of ``tau_j(t)`` (Eq. 5), time horizontal and pair ``j`` vertical, on a
diverging colour map centred on zero.
"""

from __future__ import annotations

import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.colors import TwoSlopeNorm
from matplotlib.figure import Figure

from metachron.errors import ParameterError
from metachron.plotting import DEFAULT_SPACING


def plot_snapshot(ax: Axes, ds: xr.Dataset, t: float, *, spacing: float = DEFAULT_SPACING) -> float:
    """Draw every waveform ``h_j(xi)`` at the frame nearest ``t``, offset to ``nu = j d``.

    Parameters
    ----------
    ax
        Axes to draw into.
    ds
        Run-file dataset.
    t
        Requested time; the nearest recorded frame is drawn.
    spacing
        Display spacing ``d`` along ``nu``.

    Returns
    -------
    float
        The time of the frame drawn.
    """
    frame = ds["h"].sel(time=t, method="nearest")
    shown = float(frame["time"])
    xi = np.concatenate([[0.0], np.asarray(ds["xi"].values, dtype=float)])
    h = np.asarray(frame.values, dtype=float)
    h = np.concatenate([np.zeros((h.shape[0], 1)), h], axis=1)  # hinged end h(0) = 0
    labels = np.asarray(ds["flagellum"].values)
    for j, hj in zip(labels, h, strict=True):
        ax.plot(j * spacing + hj, xi, color="tab:blue", linewidth=0.9)
    ax.set_xlabel(r"$\nu = j\,d + h_j(\xi)$" + f"  (d = {spacing:g})")
    ax.set_ylabel(r"$\xi$")
    ax.set_ylim(0.0, xi[-1])
    ax.set_title(f"t = {shown:.4g}")
    return shown


def plot_kymograph(ax: Axes, delays: xr.DataArray) -> None:
    """Image of ``tau_j(t)``: time horizontal, pair ``j`` vertical, RdBu_r centred on 0.

    The colour limits are symmetric, ``+-`` the 98th percentile of ``|tau_j|``.

    Parameters
    ----------
    ax
        Axes to draw into (a colourbar is added beside it).
    delays
        ``tau_j(t)`` with dims ``(time, pair)`` (:func:`~metachron.observables.delays_dataarray`).
    """
    time = np.asarray(delays["time"].values, dtype=float)
    pair = np.asarray(delays["pair"].values, dtype=float)
    values = np.asarray(delays.values, dtype=float)
    finite = values[np.isfinite(values)]
    # symmetric limits from the 98th percentile of |tau|: the early transient spans a few frames
    limit = float(np.percentile(np.abs(finite), 98.0)) if finite.size else 1.0
    limit = limit if limit > 0 else 1.0
    image = ax.pcolormesh(
        time,
        pair,
        values.T,
        cmap="RdBu_r",
        norm=TwoSlopeNorm(vcenter=0.0, vmin=-limit, vmax=limit),
        shading="nearest",
        rasterized=True,
    )
    ax.set_xlabel("time t")
    ax.set_ylabel("pair j (flagella j, j+1)")
    bar = ax.get_figure().colorbar(image, ax=ax, extend="both")  # type: ignore[union-attr]
    bar.set_label(r"$\tau_j(t)$")


def array_figure(
    ds: xr.Dataset,
    *,
    snapshot: float | None = None,
    delays: xr.DataArray | None = None,
    spacing: float = DEFAULT_SPACING,
) -> Figure:
    """A figure with a snapshot panel, a kymograph panel, or both side by side.

    Parameters
    ----------
    ds
        Run-file dataset.
    snapshot
        Time of the snapshot, or ``None`` for no snapshot panel.
    delays
        ``tau_j(t)`` for the kymograph panel, or ``None`` for none.
    spacing
        Display spacing ``d`` of the snapshot.

    Returns
    -------
    matplotlib.figure.Figure
    """
    panels = (["snapshot"] if snapshot is not None else []) + (
        ["kymograph"] if delays is not None else []
    )
    if not panels:
        raise ParameterError("panels", "none", "a snapshot time, delays, or both")
    widths = [1.4 if p == "snapshot" else 1.0 for p in panels]
    fig = Figure(figsize=(6.0 * len(panels), 4.5), layout="constrained")
    axes = fig.subplots(1, len(panels), width_ratios=widths, squeeze=False)[0]
    for ax, panel in zip(axes, panels, strict=True):
        if panel == "snapshot" and snapshot is not None:
            plot_snapshot(ax, ds, snapshot, spacing=spacing)
        elif delays is not None:
            plot_kymograph(ax, delays)
    return fig
