"""``metachron sweep --noise --freq-spread --asymmetry``: the extensions of issue 17 as axes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from metachron.cli.main import main
from metachron.ensemble import AnalysisSettings, EnsembleSpec, run_ensemble
from metachron.params import ModelParams
from metachron.sweep import read_sweep

T_MAX = 8.0


def test_sweep_over_asymmetry_equals_the_ensembles(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sw"
    status = main(["sweep", "--n-flagella", "6", "--asymmetry=-0.2,0.2", "--freq-spread",
                   "0.02", "--noise", "1e-4", "--samples", "1", "--seed", "5", "--t-max",
                   str(T_MAX), "--no-stop", "--workers", "1", "--out", str(out), "--json"])
    info = json.loads(capsys.readouterr().out)
    assert status == 0
    assert (info["points"], info["computed_points"]) == (2, 2)
    ds = read_sweep(out)
    assert ds.attrs["axes"] == "n_flagella,bc,noise,freq_spread,asymmetry"
    assert ds["asymmetry"].values.tolist() == [-0.2, 0.2]
    omegas = []
    for a in (-0.2, 0.2):
        spec = EnsembleSpec(n_flagella=(6,), samples=1, master_seed=5, t_max=T_MAX,
                            model=ModelParams(asymmetry=a, freq_spread=0.02, noise=1e-4),
                            analysis=AnalysisSettings(stop_on_convergence=False))
        frame = run_ensemble(spec, tmp_path / f"e{a}", workers=1, progress=False).summary
        cell = ds.sel(n_flagella=6, bc="periodic", asymmetry=a).squeeze()
        # bit-identical: the sweep's cell is the ensemble run at that point
        np.testing.assert_array_equal(cell["omega"].values, frame["omega"].to_numpy())
        omegas.append(frame["omega"].to_numpy())
    assert not np.array_equal(omegas[0], omegas[1])  # the axis reaches the samples


def test_sweep_refuses_an_asymmetry_out_of_range(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    status = main(["sweep", "--n-flagella", "6", "--asymmetry", "0.5,1.0", "--samples", "1",
                   "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1
    assert "asymmetry = 1.0 is not allowed" in err
    assert "-1 < a < 1" in err
    assert not (tmp_path / "x").exists()
