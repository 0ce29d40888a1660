"""``metachron stability``: linear stability of the twisted states of a ring (Sec. IV B),
as :data:`DESCRIPTION` says."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from metachron.cli._common import (
    add_lattice_arguments,
    figure_format,
    lattice_from_args,
    output_file,
    print_json,
)
from metachron.errors import ParameterError
from metachron.io import atomic_path, check_distinct, check_writable
from metachron.params import MAX_FLAGELLA

if TYPE_CHECKING:
    from metachron.lattice import Lattice
    from metachron.phase.carpet import CarpetStability
    from metachron.phase.coupling_function import CouplingFunction
    from metachron.phase.stability import StabilityAnalysis

DEFAULT_A = 1.0
DEFAULT_ALPHA_OVER_PI = -0.3
#: Largest --eps, --omega and --A accepted (their product must not overflow).
MAX_SCALE = 1e6

#: What ``metachron stability --help`` says (plain text: the help shows it as written).
DESCRIPTION = """\
Evaluate the growth rates of Eq. 32 for a general Gamma,
  Lambda(q) = eps omega [(g_+ + g_-)(1 - cos q) + i (g_+ - g_-) sin q],
for every twisted state of a ring, winding number n in (-N_c/2, N_c/2], psi_0 = 2 pi n / N_c
(Sec. IV B). With --lattice square|hex --shape RxC: every twisted state (m, n) of the
periodic carpet (phase advance 2 pi m / R per row, 2 pi n / C per column), its growth rate
max Re lambda over the Bloch waves (k1, k2) != (0, 0), and "stable_wave_vectors", a list of
[m, n] (docs/guide/carpets.md). Exit status: 0 if some twisted state is linearly stable; 1 if
none is (the analysis is still printed, with "stable_winding_numbers": [] or
"stable_wave_vectors": []); 2 for bad input."""
#: Image formats --plot writes.
#: One-line summary in ``metachron --help``.
HELP = "linear stability of twisted (metachronal-wave) states"


def add_gamma_arguments(parser: argparse.ArgumentParser) -> None:
    """``--gamma``, ``--A``, ``--alpha``/``--alpha-over-pi`` (shared by the phase commands)."""
    parser.add_argument(
        "--gamma", default="sinusoidal", metavar="sinusoidal|FILE.nc",
        help="coupling function: 'sinusoidal' for -A sin(psi + alpha) (Eq. 26) or "
             "a netCDF file with variables gamma_cos, gamma_sin on dim harmonic "
             "(default: sinusoidal)")
    parser.add_argument("--A", type=float, default=None,
                        help=f"coupling amplitude A > 0 (default {DEFAULT_A}; sinusoidal only)")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--alpha", type=float, default=None,
                       help="phase shift alpha in radians (default -0.3 pi; sinusoidal only)")
    group.add_argument("--alpha-over-pi", type=float, default=None,
                       help="phase shift alpha in units of pi (default -0.3)")


def gamma_from_args(args: argparse.Namespace) -> CouplingFunction:
    """The coupling function the ``--gamma``/``--A``/``--alpha`` options describe."""
    from metachron.phase.coupling_function import CouplingFunction

    alpha_given = args.alpha is not None or args.alpha_over_pi is not None
    if args.gamma != "sinusoidal":
        if args.A is not None or alpha_given:
            raise ParameterError("--A/--alpha", "given with a Gamma file",
                                 "only with --gamma sinusoidal")
        return CouplingFunction.load(args.gamma)
    alpha = math.pi * DEFAULT_ALPHA_OVER_PI
    if args.alpha is not None:
        alpha = args.alpha
    elif args.alpha_over_pi is not None:
        if not math.isfinite(math.pi * args.alpha_over_pi):
            raise ParameterError("--alpha-over-pi", args.alpha_over_pi, "must be finite")
        alpha = math.pi * args.alpha_over_pi
    A = DEFAULT_A if args.A is None else args.A
    if not 0 < A <= MAX_SCALE:
        raise ParameterError("--A", A, f"the coupling amplitude must be in (0, {MAX_SCALE:g}]")
    if not math.isfinite(alpha):
        raise ParameterError("--alpha", alpha, "must be finite (radians)")
    return CouplingFunction.sinusoidal(A, alpha)


def check_coupling_options(args: argparse.Namespace) -> None:
    """Validate ``--eps``/``--omega`` with the CLI's spelling of the names."""
    for flag, value in (("--eps", args.eps), ("--omega", args.omega)):
        if not 0 < value <= MAX_SCALE:
            raise ParameterError(flag, value, f"must be a number in (0, {MAX_SCALE:g}]")


def add_parser(subparsers: Any) -> None:
    """Register ``metachron stability``."""
    p = subparsers.add_parser(
        "stability", help=HELP,
        description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n-flagella", type=int, metavar="N",
                   help="number of flagella N_c >= 2 in the ring")
    add_lattice_arguments(p, "the growth rate of every twisted state (m, n) and "
                          "stable_wave_vectors")
    add_gamma_arguments(p)
    p.add_argument("--bc", choices=("periodic",), default="periodic",
                   help="array boundary (twisted states exist on a periodic ring or torus only)")
    p.add_argument("--eps", type=float, default=0.4, help="coupling strength (default 0.4)")
    p.add_argument("--omega", type=float, default=1.1,
                   help="intrinsic angular frequency, nondimensional (default 1.1, the "
                   "paper's; phase-reduce measures 1.117935 on the default grid)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (growth rates for k = 1 .. N_c/2)")
    p.add_argument("--plot", type=output_file, default=None, metavar="FILE.png",
                   help="write Re Lambda(q) for every winding number to this image")
    p.set_defaults(func=run)


