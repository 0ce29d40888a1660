"""Signals held back across critical sections (metachron.interrupts) and where they are used.

A Ctrl-C that lands inside xarray's netCDF write can leave its HDF5 lock held, and the write's
own clean-up then waits for that lock for good (``metachron ensemble`` hung this way on SIGINT).
Within :func:`deferred_signals` a signal is recorded and raised on leaving; the writers and
readers of :mod:`metachron.io` and the ensemble's wait for its workers run inside one.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from metachron.interrupts import deferred_signals
from metachron.io import open_dataset, write_dataset


@pytest.fixture(autouse=True)
def default_handlers() -> Iterator[None]:
    """Each test starts from Python's own handlers and leaves them so."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    for s, handler in saved.items():
        signal.signal(s, handler)


def test_a_signal_in_the_block_is_raised_on_leaving_after_the_block_ran() -> None:
    steps: list[object] = []

    def section() -> None:
        with deferred_signals() as deferral:
            signal.raise_signal(signal.SIGINT)
            steps.append(list(deferral.caught))

    with pytest.raises(KeyboardInterrupt):
        section()
    assert steps == [[signal.SIGINT]]  # the block went on after the signal
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_each_signal_is_raised_once_in_order_and_its_own_handler_acts() -> None:
    seen: list[int] = []
    caught: list[list[int]] = []
    signal.signal(signal.SIGTERM, lambda n, frame: seen.append(n))

    def section() -> None:
        with deferred_signals() as deferral:
            signal.raise_signal(signal.SIGTERM)
            signal.raise_signal(signal.SIGINT)
            signal.raise_signal(signal.SIGTERM)  # recorded once
            caught.append(list(deferral.caught))
            seen.append(0)

    with pytest.raises(KeyboardInterrupt):
        section()
    assert caught == [[signal.SIGTERM, signal.SIGINT]]
    assert seen == [0, signal.SIGTERM]  # SIGTERM's handler ran after the block, then SIGINT's


def test_sections_nest_the_inner_one_hands_its_signal_to_the_outer_one() -> None:
    order: list[object] = []

    def section() -> None:
        with deferred_signals() as outer:
            with deferred_signals() as inner:
                signal.raise_signal(signal.SIGINT)
            order.append((list(inner.caught), list(outer.caught)))

    with pytest.raises(KeyboardInterrupt):
        section()
    assert order == [([signal.SIGINT], [signal.SIGINT])]


def test_an_ignored_signal_stays_ignored() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with deferred_signals() as deferral:
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
        signal.raise_signal(signal.SIGINT)
    assert deferral.caught == []


def test_outside_the_main_thread_nothing_is_changed() -> None:
    handlers = []

    def look() -> None:
        with deferred_signals() as deferral:
            handlers.append(signal.getsignal(signal.SIGINT))
            handlers.append(deferral.caught)

    thread = threading.Thread(target=look)
    thread.start()
    thread.join()
    assert handlers == [signal.default_int_handler, []]


def _dataset() -> xr.Dataset:
    return xr.Dataset({"h": (("t", "s"), np.arange(12.0).reshape(3, 4))}, attrs={"k": 1})


def test_a_ctrl_c_during_a_netcdf_write_comes_after_the_whole_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = xr.Dataset.to_netcdf

    def interrupted_write(self: xr.Dataset, *args: object, **kwargs: object) -> object:
        signal.raise_signal(signal.SIGINT)  # as if Ctrl-C landed inside xarray's write
        return real(self, *args, **kwargs)  # type: ignore[call-overload]

    monkeypatch.setattr(xr.Dataset, "to_netcdf", interrupted_write)
    path = tmp_path / "out.nc"
    with pytest.raises(KeyboardInterrupt):
        write_dataset(_dataset(), path)
    monkeypatch.undo()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.nc"]  # no temporary file left
    np.testing.assert_array_equal(open_dataset(path)["h"].values, _dataset()["h"].values)


def test_a_ctrl_c_during_a_netcdf_read_comes_after_the_read(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = write_dataset(_dataset(), tmp_path / "in.nc")
    real = xr.Dataset.load
    loaded = []

    def interrupted_load(self: xr.Dataset, **kwargs: object) -> xr.Dataset:
        signal.raise_signal(signal.SIGINT)
        loaded.append(real(self, **kwargs))
        return loaded[-1]

    monkeypatch.setattr(xr.Dataset, "load", interrupted_load)
    with pytest.raises(KeyboardInterrupt):
        open_dataset(path)
    assert len(loaded) == 1
    assert loaded[0].attrs["k"] == 1
