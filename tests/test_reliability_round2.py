"""Issue 19, the second reliability round: each defect a careful user found, refused or fixed.

Every test failed on the code before its fix; the failure-mode table of docs/reliability.md
names the test of each row. Items 3, 5 and the ensemble parts of 7 and 8 are the ensemble's
(tests/test_ensemble.py); item 7's checkpoints are in tests/test_checkpoint.py.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from metachron.cli.main import main
from metachron.io import read_run, write_run
from metachron.params import ModelParams
from metachron.phase.coupling_function import CouplingFunction
from metachron.simulate import simulate


def cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = exc.code if isinstance(exc.code, int) else 1
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def refused(rc: int, err: str, command: str, *words: str) -> None:
    """Exit status 2, one line naming the command (and ``words``), no traceback."""
    assert rc == 2, err
    assert "Traceback" not in err
    assert err.count("\n") == 1, err
    assert err.startswith(f"metachron {command}: error: "), err
    for word in words:
        assert word in err, (word, err)


@pytest.fixture(scope="module")
def run_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("run") / "run.nc"
    write_run(simulate(ModelParams(n_flagella=3, bc="open"), 8.0, dt=4e-3).to_dataset(), path)
    return path


# -- 1. one recorded frame ------------------------------------------------------------------

def test_run_recording_one_frame_is_refused_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import metachron.simulate as simulate_module

    calls: list[int] = []
    monkeypatch.setattr(simulate_module, "simulate", lambda *a, **k: calls.append(1))
    out = tmp_path / "sub" / "a.nc"
    rc, _, err = cli(["simulate", "--n-flagella", "5", "--t-end", "5", "--record-every", "100",
                      "--out", str(out)], capsys)
    refused(rc, err, "simulate", "record_every = 100", "t_end = 5")
    assert calls == []
    assert not (tmp_path / "sub").exists()  # nothing made, not even the folder


def test_demo_too_short_to_record_is_refused_without_a_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "d1"
    rc, _, err = cli(["demo", "--t-end", "0.001", "--out", str(out)], capsys)
    refused(rc, err, "demo", "--t-end = 0.001")
    assert not out.exists()


def test_a_one_frame_run_file_is_valid(tmp_path: Path) -> None:
    # the library may record a single frame (t_end < record_every): the file it writes is valid
    result = simulate(ModelParams(n_flagella=2, bc="open"), 0.01, dt=2e-3, record_every=0.1)
    assert result.h.shape[0] == 1
    path = write_run(result.to_dataset(), tmp_path / "one.nc")
    assert read_run(path).sizes["time"] == 1


# -- 2. an output that is an input ----------------------------------------------------------

@pytest.mark.parametrize("spelling", ["same", "dot", "symlink", "hardlink"])
def test_analyze_delays_out_cannot_replace_the_run(
    spelling: str, run_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run.nc"
    run.write_bytes(run_file.read_bytes())
    before = run.read_bytes()
    target = {"same": run, "dot": tmp_path / "." / "run.nc", "symlink": tmp_path / "link.nc",
              "hardlink": tmp_path / "hard.nc"}[spelling]
    if spelling == "symlink":
        target.symlink_to(run)
    elif spelling == "hardlink":
        os.link(run, target)
    rc, _, err = cli(["analyze", str(run), "--delays-out", str(target)], capsys)
    refused(rc, err, "analyze", "--delays-out", "input file")
    assert run.read_bytes() == before


def test_phase_model_out_cannot_replace_its_gamma_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gamma = tmp_path / "g.nc"
    CouplingFunction.sinusoidal(1.0, -0.9).to_dataset().to_netcdf(gamma)
    before = gamma.read_bytes()
    rc, _, err = cli(["phase-model", "--n-flagella", "6", "--samples", "2", "--gamma",
                      str(gamma), "--out", str(gamma)], capsys)
    refused(rc, err, "phase-model", "--out", "input file")
    assert gamma.read_bytes() == before
    rc, _, err = cli(["stability", "--n-flagella", "6", "--gamma", str(gamma), "--plot",
                      str(tmp_path / "g.png")], capsys)
    assert rc in (0, 1), err  # a distinct plot name is accepted


def test_simulate_out_cannot_replace_its_initial_run(
    run_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run.nc"
    run.write_bytes(run_file.read_bytes())
    before = run.read_bytes()
    rc, _, err = cli(["simulate", "--n-flagella", "3", "--bc", "open", "--t-end", "0.2",
                      "--initial", str(run), "--out", str(run)], capsys)
    refused(rc, err, "simulate", "--out", "input file")
    assert run.read_bytes() == before


# -- 6. a traceback where one line is promised ------------------------------------------------

def test_stability_plot_with_an_unknown_image_format_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc, out, err = cli(["stability", "--n-flagella", "10", "--plot", str(tmp_path / "x.txt")],
                       capsys)
    refused(rc, err, "stability", "--plot", ".png")
    assert out == ""
    assert list(tmp_path.iterdir()) == []


# -- 8. smaller ones ---------------------------------------------------------------------------

def test_out_naming_a_folder_is_refused_not_written_as_a_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc, _, err = cli(["simulate", "--n-flagella", "2", "--t-end", "0.1",
                      "--out", f"{tmp_path}/newdir/"], capsys)
    assert rc == 2
    assert "names a folder" in err
    assert not (tmp_path / "newdir").exists()


@pytest.mark.parametrize(("value", "shown"), [("-1e-3", "dt = -0.001"), ("-inf", "dt = -inf"),
                                              ("-2E+1", "dt = -20.0")])
def test_negative_number_with_an_exponent_is_a_value(
    value: str, shown: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc, _, err = cli(["simulate", "--dt", value, "--out", str(tmp_path / "x.nc")], capsys)
    refused(rc, err, "simulate", shown)
    assert "expected one argument" not in err


def test_garbage_checkpoint_message_does_not_suggest_allow_pickle(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run.nc"
    (tmp_path / "run.checkpoint.npz").write_bytes(b"\x80\x04garbage that looks like a pickle")
    rc, _, err = cli(["simulate", "--n-flagella", "2", "--bc", "open", "--t-end", "0.2",
                      "--checkpoint-every", "0.1", "--resume", "--no-progress",
                      "--out", str(out)], capsys)
    refused(rc, err, "simulate", "run.checkpoint.npz")
    assert "allow_pickle" not in err
    assert not out.exists()


def test_phase_model_refuses_a_repeated_size(capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = cli(["phase-model", "--n-flagella", "10", "10", "--samples", "2"], capsys)
    refused(rc, err, "phase-model", "--n-flagella = 10", "only once")


# -- 9. every --json in one format -------------------------------------------------------------

def test_every_json_output_has_the_format_version_and_one_layout(
    run_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gamma_cmds = [
        ["stability", "--n-flagella", "10", "--json"],
        ["phase-model", "--n-flagella", "6", "--samples", "3", "--t-max", "200", "--json"],
        ["analyze", str(run_file), "--json"],
        ["simulate", "--n-flagella", "2", "--bc", "open", "--t-end", "0.1", "--no-progress",
         "--json", "--out", str(tmp_path / "s.nc")],
    ]
    for argv in gamma_cmds:
        rc, out, err = cli(argv, capsys)
        assert rc in (0, 1), err
        report = json.loads(out)
        assert report["format_version"] == 1, argv[0]
        # indented by two spaces with sorted keys, as print_json writes it
        assert out == json.dumps(report, indent=2, sort_keys=True) + "\n", argv[0]


def test_help_shows_no_restructured_text_or_latex_labels(
    capsys: pytest.CaptureFixture[str]
) -> None:
    for command in ("stability", "phase-model", "phase-reduce", "simulate", "demo"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = capsys.readouterr().out
        assert "``" not in text, command
        for label in ("phase-main", "sin-approx", "linear-growth-rate", "steady-state-main",
                      ":func:", ":data:"):
            assert label not in text, (command, label)


def test_t_end_help_states_its_units(capsys: pytest.CaptureFixture[str]) -> None:
    for command in ("simulate", "demo"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert "nondimensional time units of Eq. (1)" in text, command



def test_disk_full_while_writing_a_plot_names_the_file(
    run_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch
) -> None:
    import errno

    from matplotlib.figure import Figure

    def full(*args: object, **kwargs: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Figure, "savefig", full)
    out = tmp_path / "fig.png"
    rc, _, err = cli(["plot", str(run_file), "--snapshot", "1", "-o", str(out)], capsys)
    refused(rc, err, "plot", repr(str(out)), "No space left on device")
    assert list(tmp_path.iterdir()) == []


def test_disk_full_while_writing_a_checkpoint_names_the_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import errno

    from metachron.io import write_checkpoint

    def full(*args: object, **kwargs: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(np, "savez", full)
    path = tmp_path / "run.checkpoint.npz"
    with pytest.raises(OSError, match=r"cannot write '.*run\.checkpoint\.npz': No space left"):
        write_checkpoint(path, {"step": 1}, {"x": np.zeros(2)})
    assert list(tmp_path.iterdir()) == []


def test_single_flagellum_runs_and_analyze_refuses_it_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # kept on purpose (docs/reliability.md): the isolated flagellum is a valid run, but the
    # observables are delays between pairs
    out = tmp_path / "one.nc"
    rc, _, err = cli(["simulate", "--n-flagella", "1", "--bc", "open", "--t-end", "1",
                      "--no-progress", "--out", str(out)], capsys)
    assert rc == 0, err
    rc, _, err = cli(["analyze", str(out)], capsys)
    refused(rc, err, "analyze", "n_flagella = 1", "at least 2 flagella")


@pytest.mark.parametrize("command", ["ensemble", "reproduce"])
def test_malformed_scheduler_address_is_one_usage_error_without_dask(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # issue 19, item 6: 'notaurl' made distributed time out after 20 s, then print a
    # Client.__del__ traceback after the right message
    args = {"ensemble": ["--n-flagella", "4", "--samples", "1"], "reproduce": ["fig2"]}[command]
    rc, _, err = cli([command, *args, "--scheduler", "notaurl", "--out", str(tmp_path / "x")],
                     capsys)
    assert rc == 2
    assert "Traceback" not in err
    assert err.splitlines() == [
        f"metachron {command}: error: argument --scheduler: 'notaurl' is not a Dask scheduler "
        "address; expected tcp://HOST:PORT", f"(see 'metachron {command} --help')"]
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:8786", "127.0.0.1:8786",
                                     "tls://node-1.cluster:8786", "tcp://[::1]:8786",
                                     "inproc://10.0.0.1/4242/1"])
def test_well_formed_scheduler_addresses_are_accepted(address: str) -> None:
    from metachron.cli._common import scheduler_address

    assert scheduler_address(address) == address
