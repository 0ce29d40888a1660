"""``metachron sweep``: ensembles over a grid of parameter values (a phase diagram's data)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from metachron.cli._common import MODEL_DEFAULTS, add_ensemble_run_arguments, print_json
from metachron.errors import ParameterError

#: One-line summary in ``metachron --help``.
HELP = "ensembles over a grid of parameter values (phase diagrams); resumable"
#: Model options that take LIST|RANGE, with their help texts.
_MODEL_OPTIONS: tuple[tuple[str, str], ...] = (
    ("eps", "coupling strength eps"),
    ("c", "advection speed c"),
    ("length", "flagellum length L (a multiple of dx at every point)"),
    ("dx", "grid spacing along xi"),
    ("amplitude", "initial amplitude A of Eq. (4)"),
    ("coupling_range", "beyond the paper: coupling range R (integers)"),
    ("coupling_decay", "beyond the paper: decay exponent p of the r^-p weights"),
    ("noise", "beyond the paper: noise intensity D of Eq. 1, 0 <= D <= 1000"),
    ("freq_spread", "beyond the paper: frequency spread s, c_j = c (1 + s eta_j), 0 <= s < 1"),
    ("asymmetry", "beyond the paper: coupling asymmetry a, eps (1 +- a) to j +- 1, -1 < a < 1; "
     "a list starting with a negative value needs '=': --asymmetry=-0.2,0.2"),
)


def add_parser(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    """Register ``sweep`` (the numerical stack is imported here, not at the module's top)."""
    from metachron.config import MAX_RUNS_UNCONFIRMED
    from metachron.ensemble.spec import AnalysisSettings

    d, a = MODEL_DEFAULTS, AnalysisSettings()
    p = subparsers.add_parser(
        "sweep",
        help=HELP,
        description="Run an ensemble of SAMPLES random initial conditions (Eq. 4) at every "
        "point of the Cartesian product of the values given, and write DIR/sweep.nc (an "
        "xarray Dataset with one dimension per swept parameter plus 'sample', and the shares "
        "of each state with Wilson 95 % intervals) and DIR/summary.csv. Each point is an "
        "ensemble in DIR/points/<key>/ with the same seeds as 'metachron ensemble' run at "
        "that point. Values: a LIST 'a,b,c' or a RANGE 'START:STOP:COUNT' (both ends "
        "included). Rerunning the same command resumes; finished points are skipped. "
        f"A sweep of more than {MAX_RUNS_UNCONFIRMED} runs (points x samples) needs --yes.",
    )
    p.add_argument("--n-flagella", required=True, metavar="LIST|RANGE",
                   help="numbers of flagella N_c >= 2, e.g. 10,30,50")
    p.add_argument("--bc", default="periodic",
                   help="array boundaries: periodic, open, or periodic,open (default periodic)")
    p.add_argument("--samples", type=int, required=True, help="samples per grid point")
    p.add_argument("--seed", type=int, default=0, help="master seed (default 0)")
    p.add_argument("--out", "-o", type=Path, required=True, metavar="DIR",
                   help="sweep folder (created; an existing one is resumed if its parameters "
                   "match, refused otherwise)")
    g = p.add_argument_group("model (Eq. 1): one value, a LIST or a RANGE each")
    for name, text in _MODEL_OPTIONS:
        default = getattr(d, name)
        g.add_argument(f"--{name.replace('_', '-')}", metavar="LIST|RANGE", default=None,
                       help=f"{text} (default {default:g}, not swept)")
    r = p.add_argument_group("run (as in 'metachron ensemble')")
    x = p.add_argument_group("execution")
    add_ensemble_run_arguments(r, x, a)
    x.add_argument("--yes", action="store_true",
                   help=f"start a sweep of more than {MAX_RUNS_UNCONFIRMED} runs")
    p.add_argument("--json", action="store_true", help="print a JSON summary of the call")
    p.set_defaults(func=run)


def spec_from_args(args: argparse.Namespace) -> Any:
    """The :class:`~metachron.sweep.SweepSpec` of the command-line options (validated)."""
    from metachron.ensemble.spec import AnalysisSettings
    from metachron.sweep import SweepSpec, parse_values

    axes: dict[str, tuple[Any, ...]] = {
        "n_flagella": parse_values("n_flagella", args.n_flagella),
        "bc": parse_values("bc", args.bc),
    }
    for name, _ in _MODEL_OPTIONS:
        text = getattr(args, name)
        if text is not None:
            axes[name] = parse_values(name, text)
    if args.samples is None or args.samples < 1:
        raise ParameterError("--samples", args.samples, "a positive integer")
    analysis = AnalysisSettings(record_every=args.record_every,
                                window_periods=args.window_periods,
                                tol_period_fraction=args.tol_period_fraction,
                                stop_on_convergence=not args.no_stop)
    return SweepSpec(axes=axes, samples=args.samples, master_seed=args.seed, t_max=args.t_max,
                     scheme=args.scheme, dt=args.dt, analysis=analysis)


def run(args: argparse.Namespace) -> int:
    """Run ``metachron sweep``."""
    if args.connect_timeout is None or not 0 < args.connect_timeout < math.inf:
        raise ParameterError("--connect-timeout", args.connect_timeout, "a finite number > 0 (s)")
    spec = spec_from_args(args)
    from metachron.sweep import run_sweep

    result = run_sweep(spec, args.out, workers=args.workers, scheduler=args.scheduler,
                       connect_timeout=args.connect_timeout, progress=args.progress,
                       retry_failed=args.retry_failed, allow_large=args.yes)
    counts = result.summary["state"].value_counts().to_dict() if len(result.summary) else {}
    if args.json:
        print_json({"out": str(result.out_dir), "points": spec.n_points,
                    "computed_points": result.computed, "skipped_points": result.skipped,
                    "failed_samples": result.failed, "states": counts,
                    "wall_seconds": result.wall_seconds})
    else:
        print(f"{result.out_dir}: {spec.n_points} points x {spec.samples} samples; "
              f"{result.computed} points computed, {result.skipped} already done, "
              f"{result.failed} samples failed; states {counts}; {result.wall_seconds:.1f} s; "
              f"wrote sweep.nc, summary.csv")
    if result.failed:
        print(f"metachron sweep: {result.failed} sample(s) failed; their errors are in "
              f"{result.out_dir}/summary.csv; rerun with --retry-failed to recompute them",
              file=sys.stderr)
        return 1
    return 0


def plot_sweep(args: argparse.Namespace) -> int:
    """``metachron plot SWEEP.nc --phase-diagram X[,Y] --quantity Q -o FILE`` (see ``plot``)."""
    from metachron.errors import RunFileError
    from metachron.io import atomic_path, check_writable
    from metachron.sweep import read_sweep

    names = [s.strip() for s in str(args.phase_diagram).split(",")]
    if not 1 <= len(names) <= 2 or not all(names):
        raise ParameterError("--phase-diagram", args.phase_diagram,
                             "X (lines) or X,Y (heat map): swept parameters of the sweep")
    check_writable(args.output)
    try:
        ds = read_sweep(args.run)
    except RunFileError as exc:
        raise RunFileError(f"--phase-diagram needs a sweep's sweep.nc: {exc}") from None
    from metachron.plotting.sweep import phase_diagram_figure, sweep_line_figure

    quantity = args.quantity or "share_metachronal"
    if len(names) == 2:
        fig = phase_diagram_figure(ds, names[0], names[1], quantity)
    else:
        fig = sweep_line_figure(ds, names[0], quantity)
    with atomic_path(args.output) as tmp:
        fig.savefig(tmp, format=args.output.suffix.lower()[1:], dpi=150)
    return 0
