"""Executors of ensemble samples: a local process pool (default) or a Dask distributed cluster.

Every executor runs the same pure function :func:`~metachron.ensemble.sample.compute_sample`
on one :class:`~metachron.ensemble.spec.SampleSpec` at a time and yields ``(spec, dataset)``
as samples finish; the caller writes the sample files, so workers need no shared file
system. A sample that fails inside the function comes back as a ``failed`` dataset; a sample
whose worker dies is run again (a new local pool, or Dask's own rescheduling), and reported as
``failed`` only if that keeps happening.

Interrupts: local workers are started with SIGINT blocked (a Ctrl-C reaches the whole
terminal's process group, but only the parent acts on it: :func:`_signals_deferred`); when
the parent stops early (Ctrl-C, SIGTERM through :func:`sigterm_raises`, any exception), it
sets its workers' stop event: each checkpoints its running sample and exits
(:mod:`metachron.ensemble.sample`); it waits for them: no worker outlives the ensemble. The
parent waits for results with signals held back (:func:`_next_finished`), so a signal is raised
between two samples, never inside a lock of the pool. Run in this process (``workers = 1``), a
sample stops at a signal, checkpoints, and the run stops as a pool's does.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import functools
import multiprocessing
import os
import queue
import signal
import socket
import threading
import time
from collections.abc import Callable, Generator, Iterator, Sequence
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

import xarray as xr

from metachron.config import DEFAULT_CONNECT_TIMEOUT
from metachron.ensemble.sample import compute_sample, set_stop_event
from metachron.ensemble.samplefile import failed_dataset
from metachron.ensemble.spec import SampleSpec
from metachron.errors import Interrupted, MetachronError, ParameterError
from metachron.interrupts import deferred_signals

#: Times a sample whose worker process died is run again in a new local pool.
MAX_TASK_RETRIES = 3
#: Seconds to wait for a Dask scheduler before giving up.
#: Environment variables pinning numerical libraries to one thread per worker process.
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                "NUMBA_NUM_THREADS")
#: Seconds a stopped worker has to checkpoint its sample and exit before it is killed.
STOP_GRACE = 30.0
#: Exit status of ``metachron ensemble`` stopped by SIGTERM (128 + 15, the shell's convention).
SIGTERM_EXIT = 128 + signal.SIGTERM
#: Seconds between two looks for a signal while the parent waits for its workers.
_POLL_SECONDS = 0.1


class Terminated(KeyboardInterrupt):
    """SIGTERM reached the ensemble's main process (raised by :func:`sigterm_raises`).

    A :class:`KeyboardInterrupt`, so that it stops the run as Ctrl-C does and no
    ``except Exception`` on the way records it as a sample's failure.
    """


@contextlib.contextmanager
def sigterm_raises() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Terminated` in the main thread (once).

    Further SIGTERMs are ignored while the run stops (its workers checkpoint and exit); the
    previous handler is restored on leaving. Outside the main thread this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: object) -> None:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        raise Terminated

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back while worker processes are started.

    SIGINT is blocked in this thread, so that a process started meanwhile inherits the mask
    (its SIGINT stays blocked for good: a terminal's Ctrl-C reaches the whole process group,
    and only the parent acts on it, through :func:`_stop_pool`; SIGTERM is left deliverable,
    for a straggler). The Python handlers of both are deferred too
    (:func:`~metachron.interrupts.deferred_signals`), so that no KeyboardInterrupt cuts a
    worker's start in half (the worker then printed an ``EOFError`` traceback) nor leaves the
    pool's lock held.
    """
    with deferred_signals():
        old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _next_finished(finished: queue.SimpleQueue[cf.Future[Any]]) -> cf.Future[Any] | None:
    """The next future the pool finished, or None if a signal came first and did not raise.

    The wait polls a queue fed by the futures' done-callbacks, with signals held back
    (:func:`~metachron.interrupts.deferred_signals`): a Ctrl-C or SIGTERM is raised here, on
    leaving, never inside the locks of ``concurrent.futures`` (an interrupt there could leave a
    future's lock held, and the pool's manager thread waiting for it for good).
    """
    with deferred_signals() as deferral:
        while not deferral.caught:
            with contextlib.suppress(queue.Empty):
                return finished.get(timeout=_POLL_SECONDS)
    return None


def _stop_pool(pool: cf.ProcessPoolExecutor, stop: Any) -> None:
    """Stop a pool at once: its samples checkpoint and return, its workers exit.

    ``stop`` (the workers' :func:`~metachron.ensemble.sample.set_stop_event`) is set and the
    queue cancelled; each worker leaves through the pool's own shutdown, so that no result is
    cut in half on the pipe (a worker killed while sending one hangs the pool). One still
    alive after :data:`STOP_GRACE` seconds is terminated, then killed.
    """
    with deferred_signals():  # a second Ctrl-C waits for the stop (bounded by STOP_GRACE)
        stop.set()
        processes = list(getattr(pool, "_processes", {}).values())  # private since Python 3.2
        pool.shutdown(wait=False, cancel_futures=True)
        deadline = time.monotonic() + STOP_GRACE
        for proc in processes:
            with contextlib.suppress(Exception):
                proc.join(max(0.0, deadline - time.monotonic()))
        for proc in processes:
            with contextlib.suppress(Exception):
                if proc.is_alive():
                    proc.terminate()
                    proc.join(5.0)
                    if proc.is_alive():
                        proc.kill()
                        proc.join(5.0)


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


