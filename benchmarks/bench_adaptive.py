"""Step-size control (``sbdf2-adaptive``) against fixed-step sbdf2 on a subset of the ensemble.

    python benchmarks/bench_adaptive.py [--n-flagella 10,30] [--samples 2] [--t-end 40]

For each array (rings and chains) and the first ``--samples`` seeds of the reproduction's
ensemble (docs/reproduction/summary.csv), one run with the default fixed-step sbdf2
(dt = 2e-3), one with ``sbdf2-adaptive`` at each ``--rtol``, and a reference (sbdf2,
dt = 2.5e-4, whose own error is 64 times below the default's); ``omega`` and ``tau_s`` of
each run (:func:`metachron.observables.analyze`), their deviations from the reference, and
the (sub-)steps taken.
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

from metachron.observables import analyze
from metachron.observers import Observer, RunContext
from metachron.params import ModelParams
from metachron.schemes.adaptive import AdaptiveSBDF2
from metachron.simulate import simulate

SUMMARY = Path(__file__).resolve().parents[1] / "docs" / "reproduction" / "summary.csv"
REFERENCE_DT = 2.5e-4


class SubstepCounter(Observer):
    """Reads the adaptive stepper's sub-step counts at the end of the run."""

    def __init__(self) -> None:
        self.substeps = self.rejected = 0

    def finish(self, run: RunContext) -> None:
        stepper = run.stepper
        if isinstance(stepper, AdaptiveSBDF2):
            self.substeps, self.rejected = stepper.substeps, stepper.rejected


def seeds(n_flagella: int, bc: str, count: int) -> list[int]:
    """The first ``count`` seeds of the reproduction's samples of this array."""
    with SUMMARY.open() as f:
        rows = [r for r in csv.DictReader(f)
                if int(r["n_flagella"]) == n_flagella and r["bc"] == bc]
    return [int(r["seed"]) for r in sorted(rows, key=lambda r: int(r["sample"]))[:count]]


def run(params: ModelParams, t_end: float, scheme: str, dt: float,
        rtol: float | None = None) -> tuple[float, float, int, int, float]:
    """``omega, tau_s``, steps, rejected steps and wall seconds of one run."""
    counter = SubstepCounter()
    saved = AdaptiveSBDF2.default_rtol
    if rtol is not None:
        AdaptiveSBDF2.default_rtol = rtol
    try:
        wall = time.perf_counter()
        result = simulate(params, t_end, scheme=scheme, dt=dt, record_every=0.05,
                          observers=[counter])
        wall = time.perf_counter() - wall
    finally:
        AdaptiveSBDF2.default_rtol = saved
    analysis = analyze(result.to_dataset())
    steps = counter.substeps if scheme == "sbdf2-adaptive" else result.steps
    return analysis.omega, analysis.tau_s, steps, counter.rejected, wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n-flagella", default="10,30")
    parser.add_argument("--bc", default="periodic,open")
    parser.add_argument("--samples", type=int, default=2)
    parser.add_argument("--t-end", type=float, default=40.0)
    parser.add_argument("--rtol", default="1e-5,1e-6")
    args = parser.parse_args()
    rtols = [float(v) for v in args.rtol.split(",")]
    print(f"t_end = {args.t_end}, record every 0.05; reference sbdf2 dt = {REFERENCE_DT}")
    print("| N_c | bc | seed | run | steps (rejected) | wall s | omega - ref | tau_s - ref |")
    print("|---:|---|---:|---|---:|---:|---:|---:|")
    for bc in args.bc.split(","):
        for n in (int(v) for v in args.n_flagella.split(",")):
            for seed in seeds(n, bc, args.samples):
                params = ModelParams(n_flagella=n, bc=bc, seed=seed)
                ref = run(params, args.t_end, "sbdf2", REFERENCE_DT)
                cases = [("sbdf2 dt=2e-3", "sbdf2", 2e-3, None)]
                cases += [(f"adaptive rtol={r:g}", "sbdf2-adaptive", 0.05, r) for r in rtols]
                print(f"| {n} | {bc} | {seed} | reference | {ref[2]} | {ref[4]:.1f} | "
                      f"omega = {ref[0]:.8f} | tau_s = {ref[1]:.3e} |", flush=True)
                for label, scheme, dt, rtol in cases:
                    omega, tau_s, steps, rejected, wall = run(params, args.t_end, scheme, dt,
                                                              rtol)
                    print(f"| {n} | {bc} | {seed} | {label} | {steps} ({rejected}) | "
                          f"{wall:.1f} | {omega - ref[0]:.2e} | {tau_s - ref[1]:.2e} |",
                          flush=True)


if __name__ == "__main__":
    main()
