"""A parameter sweep over the coupling strength eps, checked against Eq. (8).

    python examples/eps_sweep.py [OUT_DIR]

First the isolated flagellum (N_c = 1, open) gives the intrinsic frequency omega_0. Then for
eps = 0.2, 0.3, 0.35, 0.4 a ring of N_c = 10 flagella is simulated from the same random phases
(seed 2) to t = 160, and the beat frequency, the state, tau_s and the winding number are
measured. In the in-phase state Eq. (8), (1 - 2 eps) dh/dt = N(h), predicts
omega = omega_0 / (1 - 2 eps) exactly; a metachronal wave beats more slowly (Sec. III A).
Writes OUT_DIR/eps_sweep.nc (an xarray Dataset on the dimension eps) and OUT_DIR/eps_sweep.png.
Takes about 5 s.
"""

from __future__ import annotations

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from _common import output_dir
from metachron.io import write_dataset
from metachron.observables import analyze, beat_frequency
from metachron.params import ModelParams
from metachron.simulate import simulate

EPS = (0.2, 0.3, 0.35, 0.4)
T_END = 160.0


def main() -> None:
    out = output_dir("eps-sweep")
    isolated = simulate(ModelParams(n_flagella=1, bc="open"), t_end=80.0, dt=4e-3)
    half = len(isolated.times) // 2  # the saturated second half of the run
    omega_0 = beat_frequency(isolated.h[half:], isolated.record_every)
    print(f"isolated flagellum: omega_0 = {omega_0:.4f}")

    base = ModelParams(n_flagella=10, bc="periodic", seed=2)
    results = []
    for eps in EPS:
        run = simulate(base.replace(eps=eps), t_end=T_END, dt=4e-3, record_every=0.04)
        a = analyze(run.to_dataset())
        results.append(a)
        print(f"eps = {eps:.2f}: omega = {a.omega:.4f} (Eq. 8: {omega_0 / (1 - 2 * eps):.4f}), "
              f"state = {a.state}, n = {a.winding_number}, tau_s = {a.tau_s:+.4f}, "
              f"converged at t = {a.t_converged}")

    eps_values = np.array(EPS)
    sweep = xr.Dataset(
        {
            "omega": ("eps", [a.omega for a in results], {"long_name": "beat frequency"}),
            "omega_eq8": ("eps", omega_0 / (1.0 - 2.0 * eps_values),
                          {"long_name": "omega_0 / (1 - 2 eps), Eq. (8)"}),
            "tau_s": ("eps", [a.tau_s for a in results], {"long_name": "tau_s, Eq. (6)"}),
            "winding_number": ("eps", [a.winding_number for a in results]),
            "state": ("eps", [a.state for a in results]),
            "converged": ("eps", [a.converged for a in results]),
        },
        coords={"eps": ("eps", eps_values, {"long_name": "coupling strength"})},
        attrs={"n_flagella": base.n_flagella, "bc": base.bc, "seed": base.seed,
               "t_end": T_END, "omega_0": omega_0},
    )
    write_dataset(sweep, out / "eps_sweep.nc")

    fig = Figure(figsize=(4.5, 3.2), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(eps_values, sweep["omega_eq8"], "-", label=r"$\omega_0/(1-2\varepsilon)$, Eq. (8)")
    for state, marker in (("in-phase", "o"), ("metachronal", "s"), ("unsynchronized", "x")):
        chosen = sweep.where(sweep["state"] == state, drop=True)
        if chosen.sizes["eps"]:
            ax.plot(chosen["eps"], chosen["omega"], marker, linestyle="none", label=state)
    ax.set_xlabel(r"$\varepsilon$")
    ax.set_ylabel(r"$\omega$")
    ax.legend()
    fig.savefig(out / "eps_sweep.png", dpi=100)


if __name__ == "__main__":
    main()
