"""The phase model Eq. 24: stability of twisted states and their selection.

    python examples/phase_model.py [OUT_DIR] [GAMMA.nc]

With the paper's sinusoidal coupling Gamma = -A sin(psi + alpha), A = 1, alpha = -0.3 pi
(Eq. 26) - or with a coupling function written by examples/phase_reduction.py or
`metachron phase-reduce --out` - this script

1. lists the linearly stable twisted states of rings of N_c = 10 and 30 (Eq.
   32: exactly -N_c/4 < n < N_c/4 for the sinusoid),
2. runs 40 random initial conditions of each ring and counts the selected winding numbers
   (the phase-model counterpart of Fig. 3), with the share of metachronal waves and its 95 %
   Wilson interval,
3. evaluates the continuum coefficients V, D, S (Eq. 39) and the wave velocity
   (Eq. 50) of the n = 1 wave of the 30-ring,

and writes OUT_DIR/phase_model.nc and OUT_DIR/winding.png. Takes about 10 s.
"""

from __future__ import annotations

import math
import sys
from collections import Counter

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from _common import output_dir
from metachron.phase.continuum import continuum_coefficients, wave_velocity
from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.phase_model import run_phase_model_ensemble
from metachron.phase.stability import twisted_state_stability
from metachron.phase.twisted import winding_statistics

EPS, OMEGA, SAMPLES = 0.4, 1.1, 40


def main() -> None:
    out = output_dir("phase-model")
    if len(sys.argv) > 2:
        gamma = CouplingFunction.load(sys.argv[2])
    else:
        gamma = CouplingFunction.sinusoidal(A=1.0, alpha=-0.3 * math.pi)

    ensembles = {}
    for n in (10, 30):
        res = twisted_state_stability(gamma, n, EPS, OMEGA)
        print(f"N_c = {n}: stable winding numbers {res.stable}")
        ensembles[n] = run_phase_model_ensemble(n, SAMPLES, gamma, bc="periodic", eps=EPS,
                                                omega=OMEGA, seed=1, t_max=5000.0)
        counts = Counter(ensembles[n]["winding"].values.tolist())
        print(f"  selected from {SAMPLES} random starts: {dict(sorted(counts.items()))}")

    stats = winding_statistics(ensembles)  # xarray.Dataset on the dim n_flagella
    for n in (10, 30):
        row = stats.sel(n_flagella=n)
        print(f"N_c = {n}: share of q != 0 = {float(row['share_nonzero']):.2f} "
              f"[{float(row['share_low']):.2f}, {float(row['share_high']):.2f}]")

    psi0 = 2.0 * math.pi / 30
    coeff = continuum_coefficients(gamma, psi0, EPS, OMEGA, d=1.0)
    v_m = float(wave_velocity(gamma, psi0, EPS, OMEGA, d=1.0))
    print(f"n = 1 wave of the 30-ring: V = {float(coeff.V):+.4f}, D = {float(coeff.D):+.4f} "
          f"(> 0: stable), S = {float(coeff.S):+.4f}, v_m = {v_m:+.3f} spacings per unit time")

    xr.merge([stats, ensembles[30]["winding"].rename({"sample": "sample_30"})]).to_netcdf(
        out / "phase_model.nc"
    )
    fig = Figure(figsize=(4.5, 3.2), layout="constrained")
    ax = fig.add_subplot()
    q = ensembles[30]["winding"].values
    edges = np.arange(q.min() - 0.5, q.max() + 1.5).tolist()
    ax.hist(q, bins=edges, rwidth=0.8)
    ax.set_xlabel("winding number n (N_c = 30)")
    ax.set_ylabel("samples")
    fig.savefig(out / "winding.png", dpi=100)


if __name__ == "__main__":
    main()
