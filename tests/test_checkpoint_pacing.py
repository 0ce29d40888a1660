"""Wall-time pacing of checkpoints (ensemble samples): none for a short sample, always at a stop.

A sample given a checkpoint file writes its periodic and final checkpoints only once
``CHECKPOINT_SECONDS`` of wall time have passed since it started or since its last one; a stop
by the parent or by a signal always writes one. ``METACHRON_CHECKPOINT_SECONDS`` sets the
pacing (0: every interval and at the end, as before). See docs/reliability.md.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path
from typing import Any

import pytest

from _samples import assert_same_sample
from metachron import observers
from metachron.ensemble import AnalysisSettings, EnsembleSpec, run_ensemble, sample
from metachron.ensemble.spec import SampleSpec
from metachron.errors import Interrupted, ParameterError
from metachron.io import read_checkpoint
from metachron.observers import Observer, RunContext
from metachron.params import ModelParams
from metachron.simulate import simulate
from metachron.sweep import SweepSpec, run_sweep
from test_ensemble_carpet import _StopAfter  # a stop mid-run

VARIABLE = "METACHRON_CHECKPOINT_SECONDS"


def _spec(t_max: float = 60.0, stop: bool = False) -> SampleSpec:
    """A ring of 6 (about half a second a sample)."""
    return EnsembleSpec(n_flagella=(6,), samples=1, master_seed=5, t_max=t_max,
                        analysis=AnalysisSettings(stop_on_convergence=stop)).sample_specs()[0]


def _written(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The steps of every checkpoint written from now on (the real write still happens)."""
    steps: list[int] = []
    real = observers.write_checkpoint

    def spy(path: Path, header: dict[str, Any], arrays: dict[str, Any]) -> None:
        steps.append(int(header["step"]))
        real(path, header, arrays)

    monkeypatch.setattr(observers, "write_checkpoint", spy)
    return steps


