"""``metachron reproduce``: the paper's Figs. 2-5, Movies 1-3 and report.md, in one command."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from metachron.cli._common import add_execution_arguments, print_json
from metachron.reproduce.targets import TARGETS

#: One-line summary in ``metachron --help``.
HELP = "recompute the paper's Figs. 2-5, movies and a report (resumable)"


def add_parser(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    """Register ``reproduce``."""
    p = subparsers.add_parser(
        "reproduce",
        help=HELP,
        description="Run (or resume) the ensembles of Sec. III and write figN.png/.pdf/.txt, "
        "movieN.gif/.mp4 and report.md into DIR. The default is the paper's full set "
        "(N_c = 10, 30, 50, 70, 100; 100 samples each, periodic and open; t_max = 200): "
        "hours on a workstation, use --workers or --scheduler. --quick (N_c = 10, 20; 5 "
        "samples; t_max = 80; figure runs with N_c = 20 to t = 40) takes about two minutes.",
    )
    p.add_argument("target", choices=TARGETS, help="what to produce (all: everything)")
    p.add_argument("--out", "-o", type=Path, required=True, metavar="DIR",
                   help="output folder (ensembles, runs, figures, movies, report.md)")
    p.add_argument("--quick", action="store_true",
                   help="small preset for a smoke test (about two minutes on two cores)")
    add_execution_arguments(p)
    p.add_argument("--json", action="store_true", help="print the files written as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``metachron reproduce``."""
    def log(message: str) -> None:
        if not args.json:
            print(f"reproduce: {message}", file=sys.stderr)

    from metachron.ensemble.executors import check_workers, connect
    from metachron.io import check_writable
    from metachron.reproduce.figures import reproduce

    # refuse bad --workers, --scheduler or --out before the first line of progress
    if args.scheduler:
        connect(args.scheduler).close()
    else:
        check_workers(args.workers)
    check_writable(args.out / "report.md")
    result = reproduce(args.target, args.out, quick=args.quick, workers=args.workers,
                       scheduler=args.scheduler, progress=args.progress, log=log)
    if args.json:
        print_json(result)
    else:
        print(f"{len(result['files'])} files in {args.out} ({result['wall_seconds']:.1f} s); "
              f"see {args.out / 'report.md'}")
    return 0
