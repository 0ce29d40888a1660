"""Synthetic run files with exactly known delays (shared by the observables tests).

``beat(xi, t)`` is a beating waveform: three harmonics of ``omega t - k xi`` with an envelope
that vanishes at the hinged end ``xi = 0``. A run with time offsets ``offset_j(t)`` holds
``h_j(xi, t) = beat(xi, t + offset_j(t))``; with constant offsets, Eq. (5) gives exactly
``tau_j = offset_{j+1} - offset_j`` (modulo the period).
"""

from __future__ import annotations

import numpy as np
import xarray as xr
from numpy.typing import NDArray

from metachron.operators import FlagellumGrid

OMEGA = 5.4
LENGTH = 12.0
DX = 0.15
WAVENUMBER = 2.0 * np.pi / 6.0


def beat(xi: NDArray[np.float64], t: NDArray[np.float64], omega: float = OMEGA) -> NDArray:
    """Waveform ``f(xi, t)`` broadcast as ``t[..., None]`` against ``xi``."""
    phase = omega * np.asarray(t)[..., None] - WAVENUMBER * xi
    envelope = (xi / LENGTH) ** 2 * (1.0 + 0.5 * xi / LENGTH)
    return envelope * (np.sin(phase) + 0.3 * np.sin(2 * phase + 0.4) + 0.1 * np.cos(3 * phase))


def offsets_from_delays(pair_delays: NDArray[np.float64]) -> NDArray[np.float64]:
    """Offsets ``o_j`` with ``o_{j+1} - o_j = pair_delays[j]`` (``o_1 = 0``)."""
    return np.concatenate([[0.0], np.cumsum(pair_delays)])


def make_run(
    offsets: NDArray[np.float64],
    *,
    t_end: float,
    record_every: float,
    bc: str = "open",
    omega: float = OMEGA,
    t_start: float = 0.0,
) -> xr.Dataset:
    """A run-file dataset with ``h_j(xi, t) = beat(xi, t + offsets[..., j])``.

    ``offsets`` has shape ``(N_c,)`` (constant) or ``(n_time, N_c)`` (time-dependent).
    """
    grid = FlagellumGrid(LENGTH, DX)
    n_frames = round((t_end - t_start) / record_every) + 1
    time = t_start + record_every * np.arange(n_frames)
    offsets = np.asarray(offsets, dtype=float)
    n_flagella = offsets.shape[-1]
    h = beat(grid.xi, time[:, None] + offsets, omega)
    return xr.Dataset(
        {"h": (("time", "flagellum", "xi"), h)},
        coords={"time": time, "flagellum": np.arange(1, n_flagella + 1), "xi": grid.xi},
        attrs={
            "format": "metachron-run",
            "format_version": 1,
            "metachron_version": "test",
            "n_flagella": n_flagella,
            "bc": bc,
            "c": 1.5,
            "eps": 0.4,
            "length": LENGTH,
            "dx": DX,
            "amplitude": 1e-8,
            "seed": 0,
            "scheme": "synthetic",
            "dt": record_every,
            "record_every": record_every,
            "t_end": float(time[-1]),
        },
    )
