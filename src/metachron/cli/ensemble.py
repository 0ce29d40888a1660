"""``metachron ensemble``: run (or resume) an ensemble of random initial conditions.

Ctrl-C (exit 130) or SIGTERM (exit 143, :data:`~metachron.ensemble.executors.SIGTERM_EXIT`)
stops the workers, keeps every finished sample and the checkpoints of the samples in
progress, and ends with one line on stderr; the same command resumes.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from metachron.cli._common import (
    MODEL_DEFAULTS,
    add_ensemble_run_arguments,
    add_robustness_arguments,
    print_json,
)
from metachron.errors import ParameterError

if TYPE_CHECKING:
    from metachron.ensemble import EnsembleSpec

#: One-line summary in ``metachron --help``.
HELP = "run an ensemble of random initial conditions (Figs. 3, 5); resumable"


def add_parser(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    """Register ``ensemble``."""
    from metachron.ensemble.spec import AnalysisSettings

    d, a = MODEL_DEFAULTS, AnalysisSettings()
    p = subparsers.add_parser(
        "ensemble",
        help=HELP,
        description="Run SAMPLES simulations of Eq. (1) from random initial phases (Eq. 4) for "
        "every N_c and boundary, each until its time delays converge or t = T_MAX, and write "
        "DIR/samples/*.nc and DIR/summary.csv. Rerunning the same command resumes: finished "
        "samples are skipped. Sample k's seed derives from the master seed, so results do not "
        "depend on the number of workers. With --lattice square|hex --shape RxC[,RxC...]: "
        "ensembles over 2D carpets, each sample stopped once its delays along every lattice "
        "direction converge, with the state (in-phase, plane-wave, defects, unsynchronized), "
        "wave vector [m, n] and defect count in the summary (docs/guide/carpets.md).",
    )
    p.add_argument("--n-flagella", metavar="LIST",
                   help="comma-separated numbers of flagella N_c >= 2, e.g. 10,30,50,70,100 "
                   "(the 1D array; a carpet takes --lattice and --shape instead)")
    p.add_argument("--lattice", choices=("chain", "square", "hex"), default="chain",
                   help="geometry: chain (default, the 1D array of --n-flagella) or a carpet, "
                   "square or hex, of every --shape")
    p.add_argument("--shape", metavar="LIST",
                   help="a carpet ensemble's shapes ROWSxCOLS, comma-separated, e.g. 8x8,16x16")
    p.add_argument("--samples", type=int, required=True,
                   help="samples per (N_c or shape, bc) (the paper: 100)")
    p.add_argument("--bc", action="append", metavar="BC",
                   help="array boundary: periodic, open, or periodic,open for both (default "
                   "periodic); on a carpet each --bc is one boundary for both axes or one per "
                   "axis, rows first (periodic,open): repeat --bc for several")
    p.add_argument("--seed", type=int, default=0, help="master seed (default 0)")
    p.add_argument("--out", "-o", type=Path, required=True, metavar="DIR",
                   help="ensemble folder (created; an existing one is resumed if its "
                   "parameters match, refused otherwise)")
    g = p.add_argument_group("model (Eq. 1)")
    g.add_argument("--eps", type=float, default=d.eps, help=f"coupling strength (default {d.eps})")
    g.add_argument("--c", type=float, default=d.c, help=f"advection speed (default {d.c})")
    g.add_argument("--length", type=float, default=d.length,
                   help=f"flagellum length L (default {d.length})")
    g.add_argument("--dx", type=float, default=d.dx, help=f"grid spacing (default {d.dx})")
    g.add_argument("--amplitude", type=float, default=d.amplitude,
                   help=f"initial amplitude A of Eq. (4) (default {d.amplitude:g})")
    g.add_argument("--coupling-range", type=int, default=d.coupling_range, metavar="R",
                   help="beyond the paper: couple flagella up to R apart (default "
                   f"{d.coupling_range}, nearest neighbours)")
    g.add_argument("--coupling-decay", type=float, default=d.coupling_decay, metavar="P",
                   help="decay exponent p of the coupling weights r^-p for R > 1 (default "
                   f"{d.coupling_decay})")
    add_robustness_arguments(g, 0.0)
    r = p.add_argument_group("run")
    x = p.add_argument_group("execution")
    add_ensemble_run_arguments(r, x, a)
    p.add_argument("--json", action="store_true", help="print a JSON summary of the call")
    p.set_defaults(func=run)


def spec_from_args(args: argparse.Namespace) -> EnsembleSpec:
    """The :class:`EnsembleSpec` of the command-line options (validated)."""
    from metachron.ensemble import AnalysisSettings, EnsembleSpec, parse_bc_list, parse_int_list
    from metachron.ensemble.parsing import parse_shape_list

    given = list(args.bc) if args.bc else ["periodic"]
    shapes: tuple[tuple[int, int], ...] = ()
    ns: tuple[int, ...] = ()
    carpet = args.lattice != "chain"
    if carpet:
        if args.n_flagella is not None:
            raise ParameterError("--n-flagella", args.n_flagella,
                                 f"not with --lattice {args.lattice}: give --shape RxC[,RxC...]")
        if args.shape is None:
            raise ParameterError("--shape", None, f"is required with --lattice {args.lattice}")
        shapes, bcs = parse_shape_list(args.shape), tuple(given)
    else:
        if args.shape is not None:
            raise ParameterError("--shape", args.shape, "needs --lattice square or hex")
        if args.n_flagella is None:
            raise ParameterError("--n-flagella", None, "is required (or --lattice and --shape)")
        ns, bcs = parse_int_list("--n-flagella", args.n_flagella), parse_bc_list(",".join(given))
    if args.samples is None or args.samples < 1:
        raise ParameterError("--samples", args.samples, "a positive integer")
    # validated against the 1D array of the first size asked for (EnsembleSpec checks every
    # array and carpet), not the default ring of 30
    first_n = shapes[0][0] * shapes[0][1] if carpet else ns[0]
    model = MODEL_DEFAULTS.replace(n_flagella=max(first_n, 2), bc="periodic" if carpet else bcs[0],
                                   eps=args.eps, c=args.c,
                                   length=args.length, dx=args.dx, amplitude=args.amplitude,
                                   coupling_range=args.coupling_range,
                                   coupling_decay=args.coupling_decay, noise=args.noise,
                                   freq_spread=args.freq_spread, asymmetry=args.asymmetry)
    analysis = AnalysisSettings(record_every=args.record_every,
                                window_periods=args.window_periods,
                                tol_period_fraction=args.tol_period_fraction,
                                stop_on_convergence=not args.no_stop)
    return EnsembleSpec(n_flagella=ns, bcs=bcs, samples=args.samples,
                        master_seed=args.seed, model=model, t_max=args.t_max,
                        scheme=args.scheme, dt=args.dt, analysis=analysis,
                        lattice=args.lattice, shapes=shapes)


def run(args: argparse.Namespace) -> int:
    """Run ``metachron ensemble``."""
    spec = spec_from_args(args)
    if args.connect_timeout is None or not 0 < args.connect_timeout < math.inf:
        raise ParameterError("--connect-timeout", args.connect_timeout, "a finite number > 0 (s)")
    # imported after validation: a refusal stays light
    from metachron.ensemble import run_ensemble
    from metachron.ensemble.executors import SIGTERM_EXIT, Terminated
    from metachron.ensemble.spec import SAMPLES_DIRNAME

    try:
        result = run_ensemble(spec, args.out, workers=args.workers, scheduler=args.scheduler,
                              connect_timeout=args.connect_timeout, progress=args.progress,
                              retry_failed=args.retry_failed)
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (Terminated): the workers are stopped
        word, code = ("terminated (SIGTERM)", SIGTERM_EXIT) if isinstance(exc, Terminated) \
            else ("interrupted", 130)
        kept = len(list((args.out / SAMPLES_DIRNAME).glob("*.nc")))
        print(f"metachron ensemble: {word}; {kept} sample file(s) kept in {args.out}, samples "
              "in progress checkpointed; rerun the same command to resume", file=sys.stderr)
        return code
    counts = result.summary["state"].value_counts().to_dict() if len(result.summary) else {}
    if args.json:
        extra = {}
        if spec.carpet:
            from metachron.ensemble.carpet_stats import carpet_statistics, summary_records

            extra = {"lattice": spec.lattice, "statistics": carpet_statistics(result.summary),
                     "samples": summary_records(result.summary)}
        print_json({"out": str(result.out_dir), "computed": result.computed,
                    "skipped": result.skipped, "failed": result.failed,
                    "recomputed": result.recomputed, "states": counts,
                    "wall_seconds": result.wall_seconds, **extra})
    else:
        print(f"{result.out_dir}: {result.computed} computed, {result.skipped} already done, "
              f"{result.failed} failed; states {counts}; {result.wall_seconds:.1f} s")
    n_failed = int((result.summary["status"] == "failed").sum()) if len(result.summary) else 0
    if n_failed:  # a cluster job must see it: exit status 1, the rest of the work is kept
        print(f"metachron ensemble: {n_failed} sample(s) failed; their errors are in "
              f"{result.out_dir}/summary.csv; rerun with --retry-failed to recompute them",
              file=sys.stderr)
        return 1
    return 0
