"""Running a sweep: one ensemble per grid point, through :func:`metachron.ensemble.run_ensemble`.

Every grid point is an ensemble in ``DIR/points/<key>/`` with its own manifest, checksummed
sample files and summary, so a sweep resumes exactly as an ensemble does: a point whose
``summary.csv`` is complete is skipped, a point with some sample files is resumed from them,
and a folder holding another sweep (or a point folder holding another ensemble) is refused
before any work starts.

Where the points run: on a local pool of ``workers`` processes, each running whole points (so
the compiled kernels are compiled once per worker, not once per point), or, when there are
fewer points to run than workers, one point after the other with its samples spread over the
pool. With ``scheduler`` every point's samples run on that Dask cluster, one point after the
other; the cluster needs no shared file system (this process writes every file). A pool worker
killed while it runs a point has that point run again in a new pool (the ensemble's
:func:`~metachron.ensemble.executors.run_tasks`), up to its retry limit.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import pandas as pd
import xarray as xr

from metachron.config import MAX_RUNS_UNCONFIRMED
from metachron.ensemble import (
    MANIFEST_NAME,
    EnsembleSpec,
    check_start,
    read_manifest,
    read_summary,
    run_ensemble,
)
from metachron.ensemble.executors import (
    DEFAULT_CONNECT_TIMEOUT,
    MAX_TASK_RETRIES,
    check_workers,
    connect,
    run_tasks,
)
from metachron.ensemble.sample import checkpoint_seconds
from metachron.errors import MetachronError, RunFileError
from metachron.io import write_dataset
from metachron.sweep.dataset import (
    SWEEP_DATASET_NAME,
    SWEEP_SUMMARY_NAME,
    build_sweep_dataset,
    point_summaries,
    sweep_summary,
    write_sweep_summary,
)
from metachron.sweep.spec import (
    SweepPoint,
    SweepSpec,
    prepare_sweep_directory,
)


@dataclasses.dataclass
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    out_dir
        The sweep folder.
    dataset
        The results (``DIR/sweep.nc``).
    summary
        All samples' summary rows (``DIR/summary.csv``).
    computed, skipped
        Grid points run in this call, and skipped because finished before.
    failed
        Failed samples in the whole sweep.
    wall_seconds
        Wall time of this call.
    """

    out_dir: Path
    dataset: xr.Dataset
    summary: pd.DataFrame
    computed: int
    skipped: int
    failed: int
    wall_seconds: float


def point_done(point: SweepPoint, out_dir: str | Path, retry_failed: bool = False) -> bool:
    """Whether a point's ensemble is finished: a complete ``summary.csv`` of the same ensemble.

    Raises
    ------
    MetachronError
        If the point's folder holds an ensemble with other parameters.
    """
    folder = point.path(out_dir)
    if not (folder / MANIFEST_NAME).exists():
        return False
    try:
        there = read_manifest(folder)
    except MetachronError:
        return False  # an unreadable manifest: run_ensemble refuses it with its own message
    if there.manifest_hash() != point.ensemble.manifest_hash():
        raise MetachronError(f"{str(folder)!r} holds an ensemble with other parameters than "
                             "this sweep's point; nothing was changed: choose another --out")
    try:
        summary = read_summary(folder)
    except RunFileError:
        return False
    return not (retry_failed and (summary["status"] == "failed").any())


def _run_point(ensemble: EnsembleSpec, folder: Path, retry_failed: bool) -> None:
    run_ensemble(ensemble, folder, workers=1, progress=False, retry_failed=retry_failed)


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(1.0)
    os._exit(1)  # the parent died (SIGKILL, SIGTERM): do not run on as an orphan


