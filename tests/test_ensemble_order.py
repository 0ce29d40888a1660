"""Samples are submitted largest first (the pool's tail is the fast ones); results unchanged."""

from __future__ import annotations

import concurrent.futures as cf
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from metachron.ensemble import EnsembleSpec, executors, run_ensemble
from metachron.ensemble.spec import SampleSpec
from metachron.params import ModelParams

SPEC = EnsembleSpec(n_flagella=(4, 8), bcs=("periodic", "open"), samples=2, master_seed=3,
                    t_max=10.0)


def test_largest_first_orders_by_flagella_times_steps_and_keeps_ties_in_order() -> None:
    specs = EnsembleSpec(n_flagella=(10, 30, 100), bcs=("periodic", "open"),
                         samples=2).sample_specs()
    assert [s.key for s in executors.largest_first(specs)] == [
        "N100_periodic_0000", "N100_periodic_0001", "N100_open_0000", "N100_open_0001",
        "N30_periodic_0000", "N30_periodic_0001", "N30_open_0000", "N30_open_0001",
        "N10_periodic_0000", "N10_periodic_0001", "N10_open_0000", "N10_open_0001"]
    assert executors.expected_cost(specs[0]) == 10 * 50_000  # t_max 200 at dt = 4e-3
    # R C = 16, 64, 24
    carpets = EnsembleSpec(lattice="square", shapes=((4, 4), (8, 8), (2, 12)), samples=1,
                           t_max=20.0, model=ModelParams(eps=0.2)).sample_specs()
    assert [s.shape for s in executors.largest_first(carpets)] == [(8, 8), (2, 12), (4, 4)]


def _recording(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The keys of the samples as ``compute_sample`` starts them (in this process)."""
    started: list[str] = []
    real = executors.compute_sample

    def recorded(spec: SampleSpec, checkpoint: Path | None = None) -> Any:
        started.append(spec.key)
        return real(spec, checkpoint)

    monkeypatch.setattr(executors, "compute_sample", recorded)
    return started


class _InlinePool:
    """A process pool that runs each task as it is submitted (the order of submission)."""

    def __init__(self, max_workers: int, mp_context: object, initializer: object,
                 initargs: object) -> None:
        pass

    def __enter__(self) -> _InlinePool:
        return self

    def __exit__(self, *exc: object) -> None:
        pass

    def submit(self, fn: Any, *args: Any) -> cf.Future[Any]:
        fut: cf.Future[Any] = cf.Future()
        fut.set_result(fn(*args))
        return fut


LARGEST_FIRST = ["N8_periodic_0000", "N8_periodic_0001", "N8_open_0000", "N8_open_0001",
                 "N4_periodic_0000", "N4_periodic_0001", "N4_open_0000", "N4_open_0001"]


def test_pool_submits_largest_first_and_the_summary_is_unchanged(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    started = _recording(monkeypatch)
    one = run_ensemble(SPEC, tmp_path / "one", workers=1, progress=False)
    assert started == LARGEST_FIRST
    started.clear()
    monkeypatch.setattr(executors.cf, "ProcessPoolExecutor", _InlinePool)
    pool = run_ensemble(SPEC, tmp_path / "pool", workers=2, progress=False)
    assert started == LARGEST_FIRST  # submitted (and here run) in that order
    # the summary keeps the spec's order (bc, N_c, sample) and every result
    assert [tuple(r) for r in pool.summary[["bc", "n_flagella", "sample"]].values] == [
        (bc, n, k) for bc in ("open", "periodic") for n in (4, 8) for k in (0, 1)]
    assert set(pool.summary["status"]) == {"done"}
    pd.testing.assert_frame_equal(pool.summary.drop(columns=["wall_seconds"]),
                                  one.summary.drop(columns=["wall_seconds"]))
    assert ((tmp_path / "pool" / "summary.csv").read_text().splitlines()[0]
            == (tmp_path / "one" / "summary.csv").read_text().splitlines()[0])


def test_dask_is_given_the_samples_largest_first(monkeypatch: pytest.MonkeyPatch) -> None:
    given: list[str] = []

    def run_dask(specs: list[SampleSpec], address: str, timeout: float) -> Any:
        given.extend(s.key for s in specs)
        return iter(())

    monkeypatch.setattr(executors, "run_dask", run_dask)
    assert list(executors.execute(SPEC.sample_specs(), scheduler="tcp://127.0.0.1:1")) == []
    assert given == LARGEST_FIRST
