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
other; the cluster needs no shared file system (this process writes every file).
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence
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
from metachron.ensemble.executors import DEFAULT_CONNECT_TIMEOUT, check_workers, connect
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


def _run_point_in_worker(ensemble: EnsembleSpec, folder: Path, retry_failed: bool) -> None:
    """:func:`_run_point` in a pool worker, which a SIGTERM ends once its sample checkpointed.

    The pool's ``terminate`` (the parent's Ctrl-C or error) sends SIGTERM; the time loop turns
    it into a stop of the running sample, which writes its checkpoint (the ensemble's
    in-process stop). The worker then exits (status 143, no traceback) instead of taking the
    next point: a worker that went on kept the parent's ``terminate`` waiting until its
    points were done.
    """
    try:
        _run_point(ensemble, folder, retry_failed)
    except KeyboardInterrupt:  # executors.Terminated (SIGTERM), or SIGINT
        raise SystemExit(128 + signal.SIGTERM) from None


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(1.0)
    os._exit(1)  # the parent died (SIGKILL, SIGTERM): do not run on as an orphan


def _init_worker(parent: int) -> None:
    """Pool workers leave Ctrl-C to the parent (which stops them) and end with it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


def _run_pool(jobs: Sequence[tuple[EnsembleSpec, Path, bool]], workers: int) -> Iterator[int]:
    """Run whole points on ``workers`` spawned processes; yields as each point finishes."""
    ctx = multiprocessing.get_context("spawn")
    pool = ctx.Pool(processes=min(workers, len(jobs)), initializer=_init_worker,
                    initargs=(os.getpid(),))
    try:
        results = [pool.apply_async(_run_point_in_worker, job) for job in jobs]
        for res in results:
            res.get()
            yield 1
        pool.close()
    finally:
        pool.terminate()  # on an error or Ctrl-C: finished sample files are kept
        pool.join()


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
        probe, :func:`metachron.ensemble.check_start`, run at every point first).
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
            jobs = [(p.ensemble, p.path(out), retry_failed) for p in pending]
            for n in _run_pool(jobs, n_workers):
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
