"""Files: atomic writes, the netCDF run file and checkpoints.

Run-file format (``format = "metachron-run"``, ``format_version = 1``), netCDF through xarray:

* variable ``h`` (float64), dimensions ``(time, flagellum, xi)``: the transverse displacement;
* coordinates ``time`` (uniform, the recording interval apart), ``flagellum`` (``1..N_c``),
  ``xi`` (``i dx``, ``i = 1..n``; the hinged end ``xi = 0``, where ``h = 0``, is not stored),
  ``row`` and ``col`` (flagellum): each flagellum's lattice site, 0-based;
* variable ``theta0`` (flagellum): the initial phases of Eq. (4), when known;
* attributes: ``format``, ``format_version``, ``metachron_version``, ``git_commit`` (of a
  source checkout; empty for an installed package), every
  :class:`~metachron.params.ModelParams` field, the lattice's ``lattice``, ``shape``,
  ``bc_rows``, ``bc_cols`` (:mod:`metachron.runfile`), ``scheme``, ``dt``, ``record_every``,
  ``t_end``, ``steps``, ``initial_condition``, ``stop_reason`` (no wall-clock value: the same
  command writes the same file).

Checkpoints are ``.npz`` archives holding the scheme's full state, the recording times and a
JSON header, written atomically; the frames recorded so far are appended to a frame log beside
it (``RUN.checkpoint.frames``, raw float64), so a checkpoint costs the frames since the last one,
not every frame again. The header records how many frames of the log belong to it; frames
appended after it (by an interrupted session) are dropped on resume. A run resumed from a
checkpoint ends bit-identical to an uninterrupted run.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
import zipfile
import zlib
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np
from numpy.typing import NDArray

from metachron.errors import MetachronError, RunFileError
from metachron.interrupts import deferred_signals
from metachron.runfile import validate_run_dataset

if TYPE_CHECKING:  # xarray (with pandas) is imported where a file is read or written
    import xarray as xr

CHECKPOINT_FORMAT = "metachron-checkpoint"
#: Version of the checkpoint layout (2: frames in the append-only frame log).
CHECKPOINT_VERSION = 2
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
    same directory (so the rename is atomic) and is removed if the block raises. An
    :class:`OSError` (a full disk, a file-size limit) is raised again naming the final file: the
    temporary file's name, or none, tells a user nothing.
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
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        if isinstance(exc, OSError) and str(final) not in str(exc):
            reason = exc.strerror or str(exc)
            raise OSError(exc.errno, f"cannot write {str(final)!r}: {reason}") from exc
        raise


def check_distinct(flag: str, output: str | os.PathLike[str] | None,
                   *inputs: str | os.PathLike[str] | None) -> None:
    """Refuse an output path that is one of the command's input files.

    The paths are compared after resolving symbolic links and ``..``, and by inode when both
    exist (hard links), so ``analyze run.nc --delays-out ./run.nc`` cannot replace its input.
    """
    if output is None:
        return
    out = Path(output)
    for given in inputs:
        if given is None:
            continue
        inp = Path(given)
        same = out.resolve() == inp.resolve()
        with contextlib.suppress(OSError):
            same = same or os.path.samefile(out, inp)
        if same:
            raise MetachronError(
                f"{flag} {str(out)!r} is the input file {str(inp)!r}: writing it would destroy "
                f"the input; choose another name"
            )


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
    try:  # a Ctrl-C inside the write would leave its HDF5 lock held: the write then hangs
        with deferred_signals(), atomic_path(path) as tmp:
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
    import xarray as xr

    try:
        with deferred_signals(), xr.open_dataset(p, engine=NETCDF_ENGINE) as ds:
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
    meta = json.dumps(
        {"format": CHECKPOINT_FORMAT, "checkpoint_version": CHECKPOINT_VERSION, **header},
        sort_keys=True,
    )
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:  # its errors name the file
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
        reason = "not an .npz archive" if "pickle" in str(exc) else str(exc)
        raise RunFileError(f"checkpoint {str(path)!r} is corrupt or unreadable: {reason}") from exc
    if not isinstance(header, dict) or header.get("format") != CHECKPOINT_FORMAT:
        raise RunFileError(f"{str(path)!r} is not a metachron checkpoint")
    if header.get("checkpoint_version") != CHECKPOINT_VERSION:
        raise RunFileError(
            f"checkpoint {str(path)!r} has layout version {header.get('checkpoint_version')!r}, "
            f"not {CHECKPOINT_VERSION} (an older metachron wrote it); remove it to start afresh"
        )
    return header, arrays


def frame_log_path_for(checkpoint: str | os.PathLike[str]) -> Path:
    """The frame log of a checkpoint ``RUN.checkpoint.npz``: ``RUN.checkpoint.frames``."""
    return Path(checkpoint).with_suffix(".frames")


def append_frames(path: str | os.PathLike[str], start: int, frames: NDArray[np.float64]) -> None:
    """Write ``frames`` (shape ``(k, ...)``) as frames ``start .. start + k - 1`` of a log.

    Anything after frame ``start`` (frames of an interrupted session that no checkpoint
    counts) is dropped first; the data are on disk (fsync) when this returns, before the
    checkpoint that counts them is written.
    """
    data = np.ascontiguousarray(frames, dtype=np.float64)
    frame_bytes = data[0].nbytes if len(data) else 0
    p = Path(path)
    try:
        with open(p, "r+b" if p.exists() else "wb") as fh:
            if frame_bytes:
                fh.truncate(start * frame_bytes)
                fh.seek(start * frame_bytes)
                fh.write(data.tobytes())
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as exc:
        raise OSError(exc.errno, f"cannot write the frame log {str(p)!r}: {exc.strerror}") from exc


def frames_crc32(frames: NDArray[np.float64], crc: int = 0) -> int:
    """CRC-32 of frames as the frame log stores them, continuing from ``crc``."""
    return zlib.crc32(np.ascontiguousarray(frames, dtype=np.float64).tobytes(), crc)


def read_frames(path: str | os.PathLike[str], count: int, shape: tuple[int, ...],
                crc: int) -> NDArray[np.float64]:
    """The first ``count`` frames of shape ``shape`` of a frame log.

    Refused (:class:`RunFileError`) if the log is shorter or its CRC-32 is not ``crc`` (the
    checkpoint's record of what it appended).
    """
    p = Path(path)
    size = int(np.prod(shape))
    if count == 0 and crc == 0:
        return np.zeros((0, *shape))
    try:
        with open(p, "rb") as fh:
            data = np.fromfile(fh, dtype=np.float64, count=count * size)
    except OSError as exc:
        raise RunFileError(f"frame log {str(p)!r} is unreadable: {exc.strerror}") from exc
    if data.size != count * size:
        raise RunFileError(
            f"frame log {str(p)!r} holds {data.size // max(size, 1)} frames, its checkpoint "
            f"counts {count}; remove both to start afresh"
        )
    if frames_crc32(data) != crc:
        raise RunFileError(
            f"frame log {str(p)!r} does not match its checkpoint (CRC-32); remove both to "
            f"start afresh"
        )
    return data.reshape((count, *shape))


def checkpoint_path_for(output: str | os.PathLike[str]) -> Path:
    """The checkpoint file that belongs beside an output file: ``RUN.checkpoint.npz``."""
    out = Path(output)
    return out.with_name(out.stem + ".checkpoint.npz")
