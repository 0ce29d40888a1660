"""One sample of an ensemble: simulate Eq. (1) with an online analysis, write a sample file.

Online analysis (:class:`OnlineAnalysis`, an observer of the time loop): every
``record_every`` the current state goes into a ring buffer that holds the last ``buffer_time``;
every ``analysis_every`` the beat frequency ``omega`` is measured on the buffer
(:func:`metachron.observables.beat_frequency`), the time delays ``tau_j(t)`` of Eq. (5) are
computed (:func:`metachron.observables.time_delays`, search window one period ``2 pi/omega``)
at the new ``tau_every``-spaced times whose window is in the buffer, appended to the history,
and the observables' convergence criterion (:func:`metachron.observables.convergence`: every
period-averaged ``tau_j`` inside a band ``tol_period_fraction * T`` for ``window_periods * T``)
is checked; once it holds, the run is asked to stop (reason ``"converged"``). Memory is the
buffer plus the coarse history, whatever ``t_max``.

The end of a sample follows :func:`metachron.observables.analyze`: steady delays = mean of
``tau_j`` from ``t_converged`` on (the last window if not converged), ``tau_s`` = their mean
(Eq. 6), state, winding number and ``2 pi n / (omega N_c)`` (Eq. 7) by
:func:`metachron.observables.classify_state`; ``omega`` is measured on the final buffer.

Sample file ``DIR/samples/N{N_c}_{bc}_{k:04d}.nc`` (netCDF4, ``format = "metachron-sample"``,
``format_version = 2``), written atomically:

* ``tau`` ``(time, pair)``: ``tau_j(t)`` every ``tau_every`` (NaN where not measurable);
* ``omega_history`` ``(analysis_time,)``: ``omega`` at every analysis;
* ``steady_tau`` ``(pair,)``; ``h_final`` ``(flagellum, xi)``: the last state; ``theta0``
  ``(flagellum,)``: the initial phases of Eq. (4);
* attributes: ``status`` (``"done"``/``"failed"``), ``error``, the identity ``n_flagella``,
  ``bc``, ``sample``, ``seed``, ``master_seed``, ``manifest_hash``, the model fields,
  ``scheme``, ``dt``, ``t_max``, results ``state``, ``omega``, ``period``, ``tau_s``,
  ``tau_std``, ``winding_number`` (NaN for open arrays, which have none),
  ``predicted_tau_s``, ``chevron_index`` (NaN unless a chevron), ``converged``,
  ``t_converged`` (NaN if not), ``spread``, ``t_end``, ``steps``, ``stop_reason``,
  ``wall_seconds``, and ``checksum`` (SHA-256 of the data and of every other attribute, so
  that a damaged or edited file is detected and recomputed).
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import json
import math
import time
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from metachron import __version__
from metachron.ensemble.spec import AnalysisSettings, SampleSpec
from metachron.errors import MetachronError, RunFileError
from metachron.io import open_dataset, write_dataset
from metachron.observables import beat_frequency, pair_indices, time_delays
from metachron.observables.delays import _shift_step
from metachron.observables.states import SteadyState, steady_state
from metachron.observers import Observer, RunContext
from metachron.operators import FlagellumGrid
from metachron.params import ModelParams
from metachron.simulate import SimulationResult, simulate
from metachron.types import FloatArray

SAMPLE_FORMAT = "metachron-sample"
#: 2: an undefined ``winding_number``/``chevron_index`` is NaN (version 1 wrote ``-1``).
SAMPLE_FORMAT_VERSION = 2
#: Half-width ``q`` of the sub-frame refinement of ``tau`` and the phase step of its search
#: grid: the observables' defaults.
_HALF_STENCIL: int = inspect.signature(time_delays).parameters["half_stencil"].default
_SHIFT_PHASE_STEP: float = inspect.signature(time_delays).parameters["shift_phase_step"].default


def optional_int(value: int | None) -> float | int:
    """An integer result as a netCDF attribute / summary value: NaN when undefined (None)."""
    return math.nan if value is None else int(value)


def _legacy_missing(attrs: dict[str, Any]) -> None:
    """Version-1 sample files marked an undefined integer with ``-1``: make it NaN.

    ``chevron_index`` starts at 1, so ``-1`` was always the marker; ``winding_number`` was
    ``-1`` for every open array (which has none) and is a real ``n = -1`` on a ring.
    """
    if int(_plain(attrs.get("format_version", 1))) >= 2:
        return
    if _plain(attrs.get("chevron_index")) == -1:
        attrs["chevron_index"] = math.nan
    if attrs.get("bc") == "open" and _plain(attrs.get("winding_number")) == -1:
        attrs["winding_number"] = math.nan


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


@dataclasses.dataclass
class SampleOutcome:
    """A computed sample: its file dataset, and the full run when one was recorded."""

    dataset: xr.Dataset
    result: SimulationResult | None = None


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


def _identity_attrs(spec: SampleSpec) -> dict[str, Any]:
    return {
        "format": SAMPLE_FORMAT,
        "format_version": SAMPLE_FORMAT_VERSION,
        "metachron_version": __version__,
        "n_flagella": spec.n_flagella,
        "bc": spec.bc,
        "sample": spec.sample,
        "seed": spec.seed,
        "master_seed": spec.master_seed,
        "manifest_hash": spec.manifest_hash,
        **dict(spec.model),
        "scheme": spec.scheme,
        "dt": spec.dt,
        "t_max": spec.t_max,
        "analysis": json.dumps(spec.analysis.to_dict(), sort_keys=True),
    }


def failed_dataset(spec: SampleSpec, error: str, wall_seconds: float = math.nan) -> xr.Dataset:
    """The sample file of a failed sample: identity, ``status = "failed"`` and the error."""
    ds = xr.Dataset(attrs={**_identity_attrs(spec), "status": "failed", "error": error,
                           "wall_seconds": wall_seconds})
    return _with_checksum(ds)


def simulate_sample(
    spec: SampleSpec,
    *,
    t_end: float | None = None,
    frame_every: float | None = None,
    stop_on_convergence: bool | None = None,
    initial_phases: FloatArray | None = None,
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

    Returns
    -------
    SampleOutcome
    """
    settings = spec.analysis
    if stop_on_convergence is not None:
        settings = dataclasses.replace(settings, stop_on_convergence=stop_on_convergence)
    params = spec.params
    t_stop = spec.t_max if t_end is None else t_end
    obs = OnlineAnalysis(params, settings)
    record = frame_every if frame_every is not None else settings.analysis_every * 5
    wall = time.perf_counter()
    initial_state = None
    if initial_phases is not None:
        from metachron.model import ArrayModel

        initial_state = ArrayModel(params).initial_condition(initial_phases)
    result = simulate(params, t_stop, scheme=spec.scheme, dt=spec.dt, record_every=record,
                      observers=[obs], initial_state=initial_state)
    omega = obs.current_omega()
    if omega is None:
        raise MetachronError(f"no beating by t = {result.steps * spec.dt:g}; increase t_max")
    res = _steady_results(obs, omega)
    wall = time.perf_counter() - wall
    steady = res.pop("steady")
    times, tau = obs.delays()
    keep = round(settings.store_every / settings.tau_every)
    phase = np.round(times / settings.tau_every).astype(np.int64) % keep == 0
    times, tau = times[phase], tau[phase].astype(np.float32)
    h_final = obs.last_state if obs.last_state is not None else result.final_state
    theta0 = (result.theta0 if result.theta0 is not None
              else np.asarray(initial_phases if initial_phases is not None else [], dtype=float))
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
            **_identity_attrs(spec),
            "status": "done",
            "error": "",
            **res,
            "t_end": float(result.steps * spec.dt),
            "steps": int(result.steps),
            "stop_reason": str(result.diagnostics.get("stop_reason") or "t_max"),
            "wall_seconds": wall,
        },
    )
    ds["tau"].encoding = {"zlib": True, "complevel": 4}
    return SampleOutcome(_with_checksum(ds), result if frame_every is not None else None)


