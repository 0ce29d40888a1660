"""Do the fast scheme and the paper's scheme select the same states? Sample by sample.

Runs ensemble samples with the paper's explicit Euler (dt = 1e-5) and with sbdf2 (dt = 4e-3),
from the same seeds (the seeds of ``metachron reproduce``'s ensemble, master seed 0), and
compares state, winding number, tau_s and omega for every sample. Expensive: the paper
scheme needs about 2e6 steps per sample.

    python benchmarks/bench_paper_agreement.py OUT_DIR [--samples 8] [--n-flagella 10,30]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from metachron.ensemble import EnsembleSpec, run_ensemble
from metachron.ensemble.spec import parse_bc_list, parse_int_list


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("out", type=Path)
    parser.add_argument("--samples", type=int, default=8)
    parser.add_argument("--n-flagella", default="10")
    parser.add_argument("--bc", default="periodic")
    parser.add_argument("--t-max", type=float, default=60.0)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    ns = parse_int_list("--n-flagella", args.n_flagella)
    bcs = parse_bc_list(args.bc)
    frames = {}
    for scheme, dt in (("sbdf2", 4e-3), ("paper", 1e-5)):
        spec = EnsembleSpec(
            n_flagella=ns,
            bcs=bcs,
            samples=args.samples,
            master_seed=0,
            t_max=args.t_max,
            scheme=scheme,
            dt=dt,
        )
        result = run_ensemble(spec, args.out / scheme, workers=args.workers, progress=False)
        frames[scheme] = result.summary.set_index(["n_flagella", "bc", "sample"]).sort_index()
        print(f"{scheme}: {result.wall_seconds:.0f} s wall")
    fast, paper = frames["sbdf2"], frames["paper"]
    print(
        "| N_c | bc | sample | state (sbdf2 / paper) | n | tau_s sbdf2 | tau_s paper | "
        "omega sbdf2 | omega paper |"
    )
    print("|---:|---|---:|---|---|---:|---:|---:|---:|")
    same = 0
    for key in fast.index:
        f, p = fast.loc[key], paper.loc[key]
        same += int(f["state"] == p["state"] and f["winding_number"] == p["winding_number"])
        print(
            f"| {key[0]} | {key[1]} | {key[2]} | {f['state']} / {p['state']} | "
            f"{f['winding_number']} / {p['winding_number']} | {f['tau_s']:.5f} | "
            f"{p['tau_s']:.5f} | {f['omega']:.4f} | {p['omega']:.4f} |"
        )
    d_tau = np.abs(fast["tau_s"] - paper["tau_s"]).max()
    d_om = np.abs(fast["omega"] / paper["omega"] - 1).max()
    print(
        f"\nsame state and winding number: {same} of {len(fast)}; "
        f"max |delta tau_s| = {d_tau:.2e}; max relative delta omega = {d_om:.2e}"
    )


if __name__ == "__main__":
    main()
