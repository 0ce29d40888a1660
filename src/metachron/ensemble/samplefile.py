"""The checksummed sample file of an ensemble: its format, writing, reading and verification.

Sample file ``DIR/samples/N{N_c}_{bc}_{k:04d}.nc`` (netCDF4, ``format = "metachron-sample"``,
``format_version = 2``), written atomically:

* ``tau`` ``(time, pair)``: ``tau_j(t)`` every ``store_every`` (float32; NaN where not
  measurable);
* ``omega_history`` ``(analysis_time,)``: ``omega`` at every analysis;
* ``steady_tau`` ``(pair,)``; ``h_final`` ``(flagellum, xi)``: the last state; ``theta0``
  ``(flagellum,)``: the initial phases of Eq. (4);
* attributes: ``status`` (``"done"``/``"failed"``), ``error``, the identity ``n_flagella``,
  ``bc``, ``sample``, ``seed``, ``master_seed``, ``manifest_hash`` (a carpet: ``lattice`` and
  ``shape`` too), the model fields,
  ``scheme``, ``dt``, ``t_max``, results ``state``, ``omega``, ``period``, ``tau_s``,
  ``tau_std``, ``winding_number`` (NaN for open arrays, which have none),
  ``predicted_tau_s``, ``chevron_index`` (NaN unless a chevron), ``converged``,
  ``t_converged`` (NaN if not), ``spread``, ``t_end``, ``steps``, ``stop_reason``,
  ``wall_seconds``, and ``checksum`` (SHA-256 of the data and of every other attribute, so
  that a damaged or edited file is detected and recomputed).

A carpet's sample file (``DIR/samples/{lattice}{R}x{C}_{bc}_{k:04d}.nc``) holds other data and
results: :mod:`metachron.ensemble.sample_carpet`.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from metachron import __version__
from metachron.ensemble.spec import SampleSpec, shape_text
from metachron.errors import RunFileError
from metachron.io import open_dataset, write_dataset

SAMPLE_FORMAT = "metachron-sample"
#: 2: an undefined ``winding_number``/``chevron_index`` is NaN (version 1 wrote ``-1``).
SAMPLE_FORMAT_VERSION = 2


def optional_int(value: int | None) -> float | int:
    """An integer result as a netCDF attribute / summary value: NaN when undefined (None)."""
    return math.nan if value is None else int(value)


def _legacy_missing(attrs: dict[str, Any]) -> None:
    """Version-1 sample files marked an undefined integer with ``-1``: make it NaN.

    ``chevron_index`` starts at 1, so ``-1`` was always the marker; ``winding_number`` was
    ``-1`` for every open array (which has none) and is a real ``n = -1`` on a ring.
    """
    if int(_plain(attrs.get("format_version", 1))) >= 2:
        return
    if _plain(attrs.get("chevron_index")) == -1:
        attrs["chevron_index"] = math.nan
    if attrs.get("bc") == "open" and _plain(attrs.get("winding_number")) == -1:
        attrs["winding_number"] = math.nan


def identity_attrs(spec: SampleSpec) -> dict[str, Any]:
    """The attributes that identify a sample and its settings (every sample file has them;
    a carpet's also ``lattice`` and ``shape``, ``"RxC"``)."""
    geometry = {"lattice": spec.lattice, "shape": shape_text(spec.shape)} if spec.carpet else {}
    return {
        "format": SAMPLE_FORMAT,
        "format_version": SAMPLE_FORMAT_VERSION,
        "metachron_version": __version__,
        "n_flagella": spec.n_flagella,
        "bc": spec.bc,
        "sample": spec.sample,
        "seed": spec.seed,
        "master_seed": spec.master_seed,
        "manifest_hash": spec.manifest_hash,
        **dict(spec.model),
        "scheme": spec.scheme,
        "dt": spec.dt,
        "t_max": spec.t_max,
        "analysis": json.dumps(spec.analysis.to_dict(), sort_keys=True),
        **geometry,
    }


def failed_dataset(spec: SampleSpec, error: str, wall_seconds: float = math.nan) -> xr.Dataset:
    """The sample file of a failed sample: identity, ``status = "failed"`` and the error."""
    ds = xr.Dataset(attrs={**identity_attrs(spec), "status": "failed", "error": error,
                           "wall_seconds": wall_seconds})
    return with_checksum(ds)


def _checksum(ds: xr.Dataset) -> str:
    h = hashlib.sha256()
    for name in sorted(str(v) for v in ds.variables):
        arr = np.ascontiguousarray(np.asarray(ds[name].values, dtype=float))
        h.update(name.encode())
        h.update(str(arr.shape).encode())
        h.update(arr.tobytes())
    attrs = {k: v for k, v in ds.attrs.items() if k != "checksum"}
    h.update(json.dumps({k: _plain(v) for k, v in attrs.items()}, sort_keys=True).encode())
    return h.hexdigest()


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, float):
        return repr(value)
    return value