def compute_sample(spec: SampleSpec) -> xr.Dataset:
    """The sample-file dataset of one sample; a failure gives a ``failed`` dataset.

    Pure (no file I/O), so that any executor (process pool, Dask) can run it.
    """
    start = time.perf_counter()
    try:
        return simulate_sample(spec).dataset
    except (MetachronError, ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        text = f"{type(exc).__name__}: {exc}"
        if not isinstance(exc, MetachronError):
            text += " | " + " / ".join(traceback.format_exc().strip().splitlines()[-3:])
        return failed_dataset(spec, text, time.perf_counter() - start)


def compute_samples(specs: Sequence[SampleSpec]) -> list[xr.Dataset]:
    """:func:`compute_sample` of each sample, in order (a convenience of the Python API)."""
    return [compute_sample(s) for s in specs]


# -- sample files ------------------------------------------------------------------------


def _checksum(ds: xr.Dataset) -> str:
    h = hashlib.sha256()
    for name in sorted(str(v) for v in ds.variables):
        arr = np.ascontiguousarray(np.asarray(ds[name].values, dtype=float))
        h.update(name.encode())
        h.update(str(arr.shape).encode())
        h.update(arr.tobytes())
    attrs = {k: v for k, v in ds.attrs.items() if k != "checksum"}
    h.update(json.dumps({k: _plain(v) for k, v in attrs.items()}, sort_keys=True).encode())
    return h.hexdigest()


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, float):
        return repr(value)
    return value


def _with_checksum(ds: xr.Dataset) -> xr.Dataset:
    ds.attrs["checksum"] = _checksum(ds)
    return ds


def write_sample(ds: xr.Dataset, path: str | Path) -> Path:
    """Write a sample dataset atomically (netCDF4)."""
    return write_dataset(ds, path)


def read_sample(path: str | Path, spec: SampleSpec | None = None) -> xr.Dataset:
    """Read and verify a sample file; raise :class:`RunFileError` if it is damaged or foreign.

    An undefined ``winding_number`` or ``chevron_index`` reads as NaN, also from a version-1
    file, which wrote ``-1`` for it (after the checksum is verified).

    Parameters
    ----------
    path
        The sample file.
    spec
        If given, the file must belong to this sample (identity and manifest hash).
    """
    ds = open_dataset(path, "sample file")
    if ds.attrs.get("format") != SAMPLE_FORMAT:
        raise RunFileError(f"{str(path)!r} is not a metachron sample file")
    if ds.attrs.get("checksum") != _checksum(ds):
        raise RunFileError(f"sample file {str(path)!r} is damaged (checksum mismatch)")
    if spec is not None:
        expected = {"n_flagella": spec.n_flagella, "bc": spec.bc, "sample": spec.sample,
                    "seed": spec.seed, "manifest_hash": spec.manifest_hash}
        for key, value in expected.items():
            if _plain(ds.attrs.get(key)) != value:
                raise RunFileError(
                    f"sample file {str(path)!r} has {key} = {ds.attrs.get(key)!r}, expected "
                    f"{value!r}"
                )
    _legacy_missing(ds.attrs)
    return ds


def run_sample(spec: SampleSpec, out_dir: str | Path) -> Path:
    """Compute one sample and write ``DIR/samples/N{N_c}_{bc}_{k:04d}.nc`` atomically."""
    return write_sample(compute_sample(spec), spec.path(out_dir))
