"""Speed of the paper's explicit Euler against the fast IMEX schemes, side by side.

For each N_c, every scheme advances the same state for a fixed number of steps in this
process; the script prints wall seconds per step and per simulated time unit, and the ratio
to ``paper`` (dt = 1e-5). Run: ``make bench`` or ``python benchmarks/bench_schemes.py``.

``--scheme sbdf2:4e-3,sbdf3:1e-2 --bc periodic,open`` times just those schemes (``name:dt``,
the ratio then to the first) on rings and chains, with the cost per flagellum-step beside.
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


def parse_cases(text: str) -> tuple[tuple[str, float], ...]:
    """``"sbdf2:4e-3,sbdf3:1e-2"`` as ``(("sbdf2", 4e-3), ("sbdf3", 1e-2))``; a name
    without ``:dt`` takes the scheme's default step."""
    cases = []
    for item in text.split(","):
        name, _, dt = item.partition(":")
        cases.append((name, float(dt) if dt else get_scheme(name).default_dt))
    return tuple(cases)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n-flagella", default="10,30,100")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--scheme", default=None,
                        help="schemes to time, name:dt,... (default: paper and the IMEX ones)")
    parser.add_argument("--bc", default="periodic")
    args = parser.parse_args()
    cases = CASES if args.scheme is None else parse_cases(args.scheme)
    print(
        f"machine: {platform.processor() or platform.machine()}, {platform.system()}, "
        f"python {platform.python_version()}, numpy {np.__version__}"
    )
    first = f"{cases[0][0]} dt = {cases[0][1]:g}"
    print(f"| N_c | bc | scheme | dt | us/step | us per flagellum-step | s per time unit "
          f"| speed-up vs {first} |")
    print("|---:|---|---|---:|---:|---:|---:|---:|")
    for bc in args.bc.split(","):
        for n in (int(x) for x in args.n_flagella.split(",")):
            params = ModelParams(n_flagella=n, bc=bc)
            per_unit = {}
            for scheme, dt in cases:
                sec = seconds_per_step(params, scheme, dt, args.steps)
                per_unit[(scheme, dt)] = sec / dt
                ratio = per_unit[cases[0]] / per_unit[(scheme, dt)]
                print(f"| {n} | {bc} | {scheme} | {dt:g} | {sec * 1e6:.1f} | "
                      f"{sec * 1e6 / n:.3f} | {sec / dt:.4g} | {ratio:.3g} |", flush=True)


if __name__ == "__main__":
    main()
