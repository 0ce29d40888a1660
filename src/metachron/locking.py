"""Frequency locking of a simulated array, and locking thresholds found by bisection.

An array is **locked** when all its flagella beat at one frequency. Over a finite run this is
tested on the last window of length ``W``: with ``theta_j(t)`` the unwrapped phase of flagellum
``j`` (the free-end phase of :func:`metachron.observables.carpet_run.free_end_phases`), its
mean frequency over the window is

    Omega_j = [theta_j(t_end) - theta_j(t_end - W)] / W,

and the run counts as locked iff ``max_j Omega_j - min_j Omega_j < tol``. The default
``tol = pi / W`` is half a phase slip per window: a locked array has ``theta_j - theta_k``
bounded, so its spread falls as ``1 / W``; an array in which some pair slips at least once per
window has a spread of at least ``2 pi / W``. Pairs that slip less often than once per window
escape the test, so near the threshold a run of finite length calls some unlocked arrays
locked (the threshold found is biased low by the slips slower than ``W``).

The **locking threshold** of one realisation (one draw of the disorder) is the smallest
coupling at which it locks. :func:`bisect_threshold` brackets it by geometric bisection
between a coupling assumed unlocked and one assumed locked; each step halves the bracket's
log-ratio. This assumes that locking is monotone in the coupling between the two ends (true
for the Strogatz-Mirollo chain, an assumption for the simulation).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from metachron.errors import ParameterError
from metachron.observers import Observer, RunContext
from metachron.types import FloatArray

if TYPE_CHECKING:
    from metachron.phase.coupling_function import CouplingFunction

__all__ = ["Bracket", "FreeEndRecorder", "bisect_threshold", "locked", "phase_model_frequencies",
           "window_frequencies"]


def window_frequencies(times: ArrayLike, theta: ArrayLike, window: float) -> FloatArray:
    """Mean frequency ``Omega_j`` of each flagellum over the last ``window`` of the record.

    Parameters
    ----------
    times
        Increasing times, shape ``(n_time,)``.
    theta
        Unwrapped phases, shape ``(n_time, N_c)``.
    window
        ``W > 0``, at most the span of ``times``; ``theta`` at ``t_end - W`` is interpolated
        linearly between the two nearest times.

    Returns
    -------
    FloatArray
        ``Omega_j``, shape ``(N_c,)``.
    """
    t = np.asarray(times, dtype=float)
    th = np.asarray(theta, dtype=float)
    if th.ndim != 2 or th.shape[0] != t.size or t.size < 2:
        raise ParameterError("theta", f"shape {th.shape}", f"(n_time = {t.size} >= 2, N_c)")
    span = float(t[-1] - t[0])
    if not (math.isfinite(window) and 0 < window <= span):
        raise ParameterError("window", window, f"must satisfy 0 < window <= {span:g} (the record)")
    start = t[-1] - window
    i = min(int(np.searchsorted(t, start, side="right")) - 1, t.size - 2)
    w = (start - t[i]) / (t[i + 1] - t[i])
    theta_start = (1.0 - w) * th[i] + w * th[i + 1]
    omega: FloatArray = (th[-1] - theta_start) / window
    return omega


def locked(frequencies: ArrayLike, window: float, tol: float | None = None) -> bool:
    """Whether the spread of the window frequencies is below ``tol`` (default ``pi / W``).

    Parameters
    ----------
    frequencies
        ``Omega_j`` from :func:`window_frequencies`.
    window
        The window ``W`` they were measured over.
    tol
        Largest spread ``max_j Omega_j - min_j Omega_j`` of a locked array; default ``pi / W``,
        half a phase slip per window (module docstring).
    """
    w = np.asarray(frequencies, dtype=float)
    if w.size == 0 or not np.all(np.isfinite(w)):
        raise ParameterError("frequencies", w.tolist(), "must be finite, at least one")
    limit = math.pi / window if tol is None else float(tol)
    if not (math.isfinite(limit) and limit > 0):
        raise ParameterError("tol", tol, "must be a finite number > 0")
    return bool(np.ptp(w) < limit)


def phase_model_frequencies(theta0: ArrayLike, gamma: CouplingFunction, *, eps: float,
                            omega: float, detuning: ArrayLike, t_run: float, window: float,
                            bc: str = "open", asymmetry: float = 0.0) -> FloatArray:
    """``Omega_j`` over the last ``window`` of a noise-free phase-model run (Eq. 24 with
    the detuning ``omega_j - omega`` and asymmetry ``a`` of docs/guide/phase-model.md).

    Integrates :func:`metachron.phase.phase_model.integrate_phase_model` (RK4, no early stop)
    from ``theta0`` to ``t_run - window``, then over the window; ``Omega_j - omega`` is the
    rotating-frame phase advance over the window (whole RK4 steps) divided by its length.

    Parameters
    ----------
    theta0
        Initial phases, shape ``(N_c,)``.
    gamma, eps, omega, bc, asymmetry
        As in :func:`metachron.phase.phase_model.integrate_phase_model`.
    detuning
        ``omega_j - omega``, shape ``(N_c,)``.
    t_run, window
        ``0 < window < t_run``.

    Returns
    -------
    FloatArray
        ``Omega_j``, shape ``(N_c,)``.
    """
    from metachron.phase.phase_model import integrate_phase_model

    if not (math.isfinite(t_run) and math.isfinite(window) and 0 < window < t_run):
        raise ParameterError("window", window, f"must satisfy 0 < window < t_run = {t_run}")
    kw: dict[str, Any] = {"eps": eps, "omega": omega, "bc": bc, "tol": 0.0,
                          "detuning": np.asarray(detuning, dtype=float),
                          "asymmetry": asymmetry}
    first = integrate_phase_model(np.asarray(theta0, dtype=float), gamma,
                                  t_max=t_run - window, **kw)
    second = integrate_phase_model(first.phi, gamma, t_max=window, dt=first.dt, **kw)
    span = float(second.t[0])
    freqs: FloatArray = omega + (second.phi[0] - first.phi[0]) / span
    return freqs


@dataclasses.dataclass(frozen=True)
class Bracket:
    """The result of :func:`bisect_threshold`.

    Attributes
    ----------
    low, high
        The final bracket: unlocked at ``low``, locked at ``high`` (as tested or assumed).
    trials
        ``(coupling, locked)`` for every coupling tested, in order.
    censored
        ``"below"`` if every test locked (the threshold may be below ``low``), ``"above"`` if
        none did (it may be above ``high``), else ``""``.
    """

    low: float
    high: float
    trials: tuple[tuple[float, bool], ...]
    censored: str

    @property
    def estimate(self) -> float:
        """The geometric mean ``sqrt(low high)`` of the bracket."""
        return math.sqrt(self.low * self.high)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"low": self.low, "high": self.high, "estimate": self.estimate,
                "censored": self.censored,
                "trials": [[float(c), bool(k)] for c, k in self.trials]}


def bisect_threshold(is_locked: Callable[[float], bool], low: float, high: float,
                     steps: int) -> Bracket:
    """Bracket the smallest locking coupling by ``steps`` geometric bisections.

    Parameters
    ----------
    is_locked
        The test at one coupling (a run and :func:`locked`).
    low, high
        ``0 < low < high``: the coupling assumed unlocked and the one assumed locked (neither
        is tested).
    steps
        Number of tests, ``>= 1``; the final bracket's ratio is ``(high / low) ** (2 **
        -steps)``.

    Returns
    -------
    Bracket
    """
    if not (math.isfinite(low) and math.isfinite(high) and 0 < low < high):
        raise ParameterError("low, high", (low, high), "must satisfy 0 < low < high, finite")
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ParameterError("steps", steps, "must be an integer >= 1")
    trials: list[tuple[float, bool]] = []
    lo, hi = float(low), float(high)
    for _ in range(steps):
        mid = math.sqrt(lo * hi)
        ok = bool(is_locked(mid))
        trials.append((mid, ok))
        if ok:
            hi = mid
        else:
            lo = mid
    results = [k for _, k in trials]
    censored = "below" if all(results) else "above" if not any(results) else ""
    return Bracket(low=lo, high=hi, trials=tuple(trials), censored=censored)


class FreeEndRecorder(Observer):
    """Keep only the free-end displacements ``h_j(L, t)`` every ``interval`` (from ``t_from``).

    A light recorder for long runs whose analysis needs one signal per flagellum
    (:func:`metachron.observables.carpet_run.free_end_phases`).
    """

    def __init__(self, interval: float, t_from: float = 0.0) -> None:
        self.interval = interval
        self.t_from = float(t_from)
        self.times: list[float] = []
        self.values: list[FloatArray] = []

    def observe(self, run: RunContext) -> None:
        if run.t >= self.t_from - 1e-12:
            self.times.append(run.t)
            self.values.append(np.array(run.stepper.h[..., -1], dtype=float))

    def as_arrays(self) -> tuple[FloatArray, NDArray[np.float64]]:
        """Times ``(T,)`` and free-end displacements ``(T, N_c)``."""
        return np.asarray(self.times, dtype=float), np.stack(self.values)
