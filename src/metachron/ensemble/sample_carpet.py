"""The sample file of a carpet sample, and its results as summary values.

A carpet's sample (``DIR/samples/{lattice}{R}x{C}_{bc}_{k:04d}.nc``, the format of
:mod:`metachron.ensemble.samplefile` with its checksum) holds

* ``tau_mean_row``, ``tau_mean_col`` and, on a hexagonal lattice, ``tau_mean_diag``
  ``(time,)``: each lattice direction's mean delay ``mean(psi) / omega`` every
  ``store_every`` (float32; directions of :mod:`metachron.observables.carpet`);
* ``omega_history`` ``(analysis_time,)``; ``theta_final`` ``(flagellum,)``: the last phase
  field (free-end phase, :mod:`metachron.observables.carpet_run`), from which the state is
  classified; ``h_final`` ``(flagellum, xi)``; ``theta0`` ``(flagellum,)``; the coordinates
  ``row`` and ``col`` of every flagellum;
* the attributes of every sample (identity with ``lattice`` and ``shape``, status, settings)
  and the results :data:`CARPET_RESULTS`: ``state`` (``in-phase``, ``plane-wave``,
  ``defects``, ``unsynchronized``), ``omega``, ``period``, ``tau_s_row``, ``tau_s_col``,
  ``tau_s_diag`` (NaN on a square lattice; each the mean delay of its direction at the last
  phase field), ``wave_vector_m``, ``wave_vector_n`` (NaN unless a plane wave or in phase on a
  periodic carpet), ``n_defects``, ``converged``, ``t_converged`` (NaN if not), ``spread``,
  ``t_end``, ``steps``, ``stop_reason``, ``wall_seconds``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import xarray as xr

from metachron.ensemble.online_carpet import CarpetOnlineAnalysis
from metachron.ensemble.samplefile import identity_attrs, optional_int
from metachron.ensemble.spec import SampleSpec
from metachron.errors import MetachronError
from metachron.lattice import Lattice
from metachron.observables.carpet import CarpetState, classify_carpet
from metachron.observables.carpet_run import PHASE_DEFINITION
from metachron.provenance import git_commit
from metachron.simulate import SimulationResult
from metachron.types import FloatArray

#: The lattice directions whose mean delay is a result (``tau_s_<direction>``).
DIRECTIONS: tuple[str, ...] = ("row", "col", "diag")
#: The results of a carpet sample (attributes and summary columns).
CARPET_RESULTS: tuple[str, ...] = (
    "state", "omega", *(f"tau_s_{d}" for d in DIRECTIONS), "wave_vector_m", "wave_vector_n",
    "n_defects", "converged", "t_converged", "spread",
)


def state_values(state: CarpetState) -> dict[str, Any]:
    """``state``, ``wave_vector_m``, ``wave_vector_n`` (NaN if none) and ``n_defects``."""
    k = state.wave_vector
    return {"state": state.state,
            "wave_vector_m": optional_int(None if k is None else k[0]),
            "wave_vector_n": optional_int(None if k is None else k[1]),
            "n_defects": state.n_defects}


def carpet_dataset(spec: SampleSpec, obs: CarpetOnlineAnalysis, result: SimulationResult,
                   omega: float, theta0: FloatArray, wall: float) -> xr.Dataset:
    """The sample-file dataset of a finished carpet sample (module docstring; no checksum)."""
    state = obs.classification()
    if state is None or obs.last_theta is None:
        raise MetachronError(f"no phase field could be measured by t = "
                             f"{result.steps * spec.dt:g}; increase t_max")
    verdict = obs.verdict(omega)
    delays = obs.direction_delays(omega)
    times, _ = obs.history()
    lattice = obs.lattice
    tau_s = {d: float(delays[d][-1]) if d in delays else math.nan for d in DIRECTIONS}
    row, col = lattice.row_col(np.arange(lattice.n_sites))
    h_final = obs.last_state if obs.last_state is not None else result.final_state
    ds = xr.Dataset(
        {
            **{f"tau_mean_{d}": (("time",), delays[d].astype(np.float32),
                                 {"long_name": f"mean delay along {d}, mean(psi) / omega"})
               for d in DIRECTIONS if d in delays},
            "omega_history": (("analysis_time",), np.asarray(obs.omegas),
                              {"long_name": "beat angular frequency of the buffered frames"}),
            "theta_final": (("flagellum",), obs.last_theta,
                            {"long_name": "last phase field theta_i", "definition":
                             PHASE_DEFINITION}),
            "h_final": (("flagellum", "xi"), h_final, {"long_name": "final state h_j(xi)"}),
            "theta0": (("flagellum",), theta0, {"long_name": "initial phases, Eq. (4)"}),
        },
        coords={
            "time": ("time", times, {"long_name": "time t (window centre)"}),
            "analysis_time": ("analysis_time", np.asarray(obs.omega_times)),
            "flagellum": ("flagellum", np.arange(1, lattice.n_sites + 1)),
            "row": ("flagellum", row), "col": ("flagellum", col),
            "xi": ("xi", result.xi),
        },
        attrs={
            **identity_attrs(spec),
            "status": "done",
            "error": "",
            **state_values(state),
            "omega": omega,
            "period": 2.0 * math.pi / omega,
            **{f"tau_s_{d}": v for d, v in tau_s.items()},
            "converged": int(verdict.converged),
            "t_converged": math.nan if verdict.t_converged is None else verdict.t_converged,
            "spread": float(verdict.spread),
            "t_end": float(result.steps * spec.dt),
            "steps": int(result.steps),
            "stop_reason": str(result.diagnostics.get("stop_reason") or "t_max"),
            "wall_seconds": wall,
            "git_commit": git_commit(),
        },
    )
    for d in delays:
        ds[f"tau_mean_{d}"].encoding = {"zlib": True, "complevel": 4}
    return ds


def current_carpet_state(ds: xr.Dataset, lattice: Lattice, tol_phase: float) -> dict[str, Any]:
    """State of a finished carpet sample by the current classifier, from ``theta_final``
    (as :func:`metachron.ensemble.run.current_state` does for a 1D sample)."""
    if ds.attrs.get("status") != "done" or "theta_final" not in ds:
        return {}
    state = classify_carpet(ds["theta_final"].values, lattice,
                            converged=bool(ds.attrs["converged"]), tol_phase=tol_phase)
    return state_values(state)
