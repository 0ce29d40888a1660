"""analyze() end to end, run-file validation, and the `metachron analyze` command."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from _synthetic_runs import OMEGA, make_run, offsets_from_delays
from metachron.cli.main import main
from metachron.errors import RunFileError
from metachron.io import write_run
from metachron.observables import analyze, validate_run_dataset

PERIOD = 2 * np.pi / OMEGA
JSON_KEYS = {
    "omega", "period", "tau_s", "tau_std", "state", "winding_number", "predicted_tau_s",
    "converged", "t_converged", "chevron_index", "n_flagella", "bc",
}


def metachronal_ring(n_flagella: int = 12, winding: int = 2, dt: float = 0.04) -> xr.Dataset:
    tau0 = 2 * np.pi * winding / (OMEGA * n_flagella)
    return make_run(tau0 * np.arange(n_flagella), t_end=20.0, record_every=dt, bc="periodic")


@pytest.mark.parametrize("winding", [2, -1])
def test_metachronal_ring(winding: int) -> None:
    n = 12
    result = analyze(metachronal_ring(n, winding))
    tau0 = 2 * np.pi * winding / (OMEGA * n)
    assert result.state == "metachronal"
    assert result.winding_number == winding
    assert result.omega == pytest.approx(OMEGA, rel=1e-6)
    assert result.tau_s == pytest.approx(tau0, abs=0.03 * 0.04)
    assert result.predicted_tau_s == pytest.approx(tau0, rel=1e-6)
    assert result.tau_std < 1e-3
    assert result.converged
    # stationary from the first sample of the double period average: t_start + 2 half-lengths
    lead = 2 * (round(PERIOD / 0.04) // 2) * 0.04
    assert result.t_converged == pytest.approx(result.t_start + lead, abs=1e-9)
    assert result.chevron_index is None


def test_in_phase_ring() -> None:
    result = analyze(make_run(np.zeros(10), t_end=20.0, record_every=0.05, bc="periodic"))
    assert result.state == "in-phase"
    assert result.winding_number == 0
    assert abs(result.tau_s) < 1e-3 * 0.05  # measured 1.1e-4 record intervals


def test_open_chevron() -> None:
    pair_tau = np.where(np.arange(1, 10) < 5, 0.035, -0.035)  # N_c = 10, sign change at j = 5
    result = analyze(make_run(offsets_from_delays(pair_tau), t_end=20.0, record_every=0.05))
    assert result.state == "chevron"
    assert result.chevron_index == 5
    assert (result.n_positive, result.n_negative) == (4, 5)
    assert result.tau_s == pytest.approx(np.mean(pair_tau), abs=0.03 * 0.05)
    assert result.winding_number is None
    assert result.predicted_tau_s is None


def test_relaxing_delays_converge_after_analytic_time() -> None:
    # offsets o_j(t) = j (tau_s + a exp(-t/lam)), slow compared with the period
    dt, t_end, lam, a, tau_s = 0.05, 60.0, 5.0, 0.03, 0.02
    time = np.arange(0.0, t_end + dt / 2, dt)
    drift = tau_s + a * np.exp(-time / lam)
    offsets = drift[:, None] * np.arange(6)[None, :]
    result = analyze(make_run(offsets, t_end=t_end, record_every=dt), omega=OMEGA)
    tol = result.tol
    # each tau_j(t) ~ tau_s + a exp(-t/lam) (to O(tau/lam) ~ 0.6 %): band tol reached at
    t_star = -lam * np.log(tol / a)
    assert result.converged
    assert result.t_converged == pytest.approx(t_star, abs=0.15 * lam)
    assert result.tau_s == pytest.approx(tau_s, abs=tol)


def test_drifting_delays_are_not_converged() -> None:
    dt, t_end = 0.05, 40.0
    time = np.arange(0.0, t_end + dt / 2, dt)
    drift = 0.01 + 0.002 * time  # tau_j grows by 0.002 per time unit
    offsets = drift[:, None] * np.arange(5)[None, :]
    result = analyze(make_run(offsets, t_end=t_end, record_every=dt))
    assert not result.converged
    assert result.t_converged is None
    assert result.state == "unsynchronized"
    assert result.to_dict()["converged"] is False


def test_to_dict_is_json() -> None:
    d = json.loads(json.dumps(analyze(metachronal_ring()).to_dict()))
    assert set(d) >= JSON_KEYS
    assert d["state"] == "metachronal"


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda ds: ds.drop_vars("h"), "no variable 'h'"),
        (lambda ds: ds.assign(h=ds["h"].transpose("flagellum", "time", "xi")), "dims"),
        (lambda ds: ds.drop_attrs(), "missing attribute"),
        (lambda ds: ds.assign_attrs(format="other"), "format"),
        (lambda ds: ds.assign_attrs(bc="ring"), "'bc'"),
        (lambda ds: ds.assign_attrs(n_flagella=5), "n_flagella"),
        (lambda ds: ds.isel(time=[0, 1, 2, 3, 5, 6, 7, 8, 9]), "uniformly"),
    ],
)
def test_invalid_datasets(edit, message: str) -> None:
    ds = make_run(np.zeros(3), t_end=2.0, record_every=0.05)
    validate_run_dataset(ds)
    with pytest.raises(RunFileError, match=message):
        validate_run_dataset(edit(ds))


def test_missing_dx_named() -> None:
    ds = make_run(np.zeros(3), t_end=2.0, record_every=0.05)
    del ds.attrs["dx"]
    with pytest.raises(RunFileError, match="dx"):
        analyze(ds)


def test_too_few_periods() -> None:
    ds = make_run(np.zeros(3), t_end=2.0 * PERIOD, record_every=0.02)
    with pytest.raises(RunFileError, match="beat periods"):
        analyze(ds)


# -- command line ---------------------------------------------------------------------


@pytest.fixture
def ring_file(tmp_path: Path) -> Path:
    path = tmp_path / "ring.nc"
    write_run(metachronal_ring(), path)
    return path


def test_cli_json(ring_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["analyze", str(ring_file), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= JSON_KEYS
    assert out["state"] == "metachronal"
    assert out["winding_number"] == 2
    assert out["n_flagella"] == 12
    assert out["bc"] == "periodic"
    assert out["chevron_index"] is None


def test_cli_summary_and_delays_out(
    ring_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    delays_path = tmp_path / "out" / "delays.nc"
    args = ["analyze", str(ring_file), "--delays-out", str(delays_path), "--window", "5"]
    assert main([*args, "--tol", "1e-3"]) == 0
    text = capsys.readouterr().out
    assert "metachronal" in text
    assert "winding number   2" in text
    with xr.open_dataset(delays_path) as saved:
        assert saved["tau"].dims == ("time", "pair")
        assert saved.sizes["pair"] == 12
        np.testing.assert_allclose(saved["tau"].values, 2 * np.pi * 2 / (OMEGA * 12), atol=1e-3)
        assert saved.attrs["window"] == 5.0
    assert [p.name for p in delays_path.parent.iterdir()] == ["delays.nc"]  # no temp file left


@pytest.mark.parametrize(
    "content", [b"this is not netCDF\n", None], ids=["text-file", "missing-file"]
)
def test_cli_bad_input_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes | None
) -> None:
    bad = tmp_path / "bad.nc"
    if content is not None:
        bad.write_bytes(content)
    delays_path = tmp_path / "delays.nc"
    assert main(["analyze", str(bad), "--json", "--delays-out", str(delays_path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1
    assert captured.err.startswith("metachron analyze: error:")
    assert "Traceback" not in captured.err
    assert not delays_path.exists()


def test_cli_short_run_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "short.nc"
    write_run(make_run(np.zeros(3), t_end=2.0 * PERIOD, record_every=0.02), path)
    assert main(["analyze", str(path)]) == 2
    assert "beat periods" in capsys.readouterr().err


# -- real short runs of the simulator ----------------------------------------------------

needs_simulator = pytest.mark.skipif(
    importlib.util.find_spec("metachron.simulate") is None, reason="no metachron.simulate"
)


def _simulated(n: int, bc: str, t_end: float, seed: int) -> xr.Dataset:
    from metachron.params import ModelParams
    from metachron.simulate import simulate

    params = ModelParams(n_flagella=n, bc=bc, seed=seed)
    return simulate(params, t_end, record_every=0.05).to_dataset()


@needs_simulator
def test_simulated_periodic_ring_of_ten_is_in_phase() -> None:
    # Fig. 3a: N_c = 10 periodic arrays always end in-phase; omega ~ 5.4 (Sec. III A)
    result = analyze(_simulated(10, "periodic", 25.0, seed=1))
    assert result.state == "in-phase"
    assert result.converged
    assert result.t_converged < 15.0
    assert result.omega == pytest.approx(5.4, rel=0.1)
    assert abs(result.tau_s) < 1e-3


@needs_simulator
def test_simulated_open_array_of_ten_is_a_balanced_chevron() -> None:
    # Sec. III B / Fig. 5a: open arrays end in chevrons; N_c = 10 gives tau_s ~ 0
    result = analyze(_simulated(10, "open", 40.0, seed=2))
    assert result.state == "chevron"
    assert result.chevron_index is not None
    assert 3 <= result.chevron_index <= 7
    assert abs(result.tau_s) < 0.1 * result.tau_std
