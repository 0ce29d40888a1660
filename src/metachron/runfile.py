"""Validation of an :class:`xarray.Dataset` as a metachron run file.

A run file holds the recorded waveforms ``h_j(xi, t)`` of one simulation of Eq. (1): the
variable ``h`` with dims ``(time, flagellum, xi)``, coordinates ``time`` (uniform, increasing;
spacing = record interval), ``flagellum`` (``1..N_c``, the lattice's flat site index plus one)
and ``xi`` (``i dx``, ``i = 1..n``; the hinged end ``xi = 0`` where ``h = 0`` is not stored),
and the model parameters as attributes. Since the lattices (:mod:`metachron.lattice`) a file
also holds the coordinates ``row(flagellum)`` and ``col(flagellum)`` (0-based, row-major) and
the attributes of :data:`LATTICE_ATTRS`; a file without them is a 1D array (files written
before them still load).

A leaf module (numpy and xarray only): :mod:`metachron.io` validates with it on reading and
writing, and the observables on analysis.
"""

from __future__ import annotations

import math
import re
from typing import TYPE_CHECKING, Any

import numpy as np

from metachron.errors import RunFileError

if TYPE_CHECKING:  # xarray (with pandas) is imported where a file is read or written
    import xarray as xr

#: Value of the ``format`` attribute of every run file.
RUN_FORMAT = "metachron-run"
#: Version of the format described in docs/run-file.md.
RUN_FORMAT_VERSION = 1
#: Attributes a run file must carry (the model parameters the observables need).
REQUIRED_ATTRS: tuple[str, ...] = (
    "format",
    "format_version",
    "n_flagella",
    "bc",
    "c",
    "eps",
    "length",
    "dx",
    "record_every",
)
#: Array boundaries per axis, and lattice kinds (as :mod:`metachron.lattice`, which this leaf
#: module does not import).
BOUNDARIES: tuple[str, ...] = ("periodic", "open")
LATTICE_KINDS: tuple[str, ...] = ("chain", "square", "hex")
#: Attributes of the geometry (:meth:`metachron.lattice.Lattice.to_attrs`), written since the
#: lattices; a file without ``lattice`` is a 1D array.
LATTICE_ATTRS: tuple[str, ...] = ("lattice", "shape", "bc_rows", "bc_cols")
#: Fewest recorded frames a run file holds (the analysis asks for three beat periods more).
MIN_FRAMES = 1


def _number_attr(ds: xr.Dataset, name: str) -> float:
    value: Any = ds.attrs[name]
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise RunFileError(f"attribute {name!r} = {value!r} is not a number") from None
    if not math.isfinite(number):
        raise RunFileError(f"attribute {name!r} = {value!r} is not finite")
    return number


def _check_attrs(ds: xr.Dataset) -> None:
    missing = [name for name in REQUIRED_ATTRS if name not in ds.attrs]
    if missing:
        raise RunFileError(f"not a run file: missing attribute(s) {', '.join(missing)}")
    if ds.attrs["format"] != RUN_FORMAT:
        raise RunFileError(
            f"not a run file: format = {ds.attrs['format']!r}, expected {RUN_FORMAT!r}"
        )
    carpet = ds.attrs.get("lattice", "chain") != "chain"  # a carpet's bc may be per axis
    if ds.attrs["bc"] not in BOUNDARIES and not (
        carpet and ds.attrs["bc"] in ("periodic,open", "open,periodic")
    ):
        raise RunFileError(f"attribute 'bc' = {ds.attrs['bc']!r} is not 'periodic' or 'open'")
    for name in ("n_flagella", "c", "eps", "length", "dx", "record_every"):
        _number_attr(ds, name)
    if _number_attr(ds, "dx") <= 0 or _number_attr(ds, "record_every") <= 0:
        raise RunFileError("attributes 'dx' and 'record_every' must be positive")


