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
    from metachron.observables.noisy import BURN_FRACTION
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
        "singularities, from the phase of each flagellum's free end. On a noisy run (noise > 0 "
        "in the file, or --noisy): the time fraction in each state, the phase-slip rate, the "
        "order parameter and the correlation length of tau_j (docs/guide/observables.md).",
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
    p.add_argument(
        "--noisy",
        action="store_true",
        help="report the noisy-run observables (time_fraction, phase_slip_rate, "
        "order_parameter, correlation_length, state, state_share) even if the run has no "
        "noise (default: only when its noise D > 0)",
    )
    p.add_argument(
        "--burn-in",
        type=float,
        metavar="T",
        help="noisy-run observables: time left out at the start of the run "
        f"(default {BURN_FRACTION:g} of its duration)",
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


def noisy_summary(report: dict[str, Any]) -> str:
    """Summary lines of the noisy-run observables of :func:`noisy_report`."""
    shares = ", ".join(f"{key} {value:.3f}" for key, value in report["time_fraction"].items())
    corr = report["correlation_length"]
    return "\n".join([
        f"noisy analysis   t = {report['noisy_t_start']:.4g} .. {report['noisy_t_end']:.4g} "
        f"({report['samples']} samples; steady-state verdict {report['steady_state']})",
        f"time fraction    {shares}",
        f"dominant state   {report['state_label']} ({report['state_share']:.3f} of the time)",
        f"phase slips      {report['phase_slip_rate']:.4g} per pair per unit time "
        f"({report['slips']} slips)",
        f"order parameter  {report['order_parameter']:.4g}",
        "correlation      " + ("longer than half the array" if corr is None
                               else f"{corr:.3g} pair spacings"),
    ])


def noisy_report(ds: xr.Dataset, result: Analysis, burn_in: float | None,
                 tol_phase: float) -> dict[str, Any]:
    """``result.to_dict()`` with the noisy-run observables: ``state`` becomes the dominant
    instantaneous state, the steady-state verdict moves to ``steady_state``."""
    from metachron.observables.noisy import analyze_noisy

    delays = result.delays
    noisy = analyze_noisy(ds, delays["time"].values, delays.values, result.omega,
                          burn_in=burn_in, tol_phase=tol_phase)
    return {**result.to_dict(), "steady_state": result.state,
            "noise": float(ds.attrs.get("noise", 0.0)), **noisy.to_dict()}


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
    noisy = args.noisy or float(ds.attrs.get("noise", 0.0)) > 0.0
    if args.burn_in is not None and not noisy:
        raise ParameterError("--burn-in", args.burn_in,
                             "only with the noisy-run observables (--noisy or a noisy run)")
    if run_lattice(ds.attrs).kind != "chain":
        if args.noisy:
            raise ParameterError("--noisy", "set", "only for a 1D run (a chain or a ring)")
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
    noisy_part = noisy_report(ds, result, args.burn_in, args.tol_phase) if noisy else None
    if args.delays_out is not None:
        delays = result.delays.to_dataset()
        delays.attrs = {"source": str(args.run), **result.to_dict()}
        delays.attrs.pop("steady_delays")
        write_dataset(delays, args.delays_out)
    if args.json:
        print_json(result.to_dict() if noisy_part is None else noisy_part)
    else:
        print(summary(result))
        if noisy_part is not None:
            print(noisy_summary(noisy_part))
    return 0
