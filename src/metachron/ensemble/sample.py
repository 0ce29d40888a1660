"""One sample of an ensemble: simulate Eq. (1) with the online analysis, make its file dataset.

The end of a sample follows :func:`metachron.observables.analyze` through the same function
(:func:`metachron.observables.states.steady_state`): steady delays = mean of ``tau_j`` from
``t_converged`` on (the last window if not converged), ``tau_s`` = their mean (Eq. 6), state,
winding number and ``2 pi n / (omega N_c)`` (Eq. 7); ``omega`` is measured on the final
buffer. The dataset is the sample file of :mod:`metachron.ensemble.samplefile`. A carpet
sample is analysed by :mod:`metachron.ensemble.online_carpet` into the sample file of
:mod:`metachron.ensemble.sample_carpet`.

A sample given a checkpoint file (the local executors give ``DIR/partial/KEY.checkpoint.npz``)
saves its whole state there (the scheme's, the online analysis' and the recorder's) every
:data:`CHECKPOINT_ANALYSES` analyses and at its end, but only once :data:`CHECKPOINT_SECONDS`
of wall time have passed since the sample started or since its last checkpoint (most samples
take a few seconds: they write none); and always, in a worker process, when its parent asks
it to stop (:func:`set_stop_event`: Ctrl-C, SIGTERM, an error in the parent), or, in the main
process, at SIGINT or SIGTERM. So a SIGKILL, the OOM killer or a power loss loses at most
:data:`CHECKPOINT_SECONDS` of a running sample's wall time plus the time of one checkpoint
interval. It resumes from that file, and a resumed sample is bit-identical to an
uninterrupted one (only ``wall_seconds`` differs). The environment variable
:data:`CHECKPOINT_SECONDS_VARIABLE` sets the pacing (0: every interval and at the end, as
``metachron simulate --checkpoint-every`` does).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
import traceback
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from metachron.ensemble.online import OnlineAnalysis
from metachron.ensemble.online_carpet import CarpetOnlineAnalysis
from metachron.ensemble.sample_carpet import carpet_dataset
from metachron.ensemble.samplefile import (
    failed_dataset,
    identity_attrs,
    optional_int,
    with_checksum,
    write_sample,
)
from metachron.ensemble.spec import SampleSpec
from metachron.errors import Interrupted, MetachronError, ParameterError, RunFileError
from metachron.observers import STOPPED_TO_RESUME, Observer, RunContext
from metachron.provenance import git_commit
from metachron.simulate import SimulationResult, simulate
from metachron.types import FloatArray

#: A sample with a checkpoint file writes it every this many analyses (``analysis_every``,
#: 2 time units by default: every 20 time units), wall time permitting
#: (:data:`CHECKPOINT_SECONDS`), and when its parent stops it.
CHECKPOINT_ANALYSES = 10
#: Wall time (s) a sample's periodic or final checkpoint waits for since the sample started
#: or since its last checkpoint (a stop by the parent or by a signal always writes one).
CHECKPOINT_SECONDS = 30.0
#: The environment variable that overrides :data:`CHECKPOINT_SECONDS` (read as each sample
#: starts, so that spawned workers see it; 0 checkpoints every interval and at the end).
CHECKPOINT_SECONDS_VARIABLE = "METACHRON_CHECKPOINT_SECONDS"
#: Attributes of :class:`OnlineAnalysis` fixed by its constructor's arguments (not saved).
_CONSTRUCTED = ("params", "settings", "interval", "weights", "sqrt_weights", "n_pairs",
                "capacity", "columns", "signal_index", "stride", "analysis_frames")


class _SavedAnalysis(OnlineAnalysis):
    """:class:`OnlineAnalysis` whose whole state goes into the run's checkpoints.

    Every attribute but the constructor's arguments is saved: arrays as they are, lists and
    deques as arrays, scalars (numbers, None, strings) as one JSON header; restored into a
    freshly constructed observer, each to its type there. Floats round-trip exactly.

    The delay history is saved without its spare rows, and the frame buffer, most of a
    checkpoint's bytes, is left out of the checkpoint of a sample that has ended (converged,
    or at ``t_max``: resumed from it, the run stops at once and only the history is read).
    Restored, its slots are zeros, as in a fresh observer. The checkpoints of an earlier
    version, whose ring was followed by a copy of its first slots (twice the slots, of the
    buffer and its norms), are read without the copy.
    """

    state_key = "online"
    #: Whether the run ended for good (set by :meth:`finish`).
    _ended = False

    #: Whether it was restored from such an ended sample's checkpoint (no frames).
    _without_frames = False

    def start(self, run: RunContext) -> None:
        # resumed from the checkpoint of a converged sample (written as it stopped): stop again
        if getattr(self, "converged", False) and self.settings.stop_on_convergence:
            run.request_stop("converged")
        elif self._without_frames and run.step < run.total_steps:
            raise MetachronError(
                f"the checkpoint is of a sample that ended at t = {run.step * run.dt:g}: it "
                "holds no frames to continue it to a later t_max; remove it to start afresh")

    def finish(self, run: RunContext) -> None:
        super().finish(run)
        # not after a stop by a signal or by the parent: that run goes on when resumed
        self._ended = run.interrupted is None and (
            run.stop_reason == "converged"
            or (run.stop_reason is None and run.step >= run.total_steps))

    def get_state(self) -> dict[str, Any]:
        arrays: dict[str, Any] = {
            "buffer": self.buffer[: 0 if self._ended else self.capacity],
            "_times": self._times[: self._rows],  # the history without its spare rows
            "_tau": self._tau[: self._rows]}
        scalars: dict[str, Any] = {}
        for name, value in vars(self).items():
            if name in _CONSTRUCTED or name in arrays:
                continue
            if isinstance(value, np.ndarray | list | deque):
                arrays[name] = np.asarray(list(value) if isinstance(value, deque) else value)
            elif value is None or isinstance(value, bool | int | float | str):
                scalars[name] = value
            elif isinstance(value, tuple):  # e.g. the delay tracker's (int, int, array, array)
                kinds = []
                for i, item in enumerate(value):
                    if isinstance(item, np.ndarray):
                        arrays[f"{name}.{i}"] = item
                        kinds.append("array")
                    elif isinstance(item, bool | int | float) and not isinstance(item, np.generic):
                        scalars[f"{name}.{i}"] = item
                        kinds.append("scalar")
                    else:
                        raise TypeError(f"cannot checkpoint OnlineAnalysis.{name}[{i}] "
                                        f"({type(item)})")
                scalars[f"{name}.tuple"] = kinds
            else:
                raise TypeError(f"cannot checkpoint OnlineAnalysis.{name} ({type(value)})")
        return {**arrays, "scalars": np.array(json.dumps(scalars))}

    def set_state(self, state: dict[str, Any]) -> None:
        scalars = json.loads(str(state["scalars"]))
        for name, kinds in [(k[:-len(".tuple")], v) for k, v in scalars.items()
                            if k.endswith(".tuple")]:
            setattr(self, name, tuple(
                np.array(state[f"{name}.{i}"]) if kind == "array" else scalars[f"{name}.{i}"]
                for i, kind in enumerate(kinds)))
        for name, value in scalars.items():
            if "." not in name:
                setattr(self, name, value)
        saved = state["buffer"][: self.capacity]  # the ring's slots, or none (get_state)
        self.buffer[: len(saved)] = saved
        self._without_frames = len(saved) == 0
        for name, array in state.items():
            if name in ("scalars", "buffer") or "." in name:
                continue
            current = getattr(self, name, None)
            if isinstance(current, list | deque):
                items = [float(v) for v in array] if array.ndim == 1 else [np.array(r)
                                                                            for r in array]
                setattr(self, name, type(current)(items) if isinstance(current, list)
                        else deque(items, maxlen=current.maxlen))
            else:
                setattr(self, name, np.array(array))
        self.norms = self.norms[: self.capacity]  # an earlier version's: twice the slots


def checkpoint_seconds() -> float:
    """The wall-time pacing of sample checkpoints: :data:`CHECKPOINT_SECONDS_VARIABLE` if set.

    Raises
    ------
    ParameterError
        If the variable is set to anything but a finite number >= 0.
    """
    text = os.environ.get(CHECKPOINT_SECONDS_VARIABLE)
    if text is None:
        return CHECKPOINT_SECONDS
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise ParameterError(CHECKPOINT_SECONDS_VARIABLE, text,
                             f"a number of seconds >= 0 (default {CHECKPOINT_SECONDS:g}; "
                             "0 checkpoints every interval)")
    return value


class SampleInterrupted(Exception):
    """A sample stopped at its parent's request (:func:`set_stop_event`), checkpointed."""


