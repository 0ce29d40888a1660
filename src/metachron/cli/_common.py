"""Argument helpers shared by the sub-commands."""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from pathlib import Path
from typing import Any

from metachron.errors import ParameterError
from metachron.lattice import KINDS, Lattice, parse_shape
from metachron.params import ModelParams

MODEL_DEFAULTS = ModelParams()


def output_file(text: str) -> Path:
    """``type=`` of an option naming an output *file*: ``DIR/`` is refused, not written as a
    file named ``DIR`` (``pathlib`` drops the trailing separator)."""
    if text.endswith(("/", os.sep)) or (os.altsep and text.endswith(os.altsep)):
        raise argparse.ArgumentTypeError(
            f"{text!r} names a folder; give a file name, e.g. {text.rstrip('/' + os.sep)}/run.nc"
        )
    return Path(text)


#: A Dask scheduler address: ``[PROTOCOL://]HOST:PORT`` (tcp, tls, ucx, ws, wss) or ``inproc://...``.
SCHEDULER_ADDRESS = re.compile(
    r"^((tcp|tls|ucx|ws|wss)://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.\-]+):\d{1,5}/?$|^inproc://\S+$"
)


def scheduler_address(text: str) -> str:
    """``type=`` of ``--scheduler``: refuse what cannot be an address before Dask tries it (a
    malformed one made ``distributed`` time out for 20 s and print a traceback)."""
    if not SCHEDULER_ADDRESS.match(text):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a Dask scheduler address; expected tcp://HOST:PORT"
        )
    return text


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """The model options of Eq. (1); defaults None so that a config file can set them."""
    d = MODEL_DEFAULTS
    g = parser.add_argument_group("model (Eq. 1)")
    g.add_argument(
        "--n-flagella",
        type=int,
        metavar="N",
        help=f"number of flagella N_c >= 1 (default {d.n_flagella}; analyze needs N_c >= 2)",
    )
    g.add_argument(
        "--bc",
        metavar="BC",
        help=f"array boundary: periodic or open (default {d.bc}); on a carpet one for both "
        "axes or one per axis, rows first (periodic,open)",
    )
    g.add_argument(
        "--lattice",
        choices=KINDS,
        help="geometry: chain (default, the 1D array of --n-flagella), or a carpet: square "
        "or hex (with --shape)",
    )
    g.add_argument(
        "--shape", metavar="ROWSxCOLS", help="a carpet's rows and columns, e.g. 16x16"
    )
    g.add_argument("--eps", type=float, help=f"coupling strength eps (default {d.eps})")
    g.add_argument("--c", type=float, help=f"advection speed c (default {d.c})")
    g.add_argument(
        "--length",
        type=float,
        metavar="L",
        help=f"flagellum length L, a multiple of dx (default {d.length})",
    )
    g.add_argument("--dx", type=float, help=f"grid spacing along xi (default {d.dx})")
    g.add_argument(
        "--amplitude",
        type=float,
        help=f"amplitude A of the initial condition Eq. (4) (default {d.amplitude:g})",
    )
    g.add_argument("--seed", type=int, help=f"seed of the initial phases (default {d.seed})")
    g.add_argument(
        "--coupling-range",
        type=int,
        metavar="R",
        help="beyond the paper: couple flagella up to R apart (default 1, nearest neighbours)",
    )
    g.add_argument(
        "--coupling-decay",
        type=float,
        metavar="P",
        help="decay exponent p of the coupling weights r^-p for R > 1 (default 1.0)",
    )
    add_robustness_arguments(g, None)


def add_robustness_arguments(group: argparse._ActionsContainer, default: float | None) -> None:
    """``--noise``, ``--freq-spread`` and ``--asymmetry`` (beyond the paper; 0 is the paper)."""
    group.add_argument("--noise", type=float, default=default, metavar="D",
                       help="beyond the paper: additive space-time white noise of intensity "
                       "0 <= D <= 1000 in Eq. 1 (default 0)")
    group.add_argument("--freq-spread", type=float, default=default, metavar="S",
                       help="beyond the paper: flagellum j advects at c (1 + s eta_j), eta_j "
                       "standard normal from the seed; 0 <= s < 1 (default 0)")
    group.add_argument("--asymmetry", type=float, default=default, metavar="A",
                       help="beyond the paper: couple to j+1 with eps (1 + a), to j-1 with "
                       "eps (1 - a) (on a square carpet along its rows, col +- 1); -1 < a < 1 "
                       "(default 0)")


def add_execution_arguments(group: argparse._ActionsContainer) -> None:
    """Where an ensemble's samples run: ``--workers``, ``--scheduler`` and ``--progress``."""
    group.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local worker processes (default: all cores; 1 = in this process)",
    )
    group.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        type=scheduler_address,
        default=None,
        help="run the samples on the Dask distributed scheduler at ADDRESS (tcp://HOST:PORT)",
    )
    group.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="progress bar over samples (default: on a terminal)",
    )


def model_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """Model fields given explicitly on the command line."""
    names = (
        "n_flagella",
        "bc",
        "eps",
        "c",
        "length",
        "dx",
        "amplitude",
        "seed",
        "coupling_range",
        "coupling_decay",
        "noise",
        "freq_spread",
        "asymmetry",
        "lattice",
        "shape",
    )
    return {k: getattr(args, k) for k in names if getattr(args, k, None) is not None}


