"""Fault injection, crashed workers: a Dask worker process killed during an ensemble.

A LocalCluster on 127.0.0.1 with two worker processes (each under a nanny) runs an ensemble;
one worker is killed with SIGKILL while it computes a sample. The scheduler reschedules the
tasks of the dead worker (``distributed.scheduler.allowed-failures``, 3 by default: a task is
given up only after killing that many workers), the nanny starts a new worker, and the
ensemble completes with every sample done and the summary of a local run. tests/test_dask.py
holds the cluster-equals-local and unreachable-scheduler cases. See docs/reliability.md.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

from metachron.ensemble import AnalysisSettings, EnsembleResult, EnsembleSpec, run_ensemble

distributed = pytest.importorskip("distributed")

#: 8 samples of about 0.4 s each (run to t_max: no early stop).
SPEC = EnsembleSpec(n_flagella=(6,), bcs=("periodic",), samples=8, master_seed=13, t_max=30.0,
                    analysis=AnalysisSettings(stop_on_convergence=False))


def test_killed_worker_tasks_are_retried_and_the_ensemble_completes(tmp_path: Path) -> None:
    local = run_ensemble(SPEC, tmp_path / "local", workers=1, progress=False)
    outcome: dict[str, EnsembleResult | BaseException] = {}

    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  host="127.0.0.1", protocol="tcp", dashboard_address=None,
                                  silence_logs=logging.CRITICAL) as cluster, \
            distributed.Client(cluster) as client:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        pids: dict[str, int] = client.run(os.getpid)  # worker address -> process id
        assert len(pids) == 2
        assert os.getpid() not in pids.values()  # worker processes, not threads

        def ensemble() -> None:
            try:
                outcome["result"] = run_ensemble(SPEC, tmp_path / "dask",
                                                 scheduler=cluster.scheduler_address,
                                                 progress=False)
            except BaseException as exc:  # reported by the main thread
                outcome["error"] = exc

        thread = threading.Thread(target=ensemble)
        thread.start()
        victim, victim_pid = sorted(pids.items())[0]
        deadline = time.monotonic() + 180
        while not client.processing().get(victim):  # wait until it holds a task
            assert thread.is_alive(), outcome
            assert time.monotonic() < deadline, "the victim never got a task"
            time.sleep(0.005)
        lost = list(client.processing()[victim])
        time.sleep(0.1)  # inside the computation
        os.kill(victim_pid, signal.SIGKILL)
        thread.join(timeout=300)
        assert not thread.is_alive()
        after = client.run(os.getpid)
    assert "error" not in outcome, outcome.get("error")
    result = outcome["result"]
    assert isinstance(result, EnsembleResult)
    assert lost, "the killed worker held no task"
    assert victim_pid not in after.values()  # it really died (the nanny started another)
    assert (result.computed, result.failed) == (8, 0)  # its samples were run again elsewhere
    assert list(result.summary["status"]) == ["done"] * 8
    assert sorted(result.summary["sample"]) == list(range(8))
    pd.testing.assert_frame_equal(result.summary.drop(columns="wall_seconds"),
                                  local.summary.drop(columns="wall_seconds"))
