"""Files: atomic writes, the netCDF run file and checkpoints.

Run-file format (``format = "metachron-run"``, ``format_version = 1``), netCDF through xarray:

* variable ``h`` (float64), dimensions ``(time, flagellum, xi)``: the transverse displacement;
* coordinates ``time`` (uniform, the recording interval apart), ``flagellum`` (``1..N_c``),
  ``xi`` (``i dx``, ``i = 1..n``; the hinged end ``xi = 0``, where ``h = 0``, is not stored),
  ``row`` and ``col`` (flagellum): each flagellum's lattice site, 0-based;
* variable ``theta0`` (flagellum): the initial phases of Eq. (4), when known;
* attributes: ``format``, ``format_version``, ``metachron_version``, every
  :class:`~metachron.params.ModelParams` field, the lattice's ``lattice``, ``shape``,
  ``bc_rows``, ``bc_cols`` (:mod:`metachron.runfile`), ``scheme``, ``dt``, ``record_every``,
  ``t_end``, ``steps``, ``initial_condition``, ``stop_reason`` (no wall-clock value: the same
  command writes the same file).

Checkpoints are ``.npz`` archives holding the scheme's full state, the frames recorded so far
and a JSON header; a run resumed from one ends bit-identical to an uninterrupted run.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
import zipfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, Final

import numpy as np
import xarray as xr
from numpy.typing import NDArray

from metachron.errors import MetachronError, RunFileError
from metachron.runfile import validate_run_dataset

CHECKPOINT_FORMAT = "metachron-checkpoint"
NETCDF_ENGINE: Final = "netcdf4"
#: Bytes :func:`check_writable` writes to probe a location (a full disk fails there).
PROBE_BYTES = 65536


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success.

    A reader never sees a half-written file under the final name: the temporary file is in the
    same directory (so the rename is atomic) and is removed if the block raises.
    """
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp's 0600 would hide results from the group
        os.replace(tmp, final)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def check_writable(path: str | os.PathLike[str]) -> None:
    """Refuse an output location that cannot be written, before any long computation.

    The folder is created if needed and :data:`PROBE_BYTES` are written to a probe file there
    (and removed), so that a read-only, missing or already full location fails now, in one
    line, rather than after the run. An existing ``path`` must be a regular file.
    """
    target = Path(path)
    parent = target.parent if str(target.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".probe.", dir=parent)
        try:
            if os.write(fd, bytes(PROBE_BYTES)) < PROBE_BYTES:
                raise OSError(28, "No space left on device")
            os.fsync(fd)
        finally:
            os.close(fd)
            os.unlink(probe)
    except OSError as exc:
        raise MetachronError(f"cannot write to {str(parent)!r}: {exc.strerror or exc}") from exc
    if target.is_dir():
        raise MetachronError(f"output path {str(target)!r} is a directory")
    if target.exists() and not target.is_file():
        raise MetachronError(f"output path {str(target)!r} exists and is not a regular file")


def _netcdf_attr(value: Any) -> Any:
    if isinstance(value, bool):
        return int(value)
    if value is None:
        return ""
    return value


def write_dataset(ds: xr.Dataset, path: str | os.PathLike[str]) -> Path:
    """Write any dataset to netCDF atomically (``netCDF4`` engine).

    Every non-empty numeric array is stored with HDF5's Fletcher-32 checksum, so that
    :func:`open_dataset` detects a damaged file instead of returning altered numbers (the
    attributes are in checksummed HDF5 object headers already).
    """
    ds = ds.copy()
    ds.attrs = {k: _netcdf_attr(v) for k, v in ds.attrs.items()}
    for var in ds.variables.values():
        if var.ndim and var.size and var.dtype.kind in "fiuc":
            var.encoding = {k: v for k, v in var.encoding.items() if k != "contiguous"}
            var.encoding["fletcher32"] = True
    try:
        with atomic_path(path) as tmp:
            ds.to_netcdf(tmp, engine=NETCDF_ENGINE)
    except RuntimeError as exc:  # netCDF4/HDF5 report a full disk as "NetCDF: HDF error"
        raise MetachronError(
            f"cannot write {str(path)!r}: {exc} (is the disk full?); no file was left"
        ) from exc
    return Path(path)


def write_run(ds: xr.Dataset, path: str | os.PathLike[str]) -> Path:
    """Write a run dataset to ``path`` atomically, after validating it."""
    validate_run(ds)
    return write_dataset(ds, path)


def open_dataset(path: str | os.PathLike[str], what: str = "file") -> xr.Dataset:
    """Load a whole netCDF file into memory, with a one-line error if it is unreadable."""
    p = Path(path)
    if not p.is_file():
        raise RunFileError(f"{what} {str(p)!r} does not exist")
    try:
        with xr.open_dataset(p, engine=NETCDF_ENGINE) as ds:
            return ds.load()
    except (OSError, ValueError, KeyError, TypeError, RuntimeError, AttributeError) as exc:
        # netCDF4 reports damaged HDF5 data or attributes as RuntimeError / AttributeError
        raise RunFileError(f"{str(p)!r} is not a readable netCDF {what}: {exc}") from exc


def validate_run(ds: xr.Dataset) -> None:
    """Check that ``ds`` follows the run-file format; raise :class:`RunFileError` if not.

    The structure is checked by :func:`metachron.runfile.validate_run_dataset`; a run file
    written by metachron must also name its scheme and time step.
    """
    validate_run_dataset(ds)
    for key in ("scheme", "dt"):
        if key not in ds.attrs:
            raise RunFileError(f"run file lacks the attribute {key!r}")


def read_run(path: str | os.PathLike[str]) -> xr.Dataset:
    """Read and validate a run file written by :func:`write_run` (``h`` must be finite)."""
    ds = open_dataset(path, "run file")
    validate_run(ds)
    if not np.isfinite(ds["h"].values).all():  # metachron never writes one: damaged or foreign
        raise RunFileError(f"run file {str(path)!r} holds non-finite values of h")
    return ds


# -- checkpoints --------------------------------------------------------------------------


def write_checkpoint(
    path: str | os.PathLike[str], header: Mapping[str, Any], arrays: Mapping[str, NDArray[Any]]
) -> None:
    """Write a checkpoint (JSON header plus arrays) atomically."""
    payload = {f"a_{k}": np.asarray(v) for k, v in arrays.items()}
    meta = json.dumps({"format": CHECKPOINT_FORMAT, **header}, sort_keys=True)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, header=np.array(meta), **payload)  # type: ignore[arg-type]
        fh.flush()
        os.fsync(fh.fileno())


def read_checkpoint(path: str | os.PathLike[str]) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
    """Read a checkpoint; a truncated or foreign file raises :class:`RunFileError`."""
    try:
        with np.load(path, allow_pickle=False) as data:
            header = json.loads(str(data["header"]))
            arrays = {k[2:]: data[k] for k in data.files if k.startswith("a_")}
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError) as exc:
        raise RunFileError(f"checkpoint {str(path)!r} is corrupt or unreadable: {exc}") from exc
    if header.get("format") != CHECKPOINT_FORMAT:
        raise RunFileError(f"{str(path)!r} is not a metachron checkpoint")
    return header, arrays


def checkpoint_path_for(output: str | os.PathLike[str]) -> Path:
    """The checkpoint file that belongs beside an output file: ``RUN.checkpoint.npz``."""
    out = Path(output)
    return out.with_name(out.stem + ".checkpoint.npz")
