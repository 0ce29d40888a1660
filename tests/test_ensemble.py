"""Ensemble runner: end to end, determinism, resume, damaged files, failures, refusals."""

from __future__ import annotations

import io
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import netCDF4
import numpy as np
import pandas as pd
import pytest
import xarray as xr

import metachron.ensemble.sample as sample_module
from metachron.cli.main import main
from metachron.ensemble import (
    COLUMNS,
    AnalysisSettings,
    EnsembleSpec,
    SampleOutcome,
    SampleSpec,
    collect_summary,
    parse_bc_list,
    parse_int_list,
    read_sample,
    read_summary,
    run_ensemble,
    simulate_sample,
    summary_dataset,
    summary_frame,
    write_sample,
)
from metachron.ensemble.samplefile import with_checksum
from metachron.errors import MetachronError, ParameterError, SimulationBlowUp
from metachron.observables import analyze
from metachron.seeding import derive_seed

TINY = EnsembleSpec(n_flagella=(6,), bcs=("periodic",), samples=3, master_seed=7, t_max=30.0)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("tiny") / "ens"
    run_ensemble(TINY, out, workers=1, progress=False)
    return out


def _frame(out: Path) -> pd.DataFrame:
    return read_summary(out).drop(columns=["wall_seconds"])


def test_tiny_ensemble_end_to_end(tiny: Path) -> None:
    summary = read_summary(tiny)
    assert list(summary.columns) == list(COLUMNS)
    assert len(summary) == 3
    assert sorted(p.name for p in (tiny / "samples").iterdir()) == [
        f"N6_periodic_{k:04d}.nc" for k in range(3)
    ]
    for k, row in summary.iterrows():
        assert row["seed"] == derive_seed(7, 6, "periodic", k)
        # a ring of 6 cannot hold a stable twisted state (|n| < N_c/4): all end in phase
        assert row["state"] == "in-phase"
        assert row["winding_number"] == 0
        assert abs(row["tau_s"]) < 1e-4
        assert row["converged"]
        assert row["stop_reason"] == "converged"
        assert 0.0 < row["t_converged"] < 10.0
        # stopped at the first analysis (every 2) that sees t_c + 10 periods of averaged
        # delays; those lag the simulation by about one period (search window + average)
        period = 2 * math.pi / row["omega"]
        stop = row["t_end"] + 0.02
        assert row["t_converged"] + 10 * period <= stop <= row["t_converged"] + 11 * period + 2.2
    # the in-phase state obeys Eq. (8), the same for every initial condition
    assert np.ptp(summary["omega"].to_numpy()) < 1e-3 * summary["omega"].iloc[0]
    manifest = json.loads((tiny / "ensemble.json").read_text())
    assert manifest["format"] == "metachron-ensemble"
    assert manifest["samples"] == 3
    assert manifest["n_flagella"] == [6]
    assert manifest["master_seed"] == 7
    assert "seed" not in manifest["model"]


def test_summary_dataset_matches_csv(tiny: Path) -> None:
    ds = summary_dataset(tiny)
    assert dict(ds.sizes) == {"bc": 1, "n_flagella": 1, "sample": 3}
    frame = read_summary(tiny)
    np.testing.assert_array_equal(ds["omega"].sel(bc="periodic", n_flagella=6).values,
                                  frame["omega"].to_numpy())
    assert list(ds["state"].values.ravel()) == ["in-phase"] * 3


def test_sample_file_contents(tiny: Path) -> None:
    spec = TINY.sample_specs()[1]
    ds = read_sample(spec.path(tiny), spec)
    assert ds["h_final"].shape == (6, 80)
    assert ds["tau"].dims == ("time", "pair")
    assert ds.sizes["pair"] == 6
    np.testing.assert_allclose(np.diff(ds["time"].values), 0.1, atol=1e-9)
    assert ds.attrs["status"] == "done"
    assert ds.attrs["seed"] == spec.seed
    assert ds["theta0"].shape == (6,)


def test_online_analysis_agrees_with_offline_analyze() -> None:
    spec = EnsembleSpec(n_flagella=(8,), bcs=("periodic",), samples=1, t_max=24.0).sample_specs()[0]
    outcome = simulate_sample(spec, frame_every=0.02, stop_on_convergence=False)
    online = outcome.dataset.attrs
    assert outcome.result is not None
    offline = analyze(outcome.result.to_dataset())
    assert online["state"] == offline.state
    assert abs(online["omega"] - offline.omega) < 1e-3 * offline.omega
    assert abs(online["tau_s"] - offline.tau_s) < 1e-4
    assert bool(online["converged"]) == offline.converged
    assert offline.t_converged is not None
    # the early delays differ (online: each chunk's own omega sets the search window)
    assert abs(online["t_converged"] - offline.t_converged) < 2.0


