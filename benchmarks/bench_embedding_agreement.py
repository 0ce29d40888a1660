"""Do long open chains select the same states on the ring-embedded path as on their sine modes?

Runs ensemble samples of open chains (the seeds of an ensemble with master seed 0) twice with
sbdf2: on the default path, which from N_c = 128 solves each step inside a periodic ring
(:mod:`metachron.schemes.embedding`), and with that path switched off, so that every step runs
in the chain's own sine modes. The two paths agree to roundoff step by step; this checks that
whole runs to convergence end in the same state, chevron index, tau_s and omega. The two
paths run side by side in two processes (one per core), each sample in turn; finished sample
files are kept in OUT_DIR and reused.

    python benchmarks/bench_embedding_agreement.py OUT_DIR [--n-flagella 128,200]
        [--samples 10]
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
from metachron.ensemble.spec import SampleSpec, parse_int_list
from metachron.schemes import embedding

PATHS = ("ring", "sine")


def sample_specs(ns: tuple[int, ...], samples: int) -> list[SampleSpec]:
    spec = EnsembleSpec(n_flagella=ns, bcs=("open",), samples=samples, master_seed=0)
    return list(spec.sample_specs())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("out", type=Path)
    parser.add_argument("--n-flagella", default="128,200")
    parser.add_argument("--samples", type=int, default=10)
    parser.add_argument("--only", choices=PATHS, help=argparse.SUPPRESS)
    args = parser.parse_args()
    ns = parse_int_list("--n-flagella", args.n_flagella)
    specs = sample_specs(ns, args.samples)
    if args.only is not None:  # one path, in this process (workers = 1)
        if args.only == "sine":
            embedding.MIN_CHAIN = 10**9
        start = time.perf_counter()
        frame = run_subset(specs, args.out / args.only, workers=1)
        print(f"{args.only}: {time.perf_counter() - start:.0f} s wall, "
              f"{frame['wall_seconds'].sum():.0f} s summed over samples", flush=True)
        return
    procs = [subprocess.Popen([sys.executable, __file__, str(args.out), "--n-flagella",
                               args.n_flagella, "--samples", str(args.samples), "--only", p])
             for p in PATHS]
    if any(p.wait() != 0 for p in procs):
        raise SystemExit("a path failed")
    ring, sine = (run_subset(specs, args.out / p, workers=1) for p in PATHS)
    print("| N_c | sample | state (ring / sine) | chevron | tau_s ring | tau_s sine | "
          "omega ring | omega sine | wall ring / sine (s) |")
    print("|---:|---:|---|---|---:|---:|---:|---:|---:|")
    same = 0
    for key in ring.index:
        r, s = ring.loc[key], sine.loc[key]
        same += int(r["state"] == s["state"] and _same(r["chevron_index"], s["chevron_index"]))
        print(f"| {key[0]} | {key[2]} | {r['state']} / {s['state']} | "
              f"{r['chevron_index']} / {s['chevron_index']} | {r['tau_s']:.6f} | "
              f"{s['tau_s']:.6f} | {r['omega']:.5f} | {s['omega']:.5f} | "
              f"{r['wall_seconds']:.1f} / {s['wall_seconds']:.1f} |")
    d_tau = np.abs(ring["tau_s"] - sine["tau_s"]).max()
    d_om = np.abs(ring["omega"] / sine["omega"] - 1).max()
    print(f"\nsame state and chevron index: {same} of {len(ring)}; max |delta tau_s| = "
          f"{d_tau:.2e}; max relative delta omega = {d_om:.2e}; summed wall ring "
          f"{ring['wall_seconds'].sum():.0f} s, sine {sine['wall_seconds'].sum():.0f} s")


if __name__ == "__main__":
    main()
