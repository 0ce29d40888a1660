"""Cost of a periodic carpet per flagellum-step against a ring of as many flagella (issue 15).

Both arrays step with sbdf2 at dt = 2e-3 from Eq. 4 (seed 0) on the paper's grid (L = 12,
dx = 0.15), single-threaded BLAS; both run in physical space after the first step (the ring:
:class:`metachron.schemes.embedding.PhysicalSBDF2`; the carpet:
:class:`metachron.schemes.torus.PhysicalTorusSBDF2`, and for comparison its modal path). The
two are timed alternately, ``--repeats`` times each, and the fastest of each is reported (the
machine is shared), as nanoseconds per flagellum-step and their ratio.

``--big ROWS`` also runs a ``ROWS x ROWS`` periodic carpet to ``--t-end`` with the default
recording interval and reports its wall time and peak memory (resident set size).

Usage: ``python benchmarks/bench_carpet.py [--side 32] [--steps 300] [--repeats 5]
[--big 128 --t-end 100]``
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np

from metachron.model import ArrayModel
from metachron.params import ModelParams
from metachron.schemes import get_scheme
from metachron.schemes.base import Stepper
from metachron.seeding import initial_phases
from metachron.simulate import simulate, single_threaded_blas

DT = 2e-3


def stepper(params: ModelParams, *, embed: bool = True) -> Stepper:
    """An sbdf2 stepper from Eq. 4, past its start-up step and the kernel's compilation."""
    model = ArrayModel(params)
    h0 = model.initial_condition(initial_phases(params.seed, params.n_flagella))
    st = get_scheme("sbdf2")(model, DT, h0, embed=embed)  # type: ignore[call-arg]
    st.advance(3)
    return st


def ns_per_flagellum_step(st: Stepper, steps: int) -> float:
    """Wall time of ``steps`` steps per flagellum-step (ns)."""
    start = time.perf_counter()
    st.advance(steps)
    return (time.perf_counter() - start) / steps / st.model.params.n_flagella * 1e9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--side", type=int, default=32)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--eps", type=float, default=0.2)
    parser.add_argument("--big", type=int, default=0, help="side of the large carpet run")
    parser.add_argument("--t-end", type=float, default=100.0)
    args = parser.parse_args()
    side = args.side
    ring = ModelParams(n_flagella=side * side, eps=args.eps)
    carpets = {kind: ModelParams.carpet(kind, (side, side), eps=eps)
               for kind, eps in (("square", args.eps), ("hex", 0.1))}
    with single_threaded_blas():
        steppers = {"ring": stepper(ring)}
        for kind, params in carpets.items():
            steppers[kind] = stepper(params)
        steppers["square modal"] = stepper(carpets["square"], embed=False)
        times: dict[str, list[float]] = {name: [] for name in steppers}
        for _ in range(args.repeats):
            for name, st in steppers.items():
                times[name].append(ns_per_flagellum_step(st, args.steps))
    best = {name: min(values) for name, values in times.items()}
    print(f"sbdf2 dt = {DT}, {args.steps} steps x {args.repeats} repeats (fastest), "
          f"N = {side * side} flagella, eps = {args.eps} (hex: 0.1)")
    print("| array | ns per flagellum-step | / ring |")
    print("|---|---:|---:|")
    for name, value in best.items():
        label = "ring" if name == "ring" else f"{name} {side}x{side} periodic"
        print(f"| {label} | {value:.0f} | {value / best['ring']:.2f} |")
    if args.big:
        params = ModelParams.carpet("square", (args.big, args.big), eps=args.eps)
        start = time.perf_counter()
        result = simulate(params, args.t_end)
        wall = time.perf_counter() - start
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        h = result.h
        print(f"\n{args.big}x{args.big} periodic square carpet, eps = {args.eps}, to t = "
              f"{args.t_end}: {result.steps} steps in {wall:.0f} s "
              f"({wall / result.steps / params.n_flagella * 1e9:.0f} ns per flagellum-step), "
              f"peak RSS {peak:.0f} MiB, {len(result.times)} frames of "
              f"{h[0].nbytes / 2**20:.1f} MiB, max|h| = {np.abs(h[-1]).max():.3g}")


if __name__ == "__main__":
    main()
