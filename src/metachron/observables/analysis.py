"""End-to-end analysis of a run file: ``omega``, ``tau_j(t)``, ``tau_s``, convergence, state.

The steps (Sec. III of the paper):

1. ``omega`` from the Fourier transform of the last ``tail_fraction`` of the run (at least
   three periods), :func:`~metachron.observables.frequency.beat_frequency`;
2. ``tau_j(t)`` of Eq. (5) with the search window ``(-T/2, T/2]``, ``T = 2 pi / omega``,
   :func:`~metachron.observables.delays.delays_dataarray`;
3. the convergence criterion of :mod:`metachron.observables.states` (defaults: band
   ``tol = 2e-3 T``, stationary window ``10 T``);
4. the steady delays ``tau_bar_j``: the mean of ``tau_j`` from ``t_converged`` to the end
   (or, if not converged, over the last window, flagged ``converged = False``); the steady
   system-averaged delay of Eq. (6), ``tau_s = <tau_bar_j>_j``, and its spread
   ``tau_std = std_j tau_bar_j``;
5. the state (:func:`~metachron.observables.states.classify_state`), with the winding number
   and the prediction ``2 pi n / (omega N_c)`` of Eq. (7) for periodic arrays.

Steps 3-5 are :func:`~metachron.observables.states.steady_state`, the function the
ensemble's online analysis decides with too, so that both agree on the same delays.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import xarray as xr

from metachron.errors import ParameterError, RunFileError
from metachron.observables.delays import delays_dataarray
from metachron.observables.frequency import beat_frequency
from metachron.observables.states import (
    TOL_PERIOD_FRACTION,
    TOL_PHASE,
    WINDOW_PERIODS,
    steady_state,
)
from metachron.runfile import validate_run_dataset

#: Fewest beat periods a run must hold.
MIN_PERIODS = 3.0


@dataclasses.dataclass(frozen=True)
class Analysis:
    """Synchronization observables of one run (see the module docstring).

    Attributes
    ----------
    omega, period
        Beat angular frequency and ``2 pi / omega``.
    tau_s, tau_std
        Steady system-averaged delay (Eq. 6) and the spread of the steady ``tau_j`` over ``j``.
    state
        ``"in-phase"``, ``"metachronal"``, ``"chevron"`` or ``"unsynchronized"``.
    winding_number, predicted_tau_s
        ``n`` and ``2 pi n / (omega N_c)`` of Eq. (7) (periodic arrays; ``None`` for open).
    converged, t_converged, spread
        Convergence verdict, the time from which the delays are stationary, and
        ``max_j (max - min)`` of the period-averaged delays over the last window.
    chevron_index, n_positive, n_negative, n_neutral
        Chevron interface (first pair of the second domain, 1-based) and domain sizes.
    n_flagella, bc, record_interval, window, tol, tol_phase, t_start, t_end
        The run and the criterion's parameters; ``t_start``/``t_end`` bound the delays.
    steady_delays
        ``tau_bar_j`` (one per pair).
    delays
        ``tau_j(t)``, dims ``(time, pair)``.
    """

    omega: float
    period: float
    tau_s: float
    tau_std: float
    state: str
    winding_number: int | None
    predicted_tau_s: float | None
    converged: bool
    t_converged: float | None
    spread: float
    chevron_index: int | None
    n_positive: int
    n_negative: int
    n_neutral: int
    n_flagella: int
    bc: str
    record_interval: float
    window: float
    tol: float
    tol_phase: float
    t_start: float
    t_end: float
    steady_delays: tuple[float, ...]
    delays: xr.DataArray = dataclasses.field(repr=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        """All scalar results as a JSON-ready dict (NaN -> ``None``; no ``delays``)."""
        out: dict[str, Any] = {}
        for field in dataclasses.fields(self):
            if field.name == "delays":
                continue
            value = getattr(self, field.name)
            if isinstance(value, tuple):
                value = [_json_number(v) for v in value]
            else:
                value = _json_number(value)
            out[field.name] = value
        return out


def _json_number(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def omega_of_tail(ds: xr.Dataset, record_interval: float, tail_fraction: float) -> float:
    """``omega`` of the last ``tail_fraction`` of the run, widened to >= 3 periods."""
    h = ds["h"].values
    n_time = h.shape[0]
    start = int(n_time * (1.0 - tail_fraction))
    omega = beat_frequency(h[start:], record_interval)
    frames_needed = math.ceil(MIN_PERIODS * 2.0 * math.pi / (omega * record_interval))
    if n_time - start < frames_needed <= n_time:
        omega = beat_frequency(h[n_time - frames_needed :], record_interval)
    periods = omega * n_time * record_interval / (2.0 * math.pi)
    if periods < MIN_PERIODS:
        raise RunFileError(
            f"run holds {periods:.2f} beat periods (omega = {omega:.3g}), "
            f"at least {MIN_PERIODS:g} are needed"
        )
    return omega


def analyze(
    ds: xr.Dataset,
    *,
    window: float | None = None,
    tol: float | None = None,
    tol_phase: float = TOL_PHASE,
    omega: float | None = None,
    tail_fraction: float = 0.25,
    stride: int = 1,
) -> Analysis:
    """Measure ``omega``, ``tau_j(t)`` (Eq. 5), ``tau_s`` (Eq. 6) and the state of a run.

    Parameters
    ----------
    ds
        A run-file dataset (validated with
        :func:`~metachron.runfile.validate_run_dataset`).
    window
        Stationary window of the convergence criterion; default ``10 T``.
    tol
        Band width of the convergence criterion (time units); default ``2e-3 T``.
    tol_phase
        Phase (rad) below which ``|omega tau_j|`` counts as zero (default 0.02).
    omega
        Beat angular frequency, if known; measured from the run's tail otherwise.
    tail_fraction
        Fraction of the run (at the end) used to measure ``omega``, widened to at least
        three periods.
    stride
        Compute ``tau_j`` at every ``stride``-th frame only.

    Returns
    -------
    Analysis

    Raises
    ------
    RunFileError
        If ``ds`` is not a run file or holds fewer than three beat periods.
    ParameterError
        If an option is out of range.
    """
    validate_run_dataset(ds)
    if not 0 < tail_fraction <= 1:
        raise ParameterError("tail_fraction", tail_fraction, "in (0, 1]")
    if not 0 < tol_phase < math.inf:
        raise ParameterError("tol_phase", tol_phase, "positive and finite (radians)")
    time = np.asarray(ds["time"].values, dtype=float)
    record_interval = float(np.mean(np.diff(time)))
    if omega is None:
        omega = omega_of_tail(ds, record_interval, tail_fraction)
    elif not 0 < omega < math.pi / record_interval:
        raise ParameterError(
            "omega", omega, f"in (0, {math.pi / record_interval:.6g}) (below the Nyquist limit)"
        )
    period = 2.0 * math.pi / omega
    window = WINDOW_PERIODS * period if window is None else window
    tol = TOL_PERIOD_FRACTION * period if tol is None else tol
    if not 0 < window < math.inf:
        raise ParameterError("window", window, "positive and finite (time units)")
    if not 0 < tol < math.inf:
        raise ParameterError("tol", tol, "positive and finite (time units)")
    delays = delays_dataarray(ds, period, stride=stride)
    t_delay = np.asarray(delays["time"].values)
    tau = delays.values
    bc = str(ds.attrs["bc"])
    verdict = steady_state(t_delay, tau, omega, bc, step=record_interval * stride,
                           window=window, tol=tol, tol_phase=tol_phase)
    info, steady = verdict.info, verdict.steady_delays
    return Analysis(
        omega=omega,
        period=period,
        tau_s=float(np.mean(steady)),
        tau_std=float(np.std(steady)),
        state=info.state,
        winding_number=info.winding_number,
        predicted_tau_s=info.predicted_tau_s,
        converged=verdict.converged,
        t_converged=verdict.t_converged,
        spread=verdict.spread,
        chevron_index=info.chevron_index,
        n_positive=info.n_positive,
        n_negative=info.n_negative,
        n_neutral=info.n_neutral,
        n_flagella=int(ds.sizes["flagellum"]),
        bc=bc,
        record_interval=record_interval,
        window=float(window),
        tol=float(tol),
        tol_phase=float(tol_phase),
        t_start=float(t_delay[0]),
        t_end=float(t_delay[-1]),
        steady_delays=tuple(float(v) for v in steady),
        delays=delays,
    )
