"""Do the fast scheme and the paper's scheme select the same states? Sample by sample.

Runs ensemble samples with the paper's explicit Euler (dt = 1e-5) and with sbdf2 (dt = 4e-3),
from the same seeds (the seeds of ``metachron reproduce``'s ensemble, master seed 0), and
compares state, winding number, tau_s and omega for every sample. Expensive: the paper
scheme needs 2-4 x 10^6 steps per sample. Finished sample files are kept in OUT_DIR and
reused, so an interrupted run resumes.

    python benchmarks/bench_paper_agreement.py OUT_DIR [--samples 8 | --sample-indices 0,6,12]
        [--n-flagella 10,30] [--bc periodic,open] [--workers 2]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pandas as pd

from metachron.ensemble import EnsembleSpec, current_state
from metachron.ensemble.executors import execute
from metachron.ensemble.parsing import parse_bc_list, parse_int_list
from metachron.ensemble.samplefile import read_sample, write_sample
from metachron.ensemble.spec import SampleSpec
from metachron.ensemble.summary import summary_frame, summary_row
from metachron.errors import RunFileError

SCHEMES = (("sbdf2", 4e-3), ("paper", 1e-5))


def run_subset(specs: list[SampleSpec], out: Path, workers: int) -> pd.DataFrame:
    """Compute the samples not already in ``out`` and return the summary of all of them."""
    todo = []
    for s in specs:
        try:
            read_sample(s.path(out), s)
        except (RunFileError, FileNotFoundError, OSError):
            todo.append(s)
    for s, ds in execute(todo, workers=workers):
        write_sample(ds, s.path(out))
    rows = []
    for s in specs:
        ds = read_sample(s.path(out), s)
        rows.append(summary_row({**ds.attrs, **current_state(ds, s.analysis.tol_phase)}))
    return summary_frame(rows).set_index(["n_flagella", "bc", "sample"]).sort_index()


def _same(a: object, b: object) -> bool:
    """Equal, or both missing (NaN / NA: no winding number on a chain, no chevron on a ring)."""
    if pd.isna(a) or pd.isna(b):
        return bool(pd.isna(a) and pd.isna(b))
    return bool(a == b)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("out", type=Path)
    parser.add_argument("--samples", type=int, default=8)
    parser.add_argument("--sample-indices", default="",
                        help="comma-separated sample indices k (instead of 0..samples-1)")
    parser.add_argument("--n-flagella", default="10")
    parser.add_argument("--bc", default="periodic")
    parser.add_argument("--t-max", type=float, default=60.0)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    ns = parse_int_list("--n-flagella", args.n_flagella)
    bcs = parse_bc_list(args.bc)
    if args.sample_indices:
        indices = parse_int_list("--sample-indices", args.sample_indices)
    else:
        indices = tuple(range(args.samples))
    frames = {}
    for scheme, dt in SCHEMES:
        spec = EnsembleSpec(n_flagella=ns, bcs=bcs, samples=max(indices) + 1, master_seed=0,
                            t_max=args.t_max, scheme=scheme, dt=dt)
        specs = [s for s in spec.sample_specs() if s.sample in indices]
        start = time.perf_counter()
        frames[scheme] = run_subset(specs, args.out / scheme, args.workers)
        print(f"{scheme}: {time.perf_counter() - start:.0f} s wall this call, "
              f"{frames[scheme]['wall_seconds'].sum():.0f} s summed over samples")
    print_comparison(frames["sbdf2"], frames["paper"], ("sbdf2", "paper"))


def print_comparison(a: pd.DataFrame, b: pd.DataFrame, names: tuple[str, str],
                     walls: bool = False) -> None:
    """Table of two summaries of the same samples, sample by sample, and the agreement."""
    x, y = names
    print(f"| N_c | bc | sample | state ({x} / {y}) | n or chevron | tau_s {x} | tau_s {y} | "
          f"omega {x} | omega {y} |" + (f" wall {x} / {y} (s) |" if walls else ""))
    print("|---:|---|---:|---|---|---:|---:|---:|---:|" + ("---:|" if walls else ""))
    same = 0
    for key in a.index:
        r, s = a.loc[key], b.loc[key]
        same += int(r["state"] == s["state"] and _same(r["winding_number"], s["winding_number"])
                    and _same(r["chevron_index"], s["chevron_index"]))
        label = "winding_number" if key[1] == "periodic" else "chevron_index"
        print(f"| {key[0]} | {key[1]} | {key[2]} | {r['state']} / {s['state']} | "
              f"{r[label]} / {s[label]} | {r['tau_s']:.6f} | {s['tau_s']:.6f} | "
              f"{r['omega']:.5f} | {s['omega']:.5f} |"
              + (f" {r['wall_seconds']:.1f} / {s['wall_seconds']:.1f} |" if walls else ""))
    d_tau = np.abs(a["tau_s"] - b["tau_s"]).max()
    d_om = np.abs(a["omega"] / b["omega"] - 1).max()
    print(f"\nsame state, winding number and chevron index: {same} of {len(a)}; "
          f"max |delta tau_s| = {d_tau:.2e}; max relative delta omega = {d_om:.2e}"
          + (f"; summed wall {x} {a['wall_seconds'].sum():.0f} s, {y} "
             f"{b['wall_seconds'].sum():.0f} s" if walls else ""))


if __name__ == "__main__":
    main()
