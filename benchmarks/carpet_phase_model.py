"""Basin statistics of the carpet phase model on periodic carpets from random phases.

For each shape, ``--samples`` initial conditions with independent uniform phases (seed of
sample ``k``: ``derive_seed(seed, rows * cols, "periodic", rows, cols, k)``) are integrated
with the sinusoidal ``Gamma = -sin(psi + alpha)``, ``alpha = -0.3 pi`` (Sec. IV B), until the
phases lock or ``--t-max``; the final frame is classified (in-phase, plane wave ``[m, n]``,
defects, unsynchronized) and compared with the linearly stable set of
:func:`metachron.phase.carpet.carpet_stability`. Prints a Markdown report.

    python benchmarks/carpet_phase_model.py --shapes 8x8,16x16 --samples 50
    python benchmarks/carpet_phase_model.py --kind hex --eps 0.15 --shapes 8x8,16x16

(In the phase model ``eps`` only sets the time scale; 0.15 keeps a hexagonal carpet below the
full model's limit 1/6.)
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import math
import time

import numpy as np

from metachron.lattice import Lattice, parse_shape
from metachron.observables.carpet import classify_carpet
from metachron.phase.carpet import carpet_stability, integrate_carpet, random_carpet_phases
from metachron.phase.coupling_function import CouplingFunction
from metachron.seeding import derive_seed


@dataclasses.dataclass
class Basin:
    """Tally of one shape's samples."""

    states: collections.Counter[str]
    waves: collections.Counter[tuple[int, int]]
    defects: list[int]
    wall: float
    t_conv: np.ndarray
    stable: list[list[int]]


def basin(lat: Lattice, gamma: CouplingFunction, samples: int, seed: int, eps: float,
          omega: float, t_max: float) -> Basin:
    """Integrate ``samples`` random initial conditions on ``lat``; tally the final states."""
    seeds = [derive_seed(seed, lat.n_sites, "periodic", lat.rows, lat.cols, k)
             for k in range(samples)]
    theta0 = random_carpet_phases(lat, seeds)
    start = time.perf_counter()
    run, _ = integrate_carpet(theta0, lat, gamma, eps=eps, omega=omega, t_max=t_max)
    wall = time.perf_counter() - start
    res = Basin(collections.Counter(), collections.Counter(), [], wall,
                run.t[run.converged], carpet_stability(lat, gamma, eps, omega).stable_wave_vectors)
    for k in range(samples):
        cls = classify_carpet(run.phi[k], lat, converged=bool(run.converged[k]))
        res.states[cls.state] += 1
        if cls.wave_vector is not None:
            res.waves[cls.wave_vector] += 1
        res.defects.append(cls.n_defects)
    return res


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kind", default="square", choices=("square", "hex"))
    parser.add_argument("--shapes", default="8x8,16x16")
    parser.add_argument("--samples", type=int, default=50)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--eps", type=float, default=0.2)
    parser.add_argument("--omega", type=float, default=1.1)
    parser.add_argument("--alpha", type=float, default=-0.3, help="alpha / pi")
    parser.add_argument("--t-max", type=float, default=20000.0)
    args = parser.parse_args()
    gamma = CouplingFunction.sinusoidal(1.0, args.alpha * math.pi)
    print(f"{args.kind} lattices, Gamma = {gamma.name}, eps = {args.eps}, omega = {args.omega}, "
          f"t_max = {args.t_max:g}, {args.samples} samples per shape, seed {args.seed}\n")
    print("| shape | in-phase | plane-wave | defects | unsynchronized | converged | "
          "median t_conv | wall (s) | linearly stable [m, n] |")
    print("|---|---|---|---|---|---|---|---|---|")
    details = []
    for text in args.shapes.split(","):
        lat = Lattice(args.kind, parse_shape(text))
        res = basin(lat, gamma, args.samples, args.seed, args.eps, args.omega, args.t_max)
        s = res.states
        median = f"{float(np.median(res.t_conv)):.0f}" if res.t_conv.size else "-"
        print(f"| {text} | {s['in-phase']} | {s['plane-wave']} | {s['defects']} | "
              f"{s['unsynchronized']} | {res.t_conv.size} | {median} | {res.wall:.1f} | "
              f"{len(res.stable)} |")
        details.append((text, res))
    for text, res in details:
        ranked = sorted(res.waves.items(), key=lambda kv: -kv[1])
        listing = ", ".join(f"[{m}, {n}]: {c}" for (m, n), c in ranked)
        inside = sum(c for (m, n), c in ranked if [m, n] in res.stable)
        print(f"\n{text}: wave vectors {listing or 'none'} ({inside} of "
              f"{sum(res.waves.values())} in the linearly stable set); "
              f"defect counts of the rest {sorted(d for d in res.defects if d)}")

if __name__ == "__main__":
    main()