#: Set by the parent process (a ``multiprocessing.Event``) to stop its workers' samples.
_STOP: Any = None


def set_stop_event(event: Any) -> None:
    """Initializer of a local worker: the event its parent sets to stop it (:func:`run_local`).

    Once it is set, the running sample stops at its next ``record_every``, writes its
    checkpoint and raises :class:`SampleInterrupted`; a sample that starts afterwards stops at
    once. The worker itself exits normally (the pool's own shutdown), so that no result is cut
    in half on its way to the parent.
    """
    global _STOP
    _STOP = event


#: Recorded frames between two looks at the parent's stop request: a look takes the
#: event's lock, so it is not made every frame; a stop waits at most this many frames (0.2
#: time units by default, tens of milliseconds of a sample's wall time).
STOP_CHECK_FRAMES = 10


class _StopOnRequest(Observer):
    """Ask the loop to stop once the parent sets :data:`_STOP`.

    With :data:`~metachron.observers.STOPPED_TO_RESUME`, so that the checkpoint is always
    written.
    """

    def __init__(self, interval: float) -> None:
        self.interval = interval

    def observe(self, run: RunContext) -> None:
        if _STOP is not None and _STOP.is_set():
            run.request_stop(STOPPED_TO_RESUME)


@dataclasses.dataclass
class SampleOutcome:
    """A computed sample: its file dataset, and the full run when one was recorded."""

    dataset: xr.Dataset
    result: SimulationResult | None = None
    #: Stopped by the parent before the end; ``dataset`` is empty, the checkpoint holds it.
    interrupted: bool = False


