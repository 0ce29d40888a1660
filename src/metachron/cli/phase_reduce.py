"""``metachron phase-reduce``: numerical phase reduction of one beating flagellum (Sec. IV A)."""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from metachron.cli._common import output_file, print_json
from metachron.errors import ParameterError
from metachron.io import check_writable, write_dataset

#: One-line summary in ``metachron --help``.
HELP = "phase-reduce one isolated flagellum: limit cycle, adjoint mode, Gamma(psi)"


def add_parser(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    """Register ``phase-reduce``."""
    p = subparsers.add_parser(
        "phase-reduce",
        help=HELP,
        description="Compute the limit cycle h0 of the isolated flagellum on the simulation's "
        "grid (Eq. 13), its adjoint zero mode U0* (Appendix A) and the coupling "
        "function Gamma(psi) with its fit -A sin(psi + alpha) (Sec. IV A). Gamma is written in "
        "the format read by 'metachron stability --gamma FILE.nc'.",
    )
    p.add_argument(
        "--length",
        type=float,
        default=12.0,
        metavar="L",
        help="flagellum length L, a multiple of dx (default 12)",
    )
    p.add_argument("--c", type=float, default=1.5, help="advection speed c (default 1.5)")
    p.add_argument("--dx", type=float, default=0.15, help="grid spacing along xi (default 0.15)")
    p.add_argument(
        "--n-theta",
        type=int,
        default=256,
        metavar="M",
        help="samples per cycle in theta, even, >= 2 order + 2 (default 256)",
    )
    p.add_argument(
        "--order",
        type=int,
        default=8,
        help="harmonics of Gamma stored in gamma_cos/gamma_sin (default 8)",
    )
    p.add_argument(
        "--no-closure-check",
        action="store_true",
        help="skip the independent solve_ivp check of the cycle's closure (~1 s)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument(
        "--out",
        type=output_file,
        metavar="FILE.nc",
        help="write h0, U0, U0_star, Gamma and gamma_cos/gamma_sin to netCDF",
    )
    p.add_argument(
        "--plot",
        type=Path,
        metavar="DIR",
        help="write limit_cycle.png, adjoint.png, gamma.png into DIR",
    )
    p.set_defaults(func=run)


def _check(args: argparse.Namespace) -> None:
    if args.n_theta < 8 or args.n_theta % 2 or args.n_theta > 8192:
        raise ParameterError("--n-theta", args.n_theta, "must be an even integer in [8, 8192]")
    if args.order < 1 or 2 * args.order + 2 > args.n_theta:
        raise ParameterError(
            "--order",
            args.order,
            f"must be an integer in [1, {args.n_theta // 2 - 1}] (n_theta/2 - 1)",
        )
    for name in ("length", "c", "dx"):
        value = getattr(args, name)
        if not math.isfinite(value):
            raise ParameterError(f"--{name}", value, "must be finite")


def _text(d: dict[str, object]) -> str:
    keys = (
        "omega",
        "period",
        "A",
        "alpha_over_pi",
        "first_harmonic_share",
        "gamma0",
        "closure_error",
        "adjoint_residual",
        "normalization_deviation",
        "wall_seconds",
    )
    lines = [f"{k:>24s}  {d[k]:.10g}" for k in keys]
    mult = ", ".join(f"{m:.4g}" for m in d["floquet_multipliers"])  # type: ignore[attr-defined]
    lines.append(f"{'|floquet multipliers|':>24s}  {mult}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run the reduction; returns 0 (errors are raised as MetachronError: exit 2)."""
    _check(args)
    if args.out is not None:
        check_writable(args.out)
    if args.plot is not None:
        check_writable(args.plot / "gamma.png")
    t0 = time.perf_counter()
    from metachron.phase.reduction import phase_reduce

    red = phase_reduce(
        (args.length, args.c, args.dx),
        n_theta=args.n_theta,
        order=args.order,
        check_closure=not args.no_closure_check,
    )
    report = red.to_dict()
    if args.out is not None:
        write_dataset(red.to_dataset(), args.out)
        report["out"] = str(args.out)
    if args.plot is not None:
        from metachron.plotting.reduction import save_reduction_plots

        report["plots"] = [str(p) for p in save_reduction_plots(red, args.plot)]
    report["wall_seconds"] = time.perf_counter() - t0
    if args.json:
        print_json(report)
    else:
        print(_text(report))
    return 0
