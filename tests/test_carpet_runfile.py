"""Carpet run files: flat site index, row/col coordinates, lattice attributes; old files load."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from metachron.errors import RunFileError
from metachron.io import read_run, write_run
from metachron.lattice import Lattice, run_lattice
from metachron.params import ModelParams
from metachron.runfile import validate_run_dataset
from metachron.simulate import simulate

#: A 1D run (open chain of 4, eps 0.3, seed 2, t = 0..1 every 0.25) written by main at 5b6ec03,
#: before the lattices: no row/col coordinates, no lattice attributes.
OLD_1D = Path(__file__).parent / "data" / "run_1d_main_5b6ec03.nc"


def test_carpet_run_file_holds_the_geometry(tmp_path: Path) -> None:
    p = ModelParams.carpet("square", (3, 4), bc="open,periodic", eps=0.1, seed=5)
    run = simulate(p, 0.02, dt=1e-3, record_every=0.01)
    path = write_run(run.to_dataset(), tmp_path / "carpet.nc")
    ds = read_run(path)
    assert ds["h"].dims == ("time", "flagellum", "xi")
    assert ds["h"].shape == (3, 12, 80)
    np.testing.assert_array_equal(ds["row"].values, [0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2])
    np.testing.assert_array_equal(ds["col"].values, [0, 1, 2, 3] * 3)
    assert ds["row"].dims == ("flagellum",)
    assert (ds.attrs["lattice"], ds.attrs["shape"]) == ("square", "3x4")
    assert (ds.attrs["bc_rows"], ds.attrs["bc_cols"], ds.attrs["bc"]) == (
        "open", "periodic", "open,periodic")
    assert run_lattice(ds.attrs) == p.geometry


def test_a_1d_run_file_names_its_chain(tmp_path: Path) -> None:
    p = ModelParams(n_flagella=5, bc="open", eps=0.3)
    ds = read_run(write_run(simulate(p, 0.02, dt=1e-3, record_every=0.01).to_dataset(),
                            tmp_path / "ring.nc"))
    assert (ds.attrs["lattice"], ds.attrs["shape"], ds.attrs["bc_cols"]) == ("chain", "1x5",
                                                                             "open")
    np.testing.assert_array_equal(ds["col"].values, np.arange(5))
    assert run_lattice(ds.attrs) == Lattice.from_1d(5, "open")


def test_a_1d_file_written_before_the_lattices_still_loads() -> None:
    ds = read_run(OLD_1D)
    assert "lattice" not in ds.attrs
    assert "row" not in ds.coords
    assert ds["h"].shape == (5, 4, 80)
    assert run_lattice(ds.attrs) == Lattice.from_1d(4, "open")
    # the same run today gives the same h, bit for bit
    today = simulate(ModelParams(n_flagella=4, bc="open", eps=0.3, seed=2), 1.0,
                     record_every=0.25)
    np.testing.assert_array_equal(today.h, ds["h"].values)


@pytest.mark.parametrize(("attrs", "match"), [
    ({"shape": "3x5"}, r"'shape' = '3x5' is not ROWSxCOLS with ROWS \* COLS = n_flagella = 12"),
    ({"lattice": "kagome"}, r"'lattice' = 'kagome' is not one of chain, square, hex"),
    ({"bc_rows": "closed"}, r"'bc_rows' = 'closed' is not 'periodic' or 'open'"),
])
def test_bad_lattice_attributes_are_refused(attrs: dict, match: str) -> None:
    p = ModelParams.carpet("square", (3, 4), eps=0.1)
    ds = simulate(p, 0.01, dt=1e-3, record_every=0.01).to_dataset()
    ds.attrs.update(attrs)
    with pytest.raises(RunFileError, match=match):
        validate_run_dataset(ds)


def test_row_coordinate_that_is_not_row_major_is_refused() -> None:
    p = ModelParams.carpet("square", (3, 4), eps=0.1)
    ds = simulate(p, 0.01, dt=1e-3, record_every=0.01).to_dataset()
    ds = ds.assign_coords(row=("flagellum", ds["row"].values[::-1]))
    with pytest.raises(RunFileError, match="coordinate 'row' is not the row-major"):
        validate_run_dataset(ds)


def test_a_carpet_run_resumes_from_its_checkpoint_bit_identically(tmp_path: Path) -> None:
    """The physical torus path's state goes through the checkpoint (the header holds the
    carpet's parameters): stopped at t = 0.5 and resumed to t = 1, the frames equal those of an
    uninterrupted run bit for bit."""
    p = ModelParams.carpet("square", (8, 8), eps=0.2, seed=1)
    whole = simulate(p, 1.0, record_every=0.1)
    ckpt = tmp_path / "carpet.checkpoint.npz"
    simulate(p, 0.5, record_every=0.1, checkpoint=ckpt, checkpoint_every=0.5)
    resumed = simulate(p, 1.0, record_every=0.1, checkpoint=ckpt, checkpoint_every=0.5,
                       resume=True)
    assert resumed.diagnostics["resumed_from_step"] == 250
    np.testing.assert_array_equal(resumed.h, whole.h)
