"""Run a simulation of Eq. (1): the one time loop, and the result object.

:func:`run_loop` owns time: it advances a :class:`~metachron.schemes.base.Stepper` and calls
the observers (:mod:`metachron.observers`) at their intervals. :func:`simulate` is the
user-facing function: it builds the model, the scheme, the standard observers (recorder,
blow-up guard, checkpoints, progress) and returns a :class:`SimulationResult`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import math
import signal
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr
from threadpoolctl import ThreadpoolController

from metachron import __version__
from metachron.errors import Interrupted, ParameterError, RunFileError
from metachron.interrupts import signals_caught
from metachron.io import frame_log_path_for, read_checkpoint, read_frames
from metachron.model import ArrayModel
from metachron.observers import (
    Checkpointer,
    FiniteGuard,
    Observer,
    ProgressBar,
    Recorder,
    RunContext,
)
from metachron.params import ModelParams
from metachron.preflight import check_initial_state
from metachron.provenance import provenance
from metachron.runfile import RUN_FORMAT, RUN_FORMAT_VERSION
from metachron.schemes import DEFAULT_SCHEME, get_scheme
from metachron.schemes.base import Stepper
from metachron.seeding import initial_phases
from metachron.timegrid import (
    default_record_every,
    steps_per_interval,
    total_steps,
)
from metachron.types import FloatArray

#: The controller of :func:`single_threaded_blas`, with ``len(sys.modules)`` when it was made.
_blas_controller: tuple[int, ThreadpoolController] | None = None


def single_threaded_blas() -> contextlib.AbstractContextManager[object]:
    """Limit BLAS to one thread: the loop's small products only lose from threading.

    Measured on 2 cores: a ``100 x 100`` by ``100 x 80`` product slows ten-fold when OpenBLAS
    threads compete with another process; parallelism comes from running samples side by side.

    The controller that finds the loaded BLAS libraries is made again only after an import
    (``sys.modules`` changed size), the way a BLAS library gets loaded: its scan of every
    loaded shared library took 0.5-1.5 ms, twice for each ensemble sample.
    """
    global _blas_controller
    modules = len(sys.modules)
    if _blas_controller is None or _blas_controller[0] != modules:
        _blas_controller = (modules, ThreadpoolController())
    return _blas_controller[1].limit(limits=1, user_api="blas")


def run_loop(run: RunContext, observers: Sequence[Observer], fresh: bool = True) -> RunContext:
    """Advance ``run.stepper`` to ``run.total_steps``, calling observers at their intervals.

    Parameters
    ----------
    run
        The context (stepper, dt, current and total step count).
    observers
        Observers; each one's ``interval`` must be a whole number of steps.
    fresh
        Whether this is the start of a run (observers then also see step 0).
    """
    run.observers = tuple(observers)
    timed = [(o, steps_per_interval(f"{type(o).__name__}.interval", o.interval, run.dt))
             for o in observers if o.interval is not None]
    for obs in observers:
        obs.start(run)
    if fresh and run.step == 0:
        for obs, _ in timed:
            obs.observe(run)
    # each observer's next step, kept rather than recomputed: this loop turns once per frame
    due = [run.step + stride - run.step % stride for _, stride in timed]
    advance = run.stepper.advance
    while run.step < run.total_steps and run.stop_reason is None and run.interrupted is None:
        target = min(min(due, default=run.total_steps), run.total_steps)
        advance(target - run.step)
        run.step = target
        for i, (obs, stride) in enumerate(timed):
            if due[i] == target:  # in the observers' order, as each one's multiple comes
                obs.observe(run)
                due[i] = target + stride
    for obs in observers:
        obs.finish(run)
    return run


@dataclasses.dataclass
class SimulationResult:
    """A finished run: recorded frames, parameters, scheme and diagnostics.

    Attributes
    ----------
    params
        Model parameters.
    scheme
        Name of the time-stepper.
    dt
        Time step.
    times
        Recording times, shape ``(T,)``.
    h
        Recorded states, shape ``(T, N_c, n)``.
    xi
        Grid positions of the unknowns, ``i dx`` for ``i = 1..n``.
    theta0
        Initial phases of Eq. (4), or None for a start from a given state.
    record_every
        Recording interval.
    steps
        Number of time steps taken in total.
    diagnostics
        Version, wall time, stop reason, resumption.
    """

    params: ModelParams
    scheme: str
    dt: float
    times: FloatArray
    h: FloatArray
    xi: FloatArray
    theta0: FloatArray | None
    record_every: float
    steps: int
    diagnostics: dict[str, Any]

    @property
    def final_state(self) -> FloatArray:
        """The last recorded state, shape ``(N_c, n)``."""
        return self.h[-1]

    def attrs(self) -> dict[str, Any]:
        """Provenance attributes of the run file (no wall-clock values: files are repeatable)."""
        return {
            "format": RUN_FORMAT,
            "format_version": RUN_FORMAT_VERSION,
            **provenance(),
            **self.params.to_dict(),
            **self.params.geometry.to_attrs(),
            "scheme": self.scheme,
            "dt": self.dt,
            "record_every": self.record_every,
            "t_end": float(self.steps * self.dt),
            "steps": self.steps,
            "initial_condition": "eq4" if self.theta0 is not None else "given state",
            "stop_reason": self.diagnostics.get("stop_reason") or "",
        }

    def to_dataset(self) -> xr.Dataset:
        """The run as an :class:`xarray.Dataset` in the run-file format (:mod:`metachron.io`)."""
        n_flag = self.params.n_flagella
        row, col = self.params.geometry.row_col(np.arange(n_flag))
        coords = {
            "time": ("time", self.times, {"long_name": "time t"}),
            "flagellum": ("flagellum", np.arange(1, n_flag + 1), {"long_name": "index j"}),
            "row": ("flagellum", row, {"long_name": "lattice row (0-based)"}),
            "col": ("flagellum", col, {"long_name": "lattice column (0-based)"}),
            "xi": ("xi", self.xi, {"long_name": "arclength xi"}),
        }
        data: dict[str, Any] = {
            "h": (("time", "flagellum", "xi"), self.h, {"long_name": "displacement h_j(xi, t)"})
        }
        if self.theta0 is not None:
            data["theta0"] = ("flagellum", self.theta0, {"long_name": "initial phase, Eq. (4)"})
        if self.params.freq_spread > 0:
            data["eta"] = ("flagellum", self.params.eta,
                           {"long_name": "frequency disorder eta_j: speed c (1 + s eta_j)"})
        return xr.Dataset(data, coords=coords, attrs=self.attrs())


#: Settings a checkpoint records that must be the same to resume from it (the final time may
#: differ: a run resumed towards another t_end equals an uninterrupted run to that t_end, as
#: long as the checkpoint lies before it).
RUN_DEFINING = ("params", "scheme", "dt", "record_every", "initial_state")


def _checkpoint_header(
    params: ModelParams, scheme: str, dt: float, record_every: float,
    initial_state: FloatArray | None, t_end: float,
) -> dict[str, Any]:
    initial = (
        "eq4" if initial_state is None
        else "sha256:" + hashlib.sha256(np.ascontiguousarray(initial_state).tobytes()).hexdigest()
    )
    return {
        "params": params.to_dict(),
        "scheme": scheme,
        "dt": dt,
        "record_every": record_every,
        "initial_state": initial,
        "t_end": t_end,
        "metachron_version": __version__,
    }


def _resume(
    path: Path, header: dict[str, Any], stepper: Stepper, observers: Sequence[Observer],
    total: int,
) -> int:
    saved, arrays = read_checkpoint(path)
    for key in RUN_DEFINING:
        if saved.get(key) != header[key]:
            raise RunFileError(
                f"checkpoint {str(path)!r} was written with {key} = {saved.get(key)!r}, "
                f"not {header[key]!r}; remove it or run with the same settings"
            )
    step = saved.get("step")
    if isinstance(step, int) and step > total:
        raise RunFileError(
            f"checkpoint {str(path)!r} is at t = {step * header['dt']:g}, beyond t_end = "
            f"{header['t_end']:g} (it was written for t_end = {saved.get('t_end')!r}); resume "
            f"with t_end >= {step * header['dt']:g}, or remove it to start afresh"
        )
    state = {k[8:]: v for k, v in arrays.items() if k.startswith("stepper.")}
    shape = np.shape(stepper.h)  # every array of a scheme's state has the state's shape
    try:  # a checkpoint whose header fits but whose arrays do not is refused, not half-used
        step = int(saved["step"])
        if step < 0 or not state or any(np.shape(v) != shape for v in state.values()):
            raise ValueError(f"step {step} or the scheme's arrays do not fit the shape {shape}")
        stepper.set_state(state)
        if not stepper.is_finite():
            raise ValueError("the saved state is not finite")
        for obs in observers:
            if isinstance(obs, Recorder):
                times = arrays["recorder.times"]
                count = int(saved["frames"])
                if count != len(times):
                    raise ValueError(f"{count} frames counted for {len(times)} recording times")
                frames = read_frames(frame_log_path_for(path), count, stepper.h.shape,
                                     int(saved["frames_crc32"]))
                obs.set_state({"times": times, "frames": frames})
            elif isinstance(obs, Checkpointer):
                obs.frames_logged = int(saved["frames"])
                obs.frames_crc = int(saved["frames_crc32"])
            elif obs.state_key is not None:
                prefix = obs.state_key + "."
                obs.set_state({k[len(prefix) :]: v for k, v in arrays.items()
                               if k.startswith(prefix)})
    except (KeyError, TypeError, ValueError) as exc:
        raise RunFileError(
            f"checkpoint {str(path)!r} is damaged or foreign ({exc}); remove it to start afresh"
        ) from exc
    return step


@contextlib.contextmanager
def _stop_on_signals(run: RunContext, enabled: bool) -> Iterator[None]:
    """While the loop runs, SIGINT and SIGTERM set ``run.interrupted`` (the loop then stops
    at its next observation, where the state is consistent) instead of killing the process.

    Only in the main thread (the only one that may install signal handlers); the previous
    handlers are restored on exit, so a second Ctrl-C after the loop acts as usual
    (:func:`metachron.interrupts.signals_caught`).
    """
    if not enabled:
        yield
        return

    def stop(signum: int, frame: object) -> None:
        run.interrupted = signum

    with signals_caught(stop):  # an ignored signal stays ignored (a pool worker's SIGINT)
        yield


def simulate(
    params: ModelParams,
    t_end: float,
    *,
    scheme: str = DEFAULT_SCHEME,
    dt: float | None = None,
    record_every: float | None = None,
    initial_state: FloatArray | None = None,
    observers: Sequence[Observer] = (),
    checkpoint: str | Path | None = None,
    checkpoint_every: float | None = None,
    checkpoint_seconds: float = 0.0,
    resume: bool = False,
    progress: bool | None = False,
) -> SimulationResult:
    """Simulate Eq. (1) from ``t = 0`` to ``t_end``.

    Parameters
    ----------
    params
        Model parameters.
    t_end
        Final time (rounded up to a whole number of steps).
    scheme
        Registered scheme name (:func:`metachron.schemes.scheme_names`); default ``sbdf2``.
    dt
        Time step; default the scheme's ``default_dt``. Explicit schemes refuse a ``dt`` above
        their stability limit.
    record_every
        Recording interval, a whole multiple of ``dt``; default the multiple of ``dt``
        nearest to :data:`DEFAULT_RECORD_EVERY`.
    initial_state
        Start from this state, shape ``(N_c, n)``, instead of Eq. (4) with ``params.seed``.
    observers
        Extra observers called by the loop.
    checkpoint
        Checkpoint file; written every ``checkpoint_every``, when the run finishes and when
        SIGINT (Ctrl-C) or SIGTERM stops it (then :class:`~metachron.errors.Interrupted` is
        raised). Its frames go to the frame log beside it (:mod:`metachron.io`).
    checkpoint_every
        Checkpoint interval (time units); required with ``checkpoint``.
    checkpoint_seconds
        Wall-time pacing of the checkpoints (seconds, >= 0; default 0: none): a periodic
        checkpoint, or the final one of a run that ended of itself, is written only once this
        much wall time has passed since the run started or since its last checkpoint; a stop
        by a signal, or by an observer's request
        :data:`~metachron.observers.STOPPED_TO_RESUME`, always writes it
        (:class:`~metachron.observers.Checkpointer`).
    resume
        Continue from ``checkpoint`` if it exists (bit-identical to an uninterrupted run).
    progress
        Show a progress bar (None: only on a terminal).

    Returns
    -------
    SimulationResult
    """
    model = ArrayModel(params)
    stepper_cls = get_scheme(scheme)
    dt = float(stepper_cls.default_dt if dt is None else dt)
    stepper_cls.check_dt(model, dt)
    steps = total_steps(t_end, dt)
    if record_every is None:
        record_every = default_record_every(dt)
    steps_per_interval("record_every", record_every, dt)
    theta0: FloatArray | None = None
    if initial_state is None:
        theta0 = initial_phases(params.seed, params.n_flagella)
        h0 = model.initial_condition(theta0)
    else:
        h0 = np.asarray(initial_state, dtype=float)
        if h0.shape != model.shape or not np.isfinite(h0).all():
            raise ParameterError("initial_state", h0.shape, f"must be finite, shape {model.shape}")
    ckpt_path = Path(checkpoint) if checkpoint is not None else None
    resuming = resume and ckpt_path is not None and ckpt_path.exists()
    if not resuming:  # a resumed run continues from its checkpoint, which already ran
        with single_threaded_blas():
            check_initial_state(stepper_cls, model, dt, h0,
                                from_amplitude=initial_state is None)
    stepper = stepper_cls(model, dt, h0)
    recorder = Recorder(record_every)
    header = _checkpoint_header(params, scheme, dt, record_every, initial_state, steps * dt)
    loop_observers: list[Observer] = [recorder, *observers]
    if ckpt_path is not None:
        if checkpoint_every is None:
            raise ParameterError("checkpoint_every", None, "is required with a checkpoint file")
        steps_per_interval("checkpoint_every", checkpoint_every, dt)
        if not (math.isfinite(checkpoint_seconds) and checkpoint_seconds >= 0):
            raise ParameterError("checkpoint_seconds", checkpoint_seconds,
                                 "a finite number of seconds >= 0 (0: no wall pacing)")
    guard_every = dt * max(1, round(min(record_every, 1.0) / dt))
    loop_observers.append(FiniteGuard(guard_every, ckpt_path))
    checkpointer = (
        Checkpointer(ckpt_path, float(checkpoint_every), header, checkpoint_seconds)
        if ckpt_path is not None and checkpoint_every is not None
        else None
    )
    if checkpointer is not None:
        loop_observers.append(checkpointer)
    loop_observers.append(ProgressBar(dt * max(1, steps // 200), enabled=progress))
    start_step = 0
    if resuming:
        assert ckpt_path is not None
        start_step = _resume(ckpt_path, header, stepper, loop_observers, steps)
    run = RunContext(stepper=stepper, dt=dt, total_steps=steps, step=start_step)
    wall = time.perf_counter()
    # overflow/NaN is reported once, by FiniteGuard (SimulationBlowUp), not as numpy warnings
    with (_stop_on_signals(run, checkpointer is not None), single_threaded_blas(),
          np.errstate(over="ignore", invalid="ignore")):
        # resumed, even from step 0 (a stop before the first step): the checkpoint holds the
        # observers' look at step 0 already, so they must not see it twice
        run_loop(run, loop_observers, fresh=not resuming)
    wall = time.perf_counter() - wall
    if checkpointer is not None:
        checkpointer.write_final(run)
    if run.interrupted is not None:
        name = signal.Signals(run.interrupted).name
        raise Interrupted(
            run.interrupted,
            f"stopped by {name} at t = {run.t:g} of {run.t_end:g}; checkpoint {ckpt_path} "
            f"written: run the same command with --resume to continue",
        )
    times, frames = recorder.as_arrays()
    return SimulationResult(
        params=params,
        scheme=scheme,
        dt=dt,
        times=times,
        h=frames,
        xi=model.grid.xi,
        theta0=theta0,
        record_every=record_every,
        steps=run.step,
        diagnostics={
            "metachron_version": __version__,
            "wall_seconds": wall,
            "resumed_from_step": start_step,
            "stop_reason": run.stop_reason,
            "steps_this_session": run.step - start_step,
        },
    )