def run_local(specs: Sequence[SampleSpec], workers: int | None = None,
              checkpoint: Callable[[SampleSpec], Path] | None = None,
              ) -> Generator[tuple[SampleSpec, xr.Dataset], None, None]:
    """Run samples on a local process pool of ``workers`` processes (default all cores).

    ``workers = 1`` runs them in this process, one after the other. Worker processes are
    started with ``spawn`` and one thread per numerical library, so that results do not
    depend on the number of workers. A worker that dies (OOM killer, SIGKILL) breaks a
    ``ProcessPoolExecutor``; the samples it took down with it are then run again in a new pool,
    each up to :data:`MAX_TASK_RETRIES` times, before they are reported as failed.
    ``checkpoint(spec)``, if given, is the sample's checkpoint file
    (:func:`~metachron.ensemble.sample.compute_sample`). If the caller stops early (an
    exception, Ctrl-C, :class:`Terminated`, closing the generator), the workers are stopped
    (they checkpoint their samples) before this returns.
    """
    n = check_workers(workers)

    def path(spec: SampleSpec) -> Path | None:
        return None if checkpoint is None else checkpoint(spec)

    if n == 1 or len(specs) <= 1:
        for spec in specs:
            try:
                dataset = compute_sample(spec, path(spec))
            except Interrupted as exc:  # the sample stopped at a signal and wrote its checkpoint
                raise (Terminated() if exc.signum == signal.SIGTERM else KeyboardInterrupt()) \
                    from None
            yield spec, dataset
        return
    tasks = [(spec, path(spec)) for spec in specs]
    with contextlib.closing(run_tasks(compute_sample, tasks, n)) as finished:
        for i, fut in finished:
            try:
                dataset = fut.result()
            except Exception as exc:  # its worker died every time, pickling, an error outside
                yield specs[i], _failed(specs[i], exc)
            else:
                yield specs[i], dataset


