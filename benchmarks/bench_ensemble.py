"""The 1000-sample ensemble (issue 21, item 1): this checkout against a reference commit.

Runs ``metachron ensemble`` (by default the paper's ensemble: N_c = 10, 30, 50, 70, 100, both
boundaries, 100 samples each, 2 workers) with this checkout's source and with the source of
``--reference`` (a temporary git worktree), one after the other, ``--pairs`` times, and prints
each run's wall time and CPU time (user + system of the whole process tree), the ratio of
each pair, and whether the two ``summary.csv`` files agree in every column but the samples'
wall times, row by row, as written (17 significant digits: to the bit).

The whole ensemble runs worker processes, so the two codes cannot share one process; they run
alternately instead, so that a drift of the machine's speed (this VM's drifts by up to 10 %
within a day) falls on both. Each tree first runs a small ensemble (numba's cache of that
tree, the imports).

Usage::

    python benchmarks/bench_ensemble.py [--reference REV] [--pairs 3] [--samples 100]
        [--n-flagella 10,30,50,70,100] [--workers 2] [-- EXTRA ENSEMBLE OPTIONS]

for example ``-- --scheme sbdf3 --dt 0.01`` for the fast setting.
"""

from __future__ import annotations

import argparse
import csv
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The fifth round of issue 21 (the code before the sixth round's fixed-cost changes).
REFERENCE = "d061109"
#: Columns that differ between two runs of the same code.
TIMING_COLUMNS = ("wall_seconds",)
PROGRAM = "import sys; from metachron.cli.main import main; sys.exit(main())"


def _environment(src: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(src)
    return env


def _check_source(src: Path) -> None:
    """Refuse to time a tree whose source is not the one imported."""
    found = subprocess.run(
        [sys.executable, "-c", "import metachron, pathlib; "
         "print(pathlib.Path(metachron.__file__).resolve().parents[1])"],
        env=_environment(src), capture_output=True, text=True, check=True).stdout.strip()
    if Path(found) != src.resolve():
        raise SystemExit(f"PYTHONPATH={src} imports metachron from {found}")


def run_ensemble(src: Path, out: Path, options: list[str]) -> tuple[float, float]:
    """Wall and CPU seconds (the process tree's user + system) of one ensemble run."""
    shutil.rmtree(out, ignore_errors=True)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", PROGRAM, "ensemble", *options, "--no-progress",
                    "--out", str(out)], env=_environment(src), check=True,
                   stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def summary_rows(out: Path) -> dict[tuple[str, ...], dict[str, str]]:
    """The rows of ``out/summary.csv`` by sample, timing columns left out."""
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {(r["n_flagella"], r["bc"], r["sample"]):
            {k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    extra = argv[argv.index("--") + 1:] if "--" in argv else []
    own = argv[: argv.index("--")] if "--" in argv else argv
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--reference", default=REFERENCE)
    parser.add_argument("--pairs", type=int, default=3)
    parser.add_argument("--samples", type=int, default=100)
    parser.add_argument("--n-flagella", default="10,30,50,70,100")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(own)
    options = ["--n-flagella", args.n_flagella, "--samples", str(args.samples), "--bc",
               "periodic,open", "--workers", str(args.workers), *extra]
    with tempfile.TemporaryDirectory(prefix="bench_ensemble_") as tmp_name:
        tmp = Path(tmp_name)
        reference = tmp / "reference"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q",
                        str(reference), args.reference], check=True)
        try:
            trees = {"this": ROOT / "src", args.reference: reference / "src"}
            for name, src in trees.items():
                _check_source(src)
                run_ensemble(src, tmp / f"warm-{name}",
                             ["--n-flagella", "10,100", "--samples", "1", "--bc", "open",
                              "--workers", str(args.workers), *extra])
            print(f"metachron ensemble {' '.join(options)}: this checkout against "
                  f"{args.reference}, {args.pairs} pairs, alternating")
            print("| pair | reference: wall, CPU | this: wall, CPU | wall ratio | CPU ratio "
                  "| same rows |")
            print("| ---: | ---: | ---: | ---: | ---: | ---: |")
            for pair in range(1, args.pairs + 1):
                times = {}
                for name, src in reversed(list(trees.items())):  # the reference first
                    times[name] = run_ensemble(src, tmp / name, options)
                ref, new = summary_rows(tmp / args.reference), summary_rows(tmp / "this")
                same = sum(1 for key, row in new.items() if ref.get(key) == row)
                (w0, c0), (w1, c1) = times[args.reference], times["this"]
                print(f"| {pair} | {w0:.1f} s, {c0:.1f} s | {w1:.1f} s, {c1:.1f} s | "
                      f"{w1 / w0:.3f} | {c1 / c0:.3f} | {same} of {len(new)} |", flush=True)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                            str(reference)], check=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
