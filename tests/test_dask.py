"""The ensemble on a Dask distributed cluster (LocalCluster on loopback) equals the local run."""

from __future__ import annotations

import time
from pathlib import Path

import pandas as pd
import pytest

from metachron.ensemble import EnsembleSpec, read_summary, run_ensemble
from metachron.ensemble.executors import connect
from metachron.errors import MetachronError

distributed = pytest.importorskip("distributed")

SPEC = EnsembleSpec(n_flagella=(6,), bcs=("periodic", "open"), samples=2, master_seed=11,
                    t_max=16.0)


def test_dask_cluster_gives_the_local_results(tmp_path: Path) -> None:
    local = run_ensemble(SPEC, tmp_path / "local", workers=1, progress=False)
    with distributed.LocalCluster(n_workers=2, processes=False, threads_per_worker=1,
                                  host="127.0.0.1", protocol="tcp", dashboard_address=None,
                                  ) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        remote = run_ensemble(SPEC, tmp_path / "dask", scheduler=cluster.scheduler_address,
                              progress=False)
    assert local.computed == remote.computed == 4
    pd.testing.assert_frame_equal(read_summary(tmp_path / "local").drop(columns="wall_seconds"),
                                  read_summary(tmp_path / "dask").drop(columns="wall_seconds"))


def test_unreachable_scheduler_is_refused_quickly(tmp_path: Path) -> None:
    start = time.perf_counter()
    message = r"cannot reach the Dask scheduler at .tcp://127\.0\.0\.1:1. within 1 s"
    with pytest.raises(MetachronError, match=message):
        run_ensemble(SPEC, tmp_path / "never", scheduler="tcp://127.0.0.1:1", connect_timeout=1.0)
    assert time.perf_counter() - start < 15.0
    assert not (tmp_path / "never").exists()


def test_malformed_scheduler_address_is_refused() -> None:
    with pytest.raises(MetachronError, match="cannot reach the Dask scheduler"):
        connect("not-an-address::", timeout=1.0)