def _ended_by_sigterm(fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)`` in a pool worker of :func:`run_tasks`, which a SIGTERM ends.

    The parent stops its workers through their stop event (:func:`_stop_pool`). A SIGTERM
    sent to a worker itself (the pool breaking when another worker died, a straggler of
    :func:`_stop_pool`, ``kill -TERM``) is turned by the time loop into a stop of the running
    sample, which writes its checkpoint and raises :class:`~metachron.errors.Interrupted` (a
    sweep point's ensemble, run in the worker, turns that into :class:`Terminated`); the
    worker then exits at once (status 128 + signal), and its task runs again as a killed
    worker's does. Returning to the pool's loop instead, it took the tasks still queued for it
    and wrote their results into a pipe that the broken pool no longer reads: the pool's
    shutdown then waited for it for good. (A ``SystemExit`` would be caught by that loop and
    sent to the parent as the task's error.)
    """
    try:
        return fn(*args)
    except Interrupted as exc:  # a sample's time loop stopped at the signal, checkpointed
        os._exit(128 + exc.signum)
    except KeyboardInterrupt:  # Terminated (SIGINT is blocked in the workers)
        os._exit(128 + signal.SIGTERM)


def _init_task_worker(stop: Any, initializer: Callable[..., None] | None,
                      initargs: tuple[Any, ...]) -> None:
    set_stop_event(stop)
    if initializer is not None:
        initializer(*initargs)


def run_tasks(fn: Callable[..., Any], tasks: Sequence[tuple[Any, ...]], workers: int,
              initializer: Callable[..., None] | None = None, initargs: tuple[Any, ...] = (),
              ) -> Generator[tuple[int, cf.Future[Any]], None, None]:
    """Run ``fn(*task)`` for every task on ``workers`` spawned processes; yield as each ends.

    Yields ``(index of the task, its finished future)``. Workers are started with ``spawn``,
    one thread per numerical library and SIGINT blocked (:func:`_signals_deferred`); each is
    given its pool's stop event (:func:`~metachron.ensemble.sample.set_stop_event`), then
    runs ``initializer(*initargs)``. A worker that a SIGTERM reaches exits once its work is
    checkpointed (:func:`_ended_by_sigterm`). A worker that dies (OOM killer, SIGKILL) breaks the
    pool: every task it took down with it (those running or queued) is submitted again in a
    new pool, each up to :data:`MAX_TASK_RETRIES` times; after that its future, holding the
    ``BrokenProcessPool``, is yielded. The parent waits with signals held back
    (:func:`_next_finished`). If the caller stops early (an exception, Ctrl-C,
    :class:`Terminated`, closing the generator), the workers are stopped
    (:func:`_stop_pool`) before this returns.
    """
    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    for k in _THREAD_VARS:
        os.environ.setdefault(k, "1")
    try:
        ctx = multiprocessing.get_context("spawn")
        retries = [0] * len(tasks)
        pending = list(range(len(tasks)))
        while pending:
            lost: list[int] = []
            stop = ctx.Event()
            with cf.ProcessPoolExecutor(max_workers=min(workers, len(pending)), mp_context=ctx,
                                        initializer=_init_task_worker,
                                        initargs=(stop, initializer, initargs)) as pool:
                with _signals_deferred():  # the workers start with SIGINT blocked
                    task = functools.partial(_ended_by_sigterm, fn)
                    futures = {pool.submit(task, *tasks[i]): i for i in pending}
                finished: queue.SimpleQueue[cf.Future[Any]] = queue.SimpleQueue()
                for submitted in futures:
                    submitted.add_done_callback(finished.put)
                try:
                    for _ in range(len(futures)):
                        while (fut := _next_finished(finished)) is None:
                            pass  # a signal whose handler did not raise: wait on
                        i = futures[fut]
                        if isinstance(fut.exception(), BrokenProcessPool) \
                                and retries[i] < MAX_TASK_RETRIES:  # a worker died
                            retries[i] += 1
                            lost.append(i)
                        else:
                            yield i, fut
                except BaseException:  # interrupted, or the caller stopped: stop the workers
                    _stop_pool(pool, stop)
                    raise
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


def _probe(address: str, timeout: float) -> None:
    """Refuse a malformed address, or a TCP/TLS one nothing listens on, in one line, fast.

    ``distributed.Client`` would take the timeout and more to fail, and its ``__del__`` then
    prints a traceback; a plain socket connection answers at once.
    """
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        protocol, location = parse_address(address, strict=True)
        host, port = parse_host_port(location) if protocol in ("tcp", "tls") else ("", 0)
    except ValueError as exc:
        raise MetachronError(f"cannot reach the Dask scheduler at {address!r}: not an address "
                             f"tcp://HOST:PORT ({exc})") from None
    if not host:
        return
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as exc:
        raise MetachronError(
            f"cannot reach the Dask scheduler at {address!r} within {timeout:g} s "
            f"({type(exc).__name__}: {exc}); is it running, and is the address "
            "tcp://HOST:PORT?"
        ) from None


def connect(address: str, timeout: float = DEFAULT_CONNECT_TIMEOUT) -> Any:
    """A ``distributed.Client`` of the scheduler at ``address``, or a clear MetachronError."""
    try:
        from distributed import Client
    except ImportError as exc:  # pragma: no cover - distributed is a dependency
        raise MetachronError("--scheduler needs the 'distributed' package") from exc
    _probe(address, timeout)
    try:
        return Client(address, timeout=f"{timeout}s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise MetachronError(
            f"cannot reach the Dask scheduler at {address!r} within {timeout:g} s "
            f"({type(exc).__name__}: {exc}); is it running, and is the address "
            "tcp://HOST:PORT?"
        ) from exc


def run_dask(specs: Sequence[SampleSpec], address: str,
             timeout: float = DEFAULT_CONNECT_TIMEOUT,
             ) -> Generator[tuple[SampleSpec, xr.Dataset], None, None]:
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


def expected_cost(spec: SampleSpec) -> int:
    """A sample's expected cost, in flagellum-steps: ``N_c`` (a carpet's ``R C``) times the
    scheme's steps to ``t_max`` (a sample that converges stops earlier, so this is an upper
    bound; every sample of an ensemble shares the scheme and ``dt``)."""
    return spec.n_flagella * max(1, round(spec.t_max / spec.dt))


def largest_first(specs: Sequence[SampleSpec]) -> list[SampleSpec]:
    """The samples in decreasing :func:`expected_cost`, ties in their given order (a stable
    sort): the slowest samples start first, so that the pool's tail is made of fast ones."""
    return sorted(specs, key=lambda spec: -expected_cost(spec))


def execute(specs: Sequence[SampleSpec], *, workers: int | None = None,
            scheduler: str | None = None,
            timeout: float = DEFAULT_CONNECT_TIMEOUT,
            checkpoint: Callable[[SampleSpec], Path] | None = None,
            ) -> Generator[tuple[SampleSpec, xr.Dataset], None, None]:
    """Run samples locally (default) or on the Dask scheduler at ``scheduler``.

    The samples are submitted largest first (:func:`largest_first`); they are yielded as they
    finish, in any order. ``checkpoint`` (local runs only: Dask workers need not share this
    file system) gives each sample's checkpoint file.
    """
    specs = largest_first(specs)
    if scheduler:
        return run_dask(specs, scheduler, timeout)
    return run_local(specs, workers, checkpoint)
