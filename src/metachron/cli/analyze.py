"""``metachron analyze``: synchronization observables of a run file (Eqs. 5-7)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from metachron.cli._common import output_file, print_json
from metachron.errors import ParameterError
from metachron.io import check_distinct, check_writable, read_run, write_dataset
from metachron.lattice import run_lattice
from metachron.runfile import validate_run_dataset

if TYPE_CHECKING:
    import xarray as xr

    from metachron.observables import Analysis

#: One-line summary in ``metachron --help``.
HELP = "beat frequency, time delays tau_j(t) (Eq. 5), tau_s and the state of a run"


def add_parser(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    """Register ``analyze``."""
    from metachron.observables.states import TOL_PERIOD_FRACTION, TOL_PHASE, WINDOW_PERIODS

    p = subparsers.add_parser(
        "analyze",
        help=HELP,
        description="Measure omega (Fourier transform of the run's last quarter), the delays "
        "tau_j(t) of Eq. (5), their steady mean tau_s, the convergence time and the state "
        "(in-phase, metachronal with winding number n and Eq. (7)'s 2 pi n/(omega N_c), "
        "chevron, unsynchronized). On a carpet (square or hex lattice): omega, the delays per "
        "lattice direction (tau_s_row, tau_s_col, tau_s_diag), the state (in-phase, "
        "plane-wave, defects, unsynchronized), the wave vector [m, n] and the phase "
        "singularities, from the phase of each flagellum's free end.",
    )
    p.add_argument("run", type=Path, metavar="RUN.nc", help="run file written by 'simulate'")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument(
        "--delays-out",
        type=output_file,
        metavar="DELAYS.nc",
        help="also write tau_j(t) (dims time, pair) to this netCDF file",
    )
    p.add_argument(
        "--window",
        type=float,
        metavar="W",
        help=f"stationary window of the convergence test, time units "
        f"(default {WINDOW_PERIODS:g} beat periods)",
    )
    p.add_argument(
        "--tol",
        type=float,
        help=f"band every period-averaged tau_j must stay in after convergence, time units "
        f"(default {TOL_PERIOD_FRACTION:g} x period)",
    )
    p.add_argument(
        "--tol-phase",
        type=float,
        default=TOL_PHASE,
        help=f"|omega tau_j| below this (rad) counts as in phase (default {TOL_PHASE:g})",
    )
    p.add_argument(
        "--omega", type=float, help="beat angular frequency, if known (default: measured)"
    )
    p.set_defaults(func=run)


def summary(result: Analysis) -> str:
    """A readable multi-line summary of an analysis."""
    lines = [
        f"array            {result.n_flagella} flagella, {result.bc}",
        f"omega            {result.omega:.6g}  (period {result.period:.6g})",
        f"state            {result.state}",
        f"tau_s            {result.tau_s:.6g}  (std over pairs {result.tau_std:.3g})",
    ]
    if result.winding_number is not None:
        lines.append(
            f"winding number   {result.winding_number}  "
            f"(Eq. 7: tau_s = {result.predicted_tau_s:.6g})"
        )
    if result.chevron_index is not None:
        lines.append(
            f"chevron          sign change at pair {result.chevron_index}  "
            f"({result.n_positive} positive, {result.n_negative} negative, "
            f"{result.n_neutral} neutral pairs)"
        )
    if result.converged:
        lines.append(f"converged        yes, from t = {result.t_converged:.4g}")
    else:
        lines.append(
            f"converged        NO (spread {result.spread:.3g} over the last {result.window:.4g}, "
            f"tol {result.tol:.3g}); tau_s is the last window's mean"
        )
    return "\n".join(lines)


def carpet_report(ds: xr.Dataset, args: argparse.Namespace) -> dict[str, Any]:
    """The JSON object of ``analyze`` on a carpet (:mod:`metachron.observables.carpet_run`)."""
    from metachron.observables.carpet_run import PHASE_DEFINITION, analyze_carpet_run

    result, lattice = analyze_carpet_run(ds, window=args.window, tol=args.tol,
                                         tol_phase=args.tol_phase, omega=args.omega)
    return {**result.to_dict(), "lattice": lattice.kind, "shape": list(lattice.shape),
            "bc": list(lattice.bc), "n_flagella": lattice.n_sites,
            "phase_definition": PHASE_DEFINITION}


def carpet_summary(report: dict[str, Any]) -> str:
    """A readable multi-line summary of :func:`carpet_report`."""
    rows, cols = report["shape"]
    lines = [f"carpet           {report['lattice']} {rows}x{cols} {','.join(report['bc'])}",
             f"omega            {report['omega']:.6g}",
             f"state            {report['state']}",
             *(f"{key:<17}{report[key]:.6g}" for key in report if key.startswith("tau_s_")),
             f"wave vector      {report['wave_vector']}",
             f"defects          {report['n_defects']}"]
    if report["converged"]:
        lines.append(f"converged        yes, from t = {report['t_converged']:.4g}")
    else:
        lines.append("converged        NO")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Analyse one run file; print JSON or a summary; optionally write the delays."""
    if args.delays_out is not None:
        check_distinct("--delays-out", args.delays_out, args.run)
        check_writable(args.delays_out)
    ds = read_run(args.run)
    validate_run_dataset(ds)
    if run_lattice(ds.attrs).kind != "chain":
        if args.delays_out is not None:
            raise ParameterError("--delays-out", str(args.delays_out),
                                 "only for a 1D run (a carpet's delays are per direction)")
        report = carpet_report(ds, args)
        if args.json:
            print_json(report)
        else:
            print(carpet_summary(report))
        return 0
    from metachron.observables import analyze

    result = analyze(
        ds, window=args.window, tol=args.tol, tol_phase=args.tol_phase, omega=args.omega
    )
    if args.delays_out is not None:
        delays = result.delays.to_dataset()
        delays.attrs = {"source": str(args.run), **result.to_dict()}
        delays.attrs.pop("steady_delays")
        write_dataset(delays, args.delays_out)
    if args.json:
        print_json(result.to_dict())
    else:
        print(summary(result))
    return 0