def _check_lattice(ds: xr.Dataset) -> None:
    """The optional lattice attributes and ``row``/``col`` coordinates (format docstring)."""
    attrs = ds.attrs
    if "lattice" not in attrs:  # written before the lattices: the 1D array
        return
    missing = [k for k in LATTICE_ATTRS if k not in attrs]
    if missing:
        raise RunFileError(f"lattice run file lacks the attribute(s) {', '.join(missing)}")
    if attrs["lattice"] not in LATTICE_KINDS:
        raise RunFileError(f"attribute 'lattice' = {attrs['lattice']!r} is not one of "
                           f"{', '.join(LATTICE_KINDS)}")
    for key in ("bc_rows", "bc_cols"):
        if attrs[key] not in BOUNDARIES:
            raise RunFileError(f"attribute {key!r} = {attrs[key]!r} is not 'periodic' or 'open'")
    match = re.fullmatch(r"(\d+)x(\d+)", str(attrs["shape"]))
    n_flagella = round(_number_attr(ds, "n_flagella"))
    if match is None or int(match[1]) * int(match[2]) != n_flagella:
        raise RunFileError(f"attribute 'shape' = {attrs['shape']!r} is not ROWSxCOLS with "
                           f"ROWS * COLS = n_flagella = {n_flagella}")
    cols = int(match[2])
    for name, expected in zip(("row", "col"), np.divmod(np.arange(n_flagella), cols),
                              strict=True):
        if name in ds.coords and not np.array_equal(ds[name].values, expected):
            raise RunFileError(f"coordinate {name!r} is not the row-major site's {name} "
                               f"for shape {attrs['shape']}")


def _check_h(ds: xr.Dataset) -> None:
    if "h" not in ds.variables:
        raise RunFileError("not a run file: no variable 'h'")
    h = ds["h"]
    if h.dims != ("time", "flagellum", "xi"):
        raise RunFileError(f"variable 'h' has dims {h.dims}, expected ('time', 'flagellum', 'xi')")
    if not np.issubdtype(h.dtype, np.floating):
        raise RunFileError(f"variable 'h' has dtype {h.dtype}, expected floating point")
    for dim in h.dims:
        if dim not in ds.coords:
            raise RunFileError(f"not a run file: no coordinate {dim!r}")
    n_flagella = round(_number_attr(ds, "n_flagella"))
    if h.sizes["flagellum"] != n_flagella:
        raise RunFileError(
            f"variable 'h' has {h.sizes['flagellum']} flagella "
            f"but attribute n_flagella = {n_flagella}"
        )
    if h.sizes["time"] < MIN_FRAMES:
        raise RunFileError(f"run holds {h.sizes['time']} frames, at least {MIN_FRAMES} are needed")


def _check_coords(ds: xr.Dataset) -> None:
    time = np.asarray(ds["time"].values, dtype=float)
    steps = np.diff(time)
    if not np.all(np.isfinite(time)) or np.any(steps <= 0):
        raise RunFileError("coordinate 'time' is not finite and strictly increasing")
    if steps.size and np.ptp(steps) > 1e-6 * steps.mean():  # one frame: nothing to compare
        raise RunFileError("coordinate 'time' is not uniformly spaced")
    xi = np.asarray(ds["xi"].values, dtype=float)
    dx = _number_attr(ds, "dx")
    expected = dx * np.arange(1, xi.size + 1)
    if not np.allclose(xi, expected, rtol=1e-9, atol=1e-9 * dx):
        raise RunFileError("coordinate 'xi' is not i*dx for i = 1..n (attribute 'dx')")
    length = _number_attr(ds, "length")
    if abs(xi[-1] - length) > 1e-6 * length:
        raise RunFileError(f"coordinate 'xi' ends at {xi[-1]:g}, not at length = {length:g}")


def validate_run_dataset(ds: xr.Dataset) -> None:
    """Check that ``ds`` is a metachron run file; raise :class:`RunFileError` if not.

    Parameters
    ----------
    ds
        The dataset to check (its ``h`` values are not read, only its metadata and
        coordinates).

    Raises
    ------
    RunFileError
        With a one-line message naming the first thing missing or wrong: an attribute of
        :data:`REQUIRED_ATTRS`, the ``format`` tag, the variable ``h`` or its dims
        ``(time, flagellum, xi)``, a coordinate, a non-uniform ``time`` or an ``xi`` that is
        not ``i dx``, ``i = 1..L/dx``.
    """
    import xarray as xr

    if not isinstance(ds, xr.Dataset):
        raise RunFileError(f"not a run file: got {type(ds).__name__}, expected an xarray Dataset")
    _check_attrs(ds)
    _check_h(ds)
    _check_lattice(ds)
    _check_coords(ds)

