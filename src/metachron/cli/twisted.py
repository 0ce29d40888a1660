"""``metachron twisted``: exact twisted states of a ring at finite coupling and their stability.

One state (``--winding n``, ``--eps E``): the periodic orbit ``h_{j+1}(xi, t) = h_j(xi, t +
tau)``, ``psi_0 = omega tau = 2 pi n / N_c``, of Eq. (1) by harmonic balance in time, its
closure in the simulator (sbdf2 over one period) and the leading Floquet exponent of every
Bloch block ``k`` (Hill's method). ``stable``: every growth rate below 1e-8 omega.

Branches (``--winding 0:K`` and/or ``--eps A:B:STEPS``): each winding number continued in
``eps`` by pseudo-arclength, with ``omega``, ``max_growth_rate`` and ``stable`` on the grid
``(n, eps)`` written to ``--out`` (netCDF) and optionally plotted (``--plot``).
Exit status 0 on success, 2 for bad input or no convergence.
"""

from __future__ import annotations

import argparse
import math
import shlex
from pathlib import Path
from typing import Any

from metachron.cli._common import figure_format, plain_text
from metachron.errors import ParameterError

#: One-line summary in ``metachron --help``.
HELP = "exact twisted states at finite coupling and their Floquet stability"

#: Most grid points of a branch computation (windings x eps values).
MAX_BRANCH_POINTS = 2000
#: Largest ring: the Bloch spectrum solves N_c/2 + 1 blocks (about 0.3 s each on the paper's
#: grid), so 1000 flagella take a few minutes per state.
MAX_RING = 1000


def add_parser(subparsers: Any) -> None:
    """Register ``metachron twisted``."""
    p = subparsers.add_parser(
        "twisted", help=HELP,
        description=plain_text(__doc__), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n-flagella", type=int, required=True, metavar="N",
                   help="number of flagella N_c >= 2 in the ring")
    p.add_argument("--winding", default="1", metavar="n|A:B",
                   help="winding number n (-N_c/2 < n <= N_c/2) or a range A:B (default 1)")
    p.add_argument("--eps", default="0.4", metavar="E|A:B:STEPS",
                   help="coupling strength, or A:B:STEPS for a branch (default 0.4)")
    p.add_argument("--c", type=float, default=1.5, help="advection speed (default 1.5)")
    p.add_argument("--length", type=float, default=12.0, help="flagellum length (default 12)")
    p.add_argument("--dx", type=float, default=0.15, help="grid spacing (default 0.15)")
    p.add_argument("--harmonics", type=int, default=None, metavar="K",
                   help="highest harmonic K (default: by the convergence test, tail < 1e-12)")
    p.add_argument("--closure-steps", type=int, default=4096, metavar="S",
                   help="sbdf2 steps per period of the closure check, at least (raised where "
                   "the scheme's stable dt needs more; default 4096)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", type=Path, default=None, metavar="FILE.nc",
                   help="write the waveform over one period (one state) or the branches")
    p.add_argument("--plot", type=Path, default=None, metavar="FILE.png",
                   help="branches only: omega(eps) per winding, stable parts solid")
    p.set_defaults(func=run)


def _int_range(text: str) -> list[int]:
    try:
        if ":" in text:
            a, b = (int(v) for v in text.split(":"))
            if b < a:
                raise ValueError
            return list(range(a, b + 1))
        return [int(text)]
    except ValueError:
        raise ParameterError("--winding", text, "must be an integer n or a range A:B with "
                             "A <= B") from None


def _eps_values(text: str) -> list[float]:
    try:
        if ":" in text:
            a_s, b_s, n_s = text.split(":")
            a, b, n = float(a_s), float(b_s), int(n_s)
            if not (math.isfinite(a) and math.isfinite(b) and a <= b and 1 <= n <= 1000):
                raise ValueError
            return [a + (b - a) * i / max(n - 1, 1) for i in range(n)] if n > 1 else [a]
        value = float(text)
        if not math.isfinite(value):
            raise ValueError
        return [value]
    except ValueError:
        raise ParameterError("--eps", text, "must be a number E or A:B:STEPS with A <= B and "
                             "1 <= STEPS <= 1000") from None


def _check(args: argparse.Namespace, windings: list[int], eps: list[float]) -> None:
    from metachron.finite.twisted import check_harmonics, check_winding
    from metachron.params import ModelParams

    if not 2 <= args.n_flagella <= MAX_RING:
        raise ParameterError("--n-flagella", args.n_flagella, f"must be in [2, {MAX_RING}] "
                             "(one Bloch block per k)")
    for e in (eps[0], eps[-1]):
        ModelParams(n_flagella=args.n_flagella, bc="periodic", c=args.c, eps=e,
                    length=args.length, dx=args.dx)
    for n in windings:
        check_winding(args.n_flagella, n)
    check_harmonics(args.harmonics)
    if not 16 <= args.closure_steps <= 10**6:
        raise ParameterError("--closure-steps", args.closure_steps, "must be in [16, 1e6]")
    if len(windings) * len(eps) > MAX_BRANCH_POINTS:
        raise ParameterError("--winding/--eps", f"{len(windings)} x {len(eps)} points",
                             f"at most {MAX_BRANCH_POINTS} (windings x eps values)")