def _report(res: StabilityAnalysis, gamma: CouplingFunction, args: argparse.Namespace
            ) -> dict[str, Any]:
    out = res.to_dict(k_max=res.n_flagella // 2)
    A, alpha = gamma.first_harmonic()
    out["parameters"] = {
        "n_flagella": res.n_flagella, "bc": args.bc, "eps": args.eps, "omega": args.omega,
        "gamma": args.gamma, "gamma_cos": list(gamma.cos_coeffs),
        "gamma_sin": list(gamma.sin_coeffs), "first_harmonic_A": A,
        "first_harmonic_alpha": alpha}
    out["has_stable_state"] = res.has_stable_state
    return out


def _table(res: StabilityAnalysis) -> str:
    lines = [f"twisted states of a ring of N_c = {res.n_flagella} (eps = {res.eps:g}, "
             f"omega = {res.omega:g})", f"{'n':>5} {'psi0/pi':>9} {'max Re Lambda':>15}  status"]
    for s in res.states:
        lines.append(f"{s.n:>5d} {s.psi0 / math.pi:>9.4f} {s.max_real:>15.6e}  {s.status}")
    lines.append(f"stable: {res.stable}  ({res.n_stable} states)")
    if res.marginal:
        lines.append(f"marginal: {res.marginal}")
    return "\n".join(lines)


def _save_plot(res: StabilityAnalysis, path: Path) -> None:
    from metachron.plotting.theory import plot_growth_rates

    fig = plot_growth_rates(res)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=figure_format("--plot", path), dpi=120)
    except OSError as exc:  # atomic_path names the file; the reason is its cause's
        reason = exc.__cause__ if isinstance(exc.__cause__, OSError) else exc
        raise ParameterError("--plot", str(path), f"cannot write: {reason.strerror}") from exc


def _carpet_table(res: CarpetStability) -> str:
    lines = [f"twisted states of a {res.lattice.describe()} carpet (eps = {res.eps:g}, "
             f"omega = {res.omega:g})", f"{'m':>5} {'n':>5} {'max Re lambda':>15}  status"]
    for s in res.states:
        lines.append(f"{s.m:>5d} {s.n:>5d} {s.max_real:>15.6e}  {s.status}")
    lines.append(f"stable: {res.stable_wave_vectors}  ({len(res.stable_wave_vectors)} states)")
    return "\n".join(lines)


def _run_carpet(args: argparse.Namespace, lattice: Lattice) -> int:
    """``stability --lattice square|hex``: :func:`metachron.phase.carpet.carpet_stability`."""
    if args.plot is not None:
        raise ParameterError("--plot", str(args.plot), "only for a ring (--n-flagella)")
    gamma = gamma_from_args(args)
    from metachron.phase.carpet import carpet_stability

    res = carpet_stability(lattice, gamma, args.eps, args.omega)

    def report() -> dict[str, Any]:
        A, alpha = gamma.first_harmonic()
        return {**res.to_dict(), "has_stable_state": bool(res.stable_wave_vectors),
                "parameters": {"lattice": lattice.kind, "shape": list(lattice.shape),
                               "bc": list(lattice.bc), "eps": args.eps,
                               "omega": args.omega, "gamma": args.gamma,
                               "gamma_cos": list(gamma.cos_coeffs),
                               "gamma_sin": list(gamma.sin_coeffs),
                               "first_harmonic_A": A, "first_harmonic_alpha": alpha}}

    return _answer(args, report, lambda: _carpet_table(res), bool(res.stable_wave_vectors))


def _answer(args: argparse.Namespace, report: Callable[[], dict[str, Any]],
            table: Callable[[], str], stable: bool) -> int:
    """Print the JSON report or the table; 1 (with a line on stderr) if nothing is stable."""
    if args.json:
        print_json(report())
    else:
        print(table())
    if not stable:
        print("metachron stability: no twisted state is linearly stable for this Gamma",
              file=sys.stderr)
        return 1
    return 0


def run(args: argparse.Namespace) -> int:
    """Run the analysis; returns 0, or 1 if no twisted state is stable."""
    check_coupling_options(args)
    lattice = lattice_from_args(args, args.n_flagella)
    if lattice is not None:
        return _run_carpet(args, lattice)
    if not 2 <= args.n_flagella <= MAX_FLAGELLA:
        raise ParameterError("--n-flagella", args.n_flagella, f"must be in [2, {MAX_FLAGELLA}]")
    if args.plot is not None:
        figure_format("--plot", args.plot)
        check_distinct("--plot", args.plot, None if args.gamma == "sinusoidal" else args.gamma)
        check_writable(args.plot)
    gamma = gamma_from_args(args)
    from metachron.phase.stability import twisted_state_stability

    res = twisted_state_stability(gamma, args.n_flagella, args.eps, args.omega)
    if args.plot is not None:
        _save_plot(res, args.plot)
    return _answer(args, lambda: _report(res, gamma, args), lambda: _table(res),
                   bool(res.has_stable_state))