def _steady_results(obs: OnlineAnalysis, omega: float) -> dict[str, Any]:
    """Steps 3-5 of :func:`metachron.observables.analyze` on the online history."""
    verdict = obs.verdict(omega)
    if verdict is None:
        times = obs.delays()[0]
        raise MetachronError(
            f"no time delay could be measured by t = {times[-1] if times.size else 0:g}; "
            "increase t_max"
        )
    info, steady = verdict.info, verdict.steady_delays
    return {
        "state": info.state,
        "omega": omega,
        "period": 2.0 * math.pi / omega,
        "tau_s": float(np.mean(steady)),
        "tau_std": float(np.std(steady)),
        "winding_number": optional_int(info.winding_number),
        "predicted_tau_s": math.nan if info.predicted_tau_s is None else info.predicted_tau_s,
        "chevron_index": optional_int(info.chevron_index),
        "n_positive": info.n_positive,
        "n_negative": info.n_negative,
        "n_neutral": info.n_neutral,
        "converged": int(verdict.converged),
        "t_converged": math.nan if verdict.t_converged is None else float(verdict.t_converged),
        "spread": float(verdict.spread),
        "steady": steady,
    }


def simulate_sample(
    spec: SampleSpec,
    *,
    t_end: float | None = None,
    frame_every: float | None = None,
    stop_on_convergence: bool | None = None,
    initial_phases: FloatArray | None = None,
    checkpoint: Path | None = None,
) -> SampleOutcome:
    """Simulate one sample with the online analysis (raises on failure).

    Parameters
    ----------
    spec
        The sample.
    t_end
        Final time (default ``spec.t_max``).
    frame_every
        Also record the full state this often and return it (figures and movies); default:
        no recording (memory stays small).
    stop_on_convergence
        Override ``spec.analysis.stop_on_convergence``.
    initial_phases
        Phases ``theta_j^0`` of Eq. (4) instead of those drawn from the seed.
    checkpoint
        Checkpoint file: resumed from if it exists, written every :data:`CHECKPOINT_ANALYSES`
        analyses and at the end once :func:`checkpoint_seconds` of wall time have passed,
        and always when the parent or a signal stops it (module docstring).

    Returns
    -------
    SampleOutcome
        ``interrupted`` if the parent stopped it (the checkpoint then holds its work).
    """
    settings = spec.analysis
    if stop_on_convergence is not None:
        settings = dataclasses.replace(settings, stop_on_convergence=stop_on_convergence)
    params = spec.params
    t_stop = spec.t_max if t_end is None else t_end
    obs: OnlineAnalysis | CarpetOnlineAnalysis
    if spec.carpet:  # its own analysis, checkpointed as it is (sample_carpet)
        obs = CarpetOnlineAnalysis(params, settings)
    else:
        obs = (_SavedAnalysis if checkpoint is not None else OnlineAnalysis)(params, settings)
    record = frame_every if frame_every is not None else settings.analysis_every * 5
    wall = time.perf_counter()
    initial_state = None
    if initial_phases is not None:
        from metachron.model import ArrayModel

        initial_state = ArrayModel(params).initial_condition(initial_phases)
    kwargs: dict[str, Any] = {}
    if checkpoint is not None:
        Path(checkpoint).parent.mkdir(parents=True, exist_ok=True)  # its frame log goes there too
        kwargs = {"checkpoint": checkpoint, "resume": True,
                  "checkpoint_every": settings.analysis_every * CHECKPOINT_ANALYSES,
                  "checkpoint_seconds": checkpoint_seconds()}
    result = simulate(params, t_stop, scheme=spec.scheme, dt=spec.dt, record_every=record,
                      observers=[obs, _StopOnRequest(STOP_CHECK_FRAMES * settings.record_every)],
                      initial_state=initial_state, **kwargs)
    if result.diagnostics.get("stop_reason") == STOPPED_TO_RESUME:
        return SampleOutcome(xr.Dataset(), interrupted=True)
    omega = obs.current_omega()
    if omega is None:
        raise MetachronError(f"no beating by t = {result.steps * spec.dt:g}; increase t_max")
    theta0 = (result.theta0 if result.theta0 is not None
              else np.asarray(initial_phases if initial_phases is not None else [], dtype=float))
    if isinstance(obs, CarpetOnlineAnalysis):
        ds = carpet_dataset(spec, obs, result, omega, theta0, time.perf_counter() - wall)
        return SampleOutcome(with_checksum(ds), result if frame_every is not None else None)
    res = _steady_results(obs, omega)
    wall = time.perf_counter() - wall
    steady = res.pop("steady")
    times, tau = obs.delays()
    keep = round(settings.store_every / settings.tau_every)
    phase = np.round(times / settings.tau_every).astype(np.int64) % keep == 0
    times, tau = times[phase], tau[phase].astype(np.float32)
    h_final = obs.last_state if obs.last_state is not None else result.final_state
    pair = np.arange(1, obs.n_pairs + 1)
    ds = xr.Dataset(
        {
            "tau": (("time", "pair"), tau, {"long_name": "time delay tau_j(t), Eq. (5)"}),
            "omega_history": (("analysis_time",), np.asarray(obs.omegas),
                              {"long_name": "beat angular frequency of the buffered frames"}),
            "steady_tau": (("pair",), steady, {"long_name": "steady delays tau_bar_j"}),
            "h_final": (("flagellum", "xi"), h_final, {"long_name": "final state h_j(xi)"}),
            "theta0": (("flagellum",), theta0, {"long_name": "initial phases, Eq. (4)"}),
        },
        coords={
            "time": ("time", times, {"long_name": "time t"}),
            "analysis_time": ("analysis_time", np.asarray(obs.omega_times)),
            "pair": ("pair", pair, {"long_name": "pair j (flagella j, j+1)"}),
            "flagellum": ("flagellum", np.arange(1, params.n_flagella + 1)),
            "xi": ("xi", result.xi),
        },
        attrs={
            **identity_attrs(spec),
            "status": "done",
            "error": "",
            **res,
            "t_end": float(result.steps * spec.dt),
            "steps": int(result.steps),
            "stop_reason": str(result.diagnostics.get("stop_reason") or "t_max"),
            "wall_seconds": wall,
            # provenance, not identity: a sample written by another commit still resumes
            "git_commit": git_commit(),
        },
    )
    ds["tau"].encoding = {"zlib": True, "complevel": 4}
    return SampleOutcome(with_checksum(ds), result if frame_every is not None else None)


