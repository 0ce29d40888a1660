"""``metachron stability`` and ``metachron phase-model`` on carpets (``--lattice --shape``)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
import xarray as xr

from metachron.cli.main import main
from metachron.ensemble import EnsembleSpec
from metachron.lattice import Lattice
from metachron.params import ModelParams
from metachron.phase.carpet import hex_stability_condition
from metachron.phase.coupling_function import CouplingFunction


def _json(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[int, dict[str, Any]]:
    capsys.readouterr()
    rc = main(argv)
    return rc, json.loads(capsys.readouterr().out)


@pytest.mark.parametrize(("shape", "gamma"), [
    ((8, 12), []),
    ((6, 10), ["--alpha-over-pi", "-0.1", "--A", "2"]),
    ((5, 16), ["--alpha-over-pi", "-0.45"]),
])
def test_square_stable_set_is_the_1d_condition_per_axis(
        capsys: pytest.CaptureFixture[str], shape: tuple[int, int], gamma: list[str]) -> None:
    rows, cols = shape
    common = [*gamma, "--eps", "0.2", "--json"]
    rc, carpet = _json(capsys, ["stability", "--lattice", "square", "--shape",
                                f"{rows}x{cols}", *common])
    assert rc == 0
    _, ring_r = _json(capsys, ["stability", "--n-flagella", str(rows), *common])
    _, ring_c = _json(capsys, ["stability", "--n-flagella", str(cols), *common])
    expected = sorted([m, n] for m in ring_r["stable_winding_numbers"]
                      for n in ring_c["stable_winding_numbers"])
    assert sorted(carpet["stable_wave_vectors"]) == expected
    assert len(expected) >= 4  # a real product, not the in-phase state alone
    assert len(carpet["states"]) == rows * cols
    # the growth rate of a stable state is the larger of its two rings' (Re lambda is a sum)
    rates_r = {s["n"]: s["max_real"] for s in ring_r["growth_rates"]}
    rates_c = {s["n"]: s["max_real"] for s in ring_c["growth_rates"]}
    for s in carpet["states"]:
        if [s["m"], s["n"]] in expected:
            assert s["max_real"] == pytest.approx(max(rates_r[s["m"]], rates_c[s["n"]]),
                                                  rel=1e-12)


def test_square_growth_rate_in_closed_form(capsys: pytest.CaptureFixture[str]) -> None:
    rc, d = _json(capsys, ["stability", "--lattice", "square", "--shape", "8x12", "--eps",
                           "0.2", "--json"])
    assert rc == 0
    # Gamma = -sin(psi - 0.3 pi): Re lambda = -2 eps omega cos(alpha) sum_axis cos(phi) (1 -
    # cos beta); (1, 1) is least stable along the rows of 12 (cos(2 pi/12)(1 - cos(2 pi/12)))
    state = next(s for s in d["states"] if (s["m"], s["n"]) == (1, 1))
    factor = -2 * 0.2 * 1.1 * math.cos(-0.3 * math.pi)
    expected = max(factor * math.cos(2 * math.pi / k) * (1 - math.cos(2 * math.pi / k))
                   for k in (8, 12))
    assert state["max_real"] == pytest.approx(expected, rel=1e-12)
    assert state["status"] == "stable"
    assert d["has_stable_state"] is True


def test_hex_stable_set_follows_the_derived_condition(capsys: pytest.CaptureFixture[str]) -> None:
    rc, d = _json(capsys, ["stability", "--lattice", "hex", "--shape", "6x6", "--eps", "0.1",
                           "--json"])
    assert rc == 0
    lattice = Lattice("hex", (6, 6))
    gamma = CouplingFunction.sinusoidal(1.0, -0.3 * math.pi)
    derived = sorted([s["m"], s["n"]] for s in d["states"]
                     if hex_stability_condition(gamma, lattice, s["m"], s["n"])[0])
    assert sorted(d["stable_wave_vectors"]) == derived
    assert [0, 0] in derived


def test_phase_model_one_row_carpet_is_the_ring(capsys: pytest.CaptureFixture[str]) -> None:
    flags = ["--samples", "10", "--seed", "4", "--t-max", "4000", "--json"]
    rc1, ring = _json(capsys, ["phase-model", "--n-flagella", "20", *flags])
    rc2, row = _json(capsys, ["phase-model", "--lattice", "square", "--shape", "1x20", *flags])
    assert rc1 == rc2 == 0
    windings = {int(k): v for k, v in ring["results"][0]["winding_counts"].items()}
    waves = {w["wave_vector"][1]: w["count"] for w in row["results"][0]["wave_vectors"]}
    assert all(w["wave_vector"][0] == 0 for w in row["results"][0]["wave_vectors"])
    assert waves == windings
    assert sum(windings.values()) == 10
    assert len(windings) >= 3  # measured: n = -2, 0, 1, 2


def test_phase_model_carpet_uses_the_ensembles_seeds(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "pm.nc"
    rc, d = _json(capsys, ["phase-model", "--lattice", "square", "--shape", "4x6,6x6",
                           "--samples", "3", "--seed", "11", "--eps", "0.2", "--t-max", "3000",
                           "--out", str(out), "--json"])
    assert rc == 0
    spec = EnsembleSpec(lattice="square", shapes=((4, 6), (6, 6)), samples=3, master_seed=11,
                        model=ModelParams(eps=0.2))
    with xr.open_dataset(out) as ds:
        assert [int(s) for s in ds["seed"].values] == [s.seed for s in spec.sample_specs()]
        assert list(ds["shape"].values) == ["4x6"] * 3 + ["6x6"] * 3
    results = {r["shape"]: r for r in d["results"]}
    assert set(results) == {"4x6", "6x6"}
    for r in results.values():
        assert sum(s["count"] for s in r["states"].values()) == 3
        assert [0, 0] in r["stable_wave_vectors"]


@pytest.mark.parametrize(("argv", "message"), [
    (["stability", "--lattice", "square", "--shape", "0x8", "--eps", "0.2"],
     "shape rows = 0 is not allowed"),
    (["stability", "--lattice", "square", "--shape", "8x8", "--eps", "0.25"],
     "eps = 0.25 is not allowed: must satisfy 0 <= eps < 0.25 = 1/lambda_max(A)"),
    (["stability", "--lattice", "hex", "--shape", "8x8", "--eps", "0.2"],
     "eps = 0.2 is not allowed: must satisfy 0 <= eps < 0.166667"),
    (["stability", "--lattice", "square", "--shape", "8x8", "--n-flagella", "8"],
     "--n-flagella = 8 is not allowed: not with --lattice square"),
    (["stability", "--lattice", "square", "--eps", "0.2"],
     "--shape = None is not allowed: is required with --lattice square"),
    (["stability", "--shape", "8x8"], "--shape = '8x8' is not allowed: needs --lattice"),
    (["stability", "--lattice", "square", "--shape", "8x8", "--eps", "0.2", "--plot",
      "x.png"], "--plot = 'x.png' is not allowed: only for a ring"),
    (["phase-model", "--lattice", "hex", "--shape", "8x8", "--eps", "0.1", "--bc", "open"],
     "a hexagonal lattice needs periodic boundaries on both axes"),
    (["phase-model", "--lattice", "square", "--shape", "8x0", "--eps", "0.1"],
     "shape cols = 0 is not allowed"),
    (["phase-model", "--lattice", "square", "--shape", "8x8"],
     "eps = 0.4 is not allowed: must satisfy 0 <= eps < 0.25"),
    (["phase-model", "--lattice", "square", "--shape", "8x8", "--eps", "0.1", "--asymmetry",
      "0.2"], "--asymmetry = 0.2 is not allowed: must be 0 on a carpet"),
    (["phase-model", "--lattice", "square", "--shape", "8x8", "--eps", "0.1", "--n-flagella",
      "8"], "--n-flagella = '8' is not allowed"),
    (["phase-model", "--samples", "3"], "--n-flagella = None is not allowed: is required"),
])
def test_carpet_theory_refusals_in_one_line(capsys: pytest.CaptureFixture[str],
                                            argv: list[str], message: str) -> None:
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert message in err[0]
