"""Observers of the time loop: recording, checkpoints, progress, blow-up detection, stopping.

The loop in :mod:`metachron.simulate` is the only owner of time. It calls every observer's
:meth:`Observer.start` once, :meth:`Observer.observe` every ``interval`` (a whole number of time
steps) and :meth:`Observer.finish` at the end, in the spirit of py-pde's trackers. An observer
asks the loop to stop by calling :meth:`RunContext.request_stop`.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from metachron.errors import SimulationBlowUp
from metachron.io import append_frames, frame_log_path_for, frames_crc32, write_checkpoint
from metachron.schemes.base import Stepper
from metachron.types import FloatArray


@dataclasses.dataclass
class RunContext:
    """What observers see of a running simulation."""

    stepper: Stepper
    dt: float
    total_steps: int
    step: int = 0
    stop_reason: str | None = None
    observers: tuple[Observer, ...] = ()
    #: The signal (SIGINT, SIGTERM) that asked the run to stop, once one arrived.
    interrupted: int | None = None

    @property
    def t(self) -> float:
        """Current time, ``step * dt`` (exact in the step count, so resumption is exact)."""
        return self.step * self.dt

    @property
    def t_end(self) -> float:
        """Final time of the run."""
        return self.total_steps * self.dt

    def request_stop(self, reason: str) -> None:
        """Ask the loop to stop after the current observation."""
        self.stop_reason = reason





class Observer:
    """Base class: override what you need. ``interval`` is in time units (None: never)."""

    interval: float | None = None
    #: Key under which :meth:`get_state` is stored in checkpoints (None: stateless).
    state_key: str | None = None

    def start(self, run: RunContext) -> None:
        """Called once before the first step (also on resumption)."""

    def observe(self, run: RunContext) -> None:
        """Called every ``interval`` and at step 0 of a fresh run."""

    def finish(self, run: RunContext) -> None:
        """Called once after the last step (also when stopped early)."""

    def get_state(self) -> dict[str, NDArray[Any]]:
        """Arrays to save in a checkpoint."""
        return {}

    def set_state(self, state: dict[str, NDArray[Any]]) -> None:
        """Restore what :meth:`get_state` returned."""


class Recorder(Observer):
    """Keep the physical state every ``interval`` (the frames of the run file)."""

    state_key = "recorder"

    def __init__(self, interval: float) -> None:
        self.interval = interval
        self.times: list[float] = []
        self.frames: list[FloatArray] = []

    def observe(self, run: RunContext) -> None:
        self.times.append(run.t)
        self.frames.append(run.stepper.h)  # a new array for every scheme (Stepper.h)

    def get_state(self) -> dict[str, NDArray[Any]]:
        if not self.frames:
            return {"times": np.zeros(0), "frames": np.zeros((0,))}
        return {"times": np.asarray(self.times), "frames": np.stack(self.frames)}

    def set_state(self, state: dict[str, NDArray[Any]]) -> None:
        self.times = [float(t) for t in state["times"]]
        self.frames = [np.array(f) for f in state["frames"]] if len(self.times) else []

    def as_arrays(self) -> tuple[FloatArray, FloatArray]:
        """Times and frames as arrays, shapes ``(T,)`` and ``(T, ..., N_c, n)``."""
        return np.asarray(self.times), np.stack(self.frames)


class FiniteGuard(Observer):
    """Stop with :class:`SimulationBlowUp` as soon as the state holds NaN or infinity."""

    def __init__(self, interval: float, checkpoint: Path | None = None) -> None:
        self.interval = interval
        self.checkpoint = checkpoint

    def observe(self, run: RunContext) -> None:
        if run.stepper.is_finite():
            return
        # only a checkpoint that exists is named (none is written before the first interval,
        # nor, with wall pacing, before its seconds have passed)
        kept = (f"; last checkpoint kept at {self.checkpoint}"
                if self.checkpoint is not None and self.checkpoint.exists() else "")
        raise SimulationBlowUp(
            f"the solution became non-finite by t = {run.t:.6g} (scheme {run.stepper.name!r}, "
            f"dt = {run.dt:g}, {run.stepper.model.params}){kept}; try a smaller dt"
        )

    def finish(self, run: RunContext) -> None:
        """Check once more at the end: the last steps may fall between two checks."""
        self.observe(run)


#: ``stop_reason`` of a run stopped to be resumed later (its parent process asked it to stop):
#: like a stop by a signal, its final checkpoint is written whatever the wall pacing.
STOPPED_TO_RESUME = "interrupted"


class Checkpointer(Observer):
    """Write the full state of the run (scheme and observers) atomically every ``interval``.

    The :class:`Recorder`'s frames go to the append-only frame log beside the checkpoint
    (:func:`metachron.io.append_frames`): each checkpoint writes only the frames recorded since
    the previous one, and its header counts the frames of the log that belong to it.

    With ``min_seconds > 0`` the checkpoints are paced by wall time as well: a periodic
    checkpoint, and the final one of a run that ended of itself (:meth:`write_final`), is
    written only once ``min_seconds`` of wall time have passed since this observer was made
    (the run's start) or since its last checkpoint. A run stopped by a signal or by
    :data:`STOPPED_TO_RESUME` always writes its final checkpoint. At most ``min_seconds`` of
    wall time plus one ``interval`` of the run's work is then lost to a SIGKILL.
    """

    def __init__(self, path: Path, interval: float, header: dict[str, Any],
                 min_seconds: float = 0.0) -> None:
        self.path = Path(path)
        self.frame_log = frame_log_path_for(self.path)
        self.interval = interval
        self.header = header
        self.min_seconds = min_seconds
        #: Frames already in the frame log and their CRC-32 (set on resumption).
        self.frames_logged = 0
        self.frames_crc = 0
        self._last_write = time.perf_counter()

    def _too_soon(self) -> bool:
        return (self.min_seconds > 0
                and time.perf_counter() - self._last_write < self.min_seconds)

    def observe(self, run: RunContext) -> None:
        if run.step == 0 or not run.stepper.is_finite():  # never overwrite a good one with NaN
            return
        if not self._too_soon():
            self.write(run)

    def write_final(self, run: RunContext) -> None:
        """The checkpoint after the loop: always after a stop to be resumed, else paced."""
        if run.interrupted is None and run.stop_reason != STOPPED_TO_RESUME \
                and self._too_soon():
            return
        self.write(run)

    def write(self, run: RunContext) -> None:
        """Write the checkpoint now."""
        arrays: dict[str, NDArray[Any]] = {
            f"stepper.{k}": v for k, v in run.stepper.get_state().items()
        }
        frames = 0
        for obs in run.observers:
            if isinstance(obs, Recorder):
                frames = len(obs.frames)
                if frames > self.frames_logged:
                    new = np.stack(obs.frames[self.frames_logged:])
                    append_frames(self.frame_log, self.frames_logged, new)
                    self.frames_logged, self.frames_crc = frames, frames_crc32(new, self.frames_crc)
                arrays["recorder.times"] = np.asarray(obs.times)
            elif obs.state_key is not None:
                for k, v in obs.get_state().items():
                    arrays[f"{obs.state_key}.{k}"] = v
        header = {**self.header, "step": run.step, "frames": frames,
                  "frames_crc32": self.frames_crc}
        write_checkpoint(self.path, header, arrays)
        self._last_write = time.perf_counter()


class ProgressBar(Observer):
    """A tqdm progress bar over simulated time (shown on a terminal only, by default)."""

    def __init__(self, interval: float, enabled: bool | None = None) -> None:
        self.interval = interval
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self._bar: Any = None

    def start(self, run: RunContext) -> None:
        if not self.enabled:
            return
        from tqdm.auto import tqdm

        self._bar = tqdm(total=run.total_steps, initial=run.step, unit="step", desc="simulate")

    def observe(self, run: RunContext) -> None:
        if self._bar is not None:
            self._bar.update(run.step - self._bar.n)
            self._bar.set_postfix(t=f"{run.t:.2f}")

    def finish(self, run: RunContext) -> None:
        if self._bar is not None:
            self._bar.update(run.step - self._bar.n)
            self._bar.close()