def compute_sample(spec: SampleSpec, checkpoint: Path | None = None) -> xr.Dataset:
    """The sample-file dataset of one sample; a failure gives a ``failed`` dataset.

    Without ``checkpoint``, pure (no file I/O), so that any executor (process pool, Dask) can
    run it. With it, the sample resumes from that file if it holds a readable checkpoint (an
    unreadable one is removed and the sample starts afresh) and checkpoints there.

    Raises
    ------
    SampleInterrupted
        If the parent process stopped it (:func:`set_stop_event`), after its checkpoint.
    Interrupted
        If, run in this process with ``checkpoint``, it stopped at SIGINT or SIGTERM, after its
        checkpoint.
    """
    if _STOP is not None and _STOP.is_set():  # queued before the stop: do not start it
        raise SampleInterrupted(f"sample {spec.key} not started: its worker is stopping")
    start = time.perf_counter()
    try:
        if checkpoint is None:
            outcome = simulate_sample(spec)
        else:
            try:
                outcome = simulate_sample(spec, checkpoint=checkpoint)
            except RunFileError:  # damaged or foreign: start afresh
                checkpoint.unlink(missing_ok=True)
                outcome = simulate_sample(spec, checkpoint=checkpoint)
    except Interrupted:  # run in this process, stopped by a signal: not a failure of the sample
        raise
    except (MetachronError, ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        text = f"{type(exc).__name__}: {exc}"
        if not isinstance(exc, MetachronError):
            text += " | " + " / ".join(traceback.format_exc().strip().splitlines()[-3:])
        return failed_dataset(spec, text, time.perf_counter() - start)
    if outcome.interrupted:
        raise SampleInterrupted(f"sample {spec.key} stopped; its checkpoint holds its work")
    return outcome.dataset


def compute_samples(specs: Sequence[SampleSpec]) -> list[xr.Dataset]:
    """:func:`compute_sample` of each sample, in order (a convenience of the Python API)."""
    return [compute_sample(s) for s in specs]


def run_sample(spec: SampleSpec, out_dir: str | Path) -> Path:
    """Compute one sample and write ``DIR/samples/N{N_c}_{bc}_{k:04d}.nc`` atomically."""
    return write_sample(compute_sample(spec), spec.path(out_dir))
