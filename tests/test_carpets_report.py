"""The docs/carpets.md generator (benchmarks/carpets.py) in its quick mode.

The quick mode simulates 4 x 4 carpets (square, hexagonal, open; 2, 2 and 1 samples to
t = 30), runs the phase model from the same initial phases and writes the page and its
figures into a temporary folder. The tests recompute the page's numbers independently: the
state counts and Wilson intervals from the cached records, one sample by a fresh simulation
analysed as ``metachron analyze`` does (from the run file's dataset), and the phase model's
prediction by a direct integration from Eq. 4's phases.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from metachron.observables.carpet import classify_carpet
from metachron.observables.carpet_run import analyze_carpet_run
from metachron.phase.carpet import integrate_carpet
from metachron.phase.coupling_function import CouplingFunction
from metachron.seeding import initial_phases
from metachron.simulate import simulate
from metachron.statistics import wilson_interval

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "carpets.py"


def _load() -> ModuleType:
    spec = importlib.util.spec_from_file_location("carpets_report", SCRIPT)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses resolve their module by name
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> tuple[ModuleType, Path, str]:
    mod = _load()
    out = tmp_path_factory.mktemp("carpets")
    page = mod.main(["--quick", str(out)])
    return mod, out, page.read_text()


def _row(text: str, first: str, header: str) -> list[str]:
    """Cells of the table row that starts with ``first`` in the table after ``header``."""
    section = text[text.index(header):]
    for line in section.splitlines():
        if line.startswith(f"| {first} |"):
            return [c.strip() for c in line.strip("|").split("|")]
    raise AssertionError(f"no row {first!r} after {header!r}")


def _share(count: int, total: int) -> str:
    lo, hi = wilson_interval(count, total)
    return f"{count} ({100 * count / total:.0f} %, {100 * lo:.0f}-{100 * hi:.0f} %)"


def test_state_table_equals_the_cached_records(report: tuple[ModuleType, Path, str]) -> None:
    mod, out, text = report
    for batch in mod.QUICK_BATCHES[:2]:  # the periodic ones
        records = [mod.json.loads(p.read_text())
                   for p in sorted((out / "cache" / "samples").glob(f"{batch.name}_*.json"))]
        assert len(records) == batch.samples == 2
        cells = _row(text, mod.describe(batch), "## Final states")
        assert cells[2] == f"2 of {batch.samples}"
        for column, state in enumerate(("in-phase", "plane-wave", "defects",
                                        "unsynchronized"), start=3):
            assert cells[column] == _share(sum(r["state"] == state for r in records), 2)
        conv = [r["t_converged"] for r in records if r["converged"]]
        assert cells[7] == _share(len(conv), 2)
        if conv:
            assert cells[8].startswith(f"{np.median(conv):.1f} (")


def test_a_sample_equals_a_fresh_simulation_analysed_as_metachron_analyze(
        report: tuple[ModuleType, Path, str]) -> None:
    mod, out, _ = report
    batch = mod.QUICK_BATCHES[0]
    rec = mod.json.loads((out / "cache" / "samples" / f"{batch.name}_000.json").read_text())
    params = batch.params(0)
    assert rec["seed"] == params.seed
    res = simulate(params, rec["t_end"], dt=mod.DT, record_every=mod.RECORD_EVERY)
    analysis, _ = analyze_carpet_run(res.to_dataset())
    got: dict[str, Any] = analysis.to_dict()
    assert got["state"] == rec["state"]
    assert got["wave_vector"] == rec["wave_vector"]
    assert got["n_defects"] == rec["n_defects"]
    assert got["converged"] == rec["converged"]
    # omega: the run file's is fitted to every flagellum's whole waveform, the report's to
    # 16 free ends: they agree far below the in-phase state's 5.5887
    assert got["omega"] == pytest.approx(rec["omega"], rel=1e-6)
    assert got["t_converged"] == pytest.approx(rec["t_converged"], abs=0.1)
    # the waveform seen from above is the last full frame the run recorded, at t_final
    frame = int(np.argmin(np.abs(res.times - rec["t_final"])))
    assert res.times[frame] == pytest.approx(rec["t_final"], abs=1e-9)
    mid = res.h.shape[-1] // 2
    assert np.allclose(res.h[frame][:, -1], rec["h_end_final"], atol=1e-5)
    assert np.allclose(res.h[frame][:, mid], rec["h_mid_final"], atol=1e-5)


def test_phase_model_row_equals_a_direct_integration(
        report: tuple[ModuleType, Path, str]) -> None:
    mod, _, text = report
    gamma = CouplingFunction.sinusoidal(1.0, -0.3 * math.pi)
    for batch in mod.QUICK_BATCHES:
        lat = batch.lattice
        theta0 = np.stack([initial_phases(batch.params(k).seed, lat.n_sites)
                           for k in range(batch.samples)])
        run, _ = integrate_carpet(theta0, lat, gamma, eps=batch.eps, omega=1.117935,
                                  t_max=batch.pm_t_max)
        states = [classify_carpet(run.phi[k], lat, converged=bool(run.converged[k])).state
                  for k in range(batch.samples)]
        cells = _row(text, mod.describe(batch), "## The phase model")
        assert cells[1] == str(batch.samples)
        for column, state in enumerate(("in-phase", "plane-wave", "defects",
                                        "unsynchronized"), start=2):
            assert cells[column] == _share(states.count(state), batch.samples)
        assert cells[6] == f"{int(run.converged.sum())} (t_max {batch.pm_t_max:g})"


def test_figures_and_movie_are_written(report: tuple[ModuleType, Path, str]) -> None:
    _, out, text = report
    for name in ("carpets_wave_vectors.png", "carpets_convergence.png",
                 "carpets_open_open4.png", "carpets_movie.gif", "carpets_movie.mp4"):
        path = out / "figures" / name
        assert path.stat().st_size > 1000, name
        assert f"figures/{name}" in text
