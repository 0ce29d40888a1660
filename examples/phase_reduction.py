"""Phase reduction of the isolated flagellum (Sec. IV A, Appendix A).

    python examples/phase_reduction.py [OUT_DIR]

Computes the limit cycle h0(xi, theta) on the simulation's grid (L = 12, c = 1.5, dx = 0.15),
the Floquet zero mode U0 = dh0/dtheta, the adjoint zero mode U0* normalised by
Eq. 17, and the coupling function Gamma(psi) of Eq. 24 with its
sinusoidal part -A sin(psi + alpha) (Eq. 26). Checks the invariant Gamma(0) = 1 and
the pair's stability (only in-phase synchrony, Sec. IV B), and writes OUT_DIR/gamma.nc (readable
by `metachron stability --gamma`) and OUT_DIR/gamma.png. Takes about 10 s.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from _common import output_dir
from metachron.io import write_dataset
from metachron.phase.reduction import phase_reduce


def main() -> None:
    out = output_dir("phase-reduction")
    red = phase_reduce(n_theta=128)  # default parameters: the paper's grid with L = 12
    print(f"omega = {red.omega:.5f} (paper: 1.1), A = {red.A:.4f}, "
          f"alpha = {red.alpha:.4f} rad = {red.alpha / math.pi:.4f} pi (paper: about -0.3 pi)")
    print(f"Gamma(0) = {red.gamma0:.12f} (exactly 1 by Eq. 17); "
          f"first-harmonic share {red.first_harmonic_share:.6f}")
    print("leading Floquet multipliers |mu|:", np.round(np.abs(red.floquet_multipliers[:4]), 6))

    psi = np.linspace(-math.pi, math.pi, 9)
    rate = red.pair_rate(psi, eps=0.4)  # two flagella: d psi/dt = eps omega [G(psi) - G(-psi)]
    print("pair: d psi/dt at psi = -pi..pi:", np.round(rate, 4))

    ds = red.to_dataset()  # xarray.Dataset: h0, U0, U0_star (theta, xi), Gamma (psi), ...
    write_dataset(ds, out / "gamma.nc")

    fig = Figure(figsize=(4.5, 3.2), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(ds["psi"], ds["Gamma"], label=r"$\Gamma(\psi)$")
    ax.plot(ds["psi"], ds["Gamma_sin_fit"], "--", label=r"$-A\sin(\psi+\alpha)$")
    ax.set_xlabel(r"$\psi$")
    ax.legend()
    fig.savefig(out / "gamma.png", dpi=100)


if __name__ == "__main__":
    main()
