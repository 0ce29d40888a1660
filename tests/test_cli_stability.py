"""Tests of ``metachron stability`` / ``metachron phase-model`` and the theory figures."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from metachron.cli.main import main
from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.stability import twisted_state_stability
from metachron.phase.twisted import fit_discrete_gaussian
from metachron.plotting.theory import (
    plot_collective_frequency,
    plot_continuum_coefficients,
    plot_growth_rates,
    plot_stable_counts,
    plot_winding_histogram,
)


def _json(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[int, dict]:
    rc = main(argv)
    out = capsys.readouterr().out
    return rc, json.loads(out)


def test_json_default_gamma(capsys: pytest.CaptureFixture[str]) -> None:
    rc, d = _json(capsys, ["stability", "--n-flagella", "12", "--json"])
    assert rc == 0
    assert d["stable_winding_numbers"] == [-2, -1, 0, 1, 2]
    assert d["marginal_winding_numbers"] == [-3, 3]
    assert d["n_stable"] == 5
    assert d["parameters"]["first_harmonic_alpha"] == pytest.approx(-0.3 * math.pi, abs=1e-14)
    assert d["parameters"]["eps"] == 0.4
    rates = {e["n"]: e for e in d["growth_rates"]}
    assert sorted(rates) == list(range(-5, 7))
    assert len(rates[1]["real"]) == 6
    # Re Lambda_k for k = 1: -2 eps omega cos(alpha) cos(psi0) (1 - cos(2 pi/12))
    expected = -2 * 0.44 * math.cos(-0.3 * math.pi) * math.cos(math.pi / 6) \
        * (1 - math.cos(math.pi / 6))
    assert rates[1]["real"][0] == pytest.approx(expected, rel=1e-12)
    assert rates[1]["max_real"] == pytest.approx(expected, rel=1e-12)


def test_alpha_options_and_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    rc1, d1 = _json(capsys, ["stability", "--n-flagella", "10", "--alpha", "-0.5", "--A", "2",
                             "--eps", "0.1", "--omega", "5", "--json"])
    rc2, d2 = _json(capsys, ["stability", "--n-flagella", "10", "--alpha-over-pi",
                             str(-0.5 / math.pi), "--A", "2", "--eps", "0.1", "--omega", "5",
                             "--json"])
    assert rc1 == rc2 == 0
    assert d1["growth_rates"][3]["real"] == pytest.approx(d2["growth_rates"][3]["real"],
                                                          rel=1e-12)
    path = tmp_path / "g.nc"
    CouplingFunction.sinusoidal(2.0, -0.5).to_dataset().to_netcdf(path)
    rc3, d3 = _json(capsys, ["stability", "--n-flagella", "10", "--gamma", str(path),
                             "--eps", "0.1", "--omega", "5", "--json"])
    assert rc3 == 0
    assert d3["growth_rates"][3]["real"] == pytest.approx(d1["growth_rates"][3]["real"],
                                                          abs=1e-14)


def test_no_stable_state_exits_one(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["stability", "--n-flagella", "9", "--alpha-over-pi", "-0.5", "--json"])
    captured = capsys.readouterr()
    assert rc == 1
    d = json.loads(captured.out)
    assert d["stable_winding_numbers"] == []
    assert d["has_stable_state"] is False
    assert "no twisted state is linearly stable" in captured.err


def test_table_output(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["stability", "--n-flagella", "8"]) == 0
    out = capsys.readouterr().out
    assert "stable: [-1, 0, 1]  (3 states)" in out
    assert "marginal: [-2, 2]" in out


@pytest.mark.parametrize(("argv", "needle"), [
    (["--n-flagella", "1"], "--n-flagella = 1"),
    (["--n-flagella", "6", "--A", "-1"], "--A = -1.0"),
    (["--n-flagella", "6", "--eps", "nan"], "--eps"),
    (["--n-flagella", "6", "--gamma", "/no/such/file.nc"], "does not exist"),
    (["--n-flagella", "6", "--gamma", "g.nc", "--A", "1"], "--A/--alpha"),
])
def test_bad_input_exit_two(capsys: pytest.CaptureFixture[str], argv: list[str],
                            needle: str) -> None:
    assert main(["stability", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert needle in err
    assert "Traceback" not in err


def test_malformed_gamma_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "bad.nc"
    xr.Dataset({"gamma_cos": ("harmonic", [0.0, 1.0])}).to_netcdf(path)
    assert main(["stability", "--n-flagella", "6", "--gamma", str(path)]) == 2
    assert "missing variable(s) gamma_sin" in capsys.readouterr().err


def test_plot_written(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "rates.png"
    assert main(["stability", "--n-flagella", "12", "--plot", str(path)]) == 0
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*.tmp"))


def test_phase_model_cli(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "pm.nc"
    rc, d = _json(capsys, ["phase-model", "--n-flagella", "6", "10", "--samples", "5",
                           "--seed", "3", "--t-max", "3000", "--out", str(out), "--json"])
    assert rc == 0
    assert [r["n_flagella"] for r in d["results"]] == [6, 10]
    with xr.open_dataset(out) as ds:
        assert ds.sizes["run"] == 10
        assert list(ds["size"].values) == [6, 10]
        q6 = ds["winding"].values[ds["n_flagella"].values == 6]
        assert sum(d["results"][0]["winding_counts"].values()) == 5
        assert d["results"][0]["share_nonzero"] == pytest.approx(np.count_nonzero(q6) / 5)
    assert main(["phase-model", "--n-flagella", "6", "--samples", "0"]) == 2
    assert "--samples = 0" in capsys.readouterr().err


def test_figures_build() -> None:
    g = CouplingFunction.sinusoidal(1.0, -0.3 * math.pi)
    res = twisted_state_stability(g, 12)
    fig = plot_growth_rates(res)
    # one line per winding number plus three legend proxies and the zero line
    assert len(fig.axes[0].lines) == 12 + 3 + 1
    assert len(plot_stable_counts(g, range(2, 20)).axes) == 1
    assert len(plot_continuum_coefficients(g).axes[0].lines) == 4
    assert len(plot_collective_frequency(g).axes) == 2
    q = np.array([0, 0, 1, -1, 2])
    hist = plot_winding_histogram(q, fit_discrete_gaussian(q))
    heights = [p.get_height() for p in hist.axes[0].patches]
    np.testing.assert_allclose(heights, [0.0, 0.2, 0.4, 0.2, 0.2, 0.0])
