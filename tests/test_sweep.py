"""``metachron sweep``: every cell equals ``ensemble`` run at that point; resume; bad input."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from metachron.cli.main import main
from metachron.ensemble import COLUMNS, EnsembleSpec, run_ensemble
from metachron.ensemble.statistics import Z95, wilson_interval
from metachron.errors import MetachronError, ParameterError
from metachron.params import ModelParams
from metachron.sweep import (
    SWEEP_MANIFEST_NAME,
    SweepSpec,
    parse_values,
    read_sweep,
    run_sweep,
    share_name,
)

SEED = 3
T_MAX = 60.0
GRID = {"n_flagella": (6, 8), "eps": (0.3, 0.4)}
SPEC = SweepSpec(axes=GRID, samples=2, master_seed=SEED, t_max=T_MAX)
VALUES = ("seed", "state", "omega", "tau_s", "tau_std", "winding_number", "chevron_index",
          "converged", "t_converged")


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sweep") / "sw"
    result = run_sweep(SPEC, out, workers=1, progress=False)
    assert (result.computed, result.skipped, result.failed) == (4, 0, 0)
    return out


@pytest.fixture(scope="module")
def ensembles(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[int, float], pd.DataFrame]:
    """``metachron ensemble`` run separately at every grid point, with the sweep's seed."""
    base = tmp_path_factory.mktemp("ensembles")
    out = {}
    for n in GRID["n_flagella"]:
        for eps in GRID["eps"]:
            spec = EnsembleSpec(n_flagella=(n,), samples=2, master_seed=SEED, t_max=T_MAX,
                                model=ModelParams(eps=eps))
            out[n, eps] = run_ensemble(spec, base / f"{n}_{eps}", workers=1,
                                       progress=False).summary
    return out


def test_dataset_dimensions_and_coordinates(sweep_dir: Path) -> None:
    ds = read_sweep(sweep_dir / "sweep.nc")
    assert dict(ds.sizes) == {"n_flagella": 2, "bc": 1, "eps": 2, "sample": 2}
    assert ds["n_flagella"].values.tolist() == [6, 8]
    assert ds["bc"].values.tolist() == ["periodic"]
    assert ds["eps"].values.tolist() == [0.3, 0.4]
    assert ds["omega"].dims == ("n_flagella", "bc", "eps", "sample")
    assert ds["share_metachronal"].dims == ("n_flagella", "bc", "eps")
    assert ds.attrs["axes"] == "n_flagella,bc,eps"
    assert ds.attrs["c"] == 1.5
    assert ds.attrs["samples"] == 2
    assert ds.attrs["master_seed"] == SEED
    assert ds["n_samples"].values.tolist() == [[[2, 2]], [[2, 2]]]


def test_every_cell_equals_the_ensemble_at_that_point(
    sweep_dir: Path, ensembles: dict[tuple[int, float], pd.DataFrame]
) -> None:
    ds = read_sweep(sweep_dir)
    for (n, eps), frame in ensembles.items():
        cell = ds.sel(n_flagella=n, bc="periodic", eps=eps)
        for k, row in frame.sort_values("sample").reset_index(drop=True).iterrows():
            got = cell.sel(sample=k)
            for name in VALUES:
                want, value = row[name], got[name].item()
                if name == "state":
                    assert value == want
                elif pd.isna(want):
                    assert math.isnan(value), (n, eps, k, name)
                else:
                    assert value == want, (n, eps, k, name)  # bit-identical: the same runs


def test_summary_csv_is_the_ensembles_rows_plus_the_swept_parameter(
    sweep_dir: Path, ensembles: dict[tuple[int, float], pd.DataFrame]
) -> None:
    table = pd.read_csv(sweep_dir / "summary.csv")
    assert list(table.columns) == [*COLUMNS, "eps"]
    assert len(table) == 8
    for (n, eps), frame in ensembles.items():
        part = table[(table["n_flagella"] == n) & (table["eps"] == eps)].sort_values("sample")
        np.testing.assert_array_equal(part["omega"].to_numpy(), frame["omega"].to_numpy())
        np.testing.assert_array_equal(part["seed"].to_numpy(), frame["seed"].to_numpy())


