"""SIGINT and SIGTERM held back across sections that an exception must not cut in half.

Python raises ``KeyboardInterrupt`` (or whatever a handler raises) between any two bytecodes of
the main thread. Inside a library's critical section that can leave a lock held for good: an
interrupt that lands in xarray's netCDF write between acquiring and releasing its HDF5 lock
makes the write's own clean-up wait for that lock forever, and one that lands inside
``concurrent.futures`` can leave a future's lock held while the pool's manager thread waits for
it. :func:`deferred_signals` records a signal instead and delivers it, to the handler that was
in place before, when the section ends. :func:`signals_caught`, which installs and restores
the handlers, is shared with the time loop's stop on a signal.
"""

from __future__ import annotations

import contextlib
import dataclasses
import signal
import threading
from collections.abc import Callable, Iterator
from typing import Any

#: The signals a section holds back: Ctrl-C and a batch system's SIGTERM.
HELD_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@dataclasses.dataclass
class Deferral:
    """What arrived while a section held signals back: their numbers, first one first."""

    caught: list[int] = dataclasses.field(default_factory=list)

    def record(self, signum: int, frame: object) -> None:
        """The handler installed while the section runs."""
        if signum not in self.caught:
            self.caught.append(signum)


@contextlib.contextmanager
def signals_caught(handler: Callable[[int, Any], None]) -> Iterator[None]:
    """Within the block, ``handler`` takes SIGINT and SIGTERM; on leaving, the previous
    handlers are back.

    A signal the process ignores (``SIG_IGN``: a pool worker's SIGINT, a background job's)
    stays ignored, and one whose handler Python did not install is left alone (it could not
    be restored). Outside the main thread (where no handler can be installed, and none runs)
    this does nothing.
    """
    previous: dict[signal.Signals, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for held in HELD_SIGNALS:
            current = signal.getsignal(held)
            if current is not None and current != signal.SIG_IGN:
                previous[held] = signal.signal(held, handler)
    try:
        yield
    finally:
        for held, former in previous.items():
            signal.signal(held, former)


@contextlib.contextmanager
def deferred_signals() -> Iterator[Deferral]:
    """Within the block, SIGINT and SIGTERM are recorded, not acted on.

    On leaving, the previous handlers are restored and the signals that arrived (each once) are
    raised again in order (``signal.raise_signal``), so that their own handlers act there: the
    default SIGINT handler raises ``KeyboardInterrupt`` after the block, outside any lock it
    took. Which signals are taken over is :func:`signals_caught`'s rule (an ignored one stays
    ignored; nothing happens outside the main thread). Sections nest: an inner one hands its
    signal to the outer one on leaving.
    """
    deferral = Deferral()
    try:
        with signals_caught(deferral.record):
            yield deferral
    finally:
        for signum in deferral.caught:  # in order; the first handler that raises ends it
            signal.raise_signal(signum)
