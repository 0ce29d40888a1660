"""Ensembles over carpets: keys, seeds, summary columns, resumption, agreement with ``analyze``,
the one-row carpet as the 1D ring, and the 1D manifest hash kept."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import metachron.ensemble.sample as sample_module
from _samples import assert_same_sample
from metachron.cli.main import main
from metachron.ensemble import (
    AnalysisSettings,
    EnsembleSpec,
    compute_sample,
    read_sample,
    read_summary,
    run_ensemble,
    simulate_sample,
    summary_dataset,
)
from metachron.ensemble.carpet_stats import carpet_statistics
from metachron.ensemble.sample import SampleInterrupted
from metachron.ensemble.spec import carpet_seed
from metachron.ensemble.summary import CARPET_COLUMNS
from metachron.errors import ParameterError
from metachron.io import write_run
from metachron.params import ModelParams
from metachron.seeding import derive_seed

CARPET = EnsembleSpec(lattice="square", shapes=((8, 8),), samples=2, master_seed=3,
                      t_max=20.0, model=ModelParams(eps=0.2))


@pytest.fixture(scope="module")
def carpet(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("carpet") / "ens"
    run_ensemble(CARPET, out, workers=1, progress=False)
    return out


def test_carpet_ensemble_writes_its_keys_seeds_and_columns(carpet: Path) -> None:
    summary = read_summary(carpet)
    assert list(summary.columns) == list(CARPET_COLUMNS)
    assert sorted(p.name for p in (carpet / "samples").iterdir()) == [
        "square8x8_periodic_0000.nc", "square8x8_periodic_0001.nc"]
    for k, row in summary.iterrows():
        # the carpet phase-model benchmark's rule: derive_seed(seed, R C, bc, R, C, k)
        assert row["seed"] == derive_seed(3, 64, "periodic", 8, 8, k)
        assert (row["lattice"], row["shape"], row["n_flagella"]) == ("square", "8x8", 64)
        # 8x8 at eps = 0.2 from random phases: in phase, converged, stopped early
        assert row["state"] == "in-phase"
        assert (row["wave_vector_m"], row["wave_vector_n"], row["n_defects"]) == (0, 0, 0)
        assert row["converged"]
        assert row["stop_reason"] == "converged"
        assert row["t_end"] < CARPET.t_max
        assert abs(row["tau_s_row"]) < 1e-9
        assert abs(row["tau_s_col"]) < 1e-9
        assert math.isnan(row["tau_s_diag"])
    manifest = json.loads((carpet / "ensemble.json").read_text())
    assert (manifest["lattice"], manifest["shapes"], manifest["n_flagella"]) == (
        "square", ["8x8"], [])
    ds = summary_dataset(carpet)
    assert dict(ds.sizes) == {"bc": 1, "shape": 1, "sample": 2}
    assert ds.attrs["lattice"] == "square"
    stats = carpet_statistics(summary)
    assert len(stats) == 1
    assert stats[0]["states"]["in-phase"] == {"count": 2, "share": 1.0,
                                              "low": pytest.approx(0.342380, abs=1e-6),
                                              "high": 1.0}
    assert stats[0]["wave_vectors"] == [{"wave_vector": [0, 0], "count": 2}]


def test_carpet_ensemble_resumes_bit_identically(tmp_path: Path, carpet: Path) -> None:
    out = tmp_path / "ens"
    shutil.copytree(carpet, out)
    spec = CARPET.sample_specs()[1]
    before = read_sample(spec.path(out), spec)
    before.load()
    spec.path(out).unlink()
    result = run_ensemble(CARPET, out, workers=1, progress=False)
    assert (result.computed, result.skipped) == (1, 1)
    assert_same_sample(read_sample(spec.path(out), spec), before, by_repr=True)


class _StopAfter:
    """A stop event that is set after ``calls`` checks (the parent's Ctrl-C, mid-sample)."""

    def __init__(self, calls: int) -> None:
        self.calls = calls

    def is_set(self) -> bool:
        self.calls -= 1
        return self.calls < 0


def test_carpet_sample_stopped_mid_run_resumes_bit_identically(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    spec = CARPET.sample_specs()[0]
    path = tmp_path / "partial" / "s.checkpoint.npz"
    # compute_sample checks once before it starts; then every 10 frames (0.2): t = 7.2
    monkeypatch.setattr(sample_module, "_STOP", _StopAfter(37))
    with pytest.raises(SampleInterrupted):
        compute_sample(spec, path)
    assert path.exists()
    monkeypatch.setattr(sample_module, "_STOP", None)
    resumed = compute_sample(spec, path)
    whole = compute_sample(spec)
    assert whole.attrs["stop_reason"] == "converged"
    assert resumed.attrs["steps"] == whole.attrs["steps"]
    assert_same_sample(resumed, whole, by_repr=True)  # repr: NaN (tau_s_diag) equals itself


def test_carpet_sample_resumed_from_its_final_checkpoint_gives_the_same_file(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # a worker that finished a sample whose file was not written yet leaves the checkpoint of
    # its end (its convergence); the rerun stops there again and gives the same sample
    monkeypatch.setenv("METACHRON_CHECKPOINT_SECONDS", "0")  # written however short the sample
    from metachron.io import read_checkpoint

    spec = CARPET.sample_specs()[1]
    path = tmp_path / "s.checkpoint.npz"
    first = compute_sample(spec, path)
    assert first.attrs["stop_reason"] == "converged"
    assert read_checkpoint(path)[0]["step"] == first.attrs["steps"]
    again = compute_sample(spec, path)
    assert_same_sample(again, first, by_repr=True)
    assert_same_sample(compute_sample(spec), first, by_repr=True)


def _analyze_json(ds: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> dict[str, Any]:
    run = tmp_path / "run.nc"
    write_run(ds, run)
    capsys.readouterr()
    assert main(["analyze", str(run), "--json"]) == 0
    result: dict[str, Any] = json.loads(capsys.readouterr().out)
    return result


def _compare_with_analyze(attrs: dict[str, Any], report: dict[str, Any]) -> None:
    assert attrs["state"] == report["state"]
    k = report["wave_vector"]
    assert [attrs["wave_vector_m"], attrs["wave_vector_n"]] == k
    assert attrs["n_defects"] == report["n_defects"]
    assert bool(attrs["converged"]) == report["converged"]
    # omega: the 1D fit on the last buffer vs the slope of the mean phase (measured 2e-6)
    assert abs(attrs["omega"] - report["omega"]) < 1e-5 * report["omega"]
    for d in ("row", "col", "diag"):
        if f"tau_s_{d}" in report:
            assert abs(attrs[f"tau_s_{d}"] - report[f"tau_s_{d}"]) < 1e-5
    for d in ("row", "col", "diag"):
        assert (f"tau_s_{d}" in report) == math.isfinite(attrs[f"tau_s_{d}"])
    # online, each stretch is demodulated at the omega measured by then (analyze: the final
    # one), which moves the early phases and the entry into the band: measured 0.03 T on the
    # square 8x8, 0.26 T on the hexagonal 6x6 (the 1D ensemble's test allows 2 time units)
    period = 2 * math.pi / report["omega"]
    assert abs(attrs["t_converged"] - report["t_converged"]) < 0.5 * period


@pytest.mark.parametrize("spec", [
    CARPET,
    EnsembleSpec(lattice="hex", shapes=((6, 6),), samples=1, master_seed=3, t_max=12.0,
                 model=ModelParams(eps=0.15)),
])
def test_carpet_summary_equals_analyze_json_on_the_same_sample(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], spec: EnsembleSpec) -> None:
    spec = dataclasses.replace(spec, analysis=AnalysisSettings(store_every=0.02))
    sample = spec.sample_specs()[0]
    outcome = simulate_sample(sample, frame_every=0.02, stop_on_convergence=False)
    assert outcome.result is not None
    report = _analyze_json(outcome.result.to_dataset(), tmp_path, capsys)
    attrs = dict(outcome.dataset.attrs)
    assert attrs["state"] == "in-phase"
    # the in-phase carpet beats at omega_iso / (1 - z eps), z = 4 (square), 6 (hex); omega_iso
    # of the isolated flagellum is 1.1179 (phase-reduce), less the step error of dt = 4e-3
    z = {"square": 4, "hex": 6}[spec.lattice]
    omega_iso = attrs["omega"] * (1 - z * spec.model.eps)
    assert abs(omega_iso - 1.1177) < 1e-3
    _compare_with_analyze(attrs, report)


#: A ring of 30 at eps = 0.4 whose sample 2 (master seed 1) ends in the metachronal wave n = -1.
RING = EnsembleSpec(n_flagella=(30,), samples=3, master_seed=1, t_max=40.0,
                    model=ModelParams(eps=0.4))
ROW = dataclasses.replace(RING, n_flagella=(), lattice="square", shapes=((1, 30),))


def test_one_row_carpet_sample_is_the_ring_sample(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    ring, row = RING.sample_specs()[2], ROW.sample_specs()[2]
    assert row.seed == ring.seed == derive_seed(1, 30, "periodic", 2)
    assert row.key == "square1x30_periodic_0002"
    one = simulate_sample(ring, stop_on_convergence=False).dataset
    two = simulate_sample(row, frame_every=0.02, stop_on_convergence=False)
    carpet = two.dataset
    scale = float(np.max(np.abs(one["h_final"].values)))
    np.testing.assert_allclose(carpet["h_final"].values, one["h_final"].values, rtol=0,
                               atol=1e-10 * scale)
    np.testing.assert_array_equal(carpet["theta0"].values, one["theta0"].values)
    assert (one.attrs["state"], one.attrs["winding_number"]) == ("metachronal", -1)
    assert carpet.attrs["state"] == "plane-wave"
    assert (carpet.attrs["wave_vector_m"], carpet.attrs["wave_vector_n"]) == (0, -1)
    assert abs(carpet.attrs["omega"] - one.attrs["omega"]) < 1e-9 * one.attrs["omega"]
    # tau_s = 2 pi n / (omega N_c) (Eq. 7) in both
    expected = 2 * math.pi * -1 / (one.attrs["omega"] * 30)
    assert abs(carpet.attrs["tau_s_col"] - expected) < 2e-3 * abs(expected)
    assert abs(one.attrs["tau_s"] - expected) < 2e-3 * abs(expected)
    assert two.result is not None
    _compare_with_analyze(dict(carpet.attrs), _analyze_json(two.result.to_dataset(), tmp_path,
                                                             capsys))


def _main_manifest_hash(spec: EnsembleSpec) -> str:
    """The manifest hash exactly as main's code (before carpets) computed it."""
    defaults = ModelParams()
    shared = [f.name for f in dataclasses.fields(ModelParams)
              if f.name not in ("n_flagella", "bc", "seed", "lattice", "shape")]
    model = {k: getattr(spec.model, k) for k in shared}
    hashed = {"model": {k: v for k, v in model.items()
                        if k in ("c", "eps", "length", "dx", "amplitude")
                        or v != getattr(defaults, k)},
              "master_seed": spec.master_seed, "n_flagella": list(spec.n_flagella),
              "bcs": list(spec.bcs), "samples": spec.samples, "t_max": spec.t_max,
              "scheme": spec.scheme, "dt": spec.dt, "analysis": spec.analysis.to_dict()}
    text = json.dumps(hashed, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@pytest.mark.parametrize("spec", [
    EnsembleSpec(n_flagella=(10, 30), bcs=("periodic", "open"), samples=4, master_seed=5),
    EnsembleSpec(n_flagella=(12,), samples=2, t_max=50.0,
                 model=ModelParams(eps=0.2, coupling_range=2)),
    RING,
])
def test_one_d_ensembles_keep_their_hash_keys_and_seeds(spec: EnsembleSpec) -> None:
    assert spec.manifest_hash() == _main_manifest_hash(spec)
    assert "lattice" not in spec.parameters()
    assert "shapes" not in spec.parameters()
    for s in spec.sample_specs():
        assert s.key == f"N{s.n_flagella}_{s.bc}_{s.sample:04d}"
        assert s.seed == derive_seed(spec.master_seed, s.n_flagella, s.bc, s.sample)
        assert not s.carpet


def test_carpet_seeds_and_keys_per_boundary() -> None:
    spec = EnsembleSpec(lattice="square", shapes=("4x6", (1, 8)), bcs=("periodic", "open,periodic"),
                        samples=2, master_seed=9, model=ModelParams(eps=0.2))
    keys = [s.key for s in spec.sample_specs()]
    assert keys == ["square4x6_periodic_0000", "square4x6_periodic_0001",
                    "square1x8_periodic_0000", "square1x8_periodic_0001",
                    "square4x6_open-periodic_0000", "square4x6_open-periodic_0001",
                    "square1x8_open-periodic_0000", "square1x8_open-periodic_0001"]
    seeds = {s.key: s.seed for s in spec.sample_specs()}
    assert seeds["square4x6_open-periodic_0001"] == derive_seed(9, 24, 3, 4, 6, 1)
    assert seeds["square4x6_periodic_0000"] == derive_seed(9, 24, "periodic", 4, 6, 0)
    # one row: the 1D seed of its column axis's boundary
    assert seeds["square1x8_open-periodic_0001"] == derive_seed(9, 8, "periodic", 1)
    assert carpet_seed(9, (1, 8), "open", 0) == derive_seed(9, 8, "open", 0)
    hexagonal = EnsembleSpec(lattice="hex", shapes=((4, 6),), samples=1, master_seed=9,
                             model=ModelParams(eps=0.1))
    # square and hexagonal carpets of one shape and boundary start from the same phases
    assert hexagonal.sample_specs()[0].seed == seeds["square4x6_periodic_0000"]
    assert hexagonal.manifest_hash() != dataclasses.replace(hexagonal, lattice="square"
                                                             ).manifest_hash()


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"lattice": "square", "shapes": ()}, "shapes = [] is not allowed"),
    ({"lattice": "square", "shapes": ((8, 8),), "n_flagella": (64,)},
     "n_flagella = [64] is not allowed: not with lattice 'square'"),
    ({"lattice": "square", "shapes": ("0x8",)}, "shape rows = 0 is not allowed"),
    ({"lattice": "square", "shapes": ((1, 1),)}, "needs at least 2 flagella"),
    ({"lattice": "square", "shapes": ((4, 4), (4, 4))}, "must not repeat a value"),
    ({"lattice": "square", "shapes": ((4, 4),), "model": ModelParams(eps=0.25)},
     "eps = 0.25 is not allowed: must satisfy 0 <= eps < 0.25"),
    ({"lattice": "hex", "shapes": ((4, 4),), "model": ModelParams(eps=0.2)},
     "eps = 0.2 is not allowed: must satisfy 0 <= eps < 0.166667"),
    ({"lattice": "hex", "shapes": ((4, 4),), "bcs": ("periodic,open",),
      "model": ModelParams(eps=0.1)}, "a hexagonal lattice needs periodic boundaries"),
    ({"n_flagella": (8,), "shapes": ((4, 4),)}, "needs lattice square or hex"),
    ({"lattice": "ring", "shapes": ((4, 4),)}, "lattice = 'ring' is not allowed"),
])
def test_carpet_spec_refusals(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(ParameterError, match=message.replace("(", r"\(").replace("[", r"\[")):
        EnsembleSpec(**{"samples": 1, "model": ModelParams(eps=0.2), **kwargs})


@pytest.mark.parametrize(("flags", "message"), [
    (["--lattice", "square", "--shape", "0x8", "--eps", "0.2"], "shape rows = 0 is not allowed"),
    (["--lattice", "square", "--shape", "8x8"], "eps = 0.4 is not allowed: must satisfy "
     "0 <= eps < 0.25 = 1/lambda_max(A)"),
    (["--lattice", "hex", "--shape", "8x8", "--eps", "0.2"], "must satisfy 0 <= eps < 0.166667"),
    (["--lattice", "hex", "--shape", "8x8", "--eps", "0.1", "--bc", "open"],
     "a hexagonal lattice needs periodic boundaries on both axes"),
    (["--lattice", "square", "--eps", "0.2"], "--shape = None is not allowed: is required"),
    (["--lattice", "square", "--shape", "8x8", "--n-flagella", "64", "--eps", "0.2"],
     "--n-flagella = '64' is not allowed: not with --lattice square"),
    (["--shape", "8x8", "--n-flagella", "10"], "--shape = '8x8' is not allowed: needs --lattice"),
    (["--lattice", "square", "--shape", "8x8,8x8", "--eps", "0.2"],
     "each shape may be given only once"),
    (["--lattice", "square", "--shape", "8x8", "--eps", "0.2", "--bc", "periodic;open"],
     "bc = 'periodic;open' is not allowed"),
])
def test_cli_refuses_bad_carpet_ensembles_in_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: list[str], message: str
) -> None:
    out = tmp_path / "ens"
    assert main(["ensemble", "--samples", "1", "--out", str(out), *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert message in err[0]
    assert not out.exists()


def test_cli_carpet_ensemble_json(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                  carpet: Path) -> None:
    out = tmp_path / "ens"
    shutil.copytree(carpet, out)  # the same ensemble: resumed, nothing computed
    capsys.readouterr()
    assert main(["ensemble", "--lattice", "square", "--shape", "8x8", "--samples", "2",
                 "--seed", "3", "--eps", "0.2", "--t-max", "20", "--workers", "1",
                 "--out", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert (report["computed"], report["skipped"], report["lattice"]) == (0, 2, "square")
    (stats,) = report["statistics"]
    assert (stats["shape"], stats["bc"], stats["done"]) == ("8x8", "periodic", 2)
    assert stats["states"]["in-phase"]["count"] == 2
    rows = report["samples"]  # the summary's rows, as in summary.csv
    assert [sorted(r) for r in rows] == [sorted(CARPET_COLUMNS)] * 2
    summary = read_summary(carpet)
    assert [r["seed"] for r in rows] == list(summary["seed"])
    assert [r["t_converged"] for r in rows] == list(summary["t_converged"])
    assert rows[0]["tau_s_diag"] is None


@pytest.mark.slow  # 27 s on the shared 2-core machine (two worker processes start)
def test_carpet_results_do_not_depend_on_worker_count(tmp_path: Path) -> None:
    spec = EnsembleSpec(lattice="square", shapes=((4, 4), (3, 5)), bcs=("periodic", "open"),
                        samples=1, master_seed=2, t_max=8.0, model=ModelParams(eps=0.2))
    one = run_ensemble(spec, tmp_path / "one", workers=1, progress=False)
    two = run_ensemble(spec, tmp_path / "two", workers=2, progress=False)
    assert one.computed == two.computed == 4
    a, b = (read_summary(tmp_path / d).drop(columns=["wall_seconds"]) for d in ("one", "two"))
    assert list(a["shape"]) == ["3x5", "4x4", "3x5", "4x4"]  # bc, then N_c, then shape
    assert a.equals(b)


def test_online_carpet_verdict_equals_the_rule_on_the_whole_history() -> None:
    # a plane wave [0, 1] on a 4x4 torus whose phases relax as exp(-t/3): the online verdict,
    # decided on the end of the history only, must equal the rule applied to all of it
    from types import SimpleNamespace

    from metachron.ensemble.online_carpet import CarpetOnlineAnalysis
    from metachron.observables.states import convergence
    from metachron.observers import RunContext
    from metachron.operators import FlagellumGrid

    params = ModelParams.carpet("square", (4, 4), eps=0.2)
    settings = AnalysisSettings(stop_on_convergence=False)
    obs = CarpetOnlineAnalysis(params, settings)
    lattice = params.geometry
    _, col = lattice.row_col(np.arange(lattice.n_sites))
    profile = np.linspace(0.0, 1.0, FlagellumGrid(params.length, params.dx).n)
    offsets = np.random.default_rng(1).uniform(-1.0, 1.0, lattice.n_sites)
    omega = 5.0
    stepper = SimpleNamespace(h=np.zeros((lattice.n_sites, profile.size)))
    run = RunContext(stepper=stepper, dt=0.02, total_steps=2500)  # type: ignore[arg-type]
    checked = []
    for frame in range(2500):
        t = frame * settings.record_every
        theta = omega * t + 2 * np.pi * col / 4 + 0.5 * np.exp(-t / 3.0) * offsets
        stepper.h = np.cos(theta)[:, None] * profile
        obs.observe(run)
        if obs.frames_seen % obs.analysis_frames or not obs.omegas:
            continue
        times, psi = obs.history()
        if times.size == 0:
            continue
        w = obs.omegas[-1]
        full = convergence(times, psi / w, window=settings.window_periods * 2 * np.pi / w,
                           tol=settings.tol_period_fraction * 2 * np.pi / w)
        assert (obs.converged, obs.t_converged) == (full.converged, full.t_converged), t
        if math.isfinite(full.spread):
            assert obs.spread == pytest.approx(full.spread, rel=1e-9)
        checked.append(obs.converged)
    assert checked.count(False) > 5  # unconverged at first (the band is 0.0126 rad)
    assert checked[-1]
    assert obs.verdict_from > 0  # the end of the history only was examined
    state = obs.classification()
    assert state is not None
    assert (state.state, state.wave_vector) == ("plane-wave", (0, 1))
    assert obs.t_converged is not None
    assert 12.0 < obs.t_converged < 25.0  # 0.5 * 2 * exp(-t/3) < 0.0126 / 2 from t ~ 15
