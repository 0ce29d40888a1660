"""``metachron chevron``: a chevron of an open chain as an exact periodic orbit, and its stability.

Simulates the open chain of ``--n-flagella`` flagella from the seeded initial condition (Eq. 4)
to ``--t-start``, then finds the periodic orbit of the whole chain nearby by Newton-Krylov
shooting on the sbdf2 flow map (``--steps`` steps per period, a phase condition, the period as
an unknown) and its ``--multipliers`` leading Floquet multipliers by Arnoldi. With
``--interface LIST`` it also finds the chevron with the interface at each listed pair (1-based
first pair of the second domain; guesses re-timed from the first orbit) and its multipliers.
``stable``: every multiplier but the trivial one inside the unit circle.
Exit status 0 on success, 2 for bad input.
"""

from __future__ import annotations

import argparse
from typing import Any

from metachron.cli._common import plain_text
from metachron.errors import ParameterError

#: One-line summary in ``metachron --help``.
HELP = "chevrons of open chains as periodic orbits and their Floquet multipliers"

#: Largest chain: every Newton step costs tens of periods of the whole chain.
MAX_CHAIN = 200


def add_parser(subparsers: Any) -> None:
    """Register ``metachron chevron``."""
    p = subparsers.add_parser(
        "chevron", help=HELP,
        description=plain_text(__doc__), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n-flagella", type=int, required=True, metavar="N",
                   help=f"number of flagella N_c in the open chain, 3 <= N <= {MAX_CHAIN}")
    p.add_argument("--seed", type=int, default=0, help="seed of the initial phases (default 0)")
    p.add_argument("--eps", type=float, default=0.4, help="coupling strength (default 0.4)")
    p.add_argument("--c", type=float, default=1.5, help="advection speed (default 1.5)")
    p.add_argument("--length", type=float, default=12.0, help="flagellum length (default 12)")
    p.add_argument("--dx", type=float, default=0.15, help="grid spacing (default 0.15)")
    p.add_argument("--t-start", type=float, default=100.0, metavar="T",
                   help="simulated time (time units) before shooting (default 100)")
    p.add_argument("--steps", type=int, default=300, metavar="M",
                   help="sbdf2 steps per period of the flow map (default 300, dt about 4e-3)")
    p.add_argument("--multipliers", type=int, default=8, metavar="K",
                   help="leading Floquet multipliers to compute (default 8)")
    p.add_argument("--interface", default=None, metavar="LIST",
                   help="comma-separated interface pairs to find chevrons at, e.g. 5,10,15")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def _targets(text: str | None, n_flagella: int) -> list[int]:
    if text is None:
        return []
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise ParameterError("--interface", text, "comma-separated integers") from None
    for v in values:
        if not 2 <= v <= n_flagella - 1:
            raise ParameterError("--interface", v, f"must be in [2, {n_flagella - 1}]")
    return values


def _row(orbit: Any, multipliers: Any, leading: complex) -> dict[str, Any]:
    return {
        "omega": orbit.omega, "period": orbit.period, "residual": orbit.residual,
        "newton_residuals": list(orbit.residuals), "state": orbit.state,
        "chevron_index": orbit.chevron_index, "interface_from_end": orbit.interface,
        "tau_s": float(orbit.tau.mean()), "tau": orbit.tau.tolist(),
        "multipliers": [[float(m.real), float(m.imag)] for m in multipliers],
        "leading_multiplier_abs": abs(leading), "stable": abs(leading) < 1.0,
    }


def run(args: argparse.Namespace) -> int:
    """Run ``metachron chevron``."""
    from metachron.params import ModelParams

    if not 3 <= args.n_flagella <= MAX_CHAIN:
        raise ParameterError("--n-flagella", args.n_flagella, f"must be in [3, {MAX_CHAIN}]")
    params = ModelParams(n_flagella=args.n_flagella, bc="open", c=args.c, eps=args.eps,
                         length=args.length, dx=args.dx, seed=args.seed)
    if params.eps <= 0:  # uncoupled flagella: no chevron, no common period
        raise ParameterError("eps", args.eps, "must be > 0: a chevron needs coupled flagella")
    if not 0 < args.t_start <= 1e4:
        raise ParameterError("--t-start", args.t_start, "must be in (0, 1e4]")
    if not 16 <= args.steps <= 10**5:
        raise ParameterError("--steps", args.steps, "must be in [16, 1e5]")
    size = args.n_flagella * round(args.length / args.dx)
    if not 1 <= args.multipliers <= min(50, size - 2):
        raise ParameterError("--multipliers", args.multipliers, "must be in [1, 50]")
    targets = _targets(args.interface, args.n_flagella)

    from metachron.cli._common import print_json
    from metachron.finite.chevron import (
        FlowMap,
        floquet_multipliers,
        leading_nontrivial,
        scan_interfaces,
        shoot,
        simulated_start,
    )

    h, period = simulated_start(params, t_end=args.t_start)
    flow = FlowMap(params, steps=args.steps)
    orbit = shoot(flow, h, period)
    mu = floquet_multipliers(flow, orbit, args.multipliers)
    out: dict[str, Any] = {"n_flagella": args.n_flagella, "seed": args.seed, "eps": args.eps,
                           "c": args.c, "length": args.length, "dx": args.dx,
                           "steps_per_period": args.steps, "scheme": "sbdf2",
                           **_row(orbit, mu, leading_nontrivial(mu))}
    scans = scan_interfaces(flow, orbit, targets, args.multipliers)
    out["interfaces"] = [{"target": r.target, **_row(r.orbit, r.multipliers, r.leading)}
                         for r in scans]
    if args.json:
        print_json(out)
        return 0
    print(f"open chain N_c = {args.n_flagella}, seed {args.seed}: {orbit.state} at pair "
          f"{orbit.chevron_index}, omega = {orbit.omega:.8g}, closure {orbit.residual:.2g}, "
          f"leading |mu| = {out['leading_multiplier_abs']:.6f} "
          f"({'stable' if out['stable'] else 'unstable'})")
    for r in out["interfaces"]:
        print(f"  interface {r['target']}: {r['state']} at {r['chevron_index']}, omega = "
              f"{r['omega']:.8g}, leading |mu| = {r['leading_multiplier_abs']:.6f} "
              f"({'stable' if r['stable'] else 'unstable'})")
    return 0
