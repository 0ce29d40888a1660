"""Executors of ensemble samples: a local process pool (default) or a Dask distributed cluster.

Every executor runs the same pure function :func:`~metachron.ensemble.sample.compute_sample`
on one :class:`~metachron.ensemble.spec.SampleSpec` at a time and yields ``(spec, dataset)``
as samples finish; the caller writes the sample files, so workers need no shared file
system. A sample that fails inside the function comes back as a ``failed`` dataset; a sample
whose worker dies is run again (a new local pool, or Dask's own rescheduling), and reported as
``failed`` only if that keeps happening.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing
import os
from collections.abc import Iterator, Sequence
from concurrent.futures.process import BrokenProcessPool
from typing import Any

import xarray as xr

from metachron.config import DEFAULT_CONNECT_TIMEOUT
from metachron.ensemble.sample import compute_sample
from metachron.ensemble.samplefile import failed_dataset
from metachron.ensemble.spec import SampleSpec
from metachron.errors import MetachronError, ParameterError

#: Times a sample whose worker process died is run again in a new local pool.
MAX_TASK_RETRIES = 3
#: Seconds to wait for a Dask scheduler before giving up.
#: Environment variables pinning numerical libraries to one thread per worker process.
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                "NUMBA_NUM_THREADS")


def _failed(spec: SampleSpec, exc: BaseException) -> xr.Dataset:
    return failed_dataset(spec, f"worker failure: {type(exc).__name__}: {exc}")


def default_workers() -> int:
    """All cores: ``os.cpu_count()``."""
    return os.cpu_count() or 1


def check_workers(workers: int | None) -> int:
    """Number of local workers (``None``: all cores); refuses anything but an integer >= 1."""
    n = default_workers() if workers is None else workers
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ParameterError("--workers", workers, "a positive integer (default: all cores)")
    return n


def run_local(specs: Sequence[SampleSpec],
              workers: int | None = None) -> Iterator[tuple[SampleSpec, xr.Dataset]]:
    """Run samples on a local process pool of ``workers`` processes (default all cores).

    ``workers = 1`` runs them in this process, one after the other. Worker processes are
    started with ``spawn`` and one thread per numerical library, so that results do not
    depend on the number of workers. A worker that dies (OOM killer, SIGKILL) breaks a
    ``ProcessPoolExecutor``; the samples it took down with it are then run again in a new pool,
    each up to :data:`MAX_TASK_RETRIES` times, before they are reported as failed.
    """
    n = check_workers(workers)
    if n == 1 or len(specs) <= 1:
        for spec in specs:
            yield spec, compute_sample(spec)
        return
    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    for k in _THREAD_VARS:
        os.environ.setdefault(k, "1")
    try:
        ctx = multiprocessing.get_context("spawn")
        retries = [0] * len(specs)
        pending = list(range(len(specs)))
        while pending:
            lost: list[int] = []
            with cf.ProcessPoolExecutor(max_workers=min(n, len(pending)),
                                        mp_context=ctx) as pool:
                futures = {pool.submit(compute_sample, specs[i]): i for i in pending}
                try:
                    for fut in cf.as_completed(futures):
                        i = futures[fut]
                        try:
                            dataset = fut.result()
                        except BrokenProcessPool as exc:  # a worker died: this pool is lost
                            if retries[i] < MAX_TASK_RETRIES:
                                retries[i] += 1
                                lost.append(i)
                            else:
                                yield specs[i], _failed(specs[i], exc)
                        except Exception as exc:  # pickling, or an error outside the sample
                            yield specs[i], _failed(specs[i], exc)
                        else:
                            yield specs[i], dataset
                finally:
                    for fut in futures:
                        fut.cancel()
            pending = sorted(lost)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def connect(address: str, timeout: float = DEFAULT_CONNECT_TIMEOUT) -> Any:
    """A ``distributed.Client`` of the scheduler at ``address``, or a clear MetachronError."""
    try:
        from distributed import Client
    except ImportError as exc:  # pragma: no cover - distributed is a dependency
        raise MetachronError("--scheduler needs the 'distributed' package") from exc
    try:
        return Client(address, timeout=f"{timeout}s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise MetachronError(
            f"cannot reach the Dask scheduler at {address!r} within {timeout:g} s "
            f"({type(exc).__name__}: {exc}); is it running, and is the address "
            "tcp://HOST:PORT?"
        ) from exc


def run_dask(specs: Sequence[SampleSpec], address: str,
             timeout: float = DEFAULT_CONNECT_TIMEOUT) -> Iterator[tuple[SampleSpec, xr.Dataset]]:
    """Run samples on the Dask distributed cluster whose scheduler is at ``address``.

    The workers must be able to import ``metachron`` (same version); they return the sample
    datasets to this process, which writes them.
    """
    from distributed import as_completed

    client = connect(address, timeout)
    try:
        with client.as_current():
            futures = {client.submit(compute_sample, spec, pure=False): i
                       for i, spec in enumerate(specs)}
            try:
                for fut in as_completed(list(futures)):
                    spec = specs[futures[fut]]
                    try:
                        yield spec, fut.result()
                    except Exception as exc:  # worker lost, serialization...
                        yield spec, _failed(spec, exc)
            finally:
                with contextlib.suppress(Exception):
                    client.cancel(list(futures))
    finally:
        with contextlib.suppress(Exception):
            client.close()


def execute(specs: Sequence[SampleSpec], *, workers: int | None = None,
            scheduler: str | None = None,
            timeout: float = DEFAULT_CONNECT_TIMEOUT) -> Iterator[tuple[SampleSpec, xr.Dataset]]:
    """Run samples locally (default) or on the Dask scheduler at ``scheduler``."""
    if scheduler:
        return run_dask(specs, scheduler, timeout)
    return run_local(specs, workers)
