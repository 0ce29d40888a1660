"""Benchmark of ``metachron.observables.analyze`` on a large synthetic run.

A periodic ring of 100 flagella beating at ``omega = 5.4`` as a metachronal wave with winding
number 3 (``tau_j = 2 pi 3 / (omega N_c)``), 10^4 frames x 80 points along xi. Prints the
wall time of ``analyze`` end to end and checks its answers against the exact ones.

Usage: ``python benchmarks/bench_observables.py [--record-every DT] [--frames N]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import xarray as xr

from metachron.observables import analyze
from metachron.operators import FlagellumGrid

OMEGA = 5.4


def synthetic_run(n_flagella: int, n_frames: int, record_every: float, winding: int) -> xr.Dataset:
    """A metachronal ring ``h_j(xi, t) = f(xi, t + j tau0)`` in the run-file format."""
    grid = FlagellumGrid(12.0, 0.15)
    tau0 = 2 * np.pi * winding / (OMEGA * n_flagella)
    time_ = record_every * np.arange(n_frames)
    h = np.empty((n_frames, n_flagella, grid.n))
    envelope = (grid.xi / 12.0) ** 2
    for j in range(n_flagella):
        phase = OMEGA * (time_[:, None] + j * tau0) - (2 * np.pi / 6) * grid.xi
        h[:, j] = envelope * (np.sin(phase) + 0.3 * np.sin(2 * phase + 0.4))
    return xr.Dataset(
        {"h": (("time", "flagellum", "xi"), h)},
        coords={"time": time_, "flagellum": np.arange(1, n_flagella + 1), "xi": grid.xi},
        attrs={
            "format": "metachron-run",
            "format_version": 1,
            "n_flagella": n_flagella,
            "bc": "periodic",
            "c": 1.5,
            "eps": 0.4,
            "length": 12.0,
            "dx": 0.15,
            "record_every": record_every,
        },
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--record-every", type=float, default=0.01, help="default 0.01")
    parser.add_argument("--frames", type=int, default=10_000, help="default 10000")
    parser.add_argument("--flagella", type=int, default=100, help="default 100")
    args = parser.parse_args()
    ds = synthetic_run(args.flagella, args.frames, args.record_every, winding=3)
    start = time.perf_counter()
    result = analyze(ds)
    seconds = time.perf_counter() - start
    tau0 = 2 * np.pi * 3 / (OMEGA * args.flagella)
    error = np.nanmax(np.abs(result.delays.values - tau0)) / args.record_every
    print(
        f"analyze: {args.flagella} flagella x {args.frames} frames x 80 xi, record "
        f"{args.record_every:g}: {seconds:.2f} s"
    )
    print(
        f"  state {result.state}, n = {result.winding_number}, omega rel. error "
        f"{abs(result.omega / OMEGA - 1):.1e}, max |tau_j - tau0| = {error:.1e} record intervals"
    )


if __name__ == "__main__":
    main()
