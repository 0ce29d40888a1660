"""Speed of the paper's explicit Euler against the fast IMEX schemes, side by side.

For each N_c, every scheme advances the same state for a fixed number of steps in this
process; the script prints wall seconds per step and per simulated time unit, and the ratio
to ``paper`` (dt = 1e-5). Run: ``make bench`` or ``python benchmarks/bench_schemes.py``.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from metachron.model import ArrayModel
from metachron.params import ModelParams
from metachron.schemes import get_scheme
from metachron.schemes.base import Stepper
from metachron.simulate import single_threaded_blas

CASES = (("paper", 1e-5), ("sbdf2", 2e-3), ("sbdf2", 4e-3), ("sbdf3", 2e-3))


def time_advance(stepper: Stepper, steps: int) -> float:
    """Best of seven timings of ``stepper.advance(steps)``, in seconds per step (after
    warm-up steps that compile the kernels)."""
    stepper.advance(3)
    best = np.inf
    with single_threaded_blas():
        for _ in range(7):  # the best of many: this VM's timings jitter by 20-30 %
            t0 = time.perf_counter()
            stepper.advance(steps)
            best = min(best, (time.perf_counter() - t0) / steps)
    return float(best)


def seconds_per_step(params: ModelParams, scheme: str, dt: float, steps: int) -> float:
    """Seconds per step of ``scheme`` from the Eq.-4 initial state."""
    model = ArrayModel(params)
    return time_advance(get_scheme(scheme)(model, dt, model.initial_condition()), steps)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n-flagella", default="10,30,100")
    parser.add_argument("--steps", type=int, default=2000)
    args = parser.parse_args()
    print(
        f"machine: {platform.processor() or platform.machine()}, {platform.system()}, "
        f"python {platform.python_version()}, numpy {np.__version__}"
    )
    print("| N_c | scheme | dt | us/step | s per time unit | speed-up vs paper |")
    print("|---:|---|---:|---:|---:|---:|")
    for n in (int(x) for x in args.n_flagella.split(",")):
        params = ModelParams(n_flagella=n, bc="periodic")
        per_unit = {}
        for scheme, dt in CASES:
            sec = seconds_per_step(params, scheme, dt, args.steps)
            per_unit[(scheme, dt)] = sec / dt
            ratio = per_unit[("paper", 1e-5)] / per_unit[(scheme, dt)]
            print(f"| {n} | {scheme} | {dt:g} | {sec * 1e6:.1f} | {sec / dt:.4g} | {ratio:.0f} |")


if __name__ == "__main__":
    main()
