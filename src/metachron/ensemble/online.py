"""The online analysis of an ensemble sample: an observer that decides when it has converged.

:class:`OnlineAnalysis` observes the time loop: every ``record_every`` the current state goes
into a ring buffer that holds the last ``buffer_time``; every ``analysis_every`` the beat
frequency ``omega`` is measured on the buffer (:func:`metachron.observables.beat_frequency`),
the time delays ``tau_j(t)`` of Eq. (5) are computed (:func:`metachron.observables.time_delays`,
search window one period ``2 pi/omega``) at the new ``tau_every``-spaced times whose window is
in the buffer, appended to the history, and the observables' verdict
(:func:`metachron.observables.states.steady_state`, the rule
:func:`metachron.observables.analyze` applies: every twice period-averaged ``tau_j`` inside a
band ``tol_period_fraction * T`` for ``window_periods * T``) is taken; once the history has
converged, the run is asked to stop (reason ``"converged"``). Memory is the buffer plus the
coarse history, whatever ``t_max``.
"""

from __future__ import annotations

import inspect
import math

import numpy as np

from metachron.ensemble.spec import AnalysisSettings
from metachron.errors import MetachronError
from metachron.observables import beat_frequency, pair_indices, time_delays
from metachron.observables.delays import _shift_step
from metachron.observables.states import SteadyState, steady_state
from metachron.observers import Observer, RunContext
from metachron.operators import FlagellumGrid
from metachron.params import ModelParams
from metachron.types import FloatArray

#: Half-width ``q`` of the sub-frame refinement of ``tau`` and the phase step of its search
#: grid: the observables' defaults.
_HALF_STENCIL: int = inspect.signature(time_delays).parameters["half_stencil"].default
_SHIFT_PHASE_STEP: float = inspect.signature(time_delays).parameters["shift_phase_step"].default


def delay_margin(record_interval: float, period: float) -> int:
    """Frames that :func:`~metachron.observables.time_delays` needs on each side of an output.

    Its first output frame, in closed form from the quantities it uses: the search-grid step
    of ``c`` frames (``omega c dt <= shift_phase_step``), the half window
    ``w = max(1, floor(T / (2 c dt)))`` and the refinement stencil ``q``:
    ``c (w + q) + c - 1``.
    """
    c = _shift_step(record_interval, period, _SHIFT_PHASE_STEP)
    half_window = max(1, int(np.floor(0.5 * period / (c * record_interval))))
    return c * (half_window + _HALF_STENCIL) + c - 1


class OnlineAnalysis(Observer):
    """Ring buffer of recent frames, ``tau_j(t)`` history and the convergence check.

    Parameters
    ----------
    params
        The model parameters (for ``N_c``, ``bc`` and the quadrature weights).
    settings
        Cadences, buffer length and convergence criterion.
    """

    def __init__(self, params: ModelParams, settings: AnalysisSettings) -> None:
        self.params = params
        self.settings = settings
        self.interval = settings.record_every
        grid = FlagellumGrid(params.length, params.dx)
        self.weights = np.asarray(grid.quadrature_weights(), dtype=float)
        self.n_pairs = pair_indices(params.n_flagella, params.bc)[0].size
        self.capacity = math.ceil(settings.buffer_time / settings.record_every) + 1
        self.buffer = np.zeros((self.capacity, params.n_flagella, grid.n))
        self.stride = round(settings.tau_every / settings.record_every)
        self.analysis_frames = round(settings.analysis_every / settings.record_every)
        self.frames_seen = 0  # global index of the next frame
        self.next_output = 0  # global frame index of the next tau output
        self.tau_times: list[float] = []
        self.tau_rows: list[FloatArray] = []
        self.omega_times: list[float] = []
        self.omegas: list[float] = []
        self.t_converged: float | None = None
        self.converged = False
        self.spread = math.nan
        self.last_state: FloatArray | None = None

    # -- buffer -------------------------------------------------------------------------

    def _window(self, first: int, stop: int) -> FloatArray:
        """Frames with global indices ``first .. stop - 1`` (all must be in the buffer)."""
        idx = np.arange(first, stop) % self.capacity
        return self.buffer[idx]

    def _oldest(self) -> int:
        return max(0, self.frames_seen - self.capacity)

    def observe(self, run: RunContext) -> None:
        self.buffer[self.frames_seen % self.capacity] = run.stepper.h
        self.frames_seen += 1
        if self.frames_seen % self.analysis_frames == 0:
            self.analyze(run)

    def finish(self, run: RunContext) -> None:
        self.last_state = np.array(run.stepper.h)

    # -- analysis -----------------------------------------------------------------------

    def current_omega(self) -> float | None:
        """``omega`` of the buffered frames (None if they show no beating)."""
        frames = self._window(self._oldest(), self.frames_seen)
        if frames.shape[0] < 16 or not np.any(frames):
            return None
        try:
            omega = beat_frequency(frames, self.settings.record_every)
        except MetachronError:
            return None
        return omega if math.isfinite(omega) and omega > 0 else None

    def analyze(self, run: RunContext | None) -> None:
        """Extend ``tau_j(t)`` to the newest measurable time; check convergence."""
        ri = self.settings.record_every
        omega = self.current_omega()
        t_now = (self.frames_seen - 1) * ri
        if omega is not None:
            self.omega_times.append(t_now)
            self.omegas.append(omega)
        period = 2.0 * math.pi / omega if omega is not None else math.inf
        m = delay_margin(ri, period) if omega is not None else 0
        last = self.frames_seen - 1 - m  # newest frame whose window is recorded
        targets = np.arange(self.next_output, last + 1, self.stride)
        if targets.size == 0:
            return
        rows = np.full((targets.size, self.n_pairs), np.nan)
        ok = targets - m >= self._oldest()
        if omega is not None and ok.any():
            first = int(targets[ok][0])
            window = self._window(first - m, int(targets[-1]) + m + 1)
            frames, tau = time_delays(window, self.weights, ri, period, self.params.bc,
                                      stride=self.stride, half_stencil=_HALF_STENCIL)
            if frames.size != int(ok.sum()) or frames[0] != m:
                raise MetachronError("internal: time_delays returned unexpected frames")
            rows[ok] = tau
        self.tau_times.extend(float(g) * ri for g in targets)
        self.tau_rows.extend(rows)
        self.next_output = int(targets[-1]) + self.stride
        verdict = self.verdict(omega) if omega is not None else None
        if verdict is None:
            return
        self.converged, self.t_converged = verdict.converged, verdict.t_converged
        self.spread = verdict.spread
        if self.converged and run is not None and self.settings.stop_on_convergence:
            run.request_stop("converged")

    def verdict(self, omega: float) -> SteadyState | None:
        """Convergence, steady delays and state of the history so far, for beat ``omega``.

        The observables' one rule (:func:`metachron.observables.states.steady_state`), as
        :func:`metachron.observables.analyze` applies it; None before any delay is measured.
        """
        s = self.settings
        times, tau = self.delays()
        if not np.isfinite(tau).all(axis=1).any():
            return None
        period = 2.0 * math.pi / omega
        return steady_state(times, tau, omega, self.params.bc, step=s.tau_every,
                            window=s.window_periods * period,
                            tol=s.tol_period_fraction * period, tol_phase=s.tol_phase)

    def delays(self) -> tuple[FloatArray, FloatArray]:
        """The ``tau_j(t)`` history: times ``(T,)`` and delays ``(T, n_pairs)``."""
        if not self.tau_rows:
            return np.zeros(0), np.zeros((0, self.n_pairs))
        return np.asarray(self.tau_times), np.asarray(self.tau_rows)
