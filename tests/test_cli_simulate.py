"""``metachron simulate``: output, options, config files and refusal of bad input."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from metachron import __version__
from metachron.cli.main import main
from metachron.io import read_run
from metachron.params import ModelParams
from metachron.simulate import simulate

BASE = ["simulate", "--n-flagella", "2", "--bc", "open", "--t-end", "0.4", "--no-progress"]
ENTRY_POINT = Path(sys.executable).parent / "metachron"


def run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Run the CLI in-process; argparse's own errors exit through SystemExit."""
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = exc.code if isinstance(exc.code, int) else 0
    out, err = capsys.readouterr()
    return rc, out, err


def test_json_output_and_run_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run.nc"
    rc, stdout, _ = run_cli([*BASE, "--seed", "4", "--out", str(out), "--json"], capsys)
    assert rc == 0
    report = json.loads(stdout)
    assert {"params", "scheme", "dt", "steps", "wall_seconds"} <= set(report)
    assert report["params"] == ModelParams(n_flagella=2, bc="open", seed=4).to_dict()
    assert (report["scheme"], report["dt"], report["steps"]) == ("sbdf2", 2e-3, 200)
    assert report["wall_seconds"] > 0
    assert report["frames"] == 9
    ds = read_run(out)
    assert ds["h"].shape == (9, 2, 80)
    expected = simulate(ModelParams(n_flagella=2, bc="open", seed=4), 0.4)
    assert np.array_equal(ds["h"].values, expected.h)
    assert ds.attrs["scheme"] == "sbdf2"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.nc"]


