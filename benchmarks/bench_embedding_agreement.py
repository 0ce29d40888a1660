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

import numpy as np

from bench_paper_agreement import _same, run_subset  # benchmarks/ is on sys.path
from metachron.ensemble import EnsembleSpec
from metachron.ensemble.spec import SampleSpec, parse_bc_list, parse_int_list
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
    print("| N_c | bc | sample | state (ring / own) | n or chevron | tau_s ring | tau_s own | "
          "omega ring | omega own | wall ring / own (s) |")
    print("|---:|---|---:|---|---|---:|---:|---:|---:|---:|")
    same = 0
    for key in ring.index:
        r, s = ring.loc[key], own.loc[key]
        same += int(r["state"] == s["state"] and _same(r["chevron_index"], s["chevron_index"])
                    and _same(r["winding_number"], s["winding_number"]))
        label = "winding_number" if key[1] == "periodic" else "chevron_index"
        print(f"| {key[0]} | {key[1]} | {key[2]} | {r['state']} / {s['state']} | "
              f"{r[label]} / {s[label]} | {r['tau_s']:.6f} | "
              f"{s['tau_s']:.6f} | {r['omega']:.5f} | {s['omega']:.5f} | "
              f"{r['wall_seconds']:.1f} / {s['wall_seconds']:.1f} |")
    d_tau = np.abs(ring["tau_s"] - own["tau_s"]).max()
    d_om = np.abs(ring["omega"] / own["omega"] - 1).max()
    print(f"\nsame state, winding number and chevron index: {same} of {len(ring)}; max "
          f"|delta tau_s| = {d_tau:.2e}; max relative delta omega = {d_om:.2e}; summed wall "
          f"ring {ring['wall_seconds'].sum():.0f} s, own {own['wall_seconds'].sum():.0f} s")


if __name__ == "__main__":
    main()
