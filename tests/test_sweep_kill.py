"""A pool worker of ``metachron sweep --workers 2`` killed from outside: its point runs again.

A SIGKILL of one pool worker while it runs a point (the OOM killer, ``kill -9``) used to hang
the sweep for good: ``multiprocessing.Pool`` replaced the worker, and the result of its point
never came. Now the point runs again in a new pool (its finished samples are files and are
skipped, its running sample resumes from its checkpoint), and a point that kills its worker
every time ends the sweep with one line naming it after the retries. See docs/reliability.md.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pandas as pd
import pytest

from metachron.ensemble.executors import MAX_TASK_RETRIES

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ["sweep", "--n-flagella", "6", "--eps", "0.2,0.3", "--no-stop", "--seed", "3",
         "--no-progress"]  # two points
KILLER = "N6_periodic_eps0.3"  # the point whose worker dies every time (second test)
OTHER = "N6_periodic_eps0.2"


def _env(**extra: str) -> dict[str, str]:
    # every periodic checkpoint written (no wall pacing): a killed sample resumes from one
    return {**os.environ, "PYTHONPATH": str(ROOT / "src"), "PYTHONWARNINGS": "ignore",
            "METACHRON_CHECKPOINT_SECONDS": "0", **extra}


def _command(out: Path, workers: str = "2", samples: str = "2", t_max: str = "150",
             ) -> list[str]:  # by default about 0.5 s a sample
    return [sys.executable, "-m", "metachron.cli.main", *SWEEP, "--samples", samples,
            "--t-max", t_max, "--workers", workers, "--out", str(out)]


#: The summary's columns that say which sample it is and what state it ended in. (Not
#: ``tau_s``, ``tau_std``, ``t_converged``: a sample stopped by a signal in its worker and
#: resumed from that checkpoint was seen to differ from an uninterrupted one there, in the last
#: digits and by one observation of ``t_converged``; the analysis' resume, not this fix.)
STATE_COLUMNS = ["n_flagella", "bc", "eps", "sample", "seed", "status", "state",
                 "winding_number", "chevron_index", "converged", "stop_reason", "t_end", "steps"]


def _summary(out: Path) -> pd.DataFrame:
    return pd.read_csv(out / "summary.csv")[STATE_COLUMNS]


@pytest.mark.parametrize("signum", [signal.SIGKILL,
                                    pytest.param(signal.SIGTERM, marks=pytest.mark.slow)],
                         ids=["SIGKILL", "SIGTERM"])
def test_killed_sweep_worker_reruns_its_point_and_the_sweep_completes(tmp_path: Path,
                                                                      signum: int) -> None:
    """SIGKILL (or SIGTERM) of one pool worker while both run a point: the sweep ends by
    itself, exit 0, with the summary of an uninterrupted sweep (before: it waited for the lost
    point for good; here the wait is bounded by 120 s so that the hang shows as a failure),
    in the state columns. About 20 s each on the busy 2-core machine."""
    psutil = pytest.importorskip("psutil")
    out = tmp_path / "killed"
    log = tmp_path / "err.txt"
    with open(log, "w") as fh:  # a file, not a pipe: an orphan could hold a pipe open
        proc = subprocess.Popen(_command(out), env=_env(), start_new_session=True,
                                stdout=subprocess.DEVNULL, stderr=fh)
    try:
        deadline = time.monotonic() + 240
        while not list(out.glob("points/*/samples/*.nc")):  # both workers are in a point
            assert proc.poll() is None, log.read_text()
            assert time.monotonic() < deadline
            time.sleep(0.01)
        workers = [p for p in psutil.Process(proc.pid).children()
                   if "--multiprocessing-fork" in " ".join(p.cmdline())]
        assert len(workers) == 2, workers
        done_before = len(list(out.glob("points/*/summary.csv")))
        os.kill(workers[0].pid, signum)
        proc.wait(timeout=120)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert done_before == 0, "a point had finished before the kill"
    assert proc.returncode == 0, log.read_text()
    assert not list(out.glob("points/*/partial/*"))  # every checkpoint was used and removed
    whole = tmp_path / "whole"
    subprocess.run(_command(whole, workers="1"), env=_env(), capture_output=True, timeout=240,
                   check=True)
    killed, uninterrupted = _summary(out), _summary(whole)
    assert len(killed) == 4
    assert set(killed["status"]) == {"done"}
    pd.testing.assert_frame_equal(killed, uninterrupted)


def _killer_site(folder: Path) -> Path:
    """A ``sitecustomize`` that makes every pool worker die (``os._exit(137)``, as a SIGKILL's
    status) when it starts the point ``KILLER``, once the other point has finished."""
    site = folder / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(textwrap.dedent(f"""
        import os, time
        from pathlib import Path

        import metachron.sweep.runner as runner

        _run_point = runner._run_point  # run by the pool workers only, with --workers 2


        def _dying_point(ensemble, folder, retry_failed):
            if Path(folder).name == {KILLER!r}:
                other = Path(folder).parent / {OTHER!r} / "summary.csv"
                deadline = time.monotonic() + 120
                while not other.exists() and time.monotonic() < deadline:
                    time.sleep(0.05)
                os._exit(137)
            _run_point(ensemble, folder, retry_failed)


        runner._run_point = _dying_point
    """))
    return site


def test_a_point_that_always_kills_its_worker_ends_the_sweep_after_the_retries(
        tmp_path: Path) -> None:
    """The point is run 1 + MAX_TASK_RETRIES times, then the sweep exits 2 with one line
    naming it; the other point's files are kept and the same command resumes (~20 s)."""
    site = _killer_site(tmp_path)
    out = tmp_path / "sweep"
    env = _env(PYTHONPATH=f"{site}{os.pathsep}{ROOT / 'src'}")
    cmd = _command(out, samples="1", t_max="20")
    failing = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=240)
    lines = failing.stderr.strip().splitlines()
    assert failing.returncode == 2, failing.stderr
    assert len(lines) == 1, lines
    assert lines[0].startswith("metachron sweep: error: grid point N6_periodic_eps0.3: its "
                               f"worker process died {1 + MAX_TASK_RETRIES} times"), lines
    assert "eps0.2" not in lines[0]
    assert (out / "points" / "N6_periodic_eps0.2" / "summary.csv").exists()  # kept
    assert not (out / "sweep.nc").exists()
    assert not (out / "summary.csv").exists()
    again = subprocess.run([*cmd, "--json"], env=_env(), capture_output=True, text=True,
                           timeout=240)
    assert again.returncode == 0, again.stderr
    assert '"skipped_points": 1' in again.stdout
    assert '"computed_points": 1' in again.stdout
    assert set(pd.read_csv(out / "summary.csv")["status"]) == {"done"}
