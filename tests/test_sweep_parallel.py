"""A sweep on a local pool (killed and resumed) and on a Dask cluster equals the serial sweep."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import xarray as xr

from metachron.sweep import SweepSpec, read_sweep, run_sweep

ROOT = Path(__file__).resolve().parents[1]
VALUES = ("seed", "status", "state", "omega", "tau_s", "winding_number", "chevron_index",
          "converged", "t_converged")


def _same_results(a: xr.Dataset, b: xr.Dataset) -> None:
    for name in (*VALUES, "share_in_phase", "share_metachronal", "share_chevron", "n_samples"):
        xr.testing.assert_identical(a[name], b[name])


def test_dask_cluster_gives_the_serial_results(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    spec = SweepSpec(axes={"n_flagella": (6,), "bc": ("periodic", "open"), "eps": (0.3, 0.4)},
                     samples=1, master_seed=5, t_max=16.0)
    serial = run_sweep(spec, tmp_path / "serial", workers=1, progress=False)
    with distributed.LocalCluster(n_workers=2, processes=False, threads_per_worker=1,
                                  host="127.0.0.1", protocol="tcp", dashboard_address=None,
                                  ) as cluster:
        remote = run_sweep(spec, tmp_path / "dask", scheduler=cluster.scheduler_address,
                           progress=False)
    assert serial.computed == remote.computed == 4
    assert dict(remote.dataset.sizes) == {"n_flagella": 1, "bc": 2, "eps": 2, "sample": 1}
    _same_results(serial.dataset, remote.dataset)


@pytest.mark.slow
def test_pool_sweep_killed_and_resumed_equals_the_serial_sweep(tmp_path: Path) -> None:
    """SIGKILL of the whole job (parent and pool workers) once a point has finished; the rerun
    skips the finished points and the results equal an uninterrupted serial sweep (~60 s)."""
    spec = SweepSpec(axes={"n_flagella": (6, 8), "eps": (0.3, 0.4)}, samples=2,
                     master_seed=3, t_max=60.0)
    serial = run_sweep(spec, tmp_path / "serial", workers=1, progress=False)
    out = tmp_path / "pool"
    cmd = [sys.executable, "-m", "metachron.cli.main", "sweep", "--n-flagella", "6,8",
           "--eps", "0.3,0.4", "--samples", "2", "--seed", "3", "--t-max", "60",
           "--workers", "2", "--out", str(out)]
    # every periodic checkpoint written (no wall pacing): the killed samples resume from one
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "METACHRON_CHECKPOINT_SECONDS": "0"}
    proc = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    try:
        while not list(out.glob("points/*/summary.csv")):
            assert proc.poll() is None, "the sweep ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert not (out / "sweep.nc").exists()
    done_before = len(list(out.glob("points/*/summary.csv")))
    assert 1 <= done_before < 4
    again = subprocess.run([*cmd, "--json"], env=env, capture_output=True, text=True,
                           timeout=300, check=True)
    assert f'"skipped_points": {done_before}' in again.stdout
    _same_results(serial.dataset, read_sweep(out))


@pytest.mark.slow
def test_ctrl_c_and_sigterm_stop_the_pool_workers(tmp_path: Path) -> None:
    """Ctrl-C (SIGINT to the parent alone) exits 130 and stops the workers; SIGTERM of the
    parent alone leaves no orphaned worker either: each ends within 5 s, long before the point
    it was running (4 samples to t = 400, about 20 s) would have finished and the orphan would
    have found its parent gone."""
    psutil = pytest.importorskip("psutil")
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    for sig in (signal.SIGINT, signal.SIGTERM):
        out = tmp_path / sig.name
        cmd = [sys.executable, "-m", "metachron.cli.main", "sweep", "--n-flagella", "6,8",
               "--eps", "0.3,0.4", "--samples", "4", "--t-max", "400", "--no-stop",
               "--workers", "2", "--out", str(out)]
        log = tmp_path / f"{sig.name}.err"
        with open(log, "w") as fh:  # a file, not a pipe: an orphan could hold a pipe open
            proc = subprocess.Popen(cmd, env=env, start_new_session=True,
                                    stdout=subprocess.DEVNULL, stderr=fh)
        deadline = time.monotonic() + 300
        while len(psutil.Process(proc.pid).children()) < 2:  # spawned pool workers
            assert proc.poll() is None
            assert time.monotonic() < deadline
            time.sleep(0.05)
        workers = psutil.Process(proc.pid).children(recursive=True)
        time.sleep(2.0)
        os.kill(proc.pid, sig)
        proc.wait(timeout=60)
        if sig == signal.SIGINT:
            assert proc.returncode == 130
            assert log.read_text().strip().endswith("metachron sweep: interrupted")
        _gone, alive = psutil.wait_procs(workers, timeout=5)
        for orphan in alive:
            orphan.kill()
        assert alive == [], f"{sig.name}: workers left running: {alive}"
        assert not (out / "sweep.nc").exists()


@pytest.mark.parametrize("workers", ["1", "2"])
def test_ctrl_c_stops_a_sweep_at_once_and_its_samples_resume(tmp_path: Path,
                                                             workers: str) -> None:
    """Ctrl-C (SIGINT to the parent) stops a sweep within seconds, with one line, exit 130.

    The pool's workers stop their running samples at the pool's SIGTERM (checkpointed) and exit;
    before, each went on with its points (so the parent's ``terminate`` waited for them, more
    than 120 s here) and recorded the stopped samples as failed; in one process the stopped
    sample was recorded as failed and the sweep went on.
    """
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "PYTHONWARNINGS": "ignore"}
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "metachron.cli.main", "sweep", "--n-flagella", "6",
           "--eps", "0.2,0.3", "--samples", "3", "--t-max", "300", "--no-stop", "--seed", "3",
           "--no-progress", "--workers", workers, "--out", str(out)]  # about 1 s a sample
    log = tmp_path / "err.txt"
    with open(log, "w") as fh:
        proc = subprocess.Popen(cmd, env=env, start_new_session=True,
                                stdout=subprocess.DEVNULL, stderr=fh)
    try:
        deadline = time.monotonic() + 240
        while not list(out.glob("points/*/samples/*.nc")):
            assert proc.poll() is None, log.read_text()
            assert time.monotonic() < deadline
            time.sleep(0.01)
        time.sleep(0.3)
        os.kill(proc.pid, signal.SIGINT)
        stopped = time.monotonic()
        proc.wait(timeout=60)
        assert time.monotonic() - stopped < 30
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130
    assert log.read_text().strip().splitlines() == ["metachron sweep: interrupted"]
    for path in out.glob("points/*/samples/*.nc"):
        assert xr.open_dataset(path).attrs["status"] == "done", path
    assert list(out.glob("points/*/partial/*.checkpoint.npz"))  # the stopped samples' work
    again = subprocess.run([*cmd[:-4], "--workers", "1", "--out", str(out)], env=env,
                           capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert (read_sweep(out)["status"] == "done").all()
