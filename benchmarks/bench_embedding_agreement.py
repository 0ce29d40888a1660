"""Do large arrays select the same states on the ring-embedded path as on their own modes?

Runs ensemble samples (the seeds of an ensemble with master seed 0) twice with sbdf2: on the
default path, which for large arrays steps in physical space and solves each step inside a
periodic ring (:mod:`metachron.schemes.embedding`), and with that path switched off, so that
every step runs in the array's own modes (sine modes for a chain, Hartley modes for a ring).
The two paths agree to roundoff step by step; this checks that whole runs to convergence end
in the same state, winding number or chevron index, tau_s and omega. The two paths run side
by side in two processes (one per core), each sample in turn; finished sample files are kept
in OUT_DIR and reused.

    python benchmarks/bench_embedding_agreement.py OUT_DIR [--n-flagella 128,200]
        [--bc open] [--samples 10]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

from bench_paper_agreement import print_comparison, run_subset  # benchmarks/ is on sys.path
from metachron.ensemble import EnsembleSpec
from metachron.ensemble.parsing import parse_bc_list, parse_int_list
from metachron.ensemble.spec import SampleSpec
from metachron.schemes import embedding

PATHS = ("ring", "own")


def sample_specs(ns: tuple[int, ...], bcs: tuple[str, ...], samples: int) -> list[SampleSpec]:
    spec = EnsembleSpec(n_flagella=ns, bcs=bcs, samples=samples, master_seed=0)
    return list(spec.sample_specs())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("out", type=Path)
    parser.add_argument("--n-flagella", default="128,200")
    parser.add_argument("--bc", default="open")
    parser.add_argument("--samples", type=int, default=10)
    parser.add_argument("--only", choices=PATHS, help=argparse.SUPPRESS)
    args = parser.parse_args()
    ns = parse_int_list("--n-flagella", args.n_flagella)
    bcs = parse_bc_list(args.bc)
    specs = sample_specs(ns, bcs, args.samples)
    if args.only is not None:  # one path, in this process (workers = 1)
        if args.only == "own":
            embedding.MIN_CHAIN = embedding.MIN_RING = embedding.MIN_RING_CORRECTED = 10**9
        start = time.perf_counter()
        frame = run_subset(specs, args.out / args.only, workers=1)
        print(f"{args.only}: {time.perf_counter() - start:.0f} s wall, "
              f"{frame['wall_seconds'].sum():.0f} s summed over samples", flush=True)
        return
    procs = [subprocess.Popen([sys.executable, __file__, str(args.out), "--n-flagella",
                               args.n_flagella, "--bc", args.bc, "--samples", str(args.samples),
                               "--only", p])
             for p in PATHS]
    if any(p.wait() != 0 for p in procs):
        raise SystemExit("a path failed")
    ring, own = (run_subset(specs, args.out / p, workers=1) for p in PATHS)
    print_comparison(ring, own, PATHS, walls=True)


if __name__ == "__main__":
    main()
