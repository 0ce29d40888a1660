"""Fault injection, bad input: every option of every sub-command and every config key.

The matrix is built from :func:`metachron.cli.main.build_parser`, so an option added later is
tried too (and :func:`test_every_option_is_classified` fails until its kind is known). Each
invalid value must give exit status 2, one line on stderr that starts with
``metachron COMMAND: error:`` and names the option (argparse's own errors add one line
pointing to ``--help``), no traceback, no warning and no new file. Values that an option
legitimately accepts (listed below, with the reason) must either be refused in that way or run
to a normal exit. Then: output locations that cannot be written (as root too), a full disk
(``RLIMIT_FSIZE``) before and during a run, and a numerical blow-up in an ensemble. See
docs/reliability.md; tests/test_cli_simulate.py holds hand-picked cases.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import signal
import subprocess
import sys
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import pytest

import metachron.ensemble.run as ensemble_run
from _synthetic_runs import make_run
from metachron.cli.main import build_parser, main
from metachron.config import RunSettings
from metachron.ensemble import read_summary
from metachron.errors import MetachronError
from metachron.io import PROBE_BYTES, checkpoint_path_for, read_checkpoint, read_run, write_run
from metachron.params import ModelParams
from metachron.simulate import simulate

FLOAT_VALUES = ("abc", "", "nan", "inf", "-inf", "-1", "0", "1e308", "-1e308")
INT_VALUES = ("abc", "", "1.5", "nan", "1e308", "-1", "0", "1" + "0" * 30)
ALWAYS_INVALID = {"abc", "", "1.5", "nan", "inf", "-inf"}
HUGE = {"1e308", "-1e308", "1" + "0" * 30}

#: (command, option) pairs for which a negative value is legitimate.
NEGATIVE_OK = {
    ("stability", "--alpha"), ("phase-model", "--alpha"),  # any angle
    ("stability", "--alpha-over-pi"), ("phase-model", "--alpha-over-pi"),
    ("plot", "--snapshot"),  # the nearest frame is drawn
}
#: ... for which zero is legitimate.
ZERO_OK = NEGATIVE_OK | {
    ("simulate", "--eps"), ("ensemble", "--eps"),  # an uncoupled array
    ("simulate", "--coupling-decay"), ("ensemble", "--coupling-decay"),  # equal weights r^0
    ("simulate", "--seed"), ("ensemble", "--seed"), ("phase-model", "--seed"),
    ("demo", "--seed"), ("sweep", "--seed"), ("chevron", "--seed"),
    # the extensions of issue 17: zero is the paper's model
    *((cmd, flag) for cmd in ("simulate", "ensemble", "phase-model")
      for flag in ("--noise", "--freq-spread", "--asymmetry")),
}
#: ... for which a huge value (1e308, 10^30) is harmless (and therefore accepted).
HUGE_OK = {
    ("stability", "--alpha"), ("phase-model", "--alpha"),  # sin() of any finite angle
    ("plot", "--snapshot"),  # nearest frame: the last
    ("analyze", "--window"), ("ensemble", "--window-periods"),  # never converged
    ("analyze", "--tol"), ("ensemble", "--tol-period-fraction"),  # converged at once
    ("analyze", "--tol-phase"),  # every state counts as in phase
    ("phase-model", "--t-max"), ("phase-model", "--tol"),  # a run stops when converged
    ("ensemble", "--workers"), ("reproduce", "--workers"),  # capped at the number of tasks
    ("ensemble", "--connect-timeout"),  # only a bound on the wait
    ("sweep", "--window-periods"), ("sweep", "--tol-period-fraction"),  # as in ensemble
    ("sweep", "--workers"), ("sweep", "--connect-timeout"),
}
#: Paths written by a command: a file, or a folder.
OUTPUT_FILES = {("simulate", "--out"): ".nc", ("analyze", "--delays-out"): ".nc",
                ("twisted", "--out"): ".nc", ("twisted", "--plot"): ".png",
                ("plot", "--output"): ".png", ("stability", "--plot"): ".png",
                ("phase-model", "--out"): ".nc", ("phase-reduce", "--out"): ".nc"}
OUTPUT_DIRS = {("demo", "--out"), ("phase-reduce", "--plot"), ("ensemble", "--out"),
               ("reproduce", "--out"), ("sweep", "--out")}
#: Paths read by a command (``run`` is the positional run file).
INPUT_FILES = {("simulate", "--initial"), ("simulate", "--config"), ("analyze", "run"),
               ("plot", "run"), ("stability", "--gamma"), ("phase-model", "--gamma")}
#: Free-form strings: values that must be refused.
STRINGS = {
    ("ensemble", "--n-flagella"): ("", "abc", "nan", "1e308", "-1", "0", "1", "4,4", "1.5",
                                   "4,,6", "1" + "0" * 30),
    ("ensemble", "--bc"): ("", "bogus", "periodic,periodic", "periodic;open"),
    ("simulate", "--bc"): ("", "bogus", "periodic,open", "periodic;open"),  # a chain: one
    ("simulate", "--shape"): ("", "0x4", "4x", "abc", "4x4"),  # without --lattice square|hex
    **{(command, "--shape"): ("", "0x4", "4x", "abc", "4x4")  # the same, on a 1D base
       for command in ("ensemble", "stability", "phase-model")},
    ("ensemble", "--scheduler"): ("bogus", "tcp://127.0.0.1:1"),
    ("reproduce", "--scheduler"): ("bogus",),
    ("sweep", "--n-flagella"): ("", "abc", "nan", "1e308", "-1", "0", "1", "4,4", "1.5",
                                "4,,6", "1" + "0" * 30, "4:8:0", "4:8:3.5", "4:5:3"),
    ("sweep", "--bc"): ("", "bogus", "periodic,periodic", "periodic;open"),
    ("sweep", "--scheduler"): ("bogus", "tcp://127.0.0.1:1"),
    **{("sweep", opt): ("", "abc", "nan", "inf", "-1", "1e308", "0.1,0.1", "0.1:0.4",
                        "0.1:0.4:0", "0.1:0.4:-2", "0.1:nan:3")
       for opt in ("--eps", "--c", "--length", "--dx", "--amplitude", "--coupling-range",
                   "--coupling-decay", "--noise", "--freq-spread", "--asymmetry")},
    # plot: a run file is not a sweep (--phase-diagram); --quantity only with --phase-diagram
    ("plot", "--phase-diagram"): ("", "eps", "eps,n_flagella", "a,b,c", ","),
    ("plot", "--quantity"): ("share_metachronal", "bogus", ""),
    # chevron: interface pairs lie in [2, N_c - 1]
    ("chevron", "--interface"): ("", "abc", "0", "9", "2,,3", "1.5", "nan"),
    # twisted: n must lie in (-N_c/2, N_c/2]; eps a number in [0, 1/2) or A:B:STEPS
    ("twisted", "--winding"): ("", "abc", "nan", "1.5", "-2", "3", "2:1", "0:", "a:b"),
    ("twisted", "--eps"): ("", "abc", "nan", "inf", "-0.1", "0.5", "1e308", "0.1:0.2",
                           "0.2:0.1:3", "0.1:0.2:0", "0.1:0.2:1e9"),
}
#: Exit statuses of a normal end (stability: 1 when no twisted state is stable; phase-model:
#: 1 when a sample has not converged; ensemble: 1 when a sample failed, e.g. eps = 0 never
#: synchronizes).
OK_STATUS = {"stability": {0, 1}, "phase-model": {0, 1}, "ensemble": {0, 1},
             "sweep": {0, 1}}
#: Raised instead of starting the computation of ``reproduce`` (minutes even with --quick):
#: everything before it (validation, folders, manifests) runs for real.
ACCEPTED = "computation would start now"


class _Accepted(MetachronError):
    pass


def bases(tmp: Path, run_file: Path) -> dict[str, list[str]]:
    """A valid, fast invocation of every sub-command."""
    return {
        "demo": ["demo", "--out", str(tmp / "demo"), "--n-flagella", "2", "--t-end", "12"],
        "simulate": ["simulate", "--n-flagella", "2", "--bc", "open", "--t-end", "0.4",
                     "--no-progress", "--out", str(tmp / "run.nc")],
        "analyze": ["analyze", str(run_file)],
        "plot": ["plot", str(run_file), "--snapshot", "1", "-o", str(tmp / "f.png")],
        "stability": ["stability", "--n-flagella", "6"],
        "phase-model": ["phase-model", "--n-flagella", "4", "--samples", "2", "--t-max", "50"],
        "phase-reduce": ["phase-reduce", "--n-theta", "16", "--order", "2",
                         "--no-closure-check"],
        "ensemble": ["ensemble", "--n-flagella", "4", "--samples", "1", "--t-max", "4",
                     "--workers", "1", "--connect-timeout", "1", "--no-progress", "--out",
                     str(tmp / "ens")],
        "reproduce": ["reproduce", "fig3", "--quick", "--no-progress", "--out",
                      str(tmp / "rep")],
        "chevron": ["chevron", "--n-flagella", "3", "--dx", "0.6", "--t-start", "40", "--steps",
                    "400", "--multipliers", "2"],
        "twisted": ["twisted", "--n-flagella", "4", "--winding", "0", "--eps", "0.1", "--dx",
                    "0.6", "--closure-steps", "64"],
        "sweep": ["sweep", "--n-flagella", "4", "--samples", "1", "--t-max", "4",
                  "--workers", "1", "--connect-timeout", "1", "--no-progress", "--out",
                  str(tmp / "sw")],
    }


def subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    actions = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(actions[0].choices)


def option_name(action: argparse.Action) -> str:
    longs = [o for o in action.option_strings if o.startswith("--")]
    return longs[0] if longs else (action.option_strings[0] if action.option_strings
                                   else action.dest)


@dataclass(frozen=True)
class Case:
    command: str
    option: str
    value: str  # may hold {tmp}
    kind: str  # float, int, flag, choice, string, input, output-file, output-dir
    must_refuse: bool

    @property
    def id(self) -> str:
        return f"{self.command} {self.option}={self.value!r}"


def _numeric_cases(command: str, option: str, values: tuple[str, ...], kind: str
                   ) -> Iterator[Case]:
    key = (command, option)
    for v in values:
        if v in ALWAYS_INVALID:
            refuse = True
        elif v in HUGE:
            refuse = key not in HUGE_OK or (v.startswith("-") and key not in NEGATIVE_OK)
        elif v == "-1":
            refuse = key not in NEGATIVE_OK
        else:  # "0"
            refuse = key not in ZERO_OK
        yield Case(command, option, v, kind, refuse)


def classify(command: str, action: argparse.Action) -> list[Case] | None:
    """The cases of one option, or None if its kind is unknown."""
    opt = option_name(action)
    key = (command, opt)
    if action.nargs == 0:  # store_true, --x/--no-x: an explicit value is an error
        return [Case(command, opt, "yes", "flag", True)]
    if action.choices is not None:
        return [Case(command, opt, v, "choice", True) for v in ("", "bogus")]
    if action.type is float:
        return list(_numeric_cases(command, opt, FLOAT_VALUES, "float"))
    if action.type is int:
        return list(_numeric_cases(command, opt, INT_VALUES, "int"))
    if key in OUTPUT_FILES:
        suffix = OUTPUT_FILES[key]
        values = ["", "{tmp}/adir", f"{{tmp}}/blocker.txt/x{suffix}",
                  f"/proc/metachron-test/x{suffix}", f"{{tmp}}/fifo{suffix}"]
        return [Case(command, opt, v, "output-file", True) for v in values]
    if key in OUTPUT_DIRS:
        values = ["{tmp}/blocker.txt", "{tmp}/blocker.txt/sub", "/proc/metachron-test/sub"]
        return [Case(command, opt, v, "output-dir", True) for v in values]
    if key in INPUT_FILES:
        values = ["", "{tmp}/missing.nc", "{tmp}/adir", "{tmp}/garbage.nc"]
        if key != ("simulate", "--config"):  # an empty TOML file is valid: all defaults
            values.append("{tmp}/empty.nc")
        return [Case(command, opt, v, "input", True) for v in values]
    if key in STRINGS:
        return [Case(command, opt, v, "string", True) for v in STRINGS[key]]
    return None


def all_actions() -> Iterator[tuple[str, argparse.Action]]:
    for command, sub in subparsers().items():
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            yield command, action


def all_cases() -> list[Case]:
    cases: list[Case] = []
    for command, action in all_actions():
        cases += classify(command, action) or []
    return cases


CASES = all_cases()


def test_every_option_is_classified() -> None:
    unknown = [f"{c} {option_name(a)}" for c, a in all_actions() if classify(c, a) is None]
    assert unknown == [], "add these options to a category of this module"
    commands = {c.command for c in CASES}
    assert commands == set(subparsers()), "every sub-command needs a base invocation"
    assert len(CASES) > 300


def argv_for(case: Case, tmp: Path, run_file: Path) -> list[str]:
    argv = list(bases(tmp, run_file)[case.command])
    value = case.value.replace("{tmp}", str(tmp))
    if case.option == "run":  # the positional run file
        return [argv[0], value, *argv[2:]]
    if case.option == "target":
        return [argv[0], value, *argv[2:]]
    spellings = {case.option, *(a for a in _aliases(case.command, case.option))}
    for i, word in enumerate(argv):
        if word in spellings:
            del argv[i:i + 2]
            break
    return [*argv, f"{case.option}={value}"]


def _aliases(command: str, option: str) -> list[str]:
    for action in subparsers()[command]._actions:
        if option in action.option_strings:
            return list(action.option_strings)
    return []


@pytest.fixture(scope="module")
def run_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A valid run file (synthetic open chain of 3, 20 time units) for analyze and plot."""
    path = tmp_path_factory.mktemp("input") / "in.nc"
    write_run(make_run(np.zeros(3), t_end=20.0, record_every=0.04, bc="open"), path)
    return path