def test_text_output_is_one_line_on_stderr(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    rc, stdout, stderr = run_cli([*BASE, "--out", str(tmp_path / "r.nc")], capsys)
    assert rc == 0
    assert stdout == ""
    assert stderr.count("\n") == 1
    assert stderr.startswith(f"wrote {tmp_path / 'r.nc'}")


def test_checkpoint_option_removes_the_checkpoint_when_done(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run.nc"
    rc, _, _ = run_cli([*BASE, "--checkpoint-every", "0.1", "--out", str(out)], capsys)
    assert rc == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.nc"]


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_config_file_and_precedence(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = write(tmp_path / "c.toml", '[model]\nn_flagella = 2\nbc = "open"\neps = 0.3\n'
                                     "[run]\nt_end = 0.4\ndt = 0.004\nrecord_every = 0.04\n")
    out = tmp_path / "a.nc"
    rc, _, _ = run_cli(["simulate", "--config", str(cfg), "--out", str(out)], capsys)
    assert rc == 0
    ds = read_run(out)
    assert (ds.attrs["eps"], ds.attrs["dt"], ds.attrs["bc"]) == (0.3, 0.004, "open")
    assert ds.sizes["time"] == 11
    # command-line options override the file
    out2 = tmp_path / "b.nc"
    rc, _, _ = run_cli(["simulate", "--config", str(cfg), "--eps", "0.2", "--dt", "0.002",
                        "--out", str(out2)], capsys)
    assert rc == 0
    ds2 = read_run(out2)
    assert (ds2.attrs["eps"], ds2.attrs["dt"], ds2.attrs["record_every"]) == (0.2, 0.002, 0.04)


def test_initial_run_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    first = tmp_path / "first.nc"
    assert run_cli([*BASE, "--out", str(first)], capsys)[0] == 0
    second = tmp_path / "second.nc"
    rc, _, _ = run_cli([*BASE, "--initial", str(first), "--out", str(second)], capsys)
    assert rc == 0
    a, b = read_run(first), read_run(second)
    np.testing.assert_allclose(b["h"].values[0], a["h"].values[-1], rtol=0, atol=1e-15)
    assert b.attrs["initial_condition"] == "given state"
    assert "theta0" not in b
    # a start state of another shape is refused
    rc, _, err = run_cli(["simulate", "--n-flagella", "3", "--bc", "open", "--t-end", "0.4",
                          "--initial", str(first), "--out", str(tmp_path / "x.nc")], capsys)
    assert rc == 2
    assert "initial_state" in err
    assert not (tmp_path / "x.nc").exists()


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = run_cli(["--version"], capsys)
    assert rc == 0
    assert out.strip() == f"metachron {__version__}"


# -- bad input: exit 2, one line naming the option, no traceback, no file ----------------------

BAD: list[tuple[list[str], str]] = [
    (["--n-flagella", "0"], "n_flagella"),
    (["--n-flagella", "abc"], "--n-flagella"),
    (["--bc", "ring"], "--bc"),
    (["--eps", "0.5", "--bc", "periodic"], "eps"),
    (["--eps", "1.0"], "eps"),  # open pair: bound 1/(2 cos(pi/3)) = 1
    (["--eps", "-0.1"], "eps"),
    (["--eps", "nan"], "eps"),
    (["--c", "0"], "c"),
    (["--dx", "0"], "dx"),
    (["--dx", "-0.15"], "dx"),
    (["--dx", "3"], "dx"),
    (["--length", "12.1"], "length"),
    (["--amplitude", "0"], "amplitude"),
    (["--seed", "-1"], "seed"),
    (["--coupling-range", "0"], "coupling_range"),
    (["--t-end", "0"], "t_end"),
    (["--t-end", "-1"], "t_end"),
    (["--t-end", "nan"], "t_end"),
    (["--t-end", "inf"], "t_end"),
    (["--dt", "0"], "dt"),
    (["--dt", "0.02"], "dt"),
    (["--scheme", "paper", "--dt", "1e-4"], "dt"),
    (["--scheme", "rk4"], "--scheme"),
    (["--record-every", "0.003"], "record_every"),
    (["--checkpoint-every", "0.0031"], "checkpoint_every"),
    (["--checkpoint-every", "-1"], "checkpoint_every"),
    (["--resume"], "--resume"),
    (["--initial", "missing.nc"], "missing.nc"),
]


def assert_refused(rc: int, err: str, name: str, directory: Path) -> None:
    assert rc == 2
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert lines
    assert lines[0].startswith("metachron")
    assert "error" in lines[0]
    spellings = {name, name.replace("_", "-"), name.lstrip("-").replace("-", "_")}
    assert any(s in lines[0] for s in spellings), err
    # one line; argparse usage errors add a pointer to --help
    assert len(lines) == 1 or (len(lines) == 2 and "--help" in lines[1]), err
    assert [p.name for p in directory.iterdir() if p.suffix != ".toml"] == []


@pytest.mark.parametrize(("extra", "name"), BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_option_refused(extra: list[str], name: str, tmp_path: Path,
                            capsys: pytest.CaptureFixture[str],
                            monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    rc, out, err = run_cli([*BASE, *extra, "--out", str(tmp_path / "run.nc")], capsys)
    assert out == ""
    assert_refused(rc, err, name, tmp_path)


def test_missing_out_and_out_is_a_directory(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = run_cli(BASE, capsys)
    assert_refused(rc, err, "--out", tmp_path)
    (tmp_path / "d").mkdir()
    rc, _, err = run_cli([*BASE, "--out", str(tmp_path / "d")], capsys)
    assert rc == 2
    assert "directory" in err
    assert "Traceback" not in err


MODEL_OK = '[model]\nn_flagella = 2\nbc = "open"\n'
RUN_OK = "[run]\nt_end = 0.4\n"
CONFIGS: list[tuple[str, str]] = [
    (MODEL_OK + "epsilon = 0.3\n" + RUN_OK, "[model].epsilon"),
    (MODEL_OK + RUN_OK + "t_final = 3\n", "[run].t_final"),
    (MODEL_OK + RUN_OK + "[solver]\ndt = 1\n", "--config"),
    ("[model\nn_flagella = 2\n" + RUN_OK, "--config"),  # malformed TOML
    (MODEL_OK + "n_flagella = 3\n" + RUN_OK, "--config"),  # duplicate key
    (MODEL_OK + "eps = 1.2\n" + RUN_OK, "eps"),
    ('[model]\nn_flagella = "2"\n' + RUN_OK, "n_flagella"),
    (MODEL_OK + "[run]\nt_end = -1.0\n", "t_end"),
    (MODEL_OK + RUN_OK + 'scheme = "rk4"\n', "scheme"),
    (MODEL_OK + RUN_OK + 'dt = "fast"\n', "dt"),
]


@pytest.mark.parametrize(("text", "name"), CONFIGS, ids=[n for _, n in CONFIGS])
def test_bad_config_refused(text: str, name: str, tmp_path: Path,
                            capsys: pytest.CaptureFixture[str]) -> None:
    cfg = write(tmp_path / "c.toml", text)
    rc, _, err = run_cli(["simulate", "--no-progress", "--config", str(cfg),
                          "--out", str(tmp_path / "r.nc")], capsys)
    assert_refused(rc, err, name, tmp_path)


@pytest.mark.parametrize("text", ["model = 3\n", 'run = "fast"\n', "[run]\nscheme = [1]\n",
                                  "[run]\nscheme = 2\n"])
def test_malformed_config_structure_refused(text: str, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    # tables that are not tables, or a scheme that is not a string
    cfg = write(tmp_path / "c.toml", text)
    rc, _, err = run_cli([*BASE, "--config", str(cfg), "--out", str(tmp_path / "r.nc")], capsys)
    assert rc == 2
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err
    assert any(s in err for s in ("--config", "scheme", "model", "run")), err
    assert not (tmp_path / "r.nc").exists()


def test_missing_config_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = run_cli([*BASE, "--config", str(tmp_path / "none.toml"),
                          "--out", str(tmp_path / "r.nc")], capsys)
    assert_refused(rc, err, "--config", tmp_path)
    assert "none.toml" in err


def test_short_run_is_written_or_refused_up_front(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str],
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    # t_end = 0.1 records 3 frames: the run must give a run file, or be refused before any
    # time step with a message naming the option to change
    import metachron.simulate as simulate_module  # the command imports it when it runs

    calls: list[float] = []
    real = simulate_module.simulate

    def spy(*args: object, **kwargs: object) -> object:
        calls.append(1.0)
        return real(*args, **kwargs)

    monkeypatch.setattr(simulate_module, "simulate", spy)
    out = tmp_path / "short.nc"
    rc, _, err = run_cli(["simulate", "--n-flagella", "2", "--bc", "open", "--t-end", "0.1",
                          "--out", str(out)], capsys)
    if rc == 0:
        assert read_run(out).sizes["time"] == 3
    else:
        assert_refused(rc, err, "t_end", tmp_path)
        assert calls == []


def test_blow_up_exits_2_with_the_time_and_no_file(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    # passes the start-up probe, blows up in saturated beating (ring gain 10, dt = 0.01)
    out = tmp_path / "run.nc"
    rc, _, err = run_cli(["simulate", "--n-flagella", "4", "--bc", "periodic", "--length", "30",
                          "--c", "0.05", "--eps", "0.45", "--dt", "0.01", "--t-end", "5",
                          "--no-progress", "--out", str(out)], capsys)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "non-finite by t = 2.2 " in lines[0]
    assert lines[0].endswith("try a smaller dt")
    assert not out.exists()


def test_too_large_amplitude_is_refused_up_front_with_its_bound(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run.nc"
    rc, _, err = run_cli([*BASE, "--amplitude", "1000", "--out", str(out)], capsys)
    assert rc == 2
    line = err.strip()
    assert "\n" not in line
    match = re.search(r"amplitude = 1000.0 is not allowed: must be <= ([0-9.e+-]+) for sbdf2 "
                      r"at dt = 0.002", line)
    assert match is not None, line
    # Eq. (4) on L = 12 has curvature 3.8e5 A; the sbdf2 probe accepts up to about 4.6-5
    assert 1.0e-5 < float(match.group(1)) < 1.5e-5
    assert not out.exists()


def test_failed_write_leaves_no_file(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(self: xr.Dataset, path: object, *args: object, **kwargs: object) -> None:
        Path(str(path)).write_bytes(b"half a file")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(xr.Dataset, "to_netcdf", broken)
    rc, _, err = run_cli([*BASE, "--out", str(tmp_path / "run.nc")], capsys)
    assert rc == 2
    assert "No space left" in err
    assert list(tmp_path.iterdir()) == []


# -- as a separate process -----------------------------------------------------------------


def test_subprocess_json_and_errors(tmp_path: Path) -> None:
    env = dict(os.environ)
    out = tmp_path / "run.nc"
    ok = subprocess.run([sys.executable, "-m", "metachron.cli.main", *BASE, "--out", str(out),
                         "--json"], capture_output=True, text=True, env=env, timeout=300)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["steps"] == 200
    assert read_run(out).sizes["time"] == 9
    assert ENTRY_POINT.exists()  # the console script of pyproject's [project.scripts]
    command = [str(ENTRY_POINT)]
    bad = subprocess.run([*command, *BASE, "--eps", "1.5", "--out", str(tmp_path / "x.nc")],
                         capture_output=True, text=True, env=env, timeout=300)
    assert bad.returncode == 2
    assert bad.stdout == ""
    assert bad.stderr.count("\n") == 1
    assert bad.stderr.startswith("metachron simulate: error: eps = 1.5 is not allowed")
    assert not (tmp_path / "x.nc").exists()
