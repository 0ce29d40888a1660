"""Accuracy of the fast schemes against the paper's explicit Euler (dt = 1e-5).

Trajectories start from the same state and are compared at the same final time, in the
linear regime (Eq. 4 initial condition, amplitude 1e-8) and in the saturated beating regime
(a state taken from a converged run). Prints relative L2 errors and the observed orders.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from metachron.model import ArrayModel
from metachron.params import ModelParams
from metachron.schemes import get_scheme
from metachron.simulate import simulate, single_threaded_blas

FloatArray = np.ndarray


def integrate(params: ModelParams, h0: FloatArray, scheme: str, dt: float, t: float) -> FloatArray:
    """State at time ``t`` from ``h0``."""
    model = ArrayModel(params)
    stepper = get_scheme(scheme)(model, dt, h0)
    with single_threaded_blas():
        stepper.advance(round(t / dt))
    return stepper.h


def rel(a: FloatArray, b: FloatArray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def study(name: str, params: ModelParams, h0: FloatArray, t: float, dts: list[float]) -> None:
    """Errors of every scheme against a Richardson-extrapolated paper-scheme reference."""
    t0 = time.perf_counter()
    paper = integrate(params, h0, "paper", 1e-5, t)
    paper_half = integrate(params, h0, "paper", 5e-6, t)
    ref = 2.0 * paper_half - paper  # first-order Euler: the extrapolation is O(dt^2)
    print(
        f"\n### {name}: N_c = {params.n_flagella} {params.bc}, t = {t}, "
        f"max|h| = {np.abs(ref).max():.3g} (paper runs {time.perf_counter() - t0:.0f} s)"
    )
    print(f"paper (dt = 1e-5) against the extrapolated reference: {rel(paper, ref):.3e}")
    print("| scheme | dt | rel. L2 error vs reference | observed order | vs paper dt=1e-5 |")
    print("|---|---:|---:|---:|---:|")
    for scheme in ("sbdf2", "sbdf3", "imex-euler"):
        prev = None
        for dt in dts:
            h = integrate(params, h0, scheme, dt, t)
            err = rel(h, ref)
            order = "" if prev is None else f"{np.log2(prev / err):.2f}"
            print(f"| {scheme} | {dt:g} | {err:.3e} | {order} | {rel(h, paper):.3e} |")
            prev = err


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--t-linear", type=float, default=4.0)
    parser.add_argument("--t-saturated", type=float, default=2.0)
    args = parser.parse_args()
    dts = [8e-3, 4e-3, 2e-3, 1e-3, 5e-4]
    lin = ModelParams(n_flagella=10, bc="periodic", seed=1)
    study("linear regime", lin, ArrayModel(lin).initial_condition(), args.t_linear, dts)
    sat = ModelParams(n_flagella=10, bc="open", seed=2)
    warm = simulate(sat, 60.0, dt=1e-3, record_every=1.0)
    study("saturated beating", sat, warm.final_state, args.t_saturated, dts)


if __name__ == "__main__":
    main()
