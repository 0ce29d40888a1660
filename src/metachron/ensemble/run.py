"""Run (or resume) an ensemble into its folder, and build its summary from the sample files.

:func:`run_ensemble` runs every sample of an :class:`~metachron.ensemble.spec.EnsembleSpec`
that has no valid sample file yet, on a local process pool or a Dask cluster
(:mod:`metachron.ensemble.executors`), writes each finished sample atomically to
``DIR/samples/N{N_c}_{bc}_{k:04d}.nc`` (a carpet's ``{lattice}{R}x{C}_{bc}_{k:04d}.nc``) and
the table ``DIR/summary.csv``. Rerunning the same
ensemble into the same folder resumes it: finished samples are skipped, damaged sample files
are recomputed; another ensemble's folder is refused.

While it runs, the ensemble holds an exclusive lock (``flock``) on ``DIR/.lock``: a second
ensemble on the same folder is refused at once, naming the process that holds it; the kernel
releases the lock when the process ends, however it ends. A local sample in progress keeps its
state in ``DIR/partial/KEY.checkpoint.npz`` (:mod:`metachron.ensemble.sample`), which a rerun
resumes and which is removed once the sample file is written.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import math
import os
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pandas as pd
import xarray as xr

from metachron.ensemble.executors import (
    DEFAULT_CONNECT_TIMEOUT,
    check_workers,
    connect,
    execute,
    sigterm_raises,
)
from metachron.ensemble.manifest import prepare_directory, read_manifest
from metachron.ensemble.sample import checkpoint_seconds
from metachron.ensemble.sample_carpet import current_carpet_state
from metachron.ensemble.samplefile import (
    check_written,
    optional_int,
    read_sample,
    write_sample,
)
from metachron.ensemble.spec import EnsembleSpec, SampleSpec
from metachron.ensemble.summary import (
    SUMMARY_NAME,
    summary_frame,
    summary_row,
    write_summary,
)
from metachron.errors import MetachronError, RunFileError
from metachron.interrupts import deferred_signals
from metachron.model import ArrayModel
from metachron.observables import classify_state
from metachron.preflight import check_initial_state
from metachron.schemes import get_scheme
from metachron.simulate import single_threaded_blas

LOCK_NAME = ".lock"
PARTIAL_DIRNAME = "partial"


def checkpoint_path(out_dir: str | Path, spec: SampleSpec) -> Path:
    """The checkpoint file of a sample in progress: ``DIR/partial/KEY.checkpoint.npz``."""
    return Path(out_dir) / PARTIAL_DIRNAME / f"{spec.key}.checkpoint.npz"


@contextlib.contextmanager
def folder_lock(out_dir: str | Path) -> Iterator[None]:
    """Hold an exclusive ``flock`` on ``DIR/.lock`` (holding our PID), or refuse at once.

    Raises
    ------
    MetachronError
        If another process holds it: ``... is in use by PID 1234 ...``.
    """
    path = Path(out_dir) / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            raise MetachronError(
                f"{str(out_dir)!r} is in use by PID {holder} (another metachron ensemble on "
                "this folder); wait for it to finish, or choose another --out"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)  # releases the lock (the kernel does so too if the process dies)


@dataclasses.dataclass
class EnsembleResult:
    """What :func:`run_ensemble` did.

    Attributes
    ----------
    out_dir
        The ensemble folder.
    summary
        The summary table (one row per sample with a file).
    computed, skipped, failed, recomputed
        Samples computed in this call, skipped because finished, failed (in this call or
        before), and recomputed because their file was damaged.
    wall_seconds
        Wall time of this call.
    """

    out_dir: Path
    summary: pd.DataFrame
    computed: int
    skipped: int
    failed: int
    recomputed: int
    wall_seconds: float


def _pending(spec: EnsembleSpec, out: Path, retry_failed: bool
             ) -> tuple[list[SampleSpec], dict[str, dict[str, Any]], int]:
    """The samples to compute, the summary rows of the others (read here, so that each file is
    read once per run), and the number of damaged files."""
    todo: list[SampleSpec] = []
    rows: dict[str, dict[str, Any]] = {}
    damaged = 0
    for s in spec.sample_specs():
        path = s.path(out)
        if not path.exists():
            todo.append(s)
            continue
        try:
            ds = read_sample(path, s)
        except RunFileError:
            damaged += 1
            todo.append(s)
            continue
        if retry_failed and ds.attrs.get("status") == "failed":
            todo.append(s)
            continue
        rows[s.key] = _row(ds, s, spec.analysis.tol_phase)
        # written by a session stopped between the sample file and the removal of its checkpoint
        _remove_checkpoint(checkpoint_path(out, s))
    return todo, rows, damaged


def current_state(ds: xr.Dataset, tol_phase: float) -> dict[str, Any]:
    """State of a finished sample by the current classifier, from its stored steady delays.

    The summary uses this instead of the state written when the sample ran, so that a change
    of the classification rule (:func:`metachron.observables.classify_state`) needs no new
    simulation. Failed samples and files without ``steady_tau`` keep their attributes.
    """
    attrs = ds.attrs
    if attrs.get("status") != "done" or "steady_tau" not in ds:
        return {}
    info = classify_state(ds["steady_tau"].values, float(attrs["omega"]), str(attrs["bc"]),
                          converged=bool(attrs["converged"]), tol_phase=tol_phase)
    return {
        "state": info.state,
        "winding_number": optional_int(info.winding_number),
        "predicted_tau_s": math.nan if info.predicted_tau_s is None else info.predicted_tau_s,
        "chevron_index": optional_int(info.chevron_index),
    }


def collect_summary(out_dir: str | Path, spec: EnsembleSpec | None = None) -> pd.DataFrame:
    """Build the summary table from the valid sample files of an ensemble folder.

    States are reclassified from the stored steady delays (:func:`current_state`); a
    carpet's from its last phase field
    (:func:`~metachron.ensemble.sample_carpet.current_carpet_state`).
    """
    out = Path(out_dir)
    spec = read_manifest(out) if spec is None else spec
    rows = []
    for s in spec.sample_specs():
        path = s.path(out)
        if path.exists():
            try:
                ds = read_sample(path, s)
            except RunFileError:
                continue
            rows.append(_row(ds, s, spec.analysis.tol_phase))
    return summary_frame(rows, spec.carpet)


def _row(ds: xr.Dataset, s: SampleSpec, tol_phase: float) -> dict[str, Any]:
    """The summary row of sample ``s`` from its file, or the dataset written to it, ``ds``
    (state by the current rule)."""
    state = (current_carpet_state(ds, s.params.geometry, tol_phase) if s.carpet
             else current_state(ds, tol_phase))
    return summary_row({**ds.attrs, **state})


def check_start(spec: EnsembleSpec) -> None:
    """Refuse, before any sample runs, settings whose scheme cannot start from Eq. (4).

    Runs the start-up probe (:func:`metachron.preflight.check_initial_state`) on the first
    sample of every ``(N_c, bc)``; a sample whose own phases fail it later is recorded as
    failed with the same message.

    Raises
    ------
    ParameterError
        Naming ``amplitude`` (with its largest accepted value) or ``dt``.
    """
    firsts = {(s.n_flagella, s.bc, s.shape): s for s in reversed(spec.sample_specs())}
    stepper_cls = get_scheme(spec.scheme)
    for sample in firsts.values():
        model = ArrayModel(sample.params)
        with single_threaded_blas():
            check_initial_state(stepper_cls, model, spec.dt, model.initial_condition(),
                                from_amplitude=True)


def run_ensemble(
    spec: EnsembleSpec,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    connect_timeout: float = DEFAULT_CONNECT_TIMEOUT,
    progress: bool | None = None,
    retry_failed: bool = False,
) -> EnsembleResult:
    """Run (or resume) an ensemble into ``out_dir``.

    Parameters
    ----------
    spec
        The ensemble.
    out_dir
        Its folder: ``ensemble.json``, ``samples/``, ``summary.csv``.
    workers
        Local worker processes (default ``os.cpu_count()``; 1 runs in this process).
    scheduler
        Address of a Dask distributed scheduler (``tcp://HOST:PORT``); overrides ``workers``.
    connect_timeout
        Seconds to wait for the scheduler.
    progress
        Show a progress bar over samples (None: only on a terminal).
    retry_failed
        Recompute samples recorded as failed (default: keep them).

    Returns
    -------
    EnsembleResult

    Raises
    ------
    MetachronError
        If ``out_dir`` holds another ensemble, is in use by another process (its lock), or the
        scheduler cannot be reached; nothing is written then.
    KeyboardInterrupt
        On Ctrl-C, or :class:`~metachron.ensemble.executors.Terminated` on SIGTERM (in the main
        thread): the workers are stopped first, their samples checkpointed, finished samples
        kept.
    """
    start = time.perf_counter()
    out = Path(out_dir)
    if scheduler:  # refuse an unreachable scheduler before touching the folder
        connect(scheduler, connect_timeout).close()
    else:
        check_workers(workers)
    checkpoint_seconds()  # a bad METACHRON_CHECKPOINT_SECONDS is refused before any work
    check_start(spec)
    prepare_directory(spec, out)
    with folder_lock(out), sigterm_raises():  # SIGTERM: stop the workers, as Ctrl-C does
        return _run_locked(spec, out, workers, scheduler, connect_timeout, progress,
                           retry_failed, start)


def _remove_checkpoint(path: Path) -> None:
    """Remove a finished sample's checkpoint and the frame log beside it."""
    from metachron.io import frame_log_path_for

    path.unlink(missing_ok=True)
    frame_log_path_for(path).unlink(missing_ok=True)


def _run_locked(spec: EnsembleSpec, out: Path, workers: int | None, scheduler: str | None,
                connect_timeout: float, progress: bool | None, retry_failed: bool,
                start: float) -> EnsembleResult:
    todo, rows, damaged = _pending(spec, out, retry_failed)
    skipped = len(rows)
    total = len(todo) + skipped
    from tqdm.auto import tqdm

    enabled = sys.stderr.isatty() if progress is None else progress
    failed_now = 0
    with tqdm(total=total, initial=skipped, unit="sample", desc="ensemble",
              disable=not enabled) as bar:
        bar.set_postfix(done=skipped, failed=0)
        done = skipped
        (out / PARTIAL_DIRNAME).mkdir(exist_ok=True)
        samples = execute(todo, workers=workers, scheduler=scheduler, timeout=connect_timeout,
                          checkpoint=lambda s: checkpoint_path(out, s))
        with contextlib.closing(samples):  # closed at once on an interrupt: workers stop
            for s, ds in samples:
                with deferred_signals():  # a signal waits until the sample's file is whole
                    write_sample(ds, s.path(out))
                    check_written(s.path(out), ds)
                    _remove_checkpoint(checkpoint_path(out, s))
                    if ds.attrs.get("status") == "failed":
                        failed_now += 1
                    else:
                        done += 1
                    bar.update(1)
                    bar.set_postfix(done=done, failed=failed_now)
                # the row from the dataset just written, equal to the row collect_summary
                # reads from its file (test_ensemble.py): no pass over every file at the end
                rows[s.key] = _row(ds, s, spec.analysis.tol_phase)
    with contextlib.suppress(OSError):  # empty once every sample has its file
        (out / PARTIAL_DIRNAME).rmdir()
    summary = summary_frame([rows[s.key] for s in spec.sample_specs() if s.key in rows],
                            spec.carpet)  # collect_summary(out, spec), each file read once
    write_summary(summary, out / SUMMARY_NAME)
    failed_total = int((summary["status"] == "failed").sum()) if len(summary) else 0
    return EnsembleResult(out, summary, len(todo), skipped, failed_total, damaged,
                          time.perf_counter() - start)
