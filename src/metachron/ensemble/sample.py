"""One sample of an ensemble: simulate Eq. (1) with the online analysis, make its file dataset.

The end of a sample follows :func:`metachron.observables.analyze` through the same function
(:func:`metachron.observables.states.steady_state`): steady delays = mean of ``tau_j`` from
``t_converged`` on (the last window if not converged), ``tau_s`` = their mean (Eq. 6), state,
winding number and ``2 pi n / (omega N_c)`` (Eq. 7); ``omega`` is measured on the final
buffer. The dataset is the sample file of :mod:`metachron.ensemble.samplefile`.
"""

from __future__ import annotations

import dataclasses
import math
import time
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from metachron.ensemble.online import OnlineAnalysis
from metachron.ensemble.samplefile import (
    failed_dataset,
    identity_attrs,
    optional_int,
    with_checksum,
    write_sample,
)
from metachron.ensemble.spec import SampleSpec
from metachron.errors import MetachronError
from metachron.simulate import SimulationResult, simulate
from metachron.types import FloatArray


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
            **identity_attrs(spec),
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
    return SampleOutcome(with_checksum(ds), result if frame_every is not None else None)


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


def run_sample(spec: SampleSpec, out_dir: str | Path) -> Path:
    """Compute one sample and write ``DIR/samples/N{N_c}_{bc}_{k:04d}.nc`` atomically."""
    return write_sample(compute_sample(spec), spec.path(out_dir))
