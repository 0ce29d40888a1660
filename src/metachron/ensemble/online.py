"""The online analysis of an ensemble sample: an observer that decides when it has converged.

:class:`OnlineAnalysis` observes the time loop: every ``record_every`` the current state,
scaled by the square root of the quadrature weights, goes into a ring buffer that holds the
last ``buffer_time`` (and the few columns ``h_j(xi_k, t)`` that the beat frequency is fitted
to into a small one); every ``analysis_every`` the beat frequency ``omega`` is measured on the
buffered columns (:func:`metachron.observables.beat_frequency`, the same numbers as on the
whole frames), the time delays ``tau_j(t)`` of Eq. (5) are extended to the new
``tau_every``-spaced times whose window is in the buffer, and the observables' verdict
(:func:`metachron.observables.states.steady_state`, the rule
:func:`metachron.observables.analyze` applies: every twice period-averaged ``tau_j`` inside a
band ``tol_period_fraction * T`` for ``window_periods * T``) is taken; once the history has
converged, the run is asked to stop (reason ``"converged"``). Memory is the buffer plus the
coarse history, whatever ``t_max``.

The delays are tracked rather than searched afresh (the discrete minimum of ``I_j`` over the
whole period window, :func:`metachron.observables.time_delays`, costs ``2 w + 2 q + 1``
inner products per pair and time, 65 at the defaults). Every :data:`CHECK_EVERY`-th time is
searched over the whole window, as :func:`~metachron.observables.time_delays` does; at the
times between two such checks the minimum of each pair is searched only among the shifts
that the pair's two checks span, widened by :data:`TRACK_MARGIN` on each side (typically 5
shifts instead of 59). Each pair is tracked on its own: the pairs below are searched over
the whole window between two checks, and every other pair keeps its narrow range,

* a pair whose ``I_j`` has a rival at either check (a second local minimum less than
  :data:`RIVAL_DEPTH` of its range above the deepest: the minimum may jump to it);
* a pair not locked at either check: at its minimum ``s`` the two waveforms differ in
  shape by more than :data:`LOOSE_MATCH`, ``1 - cos(angle of h_{j+1}(t), h_j(t + s)) >
  LOOSE_MATCH`` (from ``I_j`` and the two norms; a difference of amplitude alone, as at
  the ends of a chain, does not count), or the squared norm of ``h_j`` or ``h_{j+1}``
  varies over the window by more than a factor :data:`GROWTH`. These are the signs of a
  beat still growing out of Eq. (4), whose ``I_j`` can grow a deeper minimum far from the
  tracked one and lose it again between two checks (two such jumps, in a ring of 30 and a
  chain of 50, are in docs/benchmarks.md); they are heuristics, not a proof;
* a pair whose minimum falls on the edge of its tracked range (short of the window's) at
  any time between the checks.

The refinement below the shift step is the same polynomial one, so the delays agree with
:func:`~metachron.observables.time_delays` to round-off wherever the minimum of ``I_j`` over
the window is the one the checks enclose. What can be missed: at a pair locked at both
checks (in shape and in amplitude), a second, deeper minimum that appears and vanishes
between the two checks, ``CHECK_EVERY * tau_every`` apart, without being a rival at either
(docs/benchmarks.md: the same delays as the whole-window search at every time, to 1e-13, in
all 1000 samples of the reproduction's ensemble with ``sbdf3`` at ``dt = 0.01`` and in 104
with its default scheme). The compiled search reads the frames in the ring buffer where
they are (no stretch is copied out of it).

The verdict is taken on the end of the history only, as long as that gives the verdict of
the whole history (:meth:`OnlineAnalysis.verdict`), and not at all while the delays
measured so far span less than the stationary window (it would be "not converged"). The
inner products, minima and refinement are compiled loops
(:mod:`metachron.ensemble.delay_search`); ``omega`` is refined from the previous analysis's.
"""

from __future__ import annotations

import inspect
import itertools
import math

import numpy as np
from numpy.typing import NDArray