def test_shares_and_wilson_intervals(sweep_dir: Path) -> None:
    ds = read_sweep(sweep_dir)
    done = ds["status"] == "done"
    for state in ("in-phase", "metachronal", "chevron", "unsynchronized"):
        name = share_name(state)
        hits = ((ds["state"] == state) & done).sum("sample").values
        np.testing.assert_array_equal(ds[name].values, hits / 2.0)
        for idx, k in np.ndenumerate(hits):
            lo, hi = wilson_interval(int(k), 2)
            assert ds[f"{name}_low"].values[idx] == lo
            assert ds[f"{name}_high"].values[idx] == hi
    # these small rings all synchronize in phase by t = 60: share 1 and the Wilson lower end
    # for k = n = 2 in closed form, n / (n + z^2)
    np.testing.assert_array_equal(ds["share_in_phase"].values, 1.0)
    np.testing.assert_allclose(ds["share_in_phase_low"].values, 2 / (2 + Z95**2), rtol=1e-12)
    np.testing.assert_allclose(ds["share_in_phase_low"].values, 0.342380, atol=1e-6)


def test_resume_skips_finished_points_and_recomputes_a_lost_sample(
    sweep_dir: Path, tmp_path: Path
) -> None:
    out = tmp_path / "sw"
    shutil.copytree(sweep_dir, out)
    before = read_sweep(out)
    lost = out / "points" / "N8_periodic_eps0.3"
    (lost / "summary.csv").unlink()  # as if killed after its first sample
    sample_files = sorted((lost / "samples").glob("*.nc"))
    sample_files[1].unlink()
    kept = {p: p.stat().st_mtime_ns for p in (out / "points").glob("*/samples/*.nc")}
    result = run_sweep(SPEC, out, workers=1, progress=False)
    assert (result.computed, result.skipped) == (1, 3)
    for path, mtime in kept.items():
        assert path.stat().st_mtime_ns == mtime  # finished samples are not recomputed
    after = read_sweep(out)
    for name in VALUES:
        xr.testing.assert_identical(before[name], after[name])
    again = run_sweep(SPEC, out, workers=1, progress=False)
    assert (again.computed, again.skipped) == (0, 4)