def with_checksum(ds: xr.Dataset) -> xr.Dataset:
    """Set ``ds.attrs["checksum"]`` (of the data and every other attribute); returns ``ds``."""
    ds.attrs["checksum"] = _checksum(ds)
    return ds


def write_sample(ds: xr.Dataset, path: str | Path) -> Path:
    """Write a sample dataset atomically (netCDF4)."""
    return write_dataset(ds, path)


def check_written(path: str | Path, ds: xr.Dataset) -> None:
    """Check that the sample file ``path`` just written from ``ds`` opens and holds its checksum.

    A cheap check of the write (1.4 ms of CPU: the HDF5 header and attributes only, against
    10-35 ms for :func:`read_sample`'s whole read and verification, docs/benchmarks.md): the
    file under its final name is readable and is the one of ``ds``. Its data are verified
    when it is read (:func:`read_sample`: the checksum, and HDF5's Fletcher-32 of every
    array).

    Raises
    ------
    RunFileError
        If the file cannot be opened or holds another checksum.
    """
    import netCDF4

    try:
        with netCDF4.Dataset(path) as nc:
            written = nc.getncattr("checksum")
    except (OSError, AttributeError, RuntimeError) as exc:
        raise RunFileError(f"sample file {str(path)!r} cannot be read back ({exc})") from exc
    if written != ds.attrs.get("checksum"):
        raise RunFileError(f"sample file {str(path)!r} is damaged (checksum mismatch)")


def read_sample(path: str | Path, spec: SampleSpec | None = None) -> xr.Dataset:
    """Read and verify a sample file; raise :class:`RunFileError` if it is damaged or foreign.

    An undefined ``winding_number`` or ``chevron_index`` reads as NaN, also from a version-1
    file, which wrote ``-1`` for it (after the checksum is verified).

    Parameters
    ----------
    path
        The sample file.
    spec
        If given, the file must belong to this sample (identity and manifest hash).
    """
    ds = open_dataset(path, "sample file")
    if ds.attrs.get("format") != SAMPLE_FORMAT:
        raise RunFileError(f"{str(path)!r} is not a metachron sample file")
    if ds.attrs.get("checksum") != _checksum(ds):
        raise RunFileError(f"sample file {str(path)!r} is damaged (checksum mismatch)")
    if spec is not None:
        expected = {"n_flagella": spec.n_flagella, "bc": spec.bc, "sample": spec.sample,
                    "seed": spec.seed, "manifest_hash": spec.manifest_hash}
        if spec.carpet:
            expected.update(lattice=spec.lattice, shape=shape_text(spec.shape))
        for key, value in expected.items():
            if _plain(ds.attrs.get(key)) != value:
                raise RunFileError(
                    f"sample file {str(path)!r} has {key} = {ds.attrs.get(key)!r}, expected "
                    f"{value!r}"
                )
    _legacy_missing(ds.attrs)
    return ds