from metachron.ensemble.delay_search import (
    band_minima,
    inverse_vandermonde,
    refine_stencils,
    store_frame,
    store_frame_flagella_last,
)
from metachron.ensemble.spec import AnalysisSettings
from metachron.errors import MetachronError
from metachron.observables import beat_frequency, pair_indices, time_delays
from metachron.observables.delays import IntArray, search_window, wrap_delay
from metachron.observables.frequency import _MAX_FLAGELLA, _XI_FRACTIONS
from metachron.observables.states import AVERAGE_PASSES, SteadyState, steady_state
from metachron.observers import Observer, RunContext
from metachron.operators import FlagellumGrid
from metachron.params import ModelParams
from metachron.types import FloatArray

#: Half-width ``q`` of the sub-frame refinement of ``tau`` and the phase step of its search
#: grid: the observables' defaults.
_HALF_STENCIL: int = inspect.signature(time_delays).parameters["half_stencil"].default
_SHIFT_PHASE_STEP: float = inspect.signature(time_delays).parameters["shift_phase_step"].default
#: Polynomial coefficients of the refinement stencil from its values.
_TO_COEFFICIENTS = inverse_vandermonde(_HALF_STENCIL)
#: Delay outputs from one search over the whole period window to the next.
CHECK_EVERY = 25
#: Shifts the tracked search adds on each side of the range its two checks span.
TRACK_MARGIN = 2
#: A second local minimum of ``I_j`` at a check less than this fraction of ``I_j``'s range
#: above the deepest one is a rival: the outputs next to that check are searched whole for
#: that pair.
RIVAL_DEPTH = 0.5
#: A pair whose two waveforms at the minimum of ``I_j`` at a check differ in shape by more
#: than this (one minus the cosine of their angle) is not locked: the outputs next to that
#: check are searched whole for that pair.
LOOSE_MATCH = 0.02
#: Nor is a pair one of whose waveforms' squared norm varies over the check's window by
#: more than this factor (a beat still growing out of Eq. 4; a steady one's varies by about
#: 1.5 within a period).
GROWTH = 3.0


def delay_margin(record_interval: float, period: float) -> int:
    """Frames that :func:`~metachron.observables.time_delays` needs on each side of an output.

    Its first output frame, in closed form from the quantities it uses: the search-grid step
    of ``c`` frames (``omega c dt <= shift_phase_step``), the half window
    ``w = max(1, floor(T / (2 c dt)))`` and the refinement stencil ``q``:
    ``c (w + q) + c - 1``.
    """
    c, half_window = search_window(record_interval, period, _SHIFT_PHASE_STEP)
    return c * (half_window + _HALF_STENCIL) + c - 1


def omega_columns(n_flagella: int, n_xi: int) -> tuple[IntArray, IntArray]:
    """Flagella and points ``xi_k`` whose ``h_j(xi_k, t)`` :func:`beat_frequency` fits.

    The selection its ``(time, flagellum, xi)`` form makes: at most 8 flagella spread over the
    array, the points at a quarter, half, three quarters and all of the flagellum. The beat
    frequency of just these columns, shape ``(time, flagella, points)``, is the same number.
    """
    count = min(n_flagella, _MAX_FLAGELLA)
    flagella = np.unique(np.linspace(0, n_flagella - 1, count).round().astype(int))
    points = np.unique([max(0, round(f * n_xi) - 1) for f in _XI_FRACTIONS])
    return flagella.astype(np.intp), points.astype(np.intp)


def refined_omega(frames: FloatArray, record_every: float,
                  previous: list[float]) -> float | None:
    """``omega`` of buffered ``frames`` for an online analysis (None if they show no beating).

    Refined from the last of the ``previous`` analyses' ``omega`` where there is one (the
    ``start`` of :func:`~metachron.observables.beat_frequency`: the least-squares optimum to
    about ``1e-13`` relative, a few fits instead of a Brent search). Shared by the 1D and the
    carpet online analyses, so a one-row carpet measures the ring's ``omega``.
    """
    if frames.shape[0] < 16 or not np.any(frames):
        return None
    start = previous[-1] if previous else None
    try:
        omega = beat_frequency(frames, record_every, start=start)
    except MetachronError:
        return None
    return omega if math.isfinite(omega) and omega > 0 else None