def _single(args: argparse.Namespace, winding: int, eps: float, command: str) -> int:
    from metachron.cli._common import print_json
    from metachron.finite.bloch import bloch_spectrum
    from metachron.finite.output import FORMAT_VERSION, state_dataset
    from metachron.finite.twisted import closure_error, closure_steps, twisted_state
    from metachron.io import write_dataset

    state = twisted_state(args.n_flagella, winding, eps=eps, c=args.c, length=args.length,
                          dx=args.dx, n_harmonics=args.harmonics)
    spec = bloch_spectrum(state)
    steps = closure_steps(state, args.closure_steps)
    closure = closure_error(state, steps)
    if args.out is not None:
        write_dataset(state_dataset(state, spec, closure, command), args.out)
    out = {
        "format_version": FORMAT_VERSION, **state.to_dict(), "closure_error": closure,
        "closure_steps_per_period": steps, "bloch": spec.to_list(),
        "max_growth_rate": spec.max_growth_rate, "critical_k": spec.critical_k,
        "stable": spec.stable, "stable_tolerance": spec.tolerance,
        "neutral_exponent_abs": abs(spec.neutral), "n_neutral": spec.n_neutral,
    }
    if args.json:
        print_json(out)
    else:
        print(f"twisted state N_c = {args.n_flagella}, n = {winding}, eps = {eps:g}: "
              f"omega = {state.omega:.10g}, T = {state.period:.10g}, tau = {state.tau:.6g}, "
              f"K = {state.n_harmonics}\nclosure error (sbdf2, {steps} steps) = "
              f"{closure:.3g}\nmax growth rate = {spec.max_growth_rate:.6g} (k = "
              f"{spec.critical_k}): {'stable' if spec.stable else 'unstable'}")
    return 0


def _branches(args: argparse.Namespace, windings: list[int], eps: list[float],
              command: str) -> int:
    import numpy as np

    from metachron.cli._common import print_json
    from metachron.finite.bloch import STABLE_TOL, bloch_spectrum
    from metachron.finite.continuation import branch
    from metachron.finite.output import FORMAT_VERSION, branches_dataset
    from metachron.io import write_dataset

    grid = np.asarray(eps)
    omega = np.full((len(windings), grid.size), np.nan)
    growth = np.full_like(omega, np.nan)
    crit = np.full(omega.shape, -1, dtype=np.int64)
    folds: dict[int, tuple[float, ...]] = {}
    for i, n in enumerate(windings):
        br = branch(args.n_flagella, n, grid, c=args.c, length=args.length, dx=args.dx,
                    n_harmonics=args.harmonics)
        folds[n] = br.folds
        for j, st in enumerate(br.states):
            spec = bloch_spectrum(st)
            omega[i, j], growth[i, j], crit[i, j] = (st.omega, spec.max_growth_rate,
                                                     spec.critical_k)
    tol = STABLE_TOL * omega
    attrs = {"n_flagella": args.n_flagella, "c": args.c, "length": args.length, "dx": args.dx,
             "stable_tolerance_relative": STABLE_TOL}
    if args.out is not None:
        write_dataset(branches_dataset(windings, grid, omega, growth, growth < tol, crit, folds,
                                       attrs, command), args.out)
    if args.plot is not None:
        _plot(windings, grid, omega, growth < tol, args.n_flagella, args.plot)
    out = {"format_version": FORMAT_VERSION, **attrs, "windings": windings,
           "eps": grid.tolist(), "omega": omega.tolist(), "max_growth_rate": growth.tolist(),
           "stable": (growth < tol).tolist(), "critical_k": crit.tolist(),
           "folds": {str(k): list(v) for k, v in folds.items()}}
    if args.json:
        print_json(out)
    else:
        for i, n in enumerate(windings):
            band = [f"{e:g}" for e, s in zip(grid, growth[i] < tol[i], strict=True) if s]
            print(f"n = {n}: omega {omega[i, 0]:.6g} .. {omega[i, -1]:.6g}; stable at eps = "
                  f"{', '.join(band) or 'none'}")
    return 0


def _plot(windings: list[int], eps: Any, omega: Any, stable: Any, n_flagella: int,
          path: Path) -> None:
    import numpy as np
    from matplotlib.figure import Figure

    from metachron.io import atomic_path

    fig = Figure(figsize=(6, 4))  # no pyplot: no global figure or backend is touched
    ax = fig.add_subplot()
    for i, n in enumerate(windings):
        line = ax.plot(eps, omega[i], ":", lw=1)[0]
        solid = np.where(stable[i], omega[i], np.nan)
        ax.plot(eps, solid, "-", color=line.get_color(), lw=2, label=f"n = {n}")
    ax.set_xlabel("eps")
    ax.set_ylabel("omega")
    ax.set_title(f"twisted states, ring of N_c = {n_flagella} (solid: stable)")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    with atomic_path(path) as tmp:  # removed if the write fails; never a partial figure
        fig.savefig(tmp, format=figure_format("--plot", path), dpi=120)


def _command(args: argparse.Namespace) -> str:
    """The command line that reproduces this computation (for the files' provenance)."""
    parts = ["metachron", "twisted", "--n-flagella", str(args.n_flagella), "--winding",
             args.winding, "--eps", args.eps, "--c", repr(args.c), "--length", repr(args.length),
             "--dx", repr(args.dx), "--closure-steps", str(args.closure_steps)]
    if args.harmonics is not None:
        parts += ["--harmonics", str(args.harmonics)]
    return " ".join(shlex.quote(p) for p in parts)


def run(args: argparse.Namespace) -> int:
    """Compute one state or the branches; returns the exit status."""
    from metachron.io import check_writable

    windings = _int_range(args.winding)
    eps = _eps_values(args.eps)
    _check(args, windings, eps)
    single = len(windings) == 1 and ":" not in args.eps
    if args.plot is not None and single:
        raise ParameterError("--plot", str(args.plot), "only with a branch (--winding A:B or "
                             "--eps A:B:STEPS)")
    if args.plot is not None:
        figure_format("--plot", args.plot)
    for path in (args.out, args.plot):
        if path is not None:
            check_writable(path)
    command = _command(args)
    if single:
        return _single(args, windings[0], eps[0], command)
    return _branches(args, windings, eps, command)