def complete_geometry(fields: dict[str, Any]) -> dict[str, Any]:
    """Model fields with a carpet's ``n_flagella`` set from its ``shape`` (when not given),
    and the 1D defaults refused for a carpet (one line each)."""
    kind = fields.get("lattice", "chain")
    if kind == "chain" and "shape" in fields:
        raise ParameterError("--shape", fields["shape"], "needs --lattice square or hex")
    if kind != "chain":
        if "shape" not in fields:
            raise ParameterError("--shape", None, f"is required with --lattice {kind}")
        rows, cols = parse_shape(fields["shape"])
        fields = {"n_flagella": rows * cols, **fields}
    return fields


def add_lattice_arguments(parser: argparse._ActionsContainer, what: str) -> None:
    """``--lattice`` and ``--shape`` of the phase commands (``what``: what a carpet gives)."""
    parser.add_argument("--lattice", choices=KINDS, default="chain",
                        help="geometry: chain (default, the 1D array of --n-flagella) or a "
                        f"carpet, square or hex, of --shape: {what}")
    parser.add_argument("--shape", metavar="ROWSxCOLS",
                        help="a carpet's rows and columns, e.g. 16x16 (with --lattice)")


def lattice_from_args(args: argparse.Namespace, n_flagella: Any) -> Lattice | None:
    """The carpet that ``--lattice``, ``--shape`` and ``--bc`` give (validated, and ``--eps``
    checked against its limit ``1/lambda_max(A)``), or None for the 1D array (then
    ``n_flagella``, the value of ``--n-flagella``, is required and ``--shape`` refused)."""
    if args.lattice == "chain":
        if args.shape is not None:
            raise ParameterError("--shape", args.shape, "needs --lattice square or hex")
        if n_flagella is None:
            raise ParameterError("--n-flagella", None, "is required (or --lattice and --shape)")
        return None
    if n_flagella is not None:
        raise ParameterError("--n-flagella", n_flagella,
                             f"not with --lattice {args.lattice}: give --shape ROWSxCOLS")
    if args.shape is None:
        raise ParameterError("--shape", None, f"is required with --lattice {args.lattice}")
    lattice = Lattice(args.lattice, parse_shape(args.shape), args.bc)
    if lattice.n_sites < 2:
        raise ParameterError("--shape", args.shape, "needs at least 2 flagella")
    lattice.check_eps(args.eps)
    return lattice


#: Version of the ``--json`` output of every command (docs/guide/cli.md); a key that changes
#: meaning or goes away raises it.
#: Figure files that ``stability --plot`` and ``twisted --plot`` write, by suffix.
FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


def figure_format(flag: str, path: Path) -> str:
    """The format (``png``, ...) of figure file ``path``; refuses another suffix, naming
    ``flag`` (before any work, so that a long computation does not end in a traceback)."""
    suffix = path.suffix.lower()
    if suffix not in FIGURE_SUFFIXES:
        raise ParameterError(flag, str(path), f"a file name ending in {', '.join(FIGURE_SUFFIXES)}")
    return suffix[1:]


JSON_FORMAT_VERSION = 1


def print_json(obj: dict[str, Any]) -> None:
    """Print a command's ``--json`` object on stdout, the same way for every command.

    Indented by two spaces, keys sorted, NaN and infinity written as null, and a
    ``format_version`` key (:data:`JSON_FORMAT_VERSION`) added.
    """

    def clean(x: Any) -> Any:
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [clean(v) for v in x]
        return x

    json.dump(clean({**obj, "format_version": JSON_FORMAT_VERSION}), sys.stdout, indent=2,
              sort_keys=True)
    sys.stdout.write("\n")


def plain_text(doc: str | None) -> str:
    """A command module's docstring as ``--help`` text: without reST literal markup."""
    return (doc or "").replace("``", "")


def add_ensemble_run_arguments(r: argparse._ArgumentGroup, x: argparse._ArgumentGroup,
                               a: Any) -> None:
    """The run options of ``ensemble`` and ``sweep`` (group ``r``: final time, scheme, dt and
    the online analysis ``a``'s defaults, an :class:`~metachron.ensemble.AnalysisSettings`)
    and their execution options (group ``x``)."""
    from metachron.config import DEFAULT_CONNECT_TIMEOUT, SCHEME_NAMES

    r.add_argument("--t-max", type=float, default=200.0,
                   help="final time of a sample that has not converged (time units; default 200)")
    r.add_argument("--scheme", choices=SCHEME_NAMES, default="sbdf2",
                   help="time-stepper (default sbdf2)")
    r.add_argument("--dt", type=float, default=4e-3,
                   help="time step (default 4e-3, as demo: half the cost of simulate's 2e-3, "
                   "accuracy in docs/benchmarks.md)")
    r.add_argument("--record-every", type=float, default=a.record_every,
                   help=f"frame interval of the online analysis (time units, multiple of dt; "
                   f"default {a.record_every})")
    r.add_argument("--window-periods", type=float, default=a.window_periods,
                   help=f"convergence: stationary window in beat periods "
                   f"(default {a.window_periods:g})")
    r.add_argument("--tol-period-fraction", type=float, default=a.tol_period_fraction,
                   help=f"convergence: band width of tau_j as a fraction of the beat period "
                   f"(default {a.tol_period_fraction:g})")
    r.add_argument("--no-stop", action="store_true",
                   help="run every sample to --t-max even once converged")
    add_execution_arguments(x)
    x.add_argument("--connect-timeout", type=float, default=DEFAULT_CONNECT_TIMEOUT,
                   help=f"seconds to wait for the scheduler (default {DEFAULT_CONNECT_TIMEOUT:g})")
    x.add_argument("--retry-failed", action="store_true",
                   help="recompute samples recorded as failed")
