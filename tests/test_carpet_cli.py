"""Carpets from the command line: simulate, analyze (--json) and plot."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from _synthetic_runs import OMEGA, make_run
from metachron.io import read_run, write_run
from metachron.lattice import Lattice
from metachron.model import ArrayModel
from metachron.observables import analyze
from metachron.observables.carpet import CARPET_STATES
from metachron.observables.carpet_run import analyze_carpet_run, free_end_phases
from metachron.params import ModelParams
from metachron.simulate import simulate
from test_cli_simulate import run_cli


def synthetic_carpet(lattice: Lattice, phase: np.ndarray, t_end: float = 30.0) -> xr.Dataset:
    """A run file of ``lattice`` whose site ``i`` beats as ``beat(t + phase_i / OMEGA)``: its
    phase field is ``OMEGA t + phase`` (up to a constant)."""
    ds = make_run(np.asarray(phase) / OMEGA, t_end=t_end, record_every=0.02, bc="periodic")
    row, col = lattice.row_col(np.arange(lattice.n_sites))
    ds.attrs.update(lattice.to_attrs())
    ds.attrs["bc"] = lattice.bc[0] if lattice.bc[0] == lattice.bc[1] else ",".join(lattice.bc)
    return ds.assign_coords(row=("flagellum", row), col=("flagellum", col))


def test_simulate_a_carpet_writes_its_geometry(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "carpet.nc"
    rc, stdout, _ = run_cli(["simulate", "--lattice", "hex", "--shape", "3x4", "--eps", "0.1",
                             "--t-end", "0.1", "--no-progress", "--json", "--out", str(out)],
                            capsys)
    assert rc == 0
    assert json.loads(stdout)["params"]["shape"] == "3x4"
    ds = read_run(out)
    assert (ds.attrs["lattice"], ds.attrs["shape"], ds.attrs["n_flagella"]) == ("hex", "3x4", 12)
    np.testing.assert_array_equal(ds["col"].values, np.tile(np.arange(4), 3))


@pytest.mark.parametrize(("flags", "message"), [
    (["--lattice", "square", "--shape", "0x4"], "shape rows = 0 is not allowed"),
    (["--lattice", "square", "--shape", "4x4", "--eps", "0.25"],
     "eps = 0.25 is not allowed: must satisfy 0 <= eps < 0.25 = 1/lambda_max(A)"),
    (["--lattice", "hex", "--shape", "4x4", "--eps", "0.1", "--bc", "periodic,open"],
     "a hexagonal lattice needs periodic boundaries on both axes"),
    (["--lattice", "square", "--shape", "4x4", "--bc", "periodic;open"],
     "bc = 'periodic;open' is not allowed"),
    (["--lattice", "square", "--eps", "0.1"], "--shape = None is not allowed: is required"),
    (["--shape", "4x4"], "--shape = '4x4' is not allowed: needs --lattice square or hex"),
    (["--lattice", "square", "--shape", "4x4", "--n-flagella", "30", "--eps", "0.1"],
     "n_flagella = 30 is not allowed: must equal rows * cols = 16"),
])
def test_bad_carpets_are_refused_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                             flags: list[str], message: str) -> None:
    out = tmp_path / "bad.nc"
    rc, _, err = run_cli(["simulate", *flags, "--t-end", "0.1", "--no-progress", "--out",
                          str(out)], capsys)
    assert rc != 0
    assert message in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(("kind", "shape", "k"), [("square", (4, 6), (1, -2)),
                                                  ("hex", (6, 6), (1, 1))])
def test_analyze_json_of_a_synthetic_plane_wave(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str], kind: str,
                                                shape: tuple[int, int],
                                                k: tuple[int, int]) -> None:
    lat = Lattice(kind, shape)
    row, col = lat.row_col(np.arange(lat.n_sites))
    m, n = k
    path = write_run(synthetic_carpet(lat, 2 * np.pi * (m * row / shape[0] + n * col / shape[1])),
                     tmp_path / "wave.nc")
    rc, stdout, _ = run_cli(["analyze", str(path), "--json"], capsys)
    assert rc == 0
    report = json.loads(stdout)
    assert report["state"] == "plane-wave"
    assert report["wave_vector"] == [m, n]
    assert report["n_defects"] == 0
    assert report["converged"] is True
    assert abs(report["omega"] / OMEGA - 1) < 1e-9
    # delays: the phase step per direction over omega, exact for a plane wave
    assert report["tau_s_row"] == pytest.approx(2 * np.pi * m / shape[0] / OMEGA, rel=1e-6)
    assert report["tau_s_col"] == pytest.approx(2 * np.pi * n / shape[1] / OMEGA, rel=1e-6)
    if kind == "hex":  # (row + 1, col - 1)
        step = 2 * np.pi * (m / shape[0] - n / shape[1])
        assert report["tau_s_diag"] == pytest.approx(step / OMEGA, abs=1e-9)
    else:
        assert "tau_s_diag" not in report
    assert "free-end" in report["phase_definition"]


def test_analyze_finds_a_synthetic_defect_pair(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """``theta = arg(z - z1) - arg(z - z2)`` on an open 10x10 carpet: charges +1 at z1 and -1
    at z2, at the plaquette centres (3.5, 2.5) and (3.5, 6.5)."""
    lat = Lattice("square", (10, 10), "open")
    xy = lat.positions()
    z = xy[:, 0] + 1j * xy[:, 1]
    z1, z2 = complex(*lat.cartesian(3.5, 2.5)), complex(*lat.cartesian(3.5, 6.5))
    phase = np.angle(z - z1) - np.angle(z - z2)
    path = write_run(synthetic_carpet(lat, phase), tmp_path / "pair.nc")
    rc, stdout, _ = run_cli(["analyze", str(path), "--json"], capsys)
    assert rc == 0
    report = json.loads(stdout)
    assert report["state"] == "defects"
    assert report["n_defects"] == 2
    assert report["defects"] == [{"row": 3.5, "col": 2.5, "charge": 1},
                                 {"row": 3.5, "col": 6.5, "charge": -1}]
    assert report["wave_vector"] is None


def test_free_end_phase_rejects_harmonics() -> None:
    """The Hann window of two periods has zeros at the harmonics: a three-harmonic beat's
    phase is ``omega t`` plus a constant to 1e-6 rad (measured 4e-7; the window rounded to a
    whole number of frames, 58 for 58.2 per period, gave 9e-4)."""
    t = 0.02 * np.arange(3000)
    ds = make_run(np.zeros(1), t_end=t[-1], record_every=0.02)
    centres, theta = free_end_phases(ds["h"].values[:, :, -1], t, OMEGA)
    residual = theta[:, 0] - OMEGA * centres
    assert np.ptp(residual) < 1e-6


def test_a_real_one_row_carpet_agrees_with_the_1d_analysis() -> None:
    """A ring of 10 started in the twisted state n = 1 of Eq. 4 becomes the metachronal wave
    with winding number -1 (the time phase runs against Eq. 4's spatial one): the 1xN carpet
    gives the same h, the wave vector [0, -1] and the 1D tau_s (Eq. 5) to 1e-4 (the phase
    delays and the waveform delays of Eq. 5 agree to a few 1e-5 once converged)."""
    theta0 = 2 * np.pi * np.arange(10) / 10
    ring = ModelParams(n_flagella=10, eps=0.4)
    row = ModelParams.carpet("square", (1, 10), eps=0.4)
    run_1d = simulate(ring, 60.0, initial_state=ArrayModel(ring).initial_condition(theta0))
    run_2d = simulate(row, 60.0, initial_state=ArrayModel(row).initial_condition(theta0))
    one = analyze(run_1d.to_dataset())
    two, _ = analyze_carpet_run(run_2d.to_dataset())
    assert (one.state, one.winding_number) == ("metachronal", -1)
    assert (two.classification.state, two.classification.wave_vector) == ("plane-wave", (0, -1))
    assert abs(two.tau_s["col"] - one.tau_s) < 1e-4
    assert abs(two.omega / one.omega - 1) < 1e-6


def test_a_real_carpet_keeps_its_twisted_state() -> None:
    """A periodic 6x8 square carpet at eps = 0.2 started in the twisted state (1, 1) of Eq. 4
    converges to the plane wave [-1, -1] (stable: |m| < R/4 and |n| < C/4 along each axis):
    its delays are exactly one wave-vector step, ``omega tau = -2 pi / R`` and
    ``-2 pi / C``."""
    p = ModelParams.carpet("square", (6, 8), eps=0.2)
    row, col = p.geometry.row_col(np.arange(p.n_flagella))
    theta0 = 2 * np.pi * (row / 6 + col / 8)
    run = simulate(p, 60.0, initial_state=ArrayModel(p).initial_condition(theta0))
    result, _ = analyze_carpet_run(run.to_dataset())
    assert result.classification.state in CARPET_STATES
    assert result.classification.state == "plane-wave"
    assert result.classification.wave_vector == (-1, -1)
    assert result.converged
    assert result.tau_s["row"] * result.omega == pytest.approx(-2 * math.pi / 6, rel=1e-6)
    assert result.tau_s["col"] * result.omega == pytest.approx(-2 * math.pi / 8, rel=1e-6)


def test_plot_of_a_carpet_is_its_phase_snapshot(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    lat = Lattice("square", (4, 6))
    _, col = lat.row_col(np.arange(lat.n_sites))
    path = write_run(synthetic_carpet(lat, 2 * np.pi * col / 6), tmp_path / "wave.nc")
    png = tmp_path / "snap.png"
    rc, _, err = run_cli(["plot", str(path), "--snapshot", "20", "-o", str(png)], capsys)
    assert rc == 0, err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rc, _, err = run_cli(["plot", str(path), "--kymograph", "-o", str(tmp_path / "k.png")],
                         capsys)
    assert rc != 0
    assert "--kymograph = True is not allowed: only for a 1D run" in err
    assert not (tmp_path / "k.png").exists()
