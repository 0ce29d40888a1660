"""A single run: simulate a ring of flagella, analyse it, plot it, save it.

    python examples/single_run.py [OUT_DIR]

Simulates Eq. (1) for N_c = 10 flagella on a periodic ring (the paper's c = 1.5, eps = 0.4,
dx = 0.15; L = 12) from random phases (Eq. 4) to t = 30 with the default sbdf2 scheme,
measures the beat frequency, the time delays tau_j(t) of Eq. (5), tau_s (Eq. 6) and the state,
and writes OUT_DIR/run.nc (run-file format), OUT_DIR/delays.nc and OUT_DIR/array.png.
Takes a few seconds.
"""

from __future__ import annotations

from _common import output_dir
from metachron.io import write_dataset, write_run
from metachron.observables import analyze
from metachron.params import ModelParams
from metachron.plotting.array import array_figure
from metachron.simulate import simulate


def main() -> None:
    out = output_dir("single-run")
    params = ModelParams(n_flagella=10, bc="periodic", seed=1)
    result = simulate(params, t_end=30.0, dt=4e-3)  # scheme="sbdf2" by default
    ds = result.to_dataset()  # xarray.Dataset: h(time, flagellum, xi), parameters as attrs
    print(ds)

    analysis = analyze(ds)
    print(
        f"omega = {analysis.omega:.4f}, state = {analysis.state}, "
        f"tau_s = {analysis.tau_s:.2e}, converged = {analysis.converged} "
        f"(from t = {analysis.t_converged})"
    )
    write_run(ds, out / "run.nc")  # read back with metachron.io.read_run or xarray
    write_dataset(analysis.delays.to_dataset(), out / "delays.nc")  # tau_j(t): (time, pair)

    fig = array_figure(ds, snapshot=20.0, delays=analysis.delays)
    fig.savefig(out / "array.png", dpi=100)


if __name__ == "__main__":
    main()
