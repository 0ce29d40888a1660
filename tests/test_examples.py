"""Every example script runs (as a user would run it) and writes what its docstring promises.

The fast examples run in the default suite; the slower ones are marked ``slow``. Every example
prints numbers that the model fixes exactly (Eq. 8, Gamma(0) = 1, the stable twisted states of
the sinusoidal coupling), which are checked here.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import xarray as xr

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def run_example(name: str, out: Path, *extra: str) -> str:
    """Run ``examples/NAME`` in a subprocess with ``out`` as its output folder."""
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / name), str(out), *extra],
        cwd=ROOT, capture_output=True, text=True, timeout=600, env=env,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout


def test_examples_are_the_five_documented_tasks() -> None:
    names = sorted(p.name for p in EXAMPLES.glob("[!_]*.py"))
    assert names == ["ensemble.py", "eps_sweep.py", "phase_model.py", "phase_reduction.py",
                     "single_run.py"]
    for name in names:
        text = (EXAMPLES / name).read_text()
        assert "plt.show" not in text
        assert 'if __name__ == "__main__":' in text


def test_single_run(tmp_path: Path) -> None:
    out = run_example("single_run.py", tmp_path)
    assert (tmp_path / "array.png").stat().st_size > 0
    with xr.open_dataset(tmp_path / "run.nc") as ds:
        assert ds["h"].dims == ("time", "flagellum", "xi")
        assert ds.sizes["flagellum"] == 10
        assert ds.attrs["format"] == "metachron-run"
    with xr.open_dataset(tmp_path / "delays.nc") as delays:
        assert delays["tau"].dims == ("time", "pair")
        assert delays.sizes["pair"] == 10
    # Eq. (8): the in-phase ring beats 1/(1 - 2 eps) = 5 times faster than one flagellum
    omega = float(re.search(r"omega = ([\d.]+)", out).group(1))  # type: ignore[union-attr]
    assert omega == pytest.approx(5 * 1.118, rel=2e-3)
    assert "state = in-phase" in out


def test_phase_model(tmp_path: Path) -> None:
    out = run_example("phase_model.py", tmp_path)
    # Eq. 35: -N_c/4 < n < N_c/4 for the sinusoidal coupling
    assert "N_c = 10: stable winding numbers [-2, -1, 0, 1, 2]" in out
    assert f"N_c = 30: stable winding numbers {list(range(-7, 8))}" in out
    assert re.search(r"D = \+[\d.]+ \(> 0: stable\)", out)
    assert (tmp_path / "winding.png").stat().st_size > 0
    with xr.open_dataset(tmp_path / "phase_model.nc") as ds:
        assert set(ds["n_flagella"].values.tolist()) == {10, 30}


def test_phase_reduction(tmp_path: Path) -> None:
    out = run_example("phase_reduction.py", tmp_path)
    assert "Gamma(0) = 1.0000000000" in out  # Eq. 17 makes Gamma(0) = 1 exactly
    with xr.open_dataset(tmp_path / "gamma.nc") as ds:
        assert {"gamma_cos", "gamma_sin", "Gamma", "U0", "U0_star"} <= set(ds.variables)
        assert float(ds.attrs["gamma0"]) == pytest.approx(1.0, abs=1e-9)
        assert -0.5 < float(ds.attrs["alpha_over_pi"]) < 0.0  # the paper's -pi/2 < alpha < 0


@pytest.mark.slow
def test_phase_model_with_the_reduced_gamma(tmp_path: Path) -> None:
    run_example("phase_reduction.py", tmp_path)
    out = run_example("phase_model.py", tmp_path / "pm", str(tmp_path / "gamma.nc"))
    # the reduced Gamma is nearly sinusoidal with -pi/2 < alpha < 0: the same stable set
    assert f"N_c = 30: stable winding numbers {list(range(-7, 8))}" in out


@pytest.mark.slow
def test_eps_sweep(tmp_path: Path) -> None:
    run_example("eps_sweep.py", tmp_path)
    with xr.open_dataset(tmp_path / "eps_sweep.nc") as ds:
        inphase = ds.where(ds["state"] == "in-phase", drop=True)
        assert inphase.sizes["eps"] >= 2
        # Eq. (8): omega = omega_0 / (1 - 2 eps) in the in-phase state
        ratio = (inphase["omega"] / inphase["omega_eq8"]).values
        assert ratio == pytest.approx(1.0, abs=1e-3)
    assert (tmp_path / "eps_sweep.png").stat().st_size > 0


@pytest.mark.slow
def test_ensemble(tmp_path: Path) -> None:
    out = run_example("ensemble.py", tmp_path)
    assert "4 computed, 0 skipped, 0 failed" in out
    assert "rerun: 0 computed, 4 skipped" in out
    samples = sorted(p.name for p in (tmp_path / "ens" / "samples").glob("*.nc"))
    assert samples == [f"N10_periodic_{k:04d}.nc" for k in range(4)]
    assert (tmp_path / "ens" / "summary.csv").exists()
    with xr.open_dataset(tmp_path / "summary.nc") as ds:
        assert ds["state"].dims == ("bc", "n_flagella", "sample")