def test_changed_spec_is_refused_and_nothing_written(sweep_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "sw"
    shutil.copytree(sweep_dir, out)
    manifest = (out / SWEEP_MANIFEST_NAME).read_text()
    other = SweepSpec(axes={"n_flagella": (6, 8), "eps": (0.3, 0.35)}, samples=2,
                      master_seed=SEED, t_max=T_MAX)
    with pytest.raises(MetachronError, match=r"holds a sweep with other parameters .*axes"):
        run_sweep(other, out, workers=1, progress=False)
    assert (out / SWEEP_MANIFEST_NAME).read_text() == manifest
    assert sorted(p.name for p in (out / "points").iterdir()) == sorted(
        p.key for p in SPEC.points())


def test_sample_seeds_are_the_ensembles() -> None:
    for point in SPEC.points():
        ens = EnsembleSpec(n_flagella=(point.values["n_flagella"],), samples=2,
                           master_seed=SEED, t_max=T_MAX,
                           model=ModelParams(eps=point.values["eps"]))
        assert [s.seed for s in point.ensemble.sample_specs()] == [
            s.seed for s in ens.sample_specs()]
        assert point.ensemble.manifest_hash() == ens.manifest_hash()


# -- values, ranges and bad input ------------------------------------------------------------


def test_parse_values_lists_and_ranges() -> None:
    assert parse_values("eps", "0.1:0.45:8") == (0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45)
    assert parse_values("eps", "0.2") == (0.2,)
    assert parse_values("n_flagella", "10,30,50") == (10, 30, 50)
    assert parse_values("n_flagella", "10:50:3") == (10, 30, 50)
    assert parse_values("bc", "periodic,open") == ("periodic", "open")
    for name, text, message in [
        ("eps", "0.1:0.4:0", "empty range"),
        ("eps", "", "empty list"),
        ("eps", "0.1:0.4", "START:STOP:COUNT"),
        ("eps", "0.1:0.4:1", "COUNT >= 2"),
        ("eps", "0.1,x", "'x' is not one"),
        ("eps", "0.1,0.1", "repeat"),
        ("n_flagella", "10:20:4", "whole numbers"),
        ("bc", "ring", "periodic, open"),
    ]:
        with pytest.raises(ParameterError, match=message):
            parse_values(name, text)


def test_value_out_of_range_at_one_grid_point_is_refused_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # eps = 0.51 is allowed for an open pair (limit 1) but not for an open chain of 30
    status = main(["sweep", "--n-flagella", "2,30", "--bc", "open", "--eps", "0.3,0.51",
                   "--samples", "1", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1
    assert "eps = 0.51 is not allowed" in err
    assert "0.502579" in err
    assert "n_flagella = 30, bc = open, eps = 0.51" in err
    assert not (tmp_path / "x").exists()


def test_large_grid_needs_yes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status = main(["sweep", "--n-flagella", "10", "--eps", "0.1:0.4:50", "--samples", "30",
                   "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert status == 2
    assert "50 grid points x 30 samples = 1500 runs, more than 1000; rerun with --yes" in err
    assert not (tmp_path / "x").exists()


def test_unknown_or_uncarried_axis_is_refused() -> None:
    with pytest.raises(ParameterError, match="not a sweep axis"):
        SweepSpec(axes={"n_flagella": (6,), "seed": (1, 2)}, samples=1)
    with pytest.raises(ParameterError, match="required"):
        SweepSpec(axes={"eps": (0.1,)}, samples=1)
    with pytest.raises(ParameterError, match="samples"):
        SweepSpec(axes={"n_flagella": (6,)}, samples=0)


def test_cli_json_and_plots(sweep_dir: Path, tmp_path: Path,
                            capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sw"
    shutil.copytree(sweep_dir, out)
    status = main(["sweep", "--n-flagella", "6,8", "--eps", "0.3,0.4", "--samples", "2",
                   "--seed", str(SEED), "--t-max", str(T_MAX), "--workers", "1", "--out",
                   str(out), "--json"])
    info = json.loads(capsys.readouterr().out)
    assert status == 0
    assert (info["points"], info["computed_points"], info["skipped_points"]) == (4, 0, 4)
    assert info["states"] == {"in-phase": 8}
    png = tmp_path / "pd.png"
    assert main(["plot", str(out / "sweep.nc"), "--phase-diagram", "eps,n_flagella",
                 "--quantity", "share_in_phase", "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["plot", str(out), "--phase-diagram", "eps", "--quantity", "omega",
                 "-o", str(tmp_path / "line.pdf")]) == 0
    assert (tmp_path / "line.pdf").read_bytes()[:4] == b"%PDF"
    assert main(["plot", str(out), "--phase-diagram", "eps,c", "-o", str(png)]) == 2
    assert "swept parameters of this sweep: n_flagella, bc, eps" in capsys.readouterr().err


def test_phase_diagram_cells_show_value_and_sample_count(sweep_dir: Path) -> None:
    from metachron.plotting.sweep import phase_diagram_figure, sweep_line_figure

    ds = read_sweep(sweep_dir)
    fig = phase_diagram_figure(ds, "eps", "n_flagella", "share_in_phase")
    texts = [t.get_text() for t in fig.axes[0].texts]
    assert texts == ["1.00\nn = 2"] * 4
    line = sweep_line_figure(ds, "eps", "share_in_phase")
    labels = [t.get_text() for t in line.axes[0].get_legend().get_texts()]
    assert labels == ["n_flagella = 6, bc = periodic (n = 2)",
                      "n_flagella = 8, bc = periodic (n = 2)"]
