"""``metachron phase-reduce`` command line."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from metachron.cli.main import main
from metachron.phase.coupling_function import CouplingFunction


@pytest.fixture(scope="module")
def outputs(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path, Path]:
    tmp = tmp_path_factory.mktemp("pr")
    out, plots = tmp / "gamma.nc", tmp / "plots"
    capture = tmp / "stdout.json"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(
            ["phase-reduce", "--n-theta", "128", "--json", "--out", str(out), "--plot", str(plots)]
        )
    assert rc == 0
    capture.write_text(buf.getvalue())
    return json.loads(buf.getvalue()), out, plots


def test_json_has_the_documented_numbers(outputs: tuple[dict, Path, Path]) -> None:
    d, _, _ = outputs
    assert d["gamma0"] == pytest.approx(1.0, abs=1e-10)
    assert d["period"] == pytest.approx(2.0 * math.pi / d["omega"], rel=1e-14)
    assert d["alpha_over_pi"] == pytest.approx(d["alpha"] / math.pi, rel=1e-14)
    assert d["floquet_multipliers"][0] == pytest.approx(1.0, abs=1e-9)
    assert d["gamma_fourier"]["order"] == 8
    for key in (
        "A",
        "first_harmonic_share",
        "closure_error",
        "adjoint_residual",
        "normalization_deviation",
        "wall_seconds",
    ):
        assert isinstance(d[key], float)


def test_netcdf_is_readable_as_gamma_file(outputs: tuple[dict, Path, Path]) -> None:
    d, out, _ = outputs
    gamma = CouplingFunction.load(out)
    assert list(gamma.cos_coeffs) == pytest.approx(d["gamma_fourier"]["cos"], abs=1e-15)
    assert gamma.first_harmonic()[1] == pytest.approx(d["alpha"], abs=1e-12)
    assert not list(out.parent.glob("*.tmp"))


def test_plots_are_written(outputs: tuple[dict, Path, Path]) -> None:
    _, _, plots = outputs
    for name in ("limit_cycle.png", "adjoint.png", "gamma.png"):
        assert (plots / name).stat().st_size > 1000


def test_non_beating_flagellum_exits_2_with_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["phase-reduce", "--length", "6"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    assert "does not beat" in err
    assert "length = 6" in err


@pytest.mark.parametrize("argv", [["--n-theta", "7"], ["--order", "0"], ["--order", "200"]])
def test_bad_options_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["phase-reduce", *argv]) == 2
    assert "is not allowed" in capsys.readouterr().err
