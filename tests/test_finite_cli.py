"""``metachron twisted``: JSON keys, the waveform file, branches, refusals."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from metachron.cli.main import main

KEYS = {"omega", "period", "tau", "psi0", "closure_error", "bloch", "max_growth_rate", "stable",
        "format_version"}


def test_one_state_json_and_waveform(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "state.nc"
    rc = main(["twisted", "--n-flagella", "6", "--winding", "1", "--dx", "0.3",
               "--closure-steps", "1024", "--json", "--out", str(out)])
    d = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert set(d) >= KEYS
    assert d["format_version"] == 1
    assert d["period"] == pytest.approx(2 * math.pi / d["omega"], rel=1e-14)
    assert d["psi0"] == pytest.approx(2 * math.pi / 6, rel=1e-14)
    assert d["tau"] == pytest.approx(d["psi0"] / d["omega"], rel=1e-14)
    assert [b["k"] for b in d["bloch"]] == list(range(6))
    rates = [b["growth_rate"] for b in d["bloch"]]
    assert d["max_growth_rate"] == max(rates)
    assert d["stable"] == (max(rates) < d["stable_tolerance"])
    assert d["n_neutral"] == 1
    assert d["closure_error"] < 1e-3
    with xr.open_dataset(out) as ds:
        assert ds.sizes["time"] == 128
        assert ds.attrs["format_version"] == 1
        assert ds.attrs["omega"] == d["omega"]
        assert "metachron twisted" in ds.attrs["command"]
        # the file's waveform closes on itself: H(T) = H(0) (harmonic series)
        np.testing.assert_allclose(ds["growth_rate"].values, rates)


def test_branches_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out, plot = tmp_path / "branches.nc", tmp_path / "branches.png"
    rc = main(["twisted", "--n-flagella", "6", "--winding", "0:1", "--eps", "0.1:0.3:3",
               "--dx", "0.3", "--harmonics", "15", "--json", "--out", str(out), "--plot",
               str(plot)])
    d = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert plot.stat().st_size > 0
    with xr.open_dataset(out) as ds:
        assert ds["omega"].dims == ("n", "eps")
        np.testing.assert_allclose(ds["eps"].values, [0.1, 0.2, 0.3], atol=1e-15)
        omega = ds["omega"].sel(n=0).values
    # the in-phase branch is Eq. 8 at every eps
    np.testing.assert_allclose(omega * (1 - 2 * np.array([0.1, 0.2, 0.3])),
                               omega[0] * (1 - 0.2), rtol=1e-10)
    assert d["windings"] == [0, 1]


@pytest.mark.parametrize(
    ("argv", "name"),
    [(["--winding", "4"], "winding"), (["--winding", "x"], "--winding"),
     (["--eps", "0.5"], "eps"), (["--eps", "0.3:0.1:3"], "--eps"),
     (["--harmonics", "1"], "n_harmonics"), (["--closure-steps", "3"], "--closure-steps"),
     (["--plot", "p.png"], "--plot"), (["--n-flagella", "1001"], "--n-flagella")],
)
def test_refusals(capsys: pytest.CaptureFixture[str], tmp_path: Path, argv: list[str],
                  name: str) -> None:
    out = tmp_path / "x.nc"
    rc = main(["twisted", "--n-flagella", "6", "--dx", "0.3", "--out", str(out), *argv])
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.strip().splitlines()) == 1
    assert name in err
    assert not out.exists()
