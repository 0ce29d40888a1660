"""Determinism: the same command gives bit-identical output, repeated, with 1 or 2 workers,
and after a resume.

Run files carry no wall-clock value and netCDF-4 does not record HDF5 object times, so two runs
of ``metachron simulate`` give byte-identical files (also across processes and after a kill and
resume: tests/test_reliability_kill.py). Ensemble sample files hold one wall-clock value,
``wall_seconds`` (and so their ``checksum``): every array and every other attribute is
bit-identical, and so is ``summary.csv`` but for its ``wall_seconds`` column. See
docs/reliability.md; tests/test_ensemble.py compares the summaries of 1 and 2 workers.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from metachron.cli.main import main
from metachron.ensemble import EnsembleSpec, read_sample, run_ensemble
from metachron.io import read_run
from metachron.schemes import get_scheme, scheme_names

CLOCK = {"wall_seconds", "checksum"}  # the only attributes that may differ
SPEC = EnsembleSpec(n_flagella=(6, 4), bcs=("periodic", "open"), samples=2, master_seed=21,
                    t_max=16.0)


@pytest.mark.parametrize("scheme", scheme_names())
def test_simulate_twice_gives_byte_identical_run_files(scheme: str, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    dt = get_scheme(scheme).default_dt
    argv = ["simulate", "--n-flagella", "3", "--bc", "periodic", "--scheme", scheme,
            "--t-end", f"{300 * dt!r}", "--record-every", f"{25 * dt!r}", "--seed", "9",
            "--no-progress"]
    files = [tmp_path / "a.nc", tmp_path / "b.nc"]
    for path in files:
        assert main([*argv, "--out", str(path)]) == 0
    capsys.readouterr()
    a, b = (read_run(p) for p in files)
    assert np.array_equal(a["h"].values, b["h"].values)
    assert a.attrs == b.attrs
    assert files[0].read_bytes() == files[1].read_bytes()


def assert_same_sample(a: xr.Dataset, b: xr.Dataset) -> None:
    assert set(a.variables) == set(b.variables)
    for name in a.variables:
        assert np.array_equal(a[name].values, b[name].values, equal_nan=True), name
    assert set(a.attrs) == set(b.attrs)
    differ = {k for k in a.attrs if str(a.attrs[k]) != str(b.attrs[k])}
    assert differ <= CLOCK, differ


def summary_text(out: Path) -> pd.DataFrame:
    """summary.csv as text cells (full precision, as written), without wall_seconds."""
    frame = pd.read_csv(out / "summary.csv", dtype=str, keep_default_na=False)
    return frame.drop(columns="wall_seconds")


def test_ensemble_bit_identical_with_1_or_2_workers_and_after_a_resume(tmp_path: Path) -> None:
    one = tmp_path / "one"
    run_ensemble(SPEC, one, workers=1, progress=False)
    two = tmp_path / "two"
    run_ensemble(SPEC, two, workers=2, progress=False)
    resumed = tmp_path / "resumed"
    shutil.copytree(one, resumed)
    files = sorted((resumed / "samples").glob("*.nc"))
    files[0].unlink()  # lost in a kill
    files[3].unlink()
    files[5].write_bytes(files[5].read_bytes()[:1000])  # damaged
    (resumed / "summary.csv").unlink()
    result = run_ensemble(SPEC, resumed, workers=1, progress=False)
    assert (result.computed, result.skipped, result.recomputed) == (3, 5, 1)

    for other in (two, resumed):
        assert (other / "ensemble.json").read_bytes() == (one / "ensemble.json").read_bytes()
        pd.testing.assert_frame_equal(summary_text(other), summary_text(one))
        for spec in SPEC.sample_specs():
            assert_same_sample(read_sample(spec.path(other), spec),
                               read_sample(spec.path(one), spec))
    assert len(SPEC.sample_specs()) == 8