def prepare(tmp: Path) -> None:
    """Things some values point to: a file to block a folder, a directory, bad inputs."""
    (tmp / "blocker.txt").write_text("a regular file where a folder is expected\n")
    (tmp / "adir").mkdir()
    (tmp / "garbage.nc").write_bytes(b"\x89HDF but not really" * 50)
    (tmp / "empty.nc").write_bytes(b"")
    for suffix in (".nc", ".png"):
        os.mkfifo(tmp / f"fifo{suffix}")


def files_under(tmp: Path) -> set[Path]:
    return {p for p in tmp.rglob("*") if p.is_file()}


def spellings(option: str) -> set[str]:
    bare = option.lstrip("-")
    return {option, bare, bare.replace("-", "_")}


def check_refusal(case: Case, rc: int, err: str, value: str) -> None:
    assert rc == 2, f"{case.id}: exit {rc}, stderr {err!r}"
    assert "Traceback" not in err
    lines = err.rstrip("\n").splitlines()
    assert lines, f"{case.id}: nothing on stderr"
    first = lines[0]
    prefix = f"metachron {case.command}: error: "
    assert first.startswith(prefix), f"{case.id}: {err!r}"
    if first.startswith(prefix + "argument ") or "unrecognized arguments" in first:
        # argparse's own error: the message, then a pointer to the sub-command's help
        assert lines[1:] == [f"(see 'metachron {case.command} --help')"], err
    else:
        assert len(lines) == 1, f"{case.id}: not one line: {err!r}"
    names = spellings(case.option)
    if case.kind in ("input", "output-file", "output-dir"):
        names |= {value, str(Path(value)), str(Path(value).parent)}
    if case.option == "--scheduler":
        names.add("Dask scheduler")
    assert any(n and n in first for n in names), f"{case.id}: option not named: {first!r}"
    if case.kind in ("float", "int") and "argument " not in first:
        assert " is not allowed: " in first, f"{case.id}: no allowed range: {first!r}"


