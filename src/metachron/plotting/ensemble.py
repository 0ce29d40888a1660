"""Ensemble figures: histograms of ``tau_s`` (Figs. 3a-c, 5) and the share of metachronal
states versus ``N_c`` with Wilson 95 % error bars (Fig. 3d). Built on Figure objects.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from numpy.typing import ArrayLike

from metachron.observables import predicted_delay
from metachron.statistics import wilson_interval


def plot_tau_histogram(
    ax: Axes,
    tau_s: ArrayLike,
    n_flagella: int,
    *,
    omega: float | None = None,
    bins: int | Sequence[float] | None = None,
    title: str | None = None,
) -> None:
    """Histogram of the steady delays ``tau_s`` of one ``N_c``, with Eq. (7)'s values dashed.

    Parameters
    ----------
    ax
        Axes to draw into.
    tau_s
        Steady system-averaged delays of the samples (NaN ignored).
    n_flagella
        ``N_c``.
    omega
        Beat frequency for the dashed lines ``2 pi n / (omega N_c)`` (Eq. 7); None: no lines.
    bins
        Histogram bins (default: 0.004 wide, centred on 0, covering the data and +-0.1).
    title
        Panel title.
    """
    x = np.asarray(tau_s, dtype=float)
    x = x[np.isfinite(x)]
    reach = max(0.1, float(np.max(np.abs(x))) * 1.1 if x.size else 0.1)
    edges: Any = bins
    if edges is None:
        width = 0.004
        k = math.ceil(reach / width)
        edges = (np.arange(-k, k + 2) - 0.5) * width
    ax.hist(x, bins=edges, color="tab:blue", edgecolor="black", linewidth=0.5)
    if omega is not None and math.isfinite(omega):
        step = predicted_delay(1, omega, n_flagella)
        n_max = int(reach // step) + 1
        for n in range(-n_max, n_max + 1):
            ax.axvline(n * step, color="gray", linestyle="--", linewidth=0.8)
    ax.set_xlim(-reach, reach)
    ax.set_xlabel(r"steady delay $\tau_s$")
    ax.set_ylabel("samples")
    ax.set_title(title if title is not None else f"$N_c$ = {n_flagella} ({x.size} samples)")


def plot_metachronal_share(
    ax: Axes, n_flagella: Sequence[int], metachronal: Sequence[int], total: Sequence[int]
) -> None:
    """Percentage of metachronal samples versus ``N_c`` with Wilson 95 % error bars.

    Parameters
    ----------
    ax
        Axes to draw into.
    n_flagella
        The ``N_c`` values.
    metachronal, total
        Metachronal samples and samples counted, per ``N_c``.
    """
    n = np.asarray(n_flagella, dtype=float)
    k = np.asarray(metachronal, dtype=int)
    tot = np.asarray(total, dtype=int)
    pct = 100.0 * k / np.maximum(tot, 1)
    bounds = np.array([wilson_interval(int(a), int(b)) if b else (0.0, 0.0)
                       for a, b in zip(k, tot, strict=True)]) * 100.0
    err = np.clip(np.vstack([pct - bounds[:, 0], bounds[:, 1] - pct]), 0.0, None)
    ax.errorbar(n, pct, yerr=err, fmt="o-", color="tab:red", capsize=3)
    ax.set_xlabel(r"number of flagella $N_c$")
    ax.set_ylabel("metachronal samples (%)")
    ax.set_ylim(-2.0, 102.0)
    ax.set_xticks(n)
