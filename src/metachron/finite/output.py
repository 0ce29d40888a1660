"""Datasets of twisted states and branches (netCDF through :func:`metachron.io.write_dataset`)."""

from __future__ import annotations

import datetime
import platform
from typing import Any

import numpy as np
import xarray as xr

from metachron import __version__
from metachron.finite.bloch import BlochSpectrum
from metachron.finite.twisted import TwistedState

FORMAT_VERSION = 1


def provenance(command: str) -> dict[str, Any]:
    """Attributes naming the program, its version, the command and the time."""
    return {
        "metachron_version": __version__, "format_version": FORMAT_VERSION,
        "command": command, "python": platform.python_version(),
        "created_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "reference": "Wakahara & Uchida, Eq. 1 (twisted states at finite coupling); "
                     "docs/finite-coupling.md",
    }


def state_dataset(state: TwistedState, spectrum: BlochSpectrum | None, closure: float,
                  command: str, n_times: int = 128) -> xr.Dataset:
    """One flagellum's waveform ``H(xi, t)`` over one period (flagellum ``j`` is
    ``H(t + j tau)``), its harmonics and the Bloch growth rates."""
    p = state.params
    xi = p.dx * np.arange(1, round(p.length / p.dx) + 1)
    t = state.period * np.arange(n_times) / n_times
    data: dict[str, Any] = {
        "h": (("time", "xi"), state.waveform(n_times),
              {"long_name": "displacement of flagellum 0 over one period"}),
        "coeff_real": (("harmonic", "xi"), state.coefficients.real),
        "coeff_imag": (("harmonic", "xi"), state.coefficients.imag),
    }
    coords: dict[str, Any] = {"time": t, "xi": xi, "harmonic": np.arange(state.n_harmonics + 1)}
    if spectrum is not None:
        coords["k"] = spectrum.k
        data["growth_rate"] = (("k",), spectrum.growth_rates)
        data["frequency"] = (("k",), spectrum.exponents.imag)
    attrs = {**provenance(command), **state.to_dict(), "closure_error": closure,
             "coupling_range": p.coupling_range, "coupling_decay": p.coupling_decay}
    if spectrum is not None:
        attrs.update({"max_growth_rate": spectrum.max_growth_rate, "stable": spectrum.stable,
                      "stable_tolerance": spectrum.tolerance,
                      "neutral_exponent_abs": abs(spectrum.neutral)})
    return xr.Dataset(data, coords=coords, attrs=attrs)


def branches_dataset(windings: list[int], eps: np.ndarray, omega: np.ndarray,
                     growth: np.ndarray, stable: np.ndarray, critical_k: np.ndarray,
                     folds: dict[int, tuple[float, ...]], attrs: dict[str, Any],
                     command: str) -> xr.Dataset:
    """``omega``, ``max_growth_rate``, ``stable`` and the critical Bloch ``k`` on ``(n, eps)``."""
    return xr.Dataset(
        {
            "omega": (("n", "eps"), omega),
            "max_growth_rate": (("n", "eps"), growth),
            "stable": (("n", "eps"), np.asarray(stable).astype(np.int8),
                       {"long_name": "1 where every Bloch growth rate is below the tolerance"}),
            "critical_k": (("n", "eps"), critical_k),
        },
        coords={"n": np.asarray(windings), "eps": eps},
        attrs={**provenance(command), **attrs,
               "folds": "; ".join(f"n={n}: {list(f)}" for n, f in folds.items() if f) or "none"},
    )