def invoke(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str,
                                                                          list[str]]:
    """Run the CLI in-process; argparse errors exit through SystemExit."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            rc = main(argv)
        except SystemExit as exc:
            rc = exc.code if isinstance(exc.code, int) else 1
    out, err = capsys.readouterr()
    return rc, out, err, [f"{w.category.__name__}: {w.message}" for w in caught]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_invalid_value(case: Case, tmp_path: Path, run_file: Path,
                       capsys: pytest.CaptureFixture[str],
                       monkeypatch: pytest.MonkeyPatch) -> None:
    prepare(tmp_path)
    monkeypatch.chdir(tmp_path)  # relative outputs land here

    def accepted(*args: object, **kwargs: object) -> None:
        raise _Accepted(ACCEPTED)

    if case.command == "reproduce":
        monkeypatch.setattr(ensemble_run, "execute", accepted)
    before = files_under(tmp_path)
    argv = argv_for(case, tmp_path, run_file)
    value = argv[-1].split("=", 1)[1] if argv[-1].startswith("--") else argv[1]
    rc, _, err, caught = invoke(argv, capsys)
    assert caught == [], f"{case.id}: warnings {caught}"
    if not case.must_refuse and (rc in OK_STATUS.get(case.command, {0})
                                 or (rc == 2 and ACCEPTED in err)):
        assert "Traceback" not in err
        return  # a legitimate value, run to a normal end
    check_refusal(case, rc, err, value)
    assert files_under(tmp_path) == before, f"{case.id}: files written by a refused command"


# -- config keys -------------------------------------------------------------------------

TOML_VALUES = ('"abc"', '""', "nan", "inf", "-inf", "-1", "0", "1e308", "[]", "{}", "true")
CONFIG_ZERO_OK = {"eps", "seed", "coupling_decay", "noise", "freq_spread", "asymmetry"}
CONFIG_BASE = {"model": {"n_flagella": "2", "bc": '"open"'}, "run": {"t_end": "0.4"}}
CONFIG_CASES = [(table, f.name, v) for table, cls in (("model", ModelParams),
                                                       ("run", RunSettings))
                for f in fields(cls) for v in TOML_VALUES]


@pytest.mark.parametrize(("table", "key", "value"), CONFIG_CASES,
                         ids=[f"[{t}].{k}={v}" for t, k, v in CONFIG_CASES])
def test_invalid_config_value(table: str, key: str, value: str, tmp_path: Path,
                              capsys: pytest.CaptureFixture[str]) -> None:
    tables = {t: dict(entries) for t, entries in CONFIG_BASE.items()}
    tables[table][key] = value
    text = "".join(f"[{t}]\n" + "".join(f"{k} = {v}\n" for k, v in entries.items())
                   for t, entries in tables.items())
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    out = tmp_path / "r.nc"
    rc, _, err, caught = invoke(["simulate", "--no-progress", "--config", str(cfg),
                                 "--out", str(out)], capsys)
    assert caught == []
    if value == "0" and key in CONFIG_ZERO_OK:
        assert rc == 0, err
        return
    assert rc == 2, f"[{table}].{key} = {value}: exit {rc}, {err!r}"
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("metachron simulate: error: ")
    assert key in lines[0], lines[0]
    assert "Traceback" not in err
    assert not out.exists()


# -- output locations that cannot be written, even by root ---------------------------------

@pytest.mark.parametrize("where", ["under-a-file", "proc", "fifo"])
def test_unwritable_output_refused_before_computing(where: str, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str],
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    # chmod does not stop root: a path under a regular file, /proc (no new files there) and a
    # FIFO under the final name are refused by check_writable before any time step
    import metachron.simulate as simulate_module  # the command imports it when it runs

    (tmp_path / "blocker.txt").write_text("x")
    os.mkfifo(tmp_path / "fifo.nc")
    out = {"under-a-file": tmp_path / "blocker.txt" / "run.nc",
           "proc": Path("/proc/metachron-test/run.nc"), "fifo": tmp_path / "fifo.nc"}[where]
    calls: list[int] = []
    monkeypatch.setattr(simulate_module, "simulate", lambda *a, **k: calls.append(1))
    rc, _, err, _ = invoke(["simulate", "--n-flagella", "2", "--t-end", "1000",
                            "--out", str(out)], capsys)
    assert rc == 2
    assert calls == []  # refused before the (long) run
    assert err.count("\n") == 1
    assert err.startswith("metachron simulate: error: ")
    assert str(out.parent) in err or str(out) in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["blocker.txt", "fifo.nc"]



# -- a full disk ---------------------------------------------------------------------------

@contextlib.contextmanager
def file_size_limit(nbytes: int) -> Iterator[None]:
    """Writes past ``nbytes`` fail (EFBIG), as on a full disk; root is limited too."""
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    handler = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
        signal.signal(signal.SIGXFSZ, handler)


def test_full_disk_refused_before_computing(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    import metachron.simulate as simulate_module  # the command imports it when it runs

    calls: list[int] = []
    monkeypatch.setattr(simulate_module, "simulate", lambda *a, **k: calls.append(1))
    out = tmp_path / "run.nc"
    with file_size_limit(PROBE_BYTES // 2):  # not even the probe fits
        rc, _, err, _ = invoke(["simulate", "--n-flagella", "30", "--t-end", "1000",
                                "--out", str(out)], capsys)
    assert rc == 2
    assert calls == []
    assert err.count("\n") == 1
    assert err.startswith(f"metachron simulate: error: cannot write to {str(tmp_path)!r}: ")
    assert list(tmp_path.iterdir()) == []


def test_disk_full_at_the_end_leaves_no_file_and_one_line(tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]
                                                          ) -> None:
    # the run file (41 frames x 4 x 80 doubles, 105 kB) does not fit in 100 kB: HDF5 fails
    # inside netCDF4 ("NetCDF: HDF error", a RuntimeError), reported in one line
    out = tmp_path / "run.nc"
    with file_size_limit(100_000):
        rc, _, err, _ = invoke(["simulate", "--n-flagella", "4", "--bc", "open", "--t-end", "2",
                                "--no-progress", "--out", str(out)], capsys)
    assert rc == 2
    assert err.count("\n") == 1
    assert err.startswith(f"metachron simulate: error: cannot write {str(out)!r}: ")
    assert "is the disk full?" in err
    assert list(tmp_path.iterdir()) == []  # the temporary file is gone too


def test_disk_full_during_checkpoints_keeps_the_last_one_and_resumes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # the frame log beside the checkpoint grows: the append that no longer fits fails, naming
    # the file, the previous checkpoint stays whole, and --resume (space freed) ends as an
    # uninterrupted run
    out = tmp_path / "run.nc"
    argv = ["simulate", "--n-flagella", "4", "--bc", "open", "--t-end", "2", "--no-progress",
            "--checkpoint-every", "0.2", "--out", str(out)]
    with file_size_limit(80_000):  # the probe (64 kB) and the first checkpoints fit
        rc, _, err, _ = invoke(argv, capsys)
    assert rc == 2
    assert err.count("\n") == 1
    assert "File too large" in err
    ckpt = checkpoint_path_for(out)
    assert "run.checkpoint.frames" in err  # the message names the file
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.checkpoint.frames", ckpt.name]
    kept = read_checkpoint(ckpt)[0]["step"]
    assert 0 < kept < 1000
    rc, _, err, _ = invoke([*argv, "--resume"], capsys)
    assert rc == 0, err
    whole = simulate(ModelParams(n_flagella=4, bc="open"), 2.0)
    assert np.array_equal(read_run(out)["h"].values, whole.h)


def test_real_process_full_disk_and_bad_value(tmp_path: Path) -> None:
    """Through the console script: stderr is exactly one line (no warning, no HDF5 trace)."""
    exe = Path(sys.executable).parent / "metachron"
    command = [str(exe)] if exe.exists() else [sys.executable, "-m", "metachron.cli.main"]
    env = {**os.environ, "PYTHONWARNINGS": "default"}

    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, resource.RLIM_INFINITY))

    proc = subprocess.run([*command, "simulate", "--n-flagella", "4", "--bc", "open",
                           "--t-end", "2", "--c=1e308", "--out", str(tmp_path / "a.nc")],
                          capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [
        "metachron simulate: error: c = 1e+308 is not allowed: must be in (0, 1000] "
        "(upwind advection towards +xi)"]
    proc = subprocess.run([*command, "simulate", "--n-flagella", "4", "--bc", "open",
                           "--t-end", "2", "--out", str(tmp_path / "b.nc")],
                          capture_output=True, text=True, env=env, timeout=300,
                          preexec_fn=limit)
    assert proc.returncode == 2
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("metachron simulate: error: cannot write ")
    assert list(tmp_path.iterdir()) == []


# -- a numerical blow-up -------------------------------------------------------------------

def test_too_large_amplitude_refuses_an_ensemble_before_its_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "ens"
    rc, _, err, _ = invoke(["ensemble", "--n-flagella", "4,8", "--samples", "2", "--t-max", "4",
                            "--amplitude", "1e-3", "--workers", "1", "--no-progress",
                            "--out", str(out)], capsys)
    assert rc == 2
    line = err.strip()
    assert "\n" not in line
    assert line.startswith("metachron ensemble: error: amplitude = 0.001 is not allowed: "
                           "must be <= ")
    assert "for sbdf2 at dt = 0.004" in line
    assert list(tmp_path.iterdir()) == []


def test_blow_up_in_an_ensemble_is_recorded_with_time_parameters_and_advice(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # passes the start-up probe but blows up in saturated beating (ring gain 10 at dt = 0.01
    # on L = 30); the samples are recorded as failed with the time, dt, the parameters and
    # "try a smaller dt"
    out = tmp_path / "ens"
    rc, stdout, err, _ = invoke(["ensemble", "--n-flagella", "4", "--samples", "2",
                                 "--t-max", "6", "--length", "30", "--c", "0.05", "--eps",
                                 "0.45", "--dt", "0.01", "--workers", "1",
                                 "--no-progress", "--json", "--out", str(out)], capsys)
    assert rc == 1, err  # the ensemble ran to its end, but a failed sample is an exit status
    assert err.startswith("metachron ensemble: 2 sample(s) failed")
    report = json.loads(stdout)
    assert (report["computed"], report["failed"]) == (2, 2)
    summary = read_summary(out)
    assert list(summary["status"]) == ["failed", "failed"]
    for error in summary["error"]:
        assert error.startswith("SimulationBlowUp: the solution became non-finite by t = ")
        assert "dt = 0.01" in error
        assert "length=30.0" in error
        assert "eps=0.45" in error
        assert error.endswith("; try a smaller dt")


def test_closed_output_pipe_exits_quietly_with_the_sigpipe_status() -> None:
    """``metachron ... --json | head``: the reader leaves after 10 bytes of a 1.2 MB answer.

    Before the fix the command printed "error: [Errno 32] Broken pipe" and exited 2.
    """
    from metachron.cli.main import CLOSED_PIPE_STATUS

    proc = subprocess.Popen(
        [sys.executable, "-m", "metachron.cli.main", "stability", "--n-flagella", "200",
         "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None
    assert proc.stderr is not None
    assert len(proc.stdout.read(10)) == 10
    proc.stdout.close()
    err = proc.stderr.read()
    assert proc.wait(timeout=120) == CLOSED_PIPE_STATUS == 141
    assert err == b""
