"""Weak-coupling theory against a simulation ensemble: the tables and figures of docs/theory.md.

Usage::

    python benchmarks/theory_vs_simulation.py ENSEMBLE_DIR OUT_DIR [--cache DIR]

reads ``ENSEMBLE_DIR/summary.csv`` (or, while the ensemble is still running, collects the
summary from its sample files, read-only), runs the phase reduction (~5 s), the phase-model
ensembles (uniform and linear-stage starts, ``--samples`` per N_c; minutes for N_c = 100),
a few twisted-state simulations started on the limit cycle (``--twisted``, a few s each) and
``--limit-cycle-samples`` N_c = 10 samples started from random phases on the limit cycle
(about 1 s each at t = 40), and writes ``OUT_DIR/theory_report.md``,
``OUT_DIR/theory_data/*.csv`` and ``OUT_DIR/figures/theory_*.png``
(:func:`metachron.reproduce.theory.theory_report`). With ``--cache DIR`` the phase-model and
simulation results are stored as CSV and reused on the next call.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import pandas as pd

from metachron.ensemble import collect_summary, read_summary
from metachron.phase.frequency import TheoryInputs
from metachron.phase.linear_stage import linear_stage
from metachron.phase.reduction import phase_reduce
from metachron.reproduce.theory import (
    PAPER_N,
    limit_cycle_start_runs,
    phase_model_windings,
    theory_report,
    twisted_runs,
)

DEFAULT_TWISTED = "30:1,10:1,30:3,50:5,30:5,10:2,30:7"


def _cached(cache: Path | None, name: str, compute: Callable[[], pd.DataFrame]) -> pd.DataFrame:
    path = None if cache is None else cache / f"{name}.csv"
    if path is not None and path.exists():
        return pd.read_csv(path)
    t0 = time.perf_counter()
    frame = compute()
    print(f"{name}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    if path is not None:
        frame.to_csv(path, index=False, float_format="%.12g")
    return frame


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("ensemble", type=Path, help="ensemble folder (summary.csv or samples/)")
    ap.add_argument("out", type=Path, help="output folder (e.g. docs/)")
    ap.add_argument("--cache", type=Path, default=None, help="folder for cached CSV results")
    ap.add_argument("--samples", type=int, default=100, help="phase-model samples per N_c")
    ap.add_argument("--seed", type=int, default=0, help="master seed (as the ensemble)")
    ap.add_argument("--twisted", default=DEFAULT_TWISTED,
                    help="comma-separated N_c:n twisted starts ('' for none)")
    ap.add_argument("--twisted-t", type=float, default=40.0, help="their final time")
    ap.add_argument("--limit-cycle-samples", type=int, default=20,
                    help="N_c = 10 samples started on the limit cycle (0: none)")
    ap.add_argument("--limit-cycle-t", type=float, default=150.0, help="their final time")
    args = ap.parse_args(argv)
    if args.cache is not None:
        args.cache.mkdir(parents=True, exist_ok=True)
    summary_path = args.ensemble / "summary.csv"
    summary = (read_summary(summary_path) if summary_path.exists()
               else collect_summary(args.ensemble))
    red = phase_reduce()
    theory = TheoryInputs.from_reduction(red)
    assert theory.limit_cycle is not None
    stage = linear_stage(theory.limit_cycle, theory.eps)
    def uniform(n: int) -> pd.DataFrame:
        return phase_model_windings(theory, n, args.samples, seed=args.seed)

    def after_linear_stage(n: int) -> pd.DataFrame:
        return phase_model_windings(theory, n, args.samples, seed=args.seed, start="linear",
                                    stage=stage)

    pm = {
        "pm": pd.concat([_cached(args.cache, f"pm_uniform_N{n}", partial(uniform, n))
                         for n in PAPER_N], ignore_index=True),
        "pm_linear": pd.concat([_cached(args.cache, f"pm_linear_N{n}",
                                        partial(after_linear_stage, n))
                                for n in PAPER_N], ignore_index=True),
    }
    cases = [tuple(int(v) for v in c.split(":")) for c in args.twisted.split(",") if c]
    twisted = (_cached(args.cache, "twisted", lambda: twisted_runs(
        theory, cases, t_end=args.twisted_t)) if cases else None)
    lc = (_cached(args.cache, "limit_cycle_N10", lambda: limit_cycle_start_runs(
        theory, 10, range(args.limit_cycle_samples), seed=args.seed, t_end=args.limit_cycle_t))
          if args.limit_cycle_samples else None)
    path = theory_report(summary, theory, args.out, phase_models=pm, twisted=twisted,
                         limit_cycle=lc)
    print(f"linear stage: lambda = {stage.lam:.6f}, G = {stage.growth_factor:.4g}, "
          f"t_s = {stage.t_saturation:.4f}", file=sys.stderr)
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