def test_short_sample_with_the_default_pacing_writes_no_checkpoint(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(VARIABLE, raising=False)
    assert sample.checkpoint_seconds() == sample.CHECKPOINT_SECONDS == 30.0
    steps = _written(monkeypatch)
    path = tmp_path / "partial" / "s.checkpoint.npz"
    done = sample.compute_sample(_spec(), path)  # 3 periodic checkpoints due, and the final
    assert done.attrs["status"] == "done"
    assert steps == []
    assert not path.exists()
    assert_same_sample(done, sample.compute_sample(_spec()), by_repr=True)


def test_pacing_zero_writes_every_interval_and_at_the_end(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(VARIABLE, "0")
    steps = _written(monkeypatch)
    path = tmp_path / "s.checkpoint.npz"
    done = sample.compute_sample(_spec(), path)
    # every 20 time units (5000 steps of dt = 4e-3), t = 60 among them, then the final one
    assert done.attrs["steps"] == 15000
    assert steps == [5000, 10000, 15000, 15000]
    assert read_checkpoint(path)[0]["step"] == 15000


def test_periodic_checkpoints_wait_for_the_wall_time(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # a clock that reads the simulated time: one wall second per time unit
    clock = {"now": 0.0}

    class Clock:
        @staticmethod
        def perf_counter() -> float:
            return clock["now"]

    class Tick(Observer):
        interval = 1.0

        def observe(self, run: RunContext) -> None:
            clock["now"] = run.t

    monkeypatch.setattr(observers, "time", Clock)
    steps = _written(monkeypatch)
    dt = 4e-3
    simulate(ModelParams(n_flagella=3, bc="open"), 10.0, dt=dt, record_every=0.5,
             checkpoint=tmp_path / "c.npz", checkpoint_every=1.0, checkpoint_seconds=2.5,
             observers=[Tick()])
    # written at t = 3, 6, 9 (2.5 s after the start, then after each); not at t = 10 (1 s)
    assert steps == [750, 1500, 2250]


def test_a_stop_by_the_parent_always_writes_and_the_resume_is_bit_identical(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(VARIABLE, "1e9")  # no periodic or final checkpoint is ever due
    steps = _written(monkeypatch)
    spec, path = _spec(t_max=60.0), tmp_path / "s.checkpoint.npz"
    # looked at before the sample starts, then every STOP_CHECK_FRAMES = 10 frames (0.2) from
    # t = 0: the 41st look, at t = 7.8 (step 1950), stops it
    assert sample.STOP_CHECK_FRAMES == 10
    monkeypatch.setattr(sample, "_STOP", _StopAfter(40))
    with pytest.raises(sample.SampleInterrupted):
        sample.compute_sample(spec, path)
    assert steps == [1950]
    assert read_checkpoint(path)[0]["step"] == steps[0]
    monkeypatch.setattr(sample, "_STOP", None)
    resumed = sample.compute_sample(spec, path)
    assert len(steps) == 1  # resumed to its end: no further checkpoint due
    assert_same_sample(resumed, sample.compute_sample(spec), by_repr=True)


class _Signal(Observer):
    """Send this process ``signum`` once the run reaches ``at`` (a Ctrl-C in mid-run)."""

    def __init__(self, at: float, signum: int) -> None:
        self.interval, self.at, self.signum = 0.2, at, signum

    def observe(self, run: RunContext) -> None:
        if abs(run.t - self.at) < 1e-9:
            os.kill(os.getpid(), self.signum)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_always_writes_the_checkpoint(tmp_path: Path, signum: int) -> None:
    params, path = ModelParams(n_flagella=3, bc="open"), tmp_path / "c.npz"
    kwargs: dict[str, Any] = {"dt": 4e-3, "record_every": 0.2, "checkpoint": path,
                              "checkpoint_every": 2.0, "checkpoint_seconds": 1e9}
    with pytest.raises(Interrupted):
        simulate(params, 4.0, observers=[_Signal(1.0, signum)], **kwargs)
    step = read_checkpoint(path)[0]["step"]
    assert 250 <= step <= 300, step  # stopped at the observation after the signal
    resumed = simulate(params, 4.0, resume=True, **kwargs)
    assert resumed.diagnostics["resumed_from_step"] == step
    whole = simulate(params, 4.0, dt=4e-3, record_every=0.2)
    assert resumed.h.tobytes() == whole.h.tobytes()


@pytest.mark.parametrize("text", ["abc", "-1", "nan", "inf", ""])
def test_a_bad_pacing_is_refused_in_one_line_before_any_work(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, text: str) -> None:
    monkeypatch.setenv(VARIABLE, text)
    with pytest.raises(ParameterError) as caught:
        sample.checkpoint_seconds()
    message = str(caught.value)
    assert message == (f"METACHRON_CHECKPOINT_SECONDS = {text!r} is not allowed: a number of "
                       "seconds >= 0 (default 30; 0 checkpoints every interval)")
    out = tmp_path / "ens"
    with pytest.raises(ParameterError, match="METACHRON_CHECKPOINT_SECONDS"):
        run_ensemble(EnsembleSpec(n_flagella=(4,), samples=1, t_max=4.0), out, workers=1,
                     progress=False)
    assert not out.exists()
    # a sweep too (its pool workers would have failed every point, reported as dying)
    with pytest.raises(ParameterError, match="METACHRON_CHECKPOINT_SECONDS"):
        run_sweep(SweepSpec(axes={"n_flagella": (4,), "eps": (0.2, 0.3)}, samples=1,
                            t_max=4.0), tmp_path / "sweep", workers=2, progress=False)
    assert not (tmp_path / "sweep").exists()


def test_simulate_refuses_a_negative_pacing(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match=r"checkpoint_seconds = -1\.0 is not allowed"):
        simulate(ModelParams(n_flagella=3, bc="open"), 1.0, checkpoint=tmp_path / "c.npz",
                 checkpoint_every=0.5, checkpoint_seconds=-1.0)
