"""The results of a sweep: ``DIR/sweep.nc`` (an xarray Dataset) and ``DIR/summary.csv``.

``sweep.nc`` (``format = "metachron-sweep-results"``) has one dimension per axis of the sweep
(``n_flagella``, ``bc``, then the swept model parameters, with their values as coordinates) and
``sample``. Per sample: ``seed`` (-1 where a point has not run), ``status``
(``done``/``failed``, empty where a point has not run), ``state``, ``omega``, ``tau_s``,
``tau_std``, ``winding_number`` (NaN for open arrays), ``chevron_index`` (NaN unless a
chevron), ``converged``, ``t_converged`` (the ensemble's summary columns,
:mod:`metachron.ensemble.summary`). Per grid point: ``n_samples`` (finished samples),
``n_failed``, and for every state of :data:`metachron.observables.STATES` the share
``share_<state>`` of the finished samples (``-`` written ``_``: ``share_in_phase``) with its
Wilson 95 % interval ``share_<state>_low`` / ``share_<state>_high`` (NaN without samples).
Attributes: the fixed model fields, ``samples``, ``master_seed``, ``t_max``, ``scheme``,
``dt``, ``axes`` (comma-separated), ``manifest_hash`` and the provenance.

``summary.csv``: the rows of every point's ensemble summary, in the ensemble's columns plus
one column per swept model parameter.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import xarray as xr

from metachron.ensemble import COLUMNS, read_summary
from metachron.ensemble.statistics import wilson_interval
from metachron.errors import RunFileError
from metachron.io import atomic_path, open_dataset
from metachron.observables import STATES
from metachron.provenance import provenance
from metachron.sweep.spec import SweepSpec

SWEEP_DATASET_NAME = "sweep.nc"
SWEEP_SUMMARY_NAME = "summary.csv"
RESULTS_FORMAT = "metachron-sweep-results"
#: Per-sample variables of ``sweep.nc`` (summary columns).
SAMPLE_VARIABLES: tuple[str, ...] = ("seed", "status", "state", "omega", "tau_s", "tau_std",
                                     "winding_number", "chevron_index", "converged",
                                     "t_converged")
_TEXT = ("status", "state")


def share_name(state: str) -> str:
    """Variable name of a state's share: ``share_in_phase``, ``share_metachronal``..."""
    return "share_" + state.replace("-", "_")


def point_summaries(spec: SweepSpec, out_dir: str | Path) -> list[pd.DataFrame | None]:
    """Each point's ensemble summary (None where the point has no complete summary yet)."""
    frames: list[pd.DataFrame | None] = []
    for point in spec.points():
        try:
            frames.append(read_summary(point.path(out_dir)))
        except RunFileError:
            frames.append(None)
    return frames


def _column(frame: pd.DataFrame, name: str) -> np.ndarray[Any, Any]:
    col = frame[name]
    if name in _TEXT:
        return col.fillna("").astype(str).to_numpy(dtype=object)
    if name == "converged":
        return col.fillna(False).astype(bool).to_numpy()
    if name == "seed":
        return col.astype(np.int64).to_numpy()
    return pd.to_numeric(col, errors="coerce").astype(float).to_numpy()


def build_sweep_dataset(spec: SweepSpec, frames: list[pd.DataFrame | None]) -> xr.Dataset:
    """The ``sweep.nc`` Dataset (module docstring) from the points' summaries."""
    names = list(spec.axes)
    shape = [len(v) for v in spec.axes.values()]
    k = spec.samples
    data: dict[str, np.ndarray[Any, Any]] = {}
    for name in SAMPLE_VARIABLES:
        if name in _TEXT:
            data[name] = np.full((*shape, k), "", dtype=object)
        elif name == "converged":
            data[name] = np.zeros((*shape, k), dtype=bool)
        elif name == "seed":  # seeds reach 2**63: integers, -1 where a point has not run
            data[name] = np.full((*shape, k), -1, dtype=np.int64)
        else:
            data[name] = np.full((*shape, k), np.nan)
    for index, frame in zip(itertools.product(*(range(n) for n in shape)), frames, strict=True):
        if frame is None:
            continue
        rows = frame.sort_values("sample")
        cols = rows["sample"].to_numpy(dtype=int)
        for name in SAMPLE_VARIABLES:
            data[name][(*index, cols)] = _column(rows, name)
    dims = (*names, "sample")
    ds = xr.Dataset(
        {name: (dims, values) for name, values in data.items()},
        coords={**{n: (n, np.asarray(v)) for n, v in spec.axes.items()},
                "sample": ("sample", np.arange(k))},
    )
    done = data["status"] == "done"
    n_done = done.sum(axis=-1)
    ds["n_samples"] = (names, n_done)
    ds["n_failed"] = (names, (data["status"] == "failed").sum(axis=-1))
    for state in STATES:
        hits = (done & (data["state"] == state)).sum(axis=-1)
        with np.errstate(invalid="ignore", divide="ignore"):
            share = np.where(n_done > 0, hits / np.maximum(n_done, 1), np.nan)
        bounds = [wilson_interval(int(h), int(n)) if n else (math.nan, math.nan)
                  for h, n in zip(hits.ravel(), n_done.ravel(), strict=True)]
        low = np.array([b[0] for b in bounds]).reshape(hits.shape)
        high = np.array([b[1] for b in bounds]).reshape(hits.shape)
        base = share_name(state)
        ds[base] = (names, share, {"long_name": f"share of {state} states (finished samples)"})
        ds[f"{base}_low"] = (names, low, {"long_name": "Wilson 95 % interval, lower end"})
        ds[f"{base}_high"] = (names, high, {"long_name": "Wilson 95 % interval, upper end"})
    ds.attrs = {
        "format": RESULTS_FORMAT,
        "format_version": 1,
        "axes": ",".join(names),
        **spec.fixed,
        "samples": spec.samples,
        "master_seed": spec.master_seed,
        "t_max": spec.t_max,
        "scheme": spec.scheme,
        "dt": spec.dt,
        "manifest_hash": spec.manifest_hash(),
        **provenance(),
    }
    return ds


def sweep_summary(spec: SweepSpec, frames: list[pd.DataFrame | None]) -> pd.DataFrame:
    """All points' summary rows: the ensemble's columns plus the swept model parameters."""
    extra = [n for n in spec.axes if n not in ("n_flagella", "bc")]
    parts = []
    for point, frame in zip(spec.points(), frames, strict=True):
        if frame is not None:
            parts.append(frame.assign(**{n: point.values[n] for n in extra}))
    if not parts:
        return pd.DataFrame(columns=[*COLUMNS, *extra])
    return pd.concat(parts, ignore_index=True)[[*COLUMNS, *extra]]


def write_sweep_summary(frame: pd.DataFrame, path: str | Path) -> Path:
    """Write ``summary.csv`` atomically (full float precision)."""
    with atomic_path(path) as tmp:
        frame.to_csv(tmp, index=False, float_format="%.17g")
    return Path(path)


def read_sweep(path: str | Path) -> xr.Dataset:
    """Read ``sweep.nc`` (a directory is taken as ``DIR/sweep.nc``)."""
    p = Path(path)
    if p.is_dir():
        p = p / SWEEP_DATASET_NAME
    ds = open_dataset(p, "sweep file")
    if ds.attrs.get("format") != RESULTS_FORMAT:
        raise RunFileError(f"{str(p)!r} is not a metachron sweep file (format != "
                           f"{RESULTS_FORMAT!r})")
    return ds
