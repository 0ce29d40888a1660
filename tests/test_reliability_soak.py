"""Long runs hold steady: an ensemble of several minutes keeps its memory flat and accounts for
every sample (``-m slow``; ``METACHRON_SOAK_SECONDS`` sets the length, default 240 s).

The ensemble runs in this process (``workers=1``), so the memory sampled (resident set size,
every half second) is that of the time loop, the online analysis, the file writes and the
runner together. After a warm-up quarter (imports, compiled kernels, caches), the resident size
must not grow by more than :data:`MAX_GROWTH_MB`. See docs/reliability.md.
"""

from __future__ import annotations

import os
import statistics
import threading
import time
from pathlib import Path

import pytest

from metachron.ensemble import (
    AnalysisSettings,
    EnsembleResult,
    EnsembleSpec,
    read_summary,
    run_ensemble,
)

psutil = pytest.importorskip("psutil")

SECONDS = float(os.environ.get("METACHRON_SOAK_SECONDS", "240"))
#: Largest growth of the resident set after the warm-up (MB).
MAX_GROWTH_MB = 25.0


def spec(samples: int, seed: int) -> EnsembleSpec:
    return EnsembleSpec(n_flagella=(6,), bcs=("periodic",), samples=samples, master_seed=seed,
                        t_max=20.0, analysis=AnalysisSettings(stop_on_convergence=False))


@pytest.mark.slow
def test_soak_memory_flat_and_every_sample_accounted_for(tmp_path: Path) -> None:
    run_ensemble(spec(2, 0), tmp_path / "warm-up", workers=1, progress=False)  # compiles
    start = time.perf_counter()
    run_ensemble(spec(6, 2), tmp_path / "calibrate", workers=1, progress=False)
    per_sample = (time.perf_counter() - start) / 6
    samples = max(40, round(SECONDS / per_sample))
    out = tmp_path / "soak"
    outcome: dict[str, EnsembleResult | BaseException] = {}

    def ensemble() -> None:
        try:
            outcome["result"] = run_ensemble(spec(samples, 1), out, workers=1, progress=False)
        except BaseException as exc:
            outcome["error"] = exc

    process = psutil.Process()
    thread = threading.Thread(target=ensemble)
    begin = time.perf_counter()
    thread.start()
    trace: list[tuple[float, float]] = []
    while thread.is_alive():
        trace.append((time.perf_counter() - begin, process.memory_info().rss / 2**20))
        time.sleep(0.5)
    thread.join()
    wall = time.perf_counter() - begin
    assert "error" not in outcome, outcome.get("error")
    result = outcome["result"]
    assert isinstance(result, EnsembleResult)
    print(f"{samples} samples in {wall:.0f} s; RSS {trace[0][1]:.0f} -> {trace[-1][1]:.0f} MB")

    # every sample accounted for: computed once, a file each, a row each, no leftovers
    assert (result.computed, result.skipped, result.failed) == (samples, 0, 0)
    files = sorted(p.name for p in (out / "samples").iterdir())
    assert files == [s.path(out).name for s in spec(samples, 1).sample_specs()]
    summary = read_summary(out)
    assert len(summary) == samples
    assert sorted(summary["sample"]) == list(range(samples))
    assert set(summary["status"]) == {"done"}

    # memory: flat after the warm-up quarter
    assert wall > 0.5 * SECONDS, "too short to be a soak test"
    warm = [rss for t, rss in trace if wall / 4 <= t < wall / 2]
    late = [rss for t, rss in trace if t >= 3 * wall / 4]
    assert warm
    assert late
    growth = max(late) - statistics.median(warm)
    print(f"growth after warm-up: {growth:.1f} MB")
    assert growth < MAX_GROWTH_MB
