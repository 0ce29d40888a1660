"""The online analysis of a carpet sample: phases per flagellum, delays per direction, convergence.

:class:`CarpetOnlineAnalysis` observes the time loop of a carpet (a square or hexagonal
lattice) as :class:`~metachron.ensemble.online.OnlineAnalysis` does a 1D array, but measures
what ``metachron analyze`` measures on a carpet's run file
(:func:`metachron.observables.carpet_run.analyze_carpet_run`):

* every ``record_every`` it keeps the free-end displacement ``h_i(L, t)`` of every site and the
  few columns that the beat frequency is fitted to (the 1D selection,
  :func:`~metachron.ensemble.online.omega_columns`);
* every ``analysis_every`` it measures ``omega`` on the last ``buffer_time`` of those columns
  (:func:`metachron.observables.beat_frequency`, as in 1D), demodulates the free ends at
  ``omega`` (:func:`~metachron.observables.carpet_run.free_end_phases`: a Hann window two
  periods long, so ``theta_i(t)`` is defined one period after the first frame), and appends the
  phase differences ``psi = wrap(theta_{i+d} - theta_i)`` of every nearest-neighbour pair of
  every lattice direction (:func:`~metachron.observables.carpet.phase_differences`) at the
  window centres whose first frame is a multiple of ``store_every`` (default 0.1);
* the verdict is the carpet rule of ``analyze``: the delays ``psi / omega`` converge when every
  one stays in a band ``tol_period_fraction * T`` for ``window_periods * T``, decided on the
  end of the history that can still change it (:meth:`CarpetOnlineAnalysis.verdict`)
  (:func:`metachron.observables.states.convergence`, no further period average: the
  demodulation already averages over two beats), and the last phase field is classified by
  :func:`~metachron.observables.carpet.classify_carpet` (state, wave vector, defects). Once
  converged the run is asked to stop (reason ``"converged"``).

The history of ``psi`` is ``(t_max / store_every) x n_pairs`` numbers (``2 R C`` pairs on a
square lattice, ``3 R C`` on a hexagonal one): 33 MB for a 32 x 32 square carpet run to
t = 200. The whole state (frames, history, verdict) goes into the run's checkpoints
(:meth:`CarpetOnlineAnalysis.get_state`), so a resumed sample is bit-identical.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from metachron.ensemble.online import omega_columns, refined_omega
from metachron.ensemble.spec import AnalysisSettings
from metachron.lattice import Lattice
from metachron.observables.carpet import CarpetState, classify_carpet, phase_differences
from metachron.observables.carpet_run import free_end_phases
from metachron.observables.states import Convergence, convergence
from metachron.observers import Observer, RunContext
from metachron.operators import FlagellumGrid
from metachron.params import ModelParams
from metachron.types import FloatArray

#: Frames a carpet analysis needs beyond the demodulation window before it outputs (so that
#: :func:`free_end_phases`, whose window may be one frame longer where the frame times round
#: ``span / step`` the other way, has at least three window positions).
_EXTRA_FRAMES = 3


class CarpetOnlineAnalysis(Observer):
    """Free-end frames, the ``psi`` history per lattice direction and the convergence check.

    Parameters
    ----------
    params
        The carpet's model parameters (its :attr:`~metachron.params.ModelParams.geometry`).
    settings
        Cadences (``record_every``, ``store_every`` of the history, ``analysis_every``),
        ``buffer_time`` of the frequency fit and the convergence criterion.
    """

    state_key = "online"

    def __init__(self, params: ModelParams, settings: AnalysisSettings) -> None:
        self.params = params
        self.settings = settings
        self.lattice: Lattice = params.geometry
        self.interval = settings.record_every
        n_xi = FlagellumGrid(params.length, params.dx).n
        flagella, points = omega_columns(params.n_flagella, n_xi)
        self.signal_shape = (flagella.size, points.size)
        self.signal_index = (flagella[:, None] * n_xi + points).reshape(-1)
        self.capacity = math.ceil(settings.buffer_time / settings.record_every) + 1
        self.stride = round(settings.store_every / settings.record_every)
        self.analysis_frames = round(settings.analysis_every / settings.record_every)
        self.directions = self.lattice.directions
        self.pair_counts = [self.lattice.neighbour_pairs(d)[0].size for d in self.directions]
        size = 2 * self.capacity
        self.ends = np.zeros((size, params.n_flagella))  # h_i(L, t) of frames base, base + 1...
        self.signals = np.zeros((size, flagella.size * points.size))
        self.count = 0  # frames held
        self.base = 0  # global index of the first frame held
        self.frames_seen = 0
        self.next_start = 0  # global index of the next window start to output
        self._times = np.zeros(0)
        self._psi = np.zeros((0, sum(self.pair_counts)))
        self._rows = 0
        self.verdict_from = 0  # no stationary stretch starts before this history row
        self.omega_times: list[float] = []
        self.omegas: list[float] = []
        self.last_theta: FloatArray | None = None
        self.converged = False
        self.t_converged: float | None = None
        self.spread = math.nan
        self.last_state: FloatArray | None = None

    # -- frames -------------------------------------------------------------------------

    def start(self, run: RunContext) -> None:
        # resumed from the checkpoint of a converged sample (written as it stopped): stop again
        if self.converged and self.settings.stop_on_convergence:
            run.request_stop("converged")

    def observe(self, run: RunContext) -> None:
        h = run.stepper.h
        if self.count == self.ends.shape[0]:
            self.ends = np.resize(self.ends, (2 * self.count, self.ends.shape[1]))
            self.signals = np.resize(self.signals, (2 * self.count, self.signals.shape[1]))
        self.ends[self.count] = h[:, -1]
        np.take(h, self.signal_index, out=self.signals[self.count])
        self.count += 1
        self.frames_seen += 1
        if self.frames_seen % self.analysis_frames == 0:
            self.analyze(run)

    def finish(self, run: RunContext) -> None:
        self.last_state = run.stepper.h  # a new array (Stepper.h)

    def current_omega(self) -> float | None:
        """``omega`` of the last ``buffer_time`` of frames (:func:`refined_omega`)."""
        first = max(0, self.count - self.capacity)
        frames = self.signals[first : self.count].reshape(-1, *self.signal_shape)
        return refined_omega(frames, self.settings.record_every, self.omegas)

    # -- analysis -----------------------------------------------------------------------

    def analyze(self, run: RunContext | None) -> None:
        """Extend the ``psi`` history to the newest window; check convergence."""
        ri = self.settings.record_every
        omega = self.current_omega()
        if omega is None:  # no beating yet: keep only the frames the frequency fit needs
            self.next_start = max(self.next_start, self.frames_seen - self.capacity)
            self._trim()
            return
        self.omega_times.append((self.frames_seen - 1) * ri)
        self.omegas.append(omega)
        width = math.floor(4.0 * math.pi / omega / ri) + 1  # free_end_phases' two periods
        first = -(-max(self.next_start, self.base) // self.stride) * self.stride
        last = self.frames_seen - width  # newest window start whose frames are held
        if last - first < _EXTRA_FRAMES:
            return
        lo = first - self.base
        chunk = self.ends[lo : self.count]
        times: FloatArray = (np.arange(chunk.shape[0], dtype=float) + first) * ri
        centres, theta = free_end_phases(chunk, times, omega)
        keep = np.arange(0, centres.size, self.stride)
        theta = theta[keep]
        parts = phase_differences(theta, self.lattice)
        self._append(centres[keep], np.concatenate([parts[d] for d in self.directions], axis=1))
        self.last_theta = theta[-1].copy()
        self.next_start = first + int(keep[-1]) + self.stride
        self._trim()
        verdict = self.verdict(omega)
        self.converged, self.t_converged, self.spread = (verdict.converged,
                                                         verdict.t_converged, verdict.spread)
        if self.converged and run is not None and self.settings.stop_on_convergence:
            run.request_stop("converged")

    def _trim(self) -> None:
        """Drop the frames that neither the next window nor the frequency fit needs."""
        new_base = min(self.next_start, self.frames_seen - self.capacity)
        drop = new_base - self.base
        if drop <= 0:
            return
        keep = self.count - drop
        self.ends[:keep] = self.ends[drop : self.count]
        self.signals[:keep] = self.signals[drop : self.count]
        self.count, self.base = keep, new_base

    def _append(self, times: FloatArray, rows: FloatArray) -> None:
        """Add rows to the history (arrays that grow by doubling)."""
        need = self._rows + times.size
        if need > self._times.size:
            size = max(need, 2 * self._times.size, 256)
            self._times = np.resize(self._times, size)
            grown = np.empty((size, self._psi.shape[1]))
            grown[: self._rows] = self._psi[: self._rows]
            self._psi = grown
        self._times[self._rows : need] = times
        self._psi[self._rows : need] = rows
        self._rows = need

    def history(self) -> tuple[FloatArray, FloatArray]:
        """Times ``(T,)`` and phase differences ``psi`` ``(T, n_pairs)``, the directions'
        pairs one after the other (:attr:`directions`, :attr:`pair_counts`)."""
        return self._times[: self._rows], self._psi[: self._rows]

    def verdict(self, omega: float) -> Convergence:
        """The convergence of the delays ``psi / omega`` (module docstring).

        Decided on ``psi`` itself, with the band ``tol_period_fraction * T`` as the phase
        ``2 pi tol_period_fraction`` (the same test: ``omega`` cancels), so that it does not
        change as ``omega`` is refined, and only on the end of the history from
        :attr:`verdict_from` on: rows appended later can only widen a band, so no later
        stationary stretch starts before the one found (or, unconverged, before the window
        that failed), and the suffix extrema the rule compares are those of the whole history.
        ``spread`` is returned in time units.
        """
        s = self.settings
        window = s.window_periods * 2.0 * math.pi / omega
        times, psi = self.history()
        if times.size == 0:
            return Convergence(False, None, math.nan)
        window_start = int(np.searchsorted(times, times[-1] - window, side="left"))
        start = max(0, min(self.verdict_from, window_start - 1))
        conv = convergence(times[start:], psi[start:], window=window,
                           tol=2.0 * math.pi * s.tol_period_fraction)
        if conv.converged and conv.t_converged is not None:
            bound = int(np.searchsorted(times, conv.t_converged, side="left"))
        else:
            bound = window_start if math.isfinite(conv.spread) else 0
        self.verdict_from = max(self.verdict_from, bound)
        return Convergence(conv.converged, conv.t_converged, conv.spread / omega)

    def classification(self) -> CarpetState | None:
        """State, wave vector and defects of the last phase field (None before any)."""
        if self.last_theta is None:
            return None
        return classify_carpet(self.last_theta, self.lattice, converged=self.converged,
                               tol_phase=self.settings.tol_phase)

    def direction_delays(self, omega: float) -> dict[str, FloatArray]:
        """The history of each direction's mean delay ``mean(psi) / omega``, shape ``(T,)``."""
        _, psi = self.history()
        edges = np.cumsum([0, *self.pair_counts])
        return {d: psi[:, a:b].mean(axis=1) / omega
                for d, a, b in zip(self.directions, edges[:-1], edges[1:], strict=True)}

    # -- checkpoints --------------------------------------------------------------------

    _ARRAYS = ("ends", "signals", "_times", "_psi")
    _INTS = ("count", "base", "frames_seen", "next_start", "_rows", "verdict_from")

    def get_state(self) -> dict[str, NDArray[Any]]:
        state: dict[str, NDArray[Any]] = {name: getattr(self, name) for name in self._ARRAYS}
        state.update({name: np.array(getattr(self, name), dtype=np.int64)
                      for name in self._INTS})
        state["omega_times"] = np.asarray(self.omega_times, dtype=float)
        state["omegas"] = np.asarray(self.omegas, dtype=float)
        state["last_theta"] = (np.zeros(0) if self.last_theta is None else self.last_theta)
        state["verdict"] = np.array([float(self.converged),
                                     math.nan if self.t_converged is None else self.t_converged,
                                     self.spread])
        return state

    def set_state(self, state: dict[str, NDArray[Any]]) -> None:
        for name in self._ARRAYS:
            setattr(self, name, np.array(state[name], dtype=float))
        for name in self._INTS:
            setattr(self, name, int(state[name]))
        self.omega_times = [float(v) for v in state["omega_times"]]
        self.omegas = [float(v) for v in state["omegas"]]
        theta = np.array(state["last_theta"], dtype=float)
        self.last_theta = theta if theta.size else None
        converged, t_converged, spread = (float(v) for v in state["verdict"])
        self.converged = bool(converged)
        self.t_converged = None if math.isnan(t_converged) else t_converged
        self.spread = spread
