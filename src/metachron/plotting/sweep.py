"""Sweep figures: phase diagrams (a quantity over two swept parameters, as a heat map with the
number of samples in every cell) and line plots over one swept parameter.

The quantity is a variable of ``sweep.nc`` (:mod:`metachron.sweep.dataset`): a share
(``share_metachronal``...; lines get its Wilson 95 % interval as error bars) or a per-sample
variable (``omega``, ``tau_s``, ``t_converged``...; averaged over the finished samples with
a finite value, and the count is that of those samples). Axes other than the plotted ones
give one panel (heat map) or one line (line plot) per combination of their values.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from metachron.errors import ParameterError

#: Most panels of one phase-diagram figure (one per combination of the other axes).
MAX_PANELS = 16


def _axes_of(ds: xr.Dataset) -> list[str]:
    return [n for n in str(ds.attrs.get("axes", "")).split(",") if n]


def sweep_quantity(ds: xr.Dataset, quantity: str) -> tuple[xr.DataArray, xr.DataArray]:
    """The quantity per grid point and the number of samples behind each value.

    Raises
    ------
    ParameterError
        Naming ``--quantity`` if it is not a numeric variable of the sweep.
    """
    names = sorted(str(n) for n, v in ds.data_vars.items()
                   if v.dtype.kind in "fiub" and not str(n).endswith(("_low", "_high")))
    if quantity not in ds.data_vars or quantity not in names:
        raise ParameterError("--quantity", quantity, f"one of {', '.join(names)}")
    var = ds[quantity]
    done = ds["status"] == "done"
    if "sample" in var.dims:
        values = var.astype(float).where(done)
        count = values.notnull().sum("sample")
        return values.mean("sample", skipna=True), count
    return var.astype(float), ds["n_samples"]


def _check_axes(ds: xr.Dataset, names: list[str]) -> None:
    axes = _axes_of(ds)
    for name in names:
        if name not in axes:
            raise ParameterError("--phase-diagram", ",".join(names),
                                 f"swept parameters of this sweep: {', '.join(axes)}")
    if len(set(names)) < len(names):
        raise ParameterError("--phase-diagram", ",".join(names), "two different parameters")


def _others(ds: xr.Dataset, names: list[str]) -> list[dict[str, Any]]:
    rest = [n for n in _axes_of(ds) if n not in names]
    return [dict(zip(rest, combo, strict=True))
            for combo in itertools.product(*(ds[n].values.tolist() for n in rest))]


def _label(sel: dict[str, Any]) -> str:
    return ", ".join(f"{k} = {v}" for k, v in sel.items())


def phase_diagram_figure(ds: xr.Dataset, x: str, y: str,
                         quantity: str = "share_metachronal") -> Figure:
    """Heat map of ``quantity`` over the swept parameters ``x`` (columns) and ``y`` (rows).

    Each cell is written with its value and ``n =`` the samples behind it; cells are evenly
    spaced and labelled with the parameter values (so ``bc`` and uneven grids work alike).
    One panel per combination of the other axes (at most :data:`MAX_PANELS`).
    """
    _check_axes(ds, [x, y])
    value, count = sweep_quantity(ds, quantity)
    panels = _others(ds, [x, y])
    if len(panels) > MAX_PANELS:
        raise ParameterError("--phase-diagram", f"{x},{y}", f"the other axes give "
                             f"{len(panels)} panels, more than {MAX_PANELS}: plot two axes "
                             "of a sweep with fewer other values")
    share = quantity.startswith("share_")
    ncols = min(len(panels), 4)
    nrows = -(-len(panels) // ncols)
    fig = Figure(figsize=(4.6 * ncols, 3.8 * nrows), layout="constrained")
    axs = fig.subplots(nrows, ncols, squeeze=False)
    finite = value.values[np.isfinite(value.values)]
    vmin, vmax = (0.0, 1.0) if share else (
        (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0))
    image = None
    for ax, sel in zip(axs.ravel(), panels, strict=False):
        v = value.sel(sel).transpose(y, x).values
        c = count.sel(sel).transpose(y, x).values
        image = ax.imshow(v, origin="lower", aspect="auto", cmap="viridis", vmin=vmin,
                          vmax=vmax, interpolation="nearest")
        ax.set_xticks(range(ds.sizes[x]), [f"{t:g}" if isinstance(t, float) else str(t)
                                           for t in ds[x].values.tolist()])
        ax.set_yticks(range(ds.sizes[y]), [f"{t:g}" if isinstance(t, float) else str(t)
                                           for t in ds[y].values.tolist()])
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        if sel:
            ax.set_title(_label(sel), fontsize=9)
        for (i, j), n in np.ndenumerate(c):
            text = "" if not np.isfinite(v[i, j]) else f"{v[i, j]:.2f}\n"
            ax.text(j, i, f"{text}n = {int(n)}", ha="center", va="center", fontsize=7,
                    color="white" if not np.isfinite(v[i, j]) or v[i, j] < (vmin + vmax) / 2
                    else "black")
    for ax in axs.ravel()[len(panels):]:
        ax.set_visible(False)
    if image is not None:
        fig.colorbar(image, ax=axs, label=quantity)
    return fig


def sweep_line_figure(ds: xr.Dataset, x: str, quantity: str = "share_metachronal") -> Figure:
    """``quantity`` against the swept parameter ``x``, one line per combination of the others.

    Shares carry their Wilson 95 % interval as error bars; the legend gives each line's other
    parameter values and the range of sample counts behind its points.
    """
    _check_axes(ds, [x])
    value, count = sweep_quantity(ds, quantity)
    lines = _others(ds, [x])
    fig = Figure(figsize=(6.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    xs = ds[x].values
    numeric = xs.dtype.kind in "fiu"
    pos = xs.astype(float) if numeric else np.arange(xs.size, dtype=float)
    for sel in lines:
        v = value.sel(sel).values
        n = count.sel(sel).values
        counts = f"{int(n.min())}" if n.min() == n.max() else f"{int(n.min())}-{int(n.max())}"
        label = f"{_label(sel) or quantity} (n = {counts})"
        if quantity.startswith("share_") and f"{quantity}_low" in ds:
            lo = ds[f"{quantity}_low"].sel(sel).values
            hi = ds[f"{quantity}_high"].sel(sel).values
            err = np.vstack([np.clip(v - lo, 0, None), np.clip(hi - v, 0, None)])
            ax.errorbar(pos, v, yerr=err, marker="o", capsize=3, label=label)
        else:
            ax.plot(pos, v, marker="o", label=label)
    if not numeric:
        ax.set_xticks(pos, [str(t) for t in xs.tolist()])
    ax.set_xlabel(x)
    ax.set_ylabel(quantity)
    if quantity.startswith("share_"):
        ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize=8)
    return fig
