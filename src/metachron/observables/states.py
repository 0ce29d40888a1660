"""Convergence of the delays ``tau_j(t)`` and classification of the synchronized state.

Convergence criterion (the paper does not state one; docs/guide/observables.md gives this one
and its defaults): let ``tau_bar_j(t)`` be ``tau_j`` averaged over one beat period, twice (two
centred moving averages of ``round(T / dt)`` samples; this removes the oscillation of
``tau_j`` within a beat that inhomogeneous states show: up to ``+-0.03`` at the ends of an
open chevron, left at ``~1e-5`` by the double average). The run is converged from ``t_c`` on
if every ``tau_bar_j`` stays inside a band of width ``tol`` for all ``t >= t_c``::

    max_j [ max_{t >= t_c} tau_bar_j(t) - min_{t >= t_c} tau_bar_j(t) ] < tol ,

``t_converged`` is the earliest such ``t_c``, and the run counts as converged only if that
stationary stretch lasts at least ``window`` (``t_end - t_c >= window``).

States (of the steady, time-averaged delays, with phases ``phi_j = omega tau_j``):

* ``in-phase``: periodic ring with winding number ``n = 0`` and every pair on that level,
  ``round(phi_j N_c / 2 pi) = 0`` (every ``|phi_j| < pi / N_c``, half the step to the next
  twisted state: a large ring's slowest modes keep ``|phi_j|`` above ``tol_phase`` long after
  the delays are stationary); open array: every ``|phi_j| < tol_phase``;
* ``metachronal``: periodic ring with winding number ``n != 0`` (``sum_j phi_j = 2 pi n``,
  Eq. 7) and every pair on that level, ``round(phi_j N_c / 2 pi) = n``, so that
  ``tau_j ~ tau_s = 2 pi n / (omega N_c)``; for an open array, every pair of one sign
  (one domain filling the array);
* ``chevron``: open array whose delays form two domains of opposite sign (pairs with
  ``|phi_j| < tol_phase`` near the interface are neutral): ``chevron_index`` is the first
  pair ``j`` (1-based) of the second domain;
* ``unsynchronized``: not converged, or anything else.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike, NDArray

from metachron.errors import MetachronError, ParameterError
from metachron.observables.delays import predicted_delay, winding_number
from metachron.types import FloatArray

STATES: tuple[str, ...] = ("in-phase", "metachronal", "chevron", "unsynchronized")
#: Default phase tolerance ``tol_phase`` (rad) below which a pair counts as in phase.
TOL_PHASE = 0.02
#: Default convergence tolerance, as a fraction of the beat period.
TOL_PERIOD_FRACTION = 2e-3
#: Default stationary window, in beat periods.
WINDOW_PERIODS = 10.0
#: Period averages the convergence criterion applies (module docstring).
AVERAGE_PASSES = 2


def period_average(tau: ArrayLike, frames: int, passes: int = 1) -> FloatArray:
    """Centred moving average of ``tau`` over ``frames`` samples along axis 0.

    Parameters
    ----------
    tau
        Delays, shape ``(n_time, ...)``.
    frames
        Averaging length (one beat period in samples); ``1`` returns ``tau`` unchanged.
    passes
        Number of successive averages. With a period of ``P`` samples not a whole number,
        one pass leaves ``~|P - frames| / P`` of an oscillation at the beat frequency, two
        passes the square of that.

    Returns
    -------
    numpy.ndarray
        Shape ``(n_time, ...)``; NaN where a window is incomplete (about
        ``passes * frames / 2`` samples at each end) or holds NaN.
    """
    data = np.asarray(tau, dtype=float)
    if frames <= 1 or data.shape[0] < frames:
        return data.copy() if frames <= 1 else np.full_like(data, np.nan)
    if passes < 1:
        return data
    from metachron.observables._convergence_kernel import moving_averages  # loads numba

    columns = np.ascontiguousarray(data.reshape(data.shape[0], -1))
    out = np.empty_like(columns)
    moving_averages(columns, frames, passes, out)
    return out.reshape(data.shape)


@dataclasses.dataclass(frozen=True)
class Convergence:
    """Result of :func:`convergence`.

    Attributes
    ----------
    converged
        The delays are stationary (band ``tol``) over at least the last ``window``.
    t_converged
        Earliest time from which they stay in the band to the end; ``None`` if not converged.
    spread
        ``max_j`` (max - min) of the delays over the last ``window`` (NaN if the delays
        span less than ``window``).
    """

    converged: bool
    t_converged: float | None
    spread: float


def convergence(
    times: ArrayLike,
    tau: ArrayLike,
    *,
    window: float,
    tol: float,
    average_frames: int = 1,
    average_passes: int = 1,
) -> Convergence:
    """Apply the convergence criterion of the module docstring to ``tau_j(t)``.

    Parameters
    ----------
    times
        Increasing sample times, shape ``(n_time,)``.
    tau
        Delays, shape ``(n_time, n_pairs)``; NaN samples are ignored.
    window
        Shortest stationary stretch that counts as converged.
    tol
        Width of the band every (period-averaged) ``tau_j`` must stay in.
    average_frames, average_passes
        Moving average applied first (:func:`period_average`); ``average_frames = 1`` for
        none.

    Returns
    -------
    Convergence

    Notes
    -----
    The averages and the band widths of every suffix are compiled loops
    (:mod:`metachron.observables._convergence_kernel`) that do the arithmetic of the numpy
    expressions of the criterion in the same order: the same numbers to the bit.
    """
    t = np.asarray(times, dtype=float)
    if not window > 0 or not tol > 0:
        raise ParameterError("window, tol", (window, tol), "both positive")
    from metachron.observables._convergence_kernel import suffix_spread  # loads numba

    smooth = np.ascontiguousarray(
        period_average(tau, average_frames, average_passes).reshape(t.size, -1))
    if smooth.shape[1] == 0:
        raise ParameterError("shape of tau", np.shape(tau), "at least one pair")
    spread_from = np.empty(t.size)  # max_j (max - min of tau_bar_j from t on): nonincreasing
    valid = np.empty(t.size, dtype=bool)  # any finite tau_bar_j at t
    suffix_spread(smooth, spread_from, valid)
    last = t[valid][-1] if valid.any() else t[-1]
    in_window = valid & (t >= last - window)
    enough = valid.any() and t[valid][0] <= last - window
    spread = float(spread_from[np.argmax(in_window)]) if enough else float("nan")
    if not (enough and spread < tol):
        return Convergence(False, None, spread)
    first = int(np.argmax(valid & (spread_from < tol)))
    return Convergence(True, float(t[first]), spread)


@dataclasses.dataclass(frozen=True)
class StateInfo:
    """Result of :func:`classify_state`.

    Attributes
    ----------
    state
        One of :data:`STATES`.
    winding_number
        ``n`` of Eq. (7) (periodic arrays; ``None`` for open).
    predicted_tau_s
        ``2 pi n / (omega N_c)`` of Eq. (7) (periodic; ``None`` for open).
    chevron_index
        First pair (1-based) of the second domain of a chevron; ``None`` otherwise.
    n_positive, n_negative, n_neutral
        Numbers of pairs with ``omega tau_j`` above ``tol_phase``, below ``-tol_phase``,
        and in between.
    """

    state: str
    winding_number: int | None
    predicted_tau_s: float | None
    chevron_index: int | None
    n_positive: int
    n_negative: int
    n_neutral: int


def _sign_domains(signs: NDArray[np.int_]) -> tuple[int, int | None]:
    """Number of sign changes of the nonzero signs and the first index of the 2nd domain."""
    nonzero = np.flatnonzero(signs)
    changes = np.flatnonzero(np.diff(signs[nonzero]) != 0)
    if changes.size == 0:
        return 0, None
    return int(changes.size), int(nonzero[changes[0] + 1])


def classify_state(
    tau: ArrayLike,
    omega: float,
    bc: str,
    *,
    converged: bool = True,
    tol_phase: float = TOL_PHASE,
) -> StateInfo:
    """Classify a steady state from its time-averaged delays (module docstring).

    Parameters
    ----------
    tau
        Steady delays ``tau_j``, one per pair (``N_c`` for periodic, ``N_c - 1`` for open).
    omega
        Beat angular frequency.
    bc
        ``"periodic"`` or ``"open"``.
    converged
        Whether the delays converged; if not, the state is ``unsynchronized``.
    tol_phase
        Phase (rad) below which ``|omega tau_j|`` counts as zero.

    Returns
    -------
    StateInfo
    """
    phase = omega * np.asarray(tau, dtype=float)
    if bc not in ("periodic", "open"):
        raise ParameterError("bc", bc, "'periodic' or 'open'")
    signs = np.where(phase > tol_phase, 1, np.where(phase < -tol_phase, -1, 0))
    counts = (int(np.sum(signs > 0)), int(np.sum(signs < 0)), int(np.sum(signs == 0)))
    in_phase = bool(np.all(np.abs(phase) < tol_phase))
    if bc == "periodic":
        n_flagella = phase.size
        n = winding_number(tau, omega)
        levels = np.round(phase * n_flagella / (2.0 * np.pi))
        if not converged:
            state = "unsynchronized"
        elif n == 0 and np.all(levels == 0):
            # the n = 0 twisted state: every |omega tau_j| below pi/N_c, the half-step to the
            # next twisted state; on a large ring its slowest modes relax for a long time
            # after the delays have become stationary (N_c = 100: |omega tau_j| ~ 0.03 at
            # t ~ 50), so the absolute tol_phase would wrongly call it unsynchronized
            state = "in-phase"
        elif n != 0 and np.all(levels == n):
            state = "metachronal"
        else:
            state = "unsynchronized"
        return StateInfo(state, n, predicted_delay(n, omega, n_flagella), None, *counts)
    n_changes, second = _sign_domains(signs)
    chevron_index = None
    if not converged:
        state = "unsynchronized"
    elif in_phase:
        state = "in-phase"
    elif n_changes == 0:
        state = "metachronal"
    elif n_changes == 1:
        state = "chevron"
        chevron_index = None if second is None else second + 1
    else:
        state = "unsynchronized"
    return StateInfo(state, None, None, chevron_index, *counts)


@dataclasses.dataclass(frozen=True)
class SteadyState:
    """Result of :func:`steady_state`: the verdict on a ``tau_j(t)`` history.

    Attributes
    ----------
    converged, t_converged, spread
        As in :class:`Convergence`.
    steady_delays
        ``tau_bar_j``: the mean of ``tau_j`` from ``t_converged`` on (over the last ``window``
        if not converged), shape ``(n_pairs,)``.
    info
        The state (:func:`classify_state` of ``steady_delays``).
    """

    converged: bool
    t_converged: float | None
    spread: float
    steady_delays: FloatArray
    info: StateInfo


def steady_state(
    times: ArrayLike,
    tau: ArrayLike,
    omega: float,
    bc: str,
    *,
    step: float,
    window: float,
    tol: float,
    tol_phase: float = TOL_PHASE,
) -> SteadyState:
    """Convergence, steady delays and state of a ``tau_j(t)`` history: the one rule.

    Both :func:`metachron.observables.analyze` (a run file) and the ensemble's online
    analysis (a sample) decide with this function, so that they agree. The criterion of the
    module docstring (:data:`AVERAGE_PASSES` period averages of ``round(T / step)`` samples,
    ``T = 2 pi / omega``) is applied to the last stretch of NaN-free rows (the edges of a
    record, or times before the beat was measurable, have no delays); the steady delays are
    the mean of ``tau_j`` over that stretch from ``t_converged`` on, or over its last
    ``window`` if it did not converge.

    Parameters
    ----------
    times
        Increasing times, shape ``(n_time,)``, spaced ``step``.
    tau
        Delays ``tau_j(t)``, shape ``(n_time, n_pairs)``; rows with NaN are not measured.
    omega
        Beat angular frequency (sets the averaging length ``T``).
    bc
        ``"periodic"`` or ``"open"`` (:func:`classify_state`).
    step
        Spacing of ``times``.
    window, tol
        Stationary window and band width of the criterion (time units).
    tol_phase
        Phase (rad) below which ``|omega tau_j|`` counts as zero.

    Returns
    -------
    SteadyState

    Raises
    ------
    MetachronError
        If no row of ``tau`` is free of NaN.
    """
    t = np.asarray(times, dtype=float)
    delays = np.asarray(tau, dtype=float).reshape(t.size, -1)
    valid = np.isfinite(delays).all(axis=1)
    if not valid.any():
        raise MetachronError(
            f"no time delay could be measured by t = {t[-1] if t.size else 0.0:g}; "
            "run longer"
        )
    last = int(np.flatnonzero(valid)[-1])
    gaps = np.flatnonzero(~valid[:last])
    first = int(gaps[-1]) + 1 if gaps.size else 0
    t, delays = t[first : last + 1], delays[first : last + 1]
    period = 2.0 * np.pi / omega
    if t.size >= 2:
        conv = convergence(t, delays, window=window, tol=tol,
                           average_frames=max(1, round(period / step)),
                           average_passes=AVERAGE_PASSES)
    else:
        conv = Convergence(False, None, float("nan"))
    start = conv.t_converged if conv.t_converged is not None else t[-1] - window
    steady = delays[t >= start].mean(axis=0)
    info = classify_state(steady, omega, bc, converged=conv.converged, tol_phase=tol_phase)
    return SteadyState(conv.converged, conv.t_converged, conv.spread, steady, info)
