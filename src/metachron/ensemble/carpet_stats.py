"""Statistics of an ensemble over carpets, per (lattice, shape, bc): state shares, wave vectors.

For every ``(lattice, shape, bc)`` of a carpet summary (:data:`~metachron.ensemble.summary.
CARPET_COLUMNS`), over its finished (``status == "done"``) samples: the count and share of each
carpet state (:data:`metachron.observables.carpet.CARPET_STATES`) with its 95 % Wilson interval
(:func:`metachron.statistics.wilson_interval`), the number converged, the median
``t_converged`` of the converged ones, and the counts of the wave vectors ``[m, n]`` (plane
waves and the in-phase ``[0, 0]``), most frequent first. :func:`summary_records` gives the
summary's rows for ``ensemble --json``.
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

import numpy as np
import pandas as pd

from metachron.observables.carpet import CARPET_STATES
from metachron.statistics import wilson_interval


def _group(rows: pd.DataFrame) -> dict[str, Any]:
    done = rows[rows["status"] == "done"]
    n = len(done)
    states: dict[str, Any] = {}
    for state in CARPET_STATES:
        k = int((done["state"] == state).sum())
        low, high = wilson_interval(k, n) if n else (math.nan, math.nan)
        states[state] = {"count": k, "share": k / n if n else math.nan, "low": low,
                         "high": high}
    waves: Counter[tuple[int, int]] = Counter()
    for m, q in zip(done["wave_vector_m"], done["wave_vector_n"], strict=True):
        if not (pd.isna(m) or pd.isna(q)):
            waves[(int(m), int(q))] += 1
    converged = done[done["converged"].astype(bool)]
    t_conv = converged["t_converged"].astype(float).to_numpy()
    return {
        "samples": len(rows), "done": n, "failed": int(len(rows) - n),
        "converged": len(converged),
        "median_t_converged": float(np.median(t_conv)) if t_conv.size else math.nan,
        "states": states,
        "wave_vectors": [{"wave_vector": [m, q], "count": c}
                         for (m, q), c in sorted(waves.items(), key=lambda x: (-x[1], x[0]))],
    }


def carpet_statistics(summary: pd.DataFrame) -> list[dict[str, Any]]:
    """The statistics of each ``(lattice, shape, bc)`` of a carpet summary (module docstring),
    ordered as the summary (``bc``, then size)."""
    out = []
    keys = summary[["lattice", "shape", "bc"]].drop_duplicates()
    for lattice, shape, bc in keys.itertuples(index=False):
        rows = summary[(summary["lattice"] == lattice) & (summary["shape"] == shape)
                       & (summary["bc"] == bc)]
        out.append({"lattice": lattice, "shape": shape, "bc": bc, **_group(rows)})
    return out


def summary_records(summary: pd.DataFrame) -> list[dict[str, Any]]:
    """The rows of a summary as plain JSON-ready dicts (missing values as None)."""
    out = []
    for row in summary.to_dict("records"):
        out.append({k: None if pd.isna(v) else (v.item() if isinstance(v, np.generic) else v)
                    for k, v in row.items()})
    return out
