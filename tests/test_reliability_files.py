"""Fault injection, damaged files: run files, checkpoints, sample files, summaries, manifests
and Gamma files that are empty, truncated, bit-flipped or foreign are detected and reported
(one line from the command line), never silently used.

A bit flip may land in padding that no reader looks at; the guarantee tested is "refused, or
read back identical", over many random positions. netCDF files written by metachron store their
arrays with HDF5's Fletcher-32 checksum (attributes sit in checksummed object headers);
checkpoints are zip archives with CRC-32s; sample files also carry a SHA-256 of their content.
Existing cases: tests/test_checkpoint.py (truncated, garbage, empty, foreign checkpoints),
tests/test_ensemble.py (a lost, a truncated and an edited sample file are recomputed),
tests/test_analysis_cli.py (a text file given to analyze). See docs/reliability.md.
"""

from __future__ import annotations

import json
import random
import shutil
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from _synthetic_runs import make_run
from metachron.cli.main import main
from metachron.ensemble import (
    EnsembleSpec,
    read_manifest,
    read_sample,
    read_summary,
    run_ensemble,
)
from metachron.errors import MetachronError, RunFileError
from metachron.io import (
    frame_log_path_for,
    read_checkpoint,
    read_run,
    write_checkpoint,
    write_dataset,
    write_run,
)
from metachron.params import ModelParams
from metachron.phase.coupling_function import CouplingFunction
from metachron.simulate import simulate

PAIR = ModelParams(n_flagella=2, bc="open")
TINY = EnsembleSpec(n_flagella=(4,), bcs=("periodic",), samples=3, master_seed=5, t_max=8.0)


def flipped(path: Path, count: int, seed: int) -> Iterator[bytes]:
    """``count`` copies of the file's bytes, each with one random bit flipped."""
    data = path.read_bytes()
    rng = random.Random(seed)
    for _ in range(count):
        pos, bit = rng.randrange(len(data)), 1 << rng.randrange(8)
        damaged = bytearray(data)
        damaged[pos] ^= bit
        yield bytes(damaged)


def truncations(path: Path) -> Iterator[tuple[str, bytes]]:
    data = path.read_bytes()
    yield "empty", b""
    for fraction in (0.1, 0.5, 0.9):
        yield f"first {fraction:.0%}", data[: int(len(data) * fraction)]
    yield "last byte lost", data[:-1]
    yield "garbage", random.Random(0).randbytes(len(data))


def cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = exc.code if isinstance(exc.code, int) else 1
    return rc, capsys.readouterr().err


def assert_one_line_error(rc: int, err: str, command: str) -> None:
    assert rc == 2, err
    assert "Traceback" not in err
    assert err.count("\n") == 1, err
    assert err.startswith(f"metachron {command}: error: "), err


# -- run files -----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def run_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("run") / "run.nc"
    write_run(simulate(PAIR, 2.0).to_dataset(), path)
    return path


