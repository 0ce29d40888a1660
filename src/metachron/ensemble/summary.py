"""The ensemble summary: one row per sample, as ``DIR/summary.csv`` and as an xarray Dataset.

Columns (:data:`COLUMNS`): the identity ``n_flagella, bc, sample, seed``; ``status``
(``done``/``failed``); the results ``state, omega, tau_s, tau_std, winding_number,
predicted_tau_s, chevron_index, converged, t_converged, spread, t_end, steps, stop_reason``;
``wall_seconds``; ``error`` (empty unless failed). Undefined numbers are empty cells (NaN);
``winding_number`` is empty for open arrays and ``chevron_index`` unless the state is a
chevron. As a Dataset (:func:`summary_dataset`) the dims are ``(bc, n_flagella, sample)``.

An ensemble over carpets has the columns :data:`CARPET_COLUMNS` instead (a 1D ensemble's
table is unchanged): the identity with ``lattice`` and ``shape`` (``RxC``), and the carpet
results of :mod:`metachron.ensemble.sample_carpet` (``state`` in-phase / plane-wave / defects /
unsynchronized, ``tau_s_row, tau_s_col, tau_s_diag``, ``wave_vector_m, wave_vector_n``,
``n_defects``); its Dataset's dims are ``(bc, shape, sample)``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import xarray as xr

from metachron.ensemble.manifest import MANIFEST_NAME, read_manifest
from metachron.ensemble.spec import shape_text
from metachron.errors import RunFileError
from metachron.io import atomic_path

SUMMARY_NAME = "summary.csv"
COLUMNS: tuple[str, ...] = (
    "n_flagella", "bc", "sample", "seed", "status", "state", "omega", "tau_s", "tau_std",
    "winding_number", "predicted_tau_s", "chevron_index", "converged", "t_converged", "spread",
    "t_end", "steps", "stop_reason", "wall_seconds", "error",
)
_INT_COLUMNS = ("n_flagella", "sample", "seed", "winding_number", "chevron_index", "steps")
#: Columns of an ensemble over carpets: the identity ``lattice, shape, n_flagella, bc, sample,
#: seed``, ``status``, the carpet results (:data:`metachron.ensemble.sample_carpet.CARPET_RESULTS`)
#: and the run's ``t_end, steps, stop_reason, wall_seconds, error``.
CARPET_COLUMNS: tuple[str, ...] = (
    "lattice", "shape", "n_flagella", "bc", "sample", "seed", "status", "state", "omega",
    "tau_s_row", "tau_s_col", "tau_s_diag", "wave_vector_m", "wave_vector_n", "n_defects",
    "converged", "t_converged", "spread", "t_end", "steps", "stop_reason", "wall_seconds",
    "error",
)
_CARPET_INT_COLUMNS = ("n_flagella", "sample", "seed", "wave_vector_m", "wave_vector_n",
                       "n_defects", "steps")


def _is_carpet(attrs: Mapping[str, Any]) -> bool:
    return str(attrs.get("lattice", "chain")) != "chain"


def _value(attrs: Mapping[str, Any], key: str) -> Any:
    value = attrs.get(key, math.nan)
    if isinstance(value, np.generic):
        value = value.item()
    if key == "converged" and not isinstance(value, float):
        return bool(value)
    return value


def summary_row(attrs: Mapping[str, Any]) -> dict[str, Any]:
    """One summary row from a sample file's attributes (a carpet's: :data:`CARPET_COLUMNS`)."""
    row = {key: _value(attrs, key) for key in (CARPET_COLUMNS if _is_carpet(attrs) else COLUMNS)}
    if attrs.get("status") == "failed":
        for key in ("state", "stop_reason"):
            row[key] = "failed" if key == "state" else ""
    return row


def summary_frame(rows: Iterable[Mapping[str, Any]], carpet: bool | None = None) -> pd.DataFrame:
    """Rows as a DataFrame with :data:`COLUMNS`, sorted by ``bc, n_flagella, sample``.

    Rows of carpets (or ``carpet=True`` for no rows) have :data:`CARPET_COLUMNS`, sorted by
    ``bc, n_flagella, shape, sample``.
    """
    rows = list(rows)
    if carpet is None:
        carpet = bool(rows) and _is_carpet(rows[0])
    columns, ints = (CARPET_COLUMNS, _CARPET_INT_COLUMNS) if carpet else (COLUMNS, _INT_COLUMNS)
    frame = pd.DataFrame(rows, columns=list(columns))
    for col in ints:
        frame[col] = frame[col].astype("Int64")
    frame["converged"] = frame["converged"].astype("boolean")
    order = ["bc", "n_flagella", "shape", "sample"] if carpet else ["bc", "n_flagella", "sample"]
    return frame.sort_values(order, ignore_index=True)


def write_summary(frame: pd.DataFrame, path: str | Path) -> Path:
    """Write the summary CSV atomically (full float precision)."""
    with atomic_path(path) as tmp:
        frame.to_csv(tmp, index=False, float_format="%.17g")
    return Path(path)


def read_summary(path: str | Path) -> pd.DataFrame:
    """Read ``summary.csv`` (a directory is taken as ``DIR/summary.csv``).

    A damaged table raises :class:`RunFileError`: a truncated file (no final newline), a row
    without identity or status, a non-integer count, or, beside ``ensemble.json``, rows that are
    not exactly the ensemble's samples (rerunning ``metachron ensemble`` rebuilds the table).
    """
    p = Path(path)
    if p.is_dir():
        p = p / SUMMARY_NAME
    try:
        if not p.read_bytes().endswith(b"\n"):
            raise ValueError("truncated: no final newline")
        frame = pd.read_csv(p, keep_default_na=False, na_values=[""])
    except (OSError, ValueError) as exc:
        raise RunFileError(f"cannot read the summary {str(p)!r}: {exc}") from exc
    carpet = "lattice" in frame.columns
    columns = CARPET_COLUMNS if carpet else COLUMNS
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise RunFileError(f"{str(p)!r} is not an ensemble summary (missing {missing})")
    identity = list(columns[:6] if carpet else columns[:4])
    bad = ~frame["status"].isin(["done", "failed"]) | frame[identity].isna().any(axis=1)
    if bad.any():
        raise RunFileError(f"summary {str(p)!r} is damaged (row {int(bad.argmax()) + 2})")
    texts = ("state", "stop_reason", "error", "bc", "status", *(("lattice", "shape")
                                                                  if carpet else ()))
    for col in texts:
        frame[col] = frame[col].astype(object).where(frame[col].notna(), "").astype(str)
    try:
        result = summary_frame(frame.to_dict("records"), carpet)
    except (TypeError, ValueError) as exc:
        raise RunFileError(f"summary {str(p)!r} is damaged: {exc}") from exc
    if (p.parent / MANIFEST_NAME).is_file():
        specs = read_manifest(p.parent).sample_specs()
        expected = sorted((s.bc, shape_text(s.shape) if carpet else s.n_flagella, s.sample)
                          for s in specs)
        size = result["shape"] if carpet else result["n_flagella"]
        got = sorted(zip(result["bc"], size, result["sample"], strict=True))
        if carpet and set(result["lattice"]) - {specs[0].lattice}:
            got = []
        if got != expected:
            raise RunFileError(f"summary {str(p)!r} holds {len(got)} rows, not the ensemble's "
                               f"{len(expected)} samples; rerun the ensemble to rebuild it")
    return result


def summary_dataset(summary: pd.DataFrame | str | Path) -> xr.Dataset:
    """The summary as an :class:`xarray.Dataset` with dims ``(bc, n_flagella, sample)``
    (an ensemble over carpets: ``(bc, shape, sample)``, its lattice an attribute).

    Parameters
    ----------
    summary
        A summary DataFrame, or the path of ``summary.csv`` / its directory.
    """
    frame = summary if isinstance(summary, pd.DataFrame) else read_summary(summary)
    frame = frame.copy()
    carpet = "lattice" in frame.columns
    for col in (_CARPET_INT_COLUMNS if carpet else _INT_COLUMNS)[3:]:
        frame[col] = frame[col].astype(float)
    frame["converged"] = frame["converged"].astype(float)
    for col in ("n_flagella", "sample"):  # plain integers, so that the Dataset saves to netCDF
        frame[col] = frame[col].astype(np.int64)
    if carpet:  # one lattice per ensemble: an attribute; the shape is the size axis
        lattice = str(frame["lattice"].iloc[0]) if len(frame) else ""
        frame = frame.drop(columns=["lattice", "n_flagella"])
        ds = xr.Dataset.from_dataframe(frame.set_index(["bc", "shape", "sample"]))
        ds.attrs["lattice"] = lattice
    else:
        ds = xr.Dataset.from_dataframe(frame.set_index(["bc", "n_flagella", "sample"]))
    ds["converged"] = ds["converged"] == 1.0
    ds.attrs["description"] = "metachron ensemble summary (one entry per sample)"
    return ds