def _init_worker(parent: int) -> None:
    """Pool workers leave Ctrl-C to the parent (which stops them) and end with it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


def _run_pool(points: Sequence[SweepPoint], out: Path, retry_failed: bool,
              workers: int) -> Iterator[int]:
    """Run whole points on ``workers`` spawned processes; yields as each point finishes.

    A point whose worker died (SIGKILL, the OOM killer, a SIGTERM to that worker) is run
    again in a new pool, up to :data:`~metachron.ensemble.executors.MAX_TASK_RETRIES` times:
    its finished samples are files and are skipped, its running sample resumes from its
    checkpoint. The other points go on; then the sweep stops with one line naming the points
    that kept losing their worker.

    Raises
    ------
    MetachronError
        Once the other points are done, if a point's worker died every time.
    """
    jobs = [(p.ensemble, p.path(out), retry_failed) for p in points]
    lost: list[str] = []
    with contextlib.closing(run_tasks(_run_point, jobs, workers,
                                      initializer=_init_worker, initargs=(os.getpid(),),
                                      )) as finished:
        for i, fut in finished:
            if isinstance(fut.exception(), BrokenProcessPool):
                lost.append(points[i].key)
                continue
            fut.result()  # a point's error (MetachronError...) stops the sweep
            yield 1
    if lost:
        raise MetachronError(
            f"grid point{'s' if len(lost) > 1 else ''} {', '.join(sorted(lost))}: "
            f"{'their worker processes' if len(lost) > 1 else 'its worker process'} died "
            f"{1 + MAX_TASK_RETRIES} times (killed from outside, or by the out-of-memory "
            f"killer?); the finished points and samples are kept in {str(out)!r}: rerun the "
            "same command to resume"
        )


def run_sweep(
    spec: SweepSpec,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    connect_timeout: float = DEFAULT_CONNECT_TIMEOUT,
    progress: bool | None = None,
    retry_failed: bool = False,
    allow_large: bool = False,
) -> SweepResult:
    """Run (or resume) a sweep into ``out_dir``; write ``sweep.nc`` and ``summary.csv``.

    Parameters
    ----------
    spec
        The sweep (validated at every grid point when it was built).
    out_dir
        Its folder: ``sweep.json``, ``points/<key>/`` (one ensemble each), ``sweep.nc``,
        ``summary.csv``.
    workers
        Local worker processes (default ``os.cpu_count()``; 1 runs in this process).
    scheduler
        Address of a Dask distributed scheduler (``tcp://HOST:PORT``); overrides ``workers``.
    connect_timeout
        Seconds to wait for the scheduler.
    progress
        Progress bar over grid points (None: only on a terminal).
    retry_failed
        Recompute samples recorded as failed.
    allow_large
        Start a sweep of more than :data:`MAX_RUNS_UNCONFIRMED` runs (``--yes``).

    Raises
    ------
    MetachronError
        Before anything is written: a sweep larger than :data:`MAX_RUNS_UNCONFIRMED` runs
        without ``allow_large``, a folder holding another sweep, an unreachable scheduler, a
        grid point whose initial state the scheme cannot step from (the ensemble's start-up
        probe, :func:`metachron.ensemble.check_start`, run at every point first). After the
        other points, on a pool of workers: a point whose worker process died
        ``1 + MAX_TASK_RETRIES`` times (``sweep.nc`` and ``summary.csv`` are not written).
    """
    start = time.perf_counter()
    out = Path(out_dir)
    if spec.n_runs > MAX_RUNS_UNCONFIRMED and not allow_large:
        raise MetachronError(
            f"the sweep has {spec.n_points} grid points x {spec.samples} samples = "
            f"{spec.n_runs} runs, more than {MAX_RUNS_UNCONFIRMED}; rerun with --yes to start it"
        )
    n_workers = 1
    if scheduler:
        connect(scheduler, connect_timeout).close()
    else:
        n_workers = check_workers(workers)
    checkpoint_seconds()  # a bad METACHRON_CHECKPOINT_SECONDS, before anything is written
    points = spec.points()
    for p in points:  # the scheme's start-up probe at every point, before anything is written
        check_start(p.ensemble)
    prepare_sweep_directory(spec, out)
    pending = [p for p in points if not point_done(p, out, retry_failed)]
    from tqdm.auto import tqdm

    enabled = sys.stderr.isatty() if progress is None else progress
    with tqdm(total=len(points), initial=len(points) - len(pending), unit="point",
              desc="sweep", disable=not enabled) as bar:
        if scheduler or len(pending) < n_workers:
            for p in pending:
                run_ensemble(p.ensemble, p.path(out), workers=n_workers, scheduler=scheduler,
                             connect_timeout=connect_timeout, progress=False,
                             retry_failed=retry_failed)
                bar.update(1)
        elif n_workers > 1:
            for n in _run_pool(pending, out, retry_failed, n_workers):
                bar.update(n)
        else:
            for p in pending:
                _run_point(p.ensemble, p.path(out), retry_failed)
                bar.update(1)
    frames = point_summaries(spec, out)
    ds = build_sweep_dataset(spec, frames)
    summary = sweep_summary(spec, frames)
    write_dataset(ds, out / SWEEP_DATASET_NAME)
    write_sweep_summary(summary, out / SWEEP_SUMMARY_NAME)
    failed = int((summary["status"] == "failed").sum()) if len(summary) else 0
    return SweepResult(out, ds, summary, len(pending), len(points) - len(pending), failed,
                       time.perf_counter() - start)