@pytest.fixture(scope="module")
def analyzable(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A synthetic open chain of 3 over 20 time units: long enough for `analyze`."""
    path = tmp_path_factory.mktemp("syn") / "syn.nc"
    write_run(make_run(np.zeros(3), t_end=20.0, record_every=0.04, bc="open"), path)
    return path


def test_run_file_bit_flips_are_refused_or_harmless(run_file: Path, tmp_path: Path) -> None:
    original = read_run(run_file)
    detected = 0
    for i, data in enumerate(flipped(run_file, 60, seed=1)):
        path = tmp_path / f"f{i}.nc"
        path.write_bytes(data)
        try:
            ds = read_run(path)
        except RunFileError:
            detected += 1
            continue
        assert ds.identical(original), f"flip {i} changed the run silently"
    # most bytes of a small file are data, metadata or checksums; the rest is padding
    assert detected >= 30


def test_run_file_arrays_carry_checksums(run_file: Path) -> None:
    ds = read_run(run_file)
    for name in ("h", "time", "xi", "theta0"):
        assert ds[name].encoding["fletcher32"] is True


@pytest.mark.parametrize("how", ["empty", "first 10%", "first 50%", "first 90%",
                                 "last byte lost", "garbage"])
def test_truncated_run_file_refused_by_every_reader(how: str, analyzable: Path, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    data = dict(truncations(analyzable))[how]
    path = tmp_path / "bad.nc"
    path.write_bytes(data)
    with pytest.raises(RunFileError, match=r"bad\.nc"):
        read_run(path)
    for argv in (["analyze", str(path)],
                 ["plot", str(path), "--snapshot", "1", "-o", str(tmp_path / "f.png")],
                 ["simulate", "--n-flagella", "3", "--bc", "open", "--t-end", "0.2",
                  "--initial", str(path), "--out", str(tmp_path / "o.nc")]):
        rc, err = cli(argv, capsys)
        assert_one_line_error(rc, err, argv[0])
        assert "bad.nc" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.nc"]


def test_bit_flipped_run_file_through_analyze(analyzable: Path, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["analyze", str(analyzable), "--json"]) == 0
    expected = json.loads(capsys.readouterr().out)
    for i, data in enumerate(flipped(analyzable, 12, seed=2)):
        path = tmp_path / f"f{i}.nc"
        path.write_bytes(data)
        try:
            rc = main(["analyze", str(path), "--json"])
        except SystemExit as exc:  # pragma: no cover - argparse never sees the file
            rc = int(exc.code or 1)
        out, err = capsys.readouterr()
        if rc == 0:
            assert json.loads(out) == expected, f"flip {i} changed the analysis silently"
        else:
            assert_one_line_error(rc, err, "analyze")


@pytest.mark.parametrize("edit", ["nan", "inf", "foreign", "format"])
def test_run_file_with_foreign_content_refused(edit: str, analyzable: Path, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    ds = read_run(analyzable)
    if edit in ("nan", "inf"):
        ds["h"].values[100, 1, 5] = float(edit)
    elif edit == "foreign":
        ds = xr.Dataset({"temperature": ("x", np.arange(5.0))}, attrs={"title": "not a run"})
    else:
        ds.attrs["format"] = "metachron-sample"
    path = tmp_path / "x.nc"
    write_dataset(ds, path)
    with pytest.raises(RunFileError):
        read_run(path)
    rc, err = cli(["analyze", str(path)], capsys)
    assert_one_line_error(rc, err, "analyze")


# -- checkpoints ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("ckpt") / "run.checkpoint.npz"
    simulate(PAIR, 0.4, record_every=0.02, checkpoint=path, checkpoint_every=0.2)
    return path


def test_checkpoint_bit_flips_are_refused_or_resume_exactly(checkpoint: Path,
                                                           tmp_path: Path) -> None:
    whole = simulate(PAIR, 0.6, record_every=0.02)
    detected = 0
    for i, data in enumerate(flipped(checkpoint, 40, seed=3)):
        path = tmp_path / f"c{i}.npz"
        path.write_bytes(data)
        shutil.copy(frame_log_path_for(checkpoint), frame_log_path_for(path))
        try:
            resumed = simulate(PAIR, 0.6, record_every=0.02, checkpoint=path,
                               checkpoint_every=0.2, resume=True)
        except RunFileError:
            detected += 1
            continue
        assert resumed.diagnostics["resumed_from_step"] == 200
        assert np.array_equal(resumed.h, whole.h), f"flip {i} changed the run silently"
    assert detected >= 30  # zip CRC-32s cover every byte of the arrays


def test_frame_log_bit_flips_and_truncation_are_refused(checkpoint: Path,
                                                       tmp_path: Path) -> None:
    # the frames live in the append-only log beside the checkpoint, whose header holds their
    # count and CRC-32: a flipped bit or a short log is refused, never resumed silently
    log = frame_log_path_for(checkpoint)
    data = log.read_bytes()
    rng = random.Random(5)
    cases = [data[: len(data) - 8], data[:-1], b""]
    for _ in range(20):
        i = rng.randrange(len(data))
        cases.append(data[:i] + bytes([data[i] ^ (1 << rng.randrange(8))]) + data[i + 1:])
    for i, case in enumerate(cases):
        path = tmp_path / f"c{i}.npz"
        shutil.copy(checkpoint, path)
        frame_log_path_for(path).write_bytes(case)
        with pytest.raises(RunFileError, match="frame log"):
            simulate(PAIR, 0.6, record_every=0.02, checkpoint=path, checkpoint_every=0.2,
                     resume=True)


def test_frames_appended_after_the_last_checkpoint_are_dropped(checkpoint: Path,
                                                              tmp_path: Path) -> None:
    # a session killed between appending frames and writing the checkpoint that counts them
    # leaves a longer log: the resumed run ignores (and overwrites) the extra frames
    path = tmp_path / "run.checkpoint.npz"
    shutil.copy(checkpoint, path)
    log = frame_log_path_for(path)
    log.write_bytes(frame_log_path_for(checkpoint).read_bytes() + bytes(8 * 2 * 80 * 3))
    whole = simulate(PAIR, 0.6, record_every=0.02)
    resumed = simulate(PAIR, 0.6, record_every=0.02, checkpoint=path, checkpoint_every=0.2,
                       resume=True)
    assert resumed.diagnostics["resumed_from_step"] == 200
    assert np.array_equal(resumed.h, whole.h)
    assert log.stat().st_size == whole.h[0].nbytes * len(whole.times)


def _edited(header: dict[str, object], arrays: dict[str, np.ndarray], how: str
            ) -> tuple[dict[str, object], dict[str, np.ndarray]]:
    header = {k: v for k, v in header.items() if k != "format"}
    if how == "no state":
        arrays = {k: v for k, v in arrays.items() if not k.startswith("stepper.")}
    elif how == "state of another size":
        arrays = {**arrays, "stepper.u": np.zeros((3, 80))}
    elif how == "non-finite state":
        arrays = {**arrays, "stepper.u": np.full_like(arrays["stepper.u"], np.nan)}
    elif how == "frames of another size":
        header["frames"] = 11
    elif how == "no step":
        del header["step"]
    elif how == "negative step":
        header["step"] = -5
    elif how == "step not a number":
        header["step"] = "x"
    return header, arrays


@pytest.mark.parametrize("how", ["no state", "state of another size", "non-finite state",
                                 "frames of another size", "no step", "negative step",
                                 "step not a number"])
def test_checkpoint_that_fits_the_header_but_not_the_run_is_refused(
    how: str, checkpoint: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "run.checkpoint.npz"
    header, arrays = read_checkpoint(checkpoint)
    write_checkpoint(path, *_edited(header, arrays, how))
    shutil.copy(frame_log_path_for(checkpoint), frame_log_path_for(path))
    with pytest.raises(RunFileError, match="is damaged or foreign"):
        simulate(PAIR, 0.6, record_every=0.02, checkpoint=path, checkpoint_every=0.2,
                 resume=True)
    rc, err = cli(["simulate", "--n-flagella", "2", "--bc", "open", "--t-end", "0.6",
                   "--record-every", "0.02", "--checkpoint-every", "0.2", "--resume",
                   "--no-progress", "--out", str(tmp_path / "run.nc")], capsys)
    assert_one_line_error(rc, err, "simulate")
    assert "run.checkpoint.npz" in err
    assert path.exists()  # kept for the user to inspect; never overwritten silently
    assert not (tmp_path / "run.nc").exists()


# -- ensembles: sample files, summary.csv, ensemble.json -----------------------------------

@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ens") / "ens"
    run_ensemble(TINY, out, workers=1, progress=False)
    return out


def _summary(out: Path) -> pd.DataFrame:
    return read_summary(out).drop(columns=["wall_seconds"])


def test_sample_file_bit_flips_are_refused_or_harmless(tiny: Path, tmp_path: Path) -> None:
    spec = TINY.sample_specs()[0]
    original = read_sample(spec.path(tiny), spec)
    detected = 0
    for i, data in enumerate(flipped(spec.path(tiny), 40, seed=4)):
        path = tmp_path / f"s{i}.nc"
        path.write_bytes(data)
        try:
            ds = read_sample(path, spec)
        except RunFileError:
            detected += 1
            continue
        assert ds.identical(original), f"flip {i} changed the sample silently"
    assert detected >= 10


def test_damaged_and_foreign_sample_files_are_recomputed(tiny: Path, tmp_path: Path) -> None:
    out = tmp_path / "ens"
    shutil.copytree(tiny, out)
    before = _summary(out)
    files = sorted((out / "samples").glob("*.nc"))
    data = files[0].read_bytes()
    files[0].write_bytes(data[:100] + bytes([data[100] ^ 4]) + data[101:])  # one bit
    other = EnsembleSpec(n_flagella=(4,), bcs=("periodic",), samples=3, master_seed=6,
                         t_max=8.0)  # same sample names, another ensemble
    run_ensemble(other, tmp_path / "other", workers=1, progress=False)
    shutil.copy(sorted((tmp_path / "other" / "samples").glob("*.nc"))[1], files[1])
    (out / "samples" / f".{files[2].name}.abc123.tmp").write_bytes(data[:500])  # killed write
    result = run_ensemble(TINY, out, workers=1, progress=False)
    assert (result.computed, result.skipped, result.recomputed) == (2, 1, 2)
    pd.testing.assert_frame_equal(_summary(out), before)


@pytest.mark.parametrize("how", ["empty", "header only", "first half", "last row cut",
                                 "last row lost", "a row twice", "garbage", "bad count",
                                 "bad status"])
def test_damaged_summary_is_detected_and_rebuilt(how: str, tiny: Path, tmp_path: Path) -> None:
    out = tmp_path / "ens"
    shutil.copytree(tiny, out)
    path = out / "summary.csv"
    text = path.read_text()
    lines = text.splitlines(keepends=True)
    damaged = {
        "empty": "",
        "header only": lines[0],
        "first half": text[: len(text) // 2],
        "last row cut": text[:-25],
        "last row lost": "".join(lines[:-1]),
        "a row twice": "".join([*lines, lines[-1]]),
        "garbage": "\x00\x01 not a table\n",
        "bad count": lines[0] + lines[1].replace(",periodic,0,", ",periodic,0.5,", 1)
        + "".join(lines[2:]),
        "bad status": lines[0] + lines[1].replace(",done,", ",finished,", 1) + "".join(lines[2:]),
    }[how]
    path.write_text(damaged)
    with pytest.raises(RunFileError, match="summary"):
        read_summary(out)
    run_ensemble(TINY, out, workers=1, progress=False)  # the rerun rebuilds it
    pd.testing.assert_frame_equal(_summary(out), _summary(tiny))


@pytest.mark.parametrize("how", ["empty", "truncated", "a list", "samples as text",
                                 "a key lost", "other seed"])
def test_damaged_manifest_refused_and_nothing_changes(how: str, tiny: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    out = tmp_path / "ens"
    shutil.copytree(tiny, out)
    path = out / "ensemble.json"
    text = path.read_text()
    data = json.loads(text)
    damaged = {
        "empty": "",
        "truncated": text[: len(text) // 2],
        "a list": "[1, 2, 3]",
        "samples as text": json.dumps({**data, "samples": "3"}),
        "a key lost": json.dumps({k: v for k, v in data.items() if k != "dt"}),
        "other seed": json.dumps({**data, "master_seed": 6}),
    }[how]
    path.write_text(damaged)
    stamp = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
    if how == "other seed":  # a valid manifest, of another ensemble
        assert read_manifest(out).master_seed == 6
    else:
        with pytest.raises(MetachronError):
            read_manifest(out)
    rc, err = cli(["ensemble", "--n-flagella", "4", "--samples", "3", "--seed", "5",
                   "--t-max", "8", "--workers", "1", "--no-progress", "--out", str(out)],
                  capsys)
    assert_one_line_error(rc, err, "ensemble")
    assert "ensemble.json" in err or "other parameters" in err
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == stamp


# -- Gamma files (metachron stability / phase-model --gamma) -------------------------------

@pytest.fixture(scope="module")
def gamma_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("gamma") / "gamma.nc"
    write_dataset(CouplingFunction.sinusoidal(1.0, -0.3 * np.pi).to_dataset(), path)
    return path


def test_gamma_file_reads_back(gamma_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, err = cli(["stability", "--n-flagella", "6", "--gamma", str(gamma_file)], capsys)
    assert rc in (0, 1), err


@pytest.mark.parametrize("how", ["empty", "first 10%", "first 50%", "first 90%",
                                 "last byte lost", "garbage", "nan", "no gamma_sin",
                                 "wrong dims", "bit flips"])
def test_damaged_gamma_file_refused(how: str, gamma_file: Path, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "g.nc"
    good = xr.open_dataset(gamma_file, engine="netcdf4").load()
    if how in dict(truncations(gamma_file)):
        path.write_bytes(dict(truncations(gamma_file))[how])
    elif how == "nan":
        good["gamma_cos"].values[1] = np.nan
        write_dataset(good, path)
    elif how == "no gamma_sin":
        write_dataset(good.drop_vars("gamma_sin"), path)
    elif how == "wrong dims":
        write_dataset(xr.Dataset({"gamma_cos": (("a", "b"), np.ones((2, 2))),
                                  "gamma_sin": (("a", "b"), np.ones((2, 2)))}), path)
    else:  # a flip is refused, or the function read is the same
        expected = CouplingFunction.load(gamma_file)
        for data in flipped(gamma_file, 20, seed=5):
            path.write_bytes(data)
            try:
                got = CouplingFunction.load(path)
            except RunFileError:
                continue
            assert (got.cos_coeffs, got.sin_coeffs) == (expected.cos_coeffs,
                                                        expected.sin_coeffs)
        return
    with pytest.raises(RunFileError):
        CouplingFunction.load(path)
    for command in ("stability", "phase-model"):
        rc, err = cli([command, "--n-flagella", "6", "--gamma", str(path)], capsys)
        assert_one_line_error(rc, err, command)
        assert "g.nc" in err
