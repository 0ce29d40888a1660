"""Start-up cost of the command line (issue 20): what is imported before a command works.

``import metachron``, ``metachron --help``/``--version``, ``metachron COMMAND --help`` and a
command refused for bad input must not import the heavy stack (matplotlib, Dask, numba, xarray,
scipy); a command that never uses Dask, run as the `metachron` program, writes its files with
Dask hidden from xarray.
Each case runs in a fresh interpreter and reads its ``sys.modules``.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("matplotlib", "dask", "distributed", "numba", "xarray", "pandas", "netCDF4", "scipy")

PROBE = """
import json, sys
argv = json.loads(sys.argv[1])
if argv is None:
    import metachron
else:
    from metachron.cli.main import main
    try:
        status = main(argv)
    except SystemExit as exc:
        status = exc.code
heavy = json.loads(sys.argv[2])
print(json.dumps(sorted(m for m in heavy if m in sys.modules)))
"""


def loaded(argv: list[str] | None, tmp_path: object = None) -> list[str]:
    """The heavy top-level packages in ``sys.modules`` after running ``argv`` (None: import)."""
    proc = subprocess.run(
        [sys.executable, "-c", PROBE, json.dumps(argv), json.dumps(HEAVY)],
        capture_output=True, text=True, check=True, timeout=120,
    )
    result: list[str] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


def test_import_metachron_is_light() -> None:
    assert loaded(None) == []


@pytest.mark.parametrize("argv", [["--help"], ["--version"]])
def test_top_level_help_and_version_are_light(argv: list[str]) -> None:
    assert loaded(argv) == []


LIGHT_HELP = ("demo", "simulate", "analyze", "plot", "stability", "phase-model",
              "phase-reduce", "reproduce", "sweep", "twisted", "chevron")


@pytest.mark.parametrize("command", LIGHT_HELP)
def test_command_help_is_light(command: str) -> None:
    assert loaded([command, "--help"]) == []


def test_ensemble_help_is_light() -> None:
    assert loaded(["ensemble", "--help"]) == []


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--eps", "5", "--out", "never.nc"],
        ["simulate", "--t-end", "-1", "--out", "never.nc"],
        ["simulate", "--scheme", "rk45", "--out", "never.nc"],
        ["demo", "--n-flagella", "0", "--out", "never"],
        ["phase-model", "--n-flagella", "1"],
        ["stability", "--n-flagella", "1"],
        ["phase-reduce", "--n-theta", "7"],
        ["ensemble", "--n-flagella", "10", "--samples", "0", "--out", "never"],
        ["ensemble", "--n-flagella", "2", "--bc", "open", "--eps", "1.5", "--samples", "1",
         "--out", "never"],
    ],
)
def test_refusal_comes_before_the_heavy_imports(argv: list[str]) -> None:
    assert loaded(argv) == []


def test_scheme_names_known_without_the_schemes_match_the_registry() -> None:
    from metachron import config, schemes

    assert schemes.scheme_names() == config.SCHEME_NAMES
    assert config.DEFAULT_SCHEME == schemes.DEFAULT_SCHEME


def test_one_sample_limit_for_ensemble_and_phase_model() -> None:
    from metachron import config
    from metachron.ensemble import spec

    assert spec.MAX_SAMPLES is config.MAX_SAMPLES
    assert config.MAX_SAMPLES == 1_000_000


PROGRAM = """
import json, sys
sys.argv = ["metachron"] + json.loads(sys.argv[1])
from metachron.cli.main import main
status = main() if sys.argv[-1] != "--from-python" else main(sys.argv[1:-1])
imported = sorted(m for m in ("dask", "distributed", "xarray") if sys.modules.get(m))
try:
    import dask  # noqa: F401
    importable = True
except ImportError:
    importable = False
print(json.dumps([status, imported, importable]))
"""


def _program(argv: list[str]) -> list[object]:
    proc = subprocess.run([sys.executable, "-c", PROGRAM, json.dumps(argv)],
                          capture_output=True, text=True, check=True, timeout=300)
    result: list[object] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


def test_a_command_without_dask_writes_its_run_file_with_dask_hidden(tmp_path: object) -> None:
    # xarray imports dask, dask.array and dask.distributed (0.3 s) to write a netCDF file when
    # Dask is installed; the program hides them for a command that never uses Dask
    pytest.importorskip("dask")
    out = f"{tmp_path}/run.nc"
    argv = ["simulate", "--n-flagella", "4", "--t-end", "0.04", "--record-every", "0.02",
            "--out", out]
    assert _program(argv) == [0, ["xarray"], False]
    from metachron.io import read_run

    assert read_run(out).sizes["time"] == 3
    # called from Python, main hides nothing: the caller's process may use Dask afterwards
    assert _program([*argv[:-1], f"{tmp_path}/again.nc", "--from-python"]) == [
        0, ["dask", "distributed", "xarray"], True]
