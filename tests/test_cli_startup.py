"""Start-up cost of the command line (issue 20): what is imported before a command works.

``import metachron``, ``metachron --help``/``--version``, ``metachron COMMAND --help`` and a
command refused for bad input must not import the heavy stack (matplotlib, Dask, numba, xarray).
Each case runs in a fresh interpreter and reads its ``sys.modules``.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("matplotlib", "dask", "distributed", "numba", "xarray", "pandas", "netCDF4")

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
