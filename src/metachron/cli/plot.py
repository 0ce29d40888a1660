"""``metachron plot``: snapshot of the array and kymograph of tau_j(t) (Figs. 2 and 4)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from metachron.cli._common import output_file
from metachron.errors import ParameterError
from metachron.io import atomic_path, check_distinct, check_writable, read_run
from metachron.lattice import run_lattice
from metachron.plotting import DEFAULT_SPACING
from metachron.runfile import validate_run_dataset

FORMATS = (".png", ".pdf")

#: One-line summary in ``metachron --help``.
HELP = "draw a snapshot of the waveforms and/or the kymograph of tau_j(t)"


def add_parser(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    """Register ``plot``."""
    p = subparsers.add_parser(
        "plot",
        help=HELP,
        description="Snapshot: every waveform h_j(xi) at the frame nearest T, drawn at "
        "nu = j d + h_j (Figs. 2a,b, 4a). Kymograph: tau_j(t) of Eq. (5), time horizontal, "
        "pair j vertical (Figs. 2c,d, 4b). Both options: two panels. On a carpet (square or "
        "hex): the phase field at the frame nearest T (default the last), one cell per "
        "flagellum coloured by the phase of its free end, defects marked.",
    )
    p.add_argument("run", type=Path, metavar="RUN.nc", help="run file written by 'simulate'")
    p.add_argument(
        "--snapshot", type=float, metavar="T", help="time of the snapshot (nearest frame)"
    )
    p.add_argument("--kymograph", action="store_true", help="draw tau_j(t) as an image")
    p.add_argument(
        "--spacing",
        type=float,
        default=DEFAULT_SPACING,
        metavar="D",
        help=f"display spacing d between flagella along nu (default {DEFAULT_SPACING})",
    )
    p.add_argument(
        "--phase-diagram", metavar="X[,Y]", default=None,
        help="RUN.nc is a sweep's sweep.nc: heat map of --quantity over the swept parameters "
        "X (columns) and Y (rows), with the sample count per cell; with X alone, lines "
        "against X",
    )
    p.add_argument("--quantity", default=None,
                   help="with --phase-diagram: a variable of sweep.nc (default share_metachronal)")
    p.add_argument(
        "-o", "--output", type=output_file, required=True, metavar="FILE",
        help="FILE.png or FILE.pdf"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Draw the requested panels and save the figure atomically."""
    suffix = args.output.suffix.lower()
    if suffix not in FORMATS:
        raise ParameterError("--output", str(args.output), "a file name ending in .png or .pdf")
    if args.phase_diagram is not None:
        from metachron.cli.sweep import plot_sweep

        return plot_sweep(args)
    if args.quantity is not None:
        raise ParameterError("--quantity", args.quantity, "only with --phase-diagram")
    if args.snapshot is None and not args.kymograph:
        raise ParameterError("--snapshot/--kymograph", "neither", "give at least one of them")
    if args.snapshot is not None and not math.isfinite(args.snapshot):
        raise ParameterError("--snapshot", args.snapshot, "a finite time (nearest frame drawn)")
    if not 0 < args.spacing <= 1e6:
        raise ParameterError("--spacing", args.spacing, "positive, at most 1e6")
    check_distinct("--output", args.output, args.run)
    check_writable(args.output)
    ds = read_run(args.run)
    validate_run_dataset(ds)
    lattice = run_lattice(ds.attrs)
    if lattice.kind != "chain":
        if args.kymograph:
            raise ParameterError("--kymograph", True, "only for a 1D run; a carpet draws its "
                                 "phase snapshot (--snapshot T)")
        from metachron.observables.carpet_run import carpet_phase_field
        from metachron.plotting.carpet import phase_field_figure

        time, theta = carpet_phase_field(ds, args.snapshot)
        fig = phase_field_figure(theta, lattice)
        fig.axes[0].set_title(f"{fig.axes[0].get_title()}, t = {time:.4g}")
    else:
        from metachron.observables import analyze
        from metachron.plotting.array import array_figure

        delays = analyze(ds).delays if args.kymograph else None
        fig = array_figure(ds, snapshot=args.snapshot, delays=delays, spacing=args.spacing)
    with atomic_path(args.output) as tmp:
        fig.savefig(tmp, format=suffix[1:], dpi=150)
    return 0