def test_results_do_not_depend_on_worker_count(tmp_path: Path) -> None:
    spec = EnsembleSpec(n_flagella=(6, 4), bcs=("periodic", "open"), samples=2, master_seed=3,
                        t_max=16.0)
    one = run_ensemble(spec, tmp_path / "one", workers=1, progress=False)
    two = run_ensemble(spec, tmp_path / "two", workers=2, progress=False)
    assert one.computed == two.computed == 8
    pd.testing.assert_frame_equal(_frame(tmp_path / "one"), _frame(tmp_path / "two"))


def test_resume_skips_finished_and_recomputes_damaged(tmp_path: Path, tiny: Path) -> None:
    out = tmp_path / "ens"
    shutil.copytree(tiny, out)
    again = run_ensemble(TINY, out, workers=1, progress=False)
    assert (again.computed, again.skipped, again.recomputed) == (0, 3, 0)
    before = _frame(out)
    files = sorted((out / "samples").iterdir())
    files[0].unlink()  # a sample lost (killed before it finished)
    data = files[1].read_bytes()
    files[1].write_bytes(data[: len(data) // 2])  # a truncated file
    with netCDF4.Dataset(files[2], "a") as nc:  # an edited result
        nc.setncattr("state", "metachronal")
    with pytest.raises(MetachronError, match="checksum"):
        read_sample(files[2])
    resumed = run_ensemble(TINY, out, workers=1, progress=False)
    assert (resumed.computed, resumed.skipped, resumed.recomputed) == (3, 0, 2)
    pd.testing.assert_frame_equal(_frame(out), before)


def test_each_sample_file_is_read_once_per_run(tmp_path: Path, tiny: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """The summary's rows come from the reads the run makes anyway (a rerun of a finished
    ensemble of 1000 samples read every file twice: 17.7 s, now 9.9 s), and equal
    ``collect_summary`` of the folder (the table it wrote before, byte for byte)."""
    import metachron.ensemble.run as run_module

    out = tmp_path / "ens"
    shutil.copytree(tiny, out)
    reads: list[str] = []
    real = run_module.read_sample

    def counted(path: Path, spec: SampleSpec | None = None) -> xr.Dataset:
        reads.append(Path(path).name)
        return real(path, spec)

    monkeypatch.setattr(run_module, "read_sample", counted)
    written = (out / "summary.csv").read_bytes()
    again = run_ensemble(TINY, out, workers=1, progress=False)  # nothing to compute
    assert (again.computed, again.skipped) == (0, 3)
    assert sorted(reads) == sorted(p.name for p in (out / "samples").iterdir())
    assert (out / "summary.csv").read_bytes() == written
    computed = reads[0]
    (out / "samples" / computed).unlink()  # one to compute: its row from its dataset, unread
    reads.clear()
    resumed = run_ensemble(TINY, out, workers=1, progress=False)
    assert (resumed.computed, resumed.skipped) == (1, 2)
    assert sorted(reads) == sorted(p.name for p in (out / "samples").iterdir()
                                   if p.name != computed)
    monkeypatch.undo()
    pd.testing.assert_frame_equal(_frame(out), collect_summary(out).drop(
        columns=["wall_seconds"]), check_dtype=False)  # (the CSV reads 0.0 back as 0)
    text = {name: pd.read_csv(source, keep_default_na=False, dtype=str).drop(
        columns=["wall_seconds"]) for name, source in (("now", out / "summary.csv"),
                                                       ("before", io.BytesIO(written)))}
    pd.testing.assert_frame_equal(text["now"], text["before"])  # the same text but the time


def _plain_row(row: dict[str, object]) -> dict[str, object]:
    """A summary row with NaN spelled out (NaN != NaN), each value with its type."""
    return {k: ("NaN" if isinstance(v, float) and math.isnan(v) else (type(v).__name__, v))
            for k, v in row.items()}


def test_row_from_the_written_dataset_equals_the_row_read_from_its_file(
        tmp_path: Path) -> None:
    """The run builds a computed sample's summary row from the dataset it writes, not from
    reading the file back: the same dict (every value and its type) for a converged ring, an
    open chain (no winding number, not converged by t_max), a failed sample and a carpet."""
    from metachron.ensemble.run import _row
    from metachron.ensemble.sample import compute_sample
    from metachron.ensemble.samplefile import check_written, failed_dataset
    from metachron.params import ModelParams

    carpet = EnsembleSpec(lattice="square", shapes=((8, 8),), samples=1, master_seed=3,
                          t_max=20.0, model=ModelParams(eps=0.2)).sample_specs()[0]
    cases = {
        "ring": TINY.sample_specs()[0],
        "chain": EnsembleSpec(n_flagella=(7,), bcs=("open",), samples=1, master_seed=2,
                              t_max=16.0).sample_specs()[0],
        "failed": TINY.sample_specs()[1],
        "carpet": carpet,
    }
    seen = {}
    for name, spec in cases.items():
        ds = (failed_dataset(spec, "SimulationBlowUp: non-finite by t = 3", 0.25)
              if name == "failed" else compute_sample(spec))  # what compute_sample returns
        path = write_sample(ds, tmp_path / f"{name}.nc")
        check_written(path, ds)
        tol = TINY.analysis.tol_phase
        row = _row(ds, spec, tol)
        assert _plain_row(row) == _plain_row(_row(read_sample(path, spec), spec, tol)), name
        seen[name] = (row["status"], row["state"], row["converged"])
    assert seen == {"ring": ("done", "in-phase", True),
                    "chain": ("done", "unsynchronized", False),
                    "failed": ("failed", "failed", seen["failed"][2]),  # NaN: checked above
                    "carpet": ("done", "in-phase", True)}
    other = read_sample(tmp_path / "ring.nc")
    other.attrs["steps"] += 1
    with pytest.raises(MetachronError, match="damaged"):  # the file of another dataset
        check_written(tmp_path / "ring.nc", with_checksum(other))
    with pytest.raises(MetachronError, match="cannot be read back"):
        check_written(tmp_path / "none.nc", other)


def test_other_parameters_are_refused_and_nothing_changes(tmp_path: Path, tiny: Path) -> None:
    out = tmp_path / "ens"
    shutil.copytree(tiny, out)
    stamp = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
    other = EnsembleSpec(n_flagella=(6,), bcs=("periodic",), samples=4, master_seed=7,
                         t_max=30.0)
    with pytest.raises(MetachronError, match=r"other parameters \(samples: 3 there, 4 now"):
        run_ensemble(other, out, workers=1, progress=False)
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == stamp


def test_failing_sample_is_recorded_and_others_go_on(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    real = sample_module.simulate_sample

    def flaky(spec: SampleSpec, **kw: object) -> SampleOutcome:
        if spec.sample == 1:
            raise SimulationBlowUp("the solution became non-finite by t = 3")
        return real(spec, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(sample_module, "simulate_sample", flaky)
    result = run_ensemble(TINY, tmp_path / "ens", workers=1, progress=False)
    summary = result.summary
    assert result.failed == 1
    assert list(summary["status"]) == ["done", "failed", "done"]
    assert summary.loc[1, "error"] == "SimulationBlowUp: the solution became non-finite by t = 3"
    assert summary.loc[1, "state"] == "failed"
    monkeypatch.setattr(sample_module, "simulate_sample", real)
    kept = run_ensemble(TINY, tmp_path / "ens", workers=1, progress=False)
    assert (kept.computed, kept.failed) == (0, 1)  # failures are kept unless retried
    retried = run_ensemble(TINY, tmp_path / "ens", workers=1, progress=False, retry_failed=True)
    assert (retried.computed, retried.failed) == (1, 0)


@pytest.mark.parametrize(
    ("text", "expected"),
    [("10,30,50", (10, 30, 50)), (" 10, 30 ", (10, 30)), ("7", (7,))],
)
def test_parse_int_list(text: str, expected: tuple[int, ...]) -> None:
    assert parse_int_list("--n-flagella", text) == expected


@pytest.mark.parametrize("text", ["", "10,,30", "10,a", "10;30", "1.5"])
def test_parse_int_list_refuses_malformed(text: str) -> None:
    with pytest.raises(ParameterError, match="--n-flagella"):
        parse_int_list("--n-flagella", text)


def test_parse_bc_list() -> None:
    assert parse_bc_list("periodic,open") == ("periodic", "open")
    with pytest.raises(ParameterError, match="--bc"):
        parse_bc_list("ring")


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"n_flagella": (10, 10)}, "n_flagella"),
        ({"n_flagella": (1,)}, "n_flagella"),
        ({"n_flagella": (10,), "samples": 0}, "samples"),
        ({"n_flagella": (10,), "bcs": ("ring",)}, "bc"),
        ({"n_flagella": (10,), "dt": 3e-3}, "dt = 0.003"),
        ({"n_flagella": (10,), "t_max": -1.0}, "t_max"),
    ],
)
def test_spec_validation(kwargs: dict[str, object], name: str) -> None:
    with pytest.raises(ParameterError, match=name):
        EnsembleSpec(**kwargs)  # type: ignore[arg-type]


def test_analysis_settings_validation() -> None:
    with pytest.raises(ParameterError, match="store_every"):
        AnalysisSettings(store_every=0.03)
    with pytest.raises(ParameterError, match="buffer_time"):
        AnalysisSettings(buffer_time=2.5)


def test_seed_is_a_function_of_identity_only() -> None:
    a = EnsembleSpec(n_flagella=(10, 30), bcs=("periodic", "open"), samples=5, master_seed=1)
    b = EnsembleSpec(n_flagella=(30,), bcs=("open",), samples=3, master_seed=1)
    seeds_a = {(s.n_flagella, s.bc, s.sample): s.seed for s in a.sample_specs()}
    for s in b.sample_specs():
        assert seeds_a[(s.n_flagella, s.bc, s.sample)] == s.seed
    assert len(set(seeds_a.values())) == 20


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--n-flagella", "10,,30", "--samples", "2"], "--n-flagella = '10,,30'"),
        (["--n-flagella", "x", "--samples", "2"], "--n-flagella = 'x'"),
        (["--n-flagella", "10", "--samples", "0"], "--samples = 0"),
        (["--n-flagella", "10", "--samples", "2", "--bc", "ring"], "--bc = 'ring'"),
        (["--n-flagella", "10", "--samples", "2", "--scheduler", "tcp://127.0.0.1:1",
          "--connect-timeout", "1"], "cannot reach the Dask scheduler at 'tcp://127.0.0.1:1'"),
    ],
)
def test_cli_refuses_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                               argv: list[str], message: str) -> None:
    out = tmp_path / "ens"
    assert main(["ensemble", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err
    assert "Traceback" not in err
    assert not out.exists()


def test_cli_runs_and_resumes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["ensemble", "--n-flagella", "6", "--samples", "2", "--t-max", "20", "--seed", "5",
            "--out", str(tmp_path / "e"), "--workers", "1", "--json", "--no-progress"]
    assert main(argv) == 0
    first = json.loads(capsys.readouterr().out)
    assert (first["computed"], first["skipped"], first["failed"]) == (2, 0, 0)
    assert main(argv) == 0
    second = json.loads(capsys.readouterr().out)
    assert (second["computed"], second["skipped"]) == (0, 2)
    assert main([*argv[:4], "3", *argv[5:]]) == 2
    assert "other parameters" in capsys.readouterr().err
    assert os.path.exists(tmp_path / "e" / "summary.csv")


def _sample_file(tmp_path: Path, name: str, version: int, **attrs: object) -> Path:
    ds = xr.Dataset({"steady_tau": (("pair",), np.zeros(3))},
                    attrs={"format": "metachron-sample", "format_version": version,
                           "status": "done", **attrs})
    return write_sample(with_checksum(ds), tmp_path / f"{name}.nc")


@pytest.mark.parametrize("version", [1, 2])
def test_undefined_winding_number_and_chevron_index_read_as_missing(tmp_path: Path,
                                                                    version: int) -> None:
    """NaN marks an undefined number (version 2); a version-1 file's -1 still reads so.

    On a ring n = -1 is a real metachronal wave, in either version; version 1 wrote -1 for
    the winding number of every open array and for the chevron index of every non-chevron.
    """
    from metachron.ensemble.summary import summary_row

    missing = -1 if version == 1 else math.nan
    ring = read_sample(_sample_file(tmp_path, "ring", version, bc="periodic",
                                           state="metachronal", winding_number=-1,
                                           chevron_index=missing))
    chain = read_sample(_sample_file(tmp_path, "chain", version, bc="open",
                                            state="chevron", winding_number=missing,
                                            chevron_index=7))
    assert ring.attrs["winding_number"] == -1
    assert math.isnan(ring.attrs["chevron_index"])
    assert math.isnan(chain.attrs["winding_number"])
    assert chain.attrs["chevron_index"] == 7
    frame = summary_frame([summary_row(ring.attrs), summary_row(chain.attrs)])
    assert frame.loc[frame["bc"] == "periodic", "winding_number"].tolist() == [-1]
    assert frame.loc[frame["bc"] == "open", "winding_number"].isna().all()
    assert frame.loc[frame["bc"] == "periodic", "chevron_index"].isna().all()
    assert frame.loc[frame["bc"] == "open", "chevron_index"].tolist() == [7]


def test_new_sample_files_write_nan_for_undefined_numbers(tiny: Path) -> None:
    ds = read_sample(tiny / "samples" / "N6_periodic_0000.nc")
    assert ds.attrs["format_version"] == 2
    assert ds.attrs["winding_number"] == 0
    assert math.isnan(ds.attrs["chevron_index"])  # an in-phase ring has no chevron


@pytest.mark.parametrize(("k", "n"), [(0, 100), (100, 100), (0, 1), (7, 9)])
def test_wilson_interval_contains_the_share_exactly(k: int, n: int) -> None:
    # the reproduction of Fig. 3d once crashed on a round-off: k = 0 of 100 gave a lower
    # bound of 1e-17 > 0, hence a negative error bar
    from metachron.statistics import wilson_interval

    low, high = wilson_interval(k, n)
    assert low <= k / n <= high
    assert (low == 0.0) == (k == 0)
    assert (high == 1.0) == (k == n)


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--dt", "0.5", "dt = 0.5 is not allowed: must divide record_every = 0.02"),
        ("--dt", "0.003", "dt = 0.003 is not allowed: must divide record_every = 0.02"),
        ("--record-every", "10", "record_every = 10.0 is not allowed: must divide tau_every = "
         "0.02 a whole number of times (0.02/k for k = 1, 2, 3, ...: at most 0.02)"),
        ("--record-every", "0.03", "record_every = 0.03 is not allowed: must divide"),
    ],
)
def test_cli_blames_the_time_option_given(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                          option: str, value: str, message: str) -> None:
    out = tmp_path / "ens"
    argv = ["ensemble", "--n-flagella", "4", "--samples", "1", option, value, "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert message in err[0]
    assert not out.exists()


def test_record_every_dividing_tau_every_is_accepted() -> None:
    spec = EnsembleSpec(n_flagella=(4,), dt=5e-3, analysis=AnalysisSettings(record_every=0.01))
    assert (spec.dt, spec.analysis.record_every) == (5e-3, 0.01)


def test_second_ensemble_on_a_folder_in_use_is_refused_at_once(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ens"
    argv = ["ensemble", "--n-flagella", "6", "--samples", "1", "--t-max", "4", "--workers", "1",
            "--no-progress", "--out", str(out)]
    holder = subprocess.Popen(  # takes the folder's lock the way an ensemble does, and waits
        [sys.executable, "-c", "import sys, time; from metachron.ensemble.run import folder_lock"
         "\nwith folder_lock(sys.argv[1]):\n    print('locked', flush=True); time.sleep(600)",
         str(out)], stdout=subprocess.PIPE, env={**os.environ, "PYTHONWARNINGS": "ignore"})
    try:
        out.mkdir()
        assert holder.stdout is not None
        assert holder.stdout.readline() == b"locked\n"
        start = time.perf_counter()
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        # no sample computed (measured: 0.9 s, the start-up probe)
        assert time.perf_counter() - start < 10.0
        assert err == [f"metachron ensemble: error: {str(out)!r} is in use by PID {holder.pid} "
                       "(another metachron ensemble on this folder); wait for it to finish, or "
                       "choose another --out"]
        assert not (out / "samples").exists()
    finally:
        holder.kill()  # SIGKILL: the kernel releases the lock
        holder.wait()
    assert main(argv) == 0
    capsys.readouterr()
    assert len(list((out / "samples").glob("*.nc"))) == 1


def test_malformed_scheduler_is_refused_fast_in_one_line(tmp_path: Path) -> None:
    # in a subprocess: a distributed.Client that failed to start printed a Client.__del__
    # traceback at exit, after the right message, and took 4 s more
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "metachron.cli.main", "ensemble",
                           "--n-flagella", "4", "--samples", "1", "--scheduler", "notaurl",
                           "--out", str(tmp_path / "e")], capture_output=True, text=True,
                          timeout=120, env={**os.environ, "PYTHONWARNINGS": "ignore"})
    elapsed = time.perf_counter() - start
    assert proc.returncode == 2
    # a usage error: the refusal and the pointer to --help, no traceback
    assert proc.stderr.strip().splitlines() == [
        "metachron ensemble: error: argument --scheduler: 'notaurl' is not a Dask scheduler "
        "address; expected tcp://HOST:PORT", "(see 'metachron ensemble --help')"]
    # start-up and imports (measured: 4.4 s on the busy 2-core machine; before: 26 s)
    assert elapsed < 15.0
    assert not (tmp_path / "e").exists()