class OnlineAnalysis(Observer):
    """Ring buffer of recent frames, tracked ``tau_j(t)`` history and the convergence check.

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
        self.sqrt_weights = np.sqrt(self.weights)
        self.n_pairs = pair_indices(params.n_flagella, params.bc)[0].size
        self.capacity = math.ceil(settings.buffer_time / settings.record_every) + 1
        # pair p compares row p + 1 with row p: the first flagellum repeated for a ring; frame
        # f is in slot f % capacity (the compiled search reads the ring as it is)
        self.buffer = np.zeros((self.capacity, self.n_pairs + 1, grid.n))
        self.norms = np.zeros((self.capacity, self.n_pairs + 1))
        self.columns = omega_columns(params.n_flagella, grid.n)
        self.signals = np.zeros((self.capacity, self.columns[0].size, self.columns[1].size))
        self.signal_index = (self.columns[0][:, None] * grid.n + self.columns[1]).reshape(-1)
        self.stride = round(settings.tau_every / settings.record_every)
        self.analysis_frames = round(settings.analysis_every / settings.record_every)
        self.frames_seen = 0  # global index of the next frame
        self.frames_synced = 0  # frames whose squared norms are in ``norms``
        self.next_output = 0  # global frame index of the next tau output
        self._times = np.zeros(0)
        self._tau = np.zeros((0, self.n_pairs))
        self._rows = 0
        self._first_finite: float | None = None  # time of the first output with a delay
        # (frame, c, shifts, rivals or pairs not locked) of the last output (a check)
        self._track: tuple[int, int, IntArray, NDArray[np.bool_]] | None = None
        self.omega_times: list[float] = []
        self.omegas: list[float] = []
        self.t_converged: float | None = None
        self.converged = False
        self.spread = math.nan
        self.last_state: FloatArray | None = None

    # -- buffer -------------------------------------------------------------------------

    def _window(self, data: FloatArray, first: int, stop: int) -> FloatArray:
        """Frames ``first .. stop - 1`` of a ring buffer (a view unless they wrap)."""
        lo, n = first % self.capacity, stop - first
        if lo + n <= self.capacity:
            return data[lo : lo + n]
        return np.concatenate([data[lo : self.capacity], data[: lo + n - self.capacity]])

    def _restore_norms(self) -> None:
        """Squared norms of buffered frames that lack them.

        Only after resuming from a checkpoint of a version that computed the norms once per
        analysis (each frame now gets its norms as it is stored).
        """
        for frame in range(max(self.frames_synced, self._oldest()), self.frames_seen):
            slot = self.buffer[frame % self.capacity]
            self.norms[frame % self.capacity] = np.einsum("fx,fx->f", slot, slot)
        self.frames_synced = self.frames_seen

    def _oldest(self) -> int:
        return max(0, self.frames_seen - self.capacity)

    def observe(self, run: RunContext) -> None:
        slot = self.frames_seen % self.capacity
        h, flagella_last = run.stepper.physical_view()  # read here, not kept
        store = store_frame_flagella_last if flagella_last else store_frame
        store(np.ascontiguousarray(h, dtype=np.float64), self.sqrt_weights, self.buffer[slot],
              self.norms[slot], self.signals[slot].reshape(-1), self.signal_index)
        self.frames_seen += 1
        if self.frames_synced == self.frames_seen - 1:  # else a gap to restore (_restore_norms)
            self.frames_synced = self.frames_seen
        if self.frames_seen % self.analysis_frames == 0:
            self.analyze(run)

    def finish(self, run: RunContext) -> None:
        self.last_state = run.stepper.h  # a new array (Stepper.h)

    # -- analysis -----------------------------------------------------------------------

    def current_omega(self) -> float | None:
        """``omega`` of the buffered frames (None if they show no beating).

        Refined from the previous analysis's ``omega`` where there is one (the ``start`` of
        :func:`~metachron.observables.beat_frequency`: the least-squares optimum to about
        ``1e-13`` relative, a few fits instead of a Brent search).
        """
        frames = self._window(self.signals, self._oldest(), self.frames_seen)
        return refined_omega(frames, self.settings.record_every, self.omegas)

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
            if self.frames_synced < self.frames_seen:
                self._restore_norms()
            rows[ok] = self._delays_at(targets[ok], period)
        if not ok.all() or omega is None:
            self._track = None
        self._append(targets.astype(float) * ri, rows)
        self.next_output = int(targets[-1]) + self.stride
        if omega is None:
            return
        if self._finite_span() < self.settings.window_periods * 2.0 * math.pi / omega:
            # the rule's stationary window does not fit in the delays measured so far: its
            # verdict is "not converged, spread undefined" (steady_state is not called)
            self.converged, self.t_converged, self.spread = False, None, math.nan
            return
        verdict = self.verdict(omega)
        if verdict is None:
            return
        self.converged, self.t_converged = verdict.converged, verdict.t_converged
        self.spread = verdict.spread
        if self.converged and run is not None and self.settings.stop_on_convergence:
            run.request_stop("converged")

    def _finite_span(self) -> float:
        """Time from the first to the last output with any finite delay (-inf if none).

        An upper bound of the span the convergence rule finds stationary (its period averages
        are finite only where the delays are), so the rule cannot converge on less.
        """
        times, tau = self.delays()
        if self._first_finite is None:
            finite = np.flatnonzero(np.isfinite(tau).any(axis=1))
            if finite.size == 0:
                return -math.inf
            self._first_finite = float(times[finite[0]])
        recent = np.flatnonzero(np.isfinite(tau[-self.analysis_frames:]).any(axis=1))
        if recent.size:
            last = times[times.size - min(times.size, self.analysis_frames) + recent[-1]]
        else:
            last = times[np.flatnonzero(np.isfinite(tau).any(axis=1))[-1]]
        return float(last) - self._first_finite

    def _append(self, times: FloatArray, rows: FloatArray) -> None:
        """Add rows to the history (arrays that grow by doubling)."""
        need = self._rows + times.size
        if need > self._times.size:
            size = max(need, 2 * self._times.size, 256)
            self._times = np.resize(self._times, size)
            grown = np.empty((size, self.n_pairs))
            grown[: self._rows] = self._tau[: self._rows]
            self._tau = grown
        self._times[self._rows : need] = times
        self._tau[self._rows : need] = rows
        self._rows = need

    # -- tracked delays -----------------------------------------------------------------

    def _delays_at(self, targets: IntArray, period: float) -> FloatArray:
        """``tau_j`` at the equally spaced frames ``targets``, shape ``(targets, pairs)``."""
        ri, q = self.settings.record_every, _HALF_STENCIL
        c, half_window = search_window(ri, period, _SHIFT_PHASE_STEP)
        m = half_window + q
        rows = np.ascontiguousarray(targets, dtype=np.intp)  # global frames: slots mod capacity
        n_t, n_p = rows.size, self.n_pairs
        shifts = np.empty((n_t, n_p), dtype=np.intp)
        stencil = np.empty((n_t, n_p, 2 * q + 1))
        search = _Search(self.buffer, self.norms, c, half_window, q)
        bounds = [int(j) for j in np.arange(n_t - 1, -1, -CHECK_EVERY)[::-1]]
        rival = np.zeros((n_t, n_p), dtype=bool)
        track, previous = self._track, np.zeros(n_p, dtype=np.intp)
        previous_rival = rival[0]
        if (track is not None and track[0] + self.stride == targets[0] and track[1] == c):
            previous, previous_rival = np.clip(track[2], -half_window, half_window), track[3]
        elif bounds[0] != 0:
            bounds.insert(0, 0)
        checks = np.asarray(bounds)  # the checks: the whole window, equally spaced but the first
        regular = checks[1:] if checks.size > 1 and checks[0] == 0 and (
            checks[1] != CHECK_EVERY) else checks
        shifts[regular], stencil[regular], rival[regular] = search.check(rows[regular])
        if regular.size < checks.size:
            shifts[:1], stencil[:1], rival[:1] = search.check(rows[:1])
        rival[checks] |= search.unlocked(rows[checks], shifts[checks], stencil[checks])
        if bounds[0] != 0:
            bounds.insert(0, -1)
        for j0, j1 in itertools.pairwise(bounds):
            if j1 - j0 < 2:
                continue
            k0 = previous if j0 < 0 else shifts[j0]
            inner = slice(j0 + 1, j1)
            rivals = (previous_rival if j0 < 0 else rival[j0]) | rival[j1]
            shifts[inner], stencil[inner] = search.between(rows[inner], k0, shifts[j1], rivals)
        self._track = (int(targets[-1]), c, shifts[-1].copy(), rival[-1].copy())
        frac = np.empty(n_t * n_p)
        refine_stencils(stencil.reshape(-1, 2 * q + 1), _TO_COEFFICIENTS, frac)
        tau = wrap_delay((shifts + frac.reshape(n_t, n_p)) * (c * ri), period)
        if np.any(self._window(self.norms, int(rows[0]) - c * m, int(rows[-1]) + c * m + 1) == 0):
            tau[search.dead(rows)] = np.nan
        return tau

    # -- verdict ------------------------------------------------------------------------

    def verdict(self, omega: float) -> SteadyState | None:
        """Convergence, steady delays and state of the history so far, for beat ``omega``.

        The observables' one rule (:func:`metachron.observables.states.steady_state`), as
        :func:`metachron.observables.analyze` applies it; None before any delay is measured.
        It is applied to the end of the history, lengthened (doubled) until the verdict is
        the whole history's: the end holds a gap (the stretch the rule uses starts in it),
        the stationary stretch starts after its first period-averaged time, or, not
        converged, the end spans the window.
        """
        s = self.settings
        times, tau = self.delays()
        period = 2.0 * math.pi / omega
        window = s.window_periods * period
        frames = max(1, round(period / s.tau_every))
        edge = AVERAGE_PASSES * frames + 1  # rows of the end before its first complete average
        size = min(times.size, math.ceil(window / s.tau_every) + 2 * edge + self.analysis_frames)
        while True:
            # the measured rows of the end only: the whole history's grow with the run
            end: NDArray[np.bool_] = np.asarray(np.isfinite(tau[-size:]).all(axis=1), dtype=bool)
            if not end.any():
                if size == times.size:
                    return None  # no row of the history is measured
            else:
                verdict = steady_state(times[-size:], tau[-size:], omega, self.params.bc,
                                       step=s.tau_every, window=window,
                                       tol=s.tol_period_fraction * period,
                                       tol_phase=s.tol_phase)
                if size == times.size or not end[: np.flatnonzero(end)[-1]].all():
                    return verdict
                if verdict.converged and verdict.t_converged is not None and (
                        verdict.t_converged > times[-size + edge]):
                    return verdict
                if not verdict.converged and math.isfinite(verdict.spread):
                    return verdict
            size = min(times.size, 2 * size)

    def delays(self) -> tuple[FloatArray, FloatArray]:
        """The ``tau_j(t)`` history: times ``(T,)`` and delays ``(T, n_pairs)``."""
        return self._times[: self._rows], self._tau[: self._rows]


class _Search:
    """The minimum of ``I_j`` (Eq. 5) at equally spaced frames of the ring buffer.

    ``scaled`` (slot, rows ``0 .. n_pairs``, xi) and its squared norms ``norms`` (slot,
    rows) are the ring: frame ``f`` is in slot ``f % capacity``; shifts are in units of
    ``c`` frames and searched within ``-w .. w``. The inner products, minima and rival test
    are one compiled loop (:func:`metachron.ensemble.delay_search.band_minima`), whose
    count of inner products :attr:`products` adds up.
    """

    def __init__(self, scaled: FloatArray, norms: FloatArray, c: int, half_window: int,
                 q: int) -> None:
        self.scaled, self.norms = scaled, norms
        self.c, self.half_window, self.q = c, half_window, q
        self.n_pairs = scaled.shape[1] - 1
        self.all_pairs = np.arange(self.n_pairs, dtype=np.intp)
        self.products = 0

    def _minimum(self, rows: IntArray, lo: IntArray, span: IntArray, rival_depth: float = 0.0,
                 pairs: IntArray | None = None,
                 out: tuple[IntArray, FloatArray, NDArray[np.bool_]] | None = None,
                 ) -> tuple[IntArray, FloatArray, NDArray[np.bool_]]:
        """The minima among shifts ``lo[p] .. lo[p] + span[p] - 1`` of ``pairs`` (all).

        Into ``out`` (shifts, stencils, rivals) where given: the other pairs' columns are
        left as they are.
        """
        n_t, n_p, q = rows.size, self.n_pairs, self.q
        if out is None:
            out = (np.empty((n_t, n_p), dtype=np.intp), np.empty((n_t, n_p, 2 * q + 1)),
                   np.zeros((n_t, n_p), dtype=np.bool_))
        self.products += band_minima(
            self.scaled, self.norms, np.ascontiguousarray(rows, dtype=np.intp),
            self.all_pairs if pairs is None else pairs, np.ascontiguousarray(lo, dtype=np.intp),
            np.ascontiguousarray(span, dtype=np.intp), self.c, q, rival_depth, *out)
        return out

    def check(self, rows: IntArray) -> tuple[IntArray, FloatArray, NDArray[np.bool_]]:
        """The minimum over the whole window, and where ``I_j`` has a rival minimum.

        Returns the shifts, shape ``(rows, pairs)``, ``I`` around them (the refinement
        stencil), shape ``(rows, pairs, 2 q + 1)``, and the rivals, shape ``(rows, pairs)``:
        a rival is a second discrete local minimum less than :data:`RIVAL_DEPTH` of the
        range of ``I_j`` over the window above the deepest one (the minimum may jump to it).
        """
        w, n_p = self.half_window, self.n_pairs
        return self._minimum(rows, np.full(n_p, -w), np.full(n_p, 2 * w + 1), RIVAL_DEPTH)

    def between(self, rows: IntArray, k0: IntArray, k1: IntArray,
                whole: NDArray[np.bool_]) -> tuple[IntArray, FloatArray]:
        """The minimum at ``rows`` between two times whose minima are at shifts ``k0``, ``k1``.

        Per pair, searched among the shifts its two times span, widened by
        :data:`TRACK_MARGIN`; over the whole window for the pairs ``whole`` (a rival at
        either time) and for those whose minimum falls on the edge of their range (short of
        the window's) at any of the rows. Returns the shifts and stencils as :meth:`check`
        does.
        """
        w = self.half_window
        lo = np.where(whole, -w, np.maximum(np.minimum(k0, k1) - TRACK_MARGIN, -w))
        hi = np.where(whole, w, np.minimum(np.maximum(k0, k1) + TRACK_MARGIN, w))
        out = self._minimum(rows, lo, hi - lo + 1)
        shifts = out[0]
        edge = ((shifts == lo) & (lo > -w)) | ((shifts == hi) & (hi < w))
        redo = np.flatnonzero(edge.any(axis=0)).astype(np.intp)
        if redo.size:
            lo[redo], hi[redo] = -w, w
            self._minimum(rows, lo, hi - lo + 1, pairs=redo, out=out)
        return out[0], out[1]

    def unlocked(self, rows: IntArray, shifts: IntArray,
                 stencil: FloatArray) -> NDArray[np.bool_]:
        """Where the pair at ``rows``, minimum at ``shifts`` (stencils ``stencil``), is not locked.

        The two waveforms there, ``a = h_{j+1}(t)`` and ``b = h_j(t + s c dt)``, differ in
        shape by more than :data:`LOOSE_MATCH` (``1 - a.b / (|a| |b|)``, with ``2 a.b =
        |a|^2 + |b|^2 - I_j``), or the squared norm of either flagellum's waveform varies
        over the window by more than a factor :data:`GROWTH` (so also where it vanishes
        somewhere in the window). Shape ``(rows, pairs)``.
        """
        n_slots, n_p = self.scaled.shape[0], self.n_pairs
        own = self.norms[rows % n_slots, 1 : n_p + 1]
        shifted = self.norms[(rows[:, None] + self.c * shifts) % n_slots, np.arange(n_p)]
        twice_dot = own + shifted - stencil[:, :, self.q]
        unlocked: NDArray[np.bool_] = twice_dot < 2.0 * (1.0 - LOOSE_MATCH) * np.sqrt(
            own * shifted)
        window = self._window_norms(rows)
        growing = window.max(axis=1) > GROWTH * window.min(axis=1)  # (rows, pairs + 1)
        unlocked |= growing[:, :n_p] | growing[:, 1 : n_p + 1]
        return unlocked

    def dead(self, rows: IntArray) -> FloatArray:
        """Where a waveform of the pair vanishes over the window: ``(rows, pairs)`` booleans."""
        window_max = self._window_norms(rows)[:, :, : self.n_pairs].max(axis=1)
        return (self.norms[rows % self.scaled.shape[0], 1:] == 0.0) | (window_max == 0.0)

    def _window_norms(self, rows: IntArray) -> FloatArray:
        """The squared norms over each row's window (every shift and the stencil's reach),
        shape ``(rows, 2 (w + q) + 1, pairs + 1)``."""
        m = self.half_window + self.q
        window: FloatArray = self.norms[
            (rows[:, None] + self.c * np.arange(-m, m + 1)) % self.scaled.shape[0]]
        return window
