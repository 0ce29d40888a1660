"""``metachron demo``: the main job. Simulate a ring of flagella until it synchronizes,
analyse it and write the run file, the analysis and a figure into one folder."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from metachron.cli._common import print_json
from metachron.config import DEFAULT_SCHEME, RunSettings
from metachron.errors import ParameterError
from metachron.io import atomic_path, check_writable, write_run
from metachron.params import ModelParams

#: One-line summary in ``metachron --help``.
HELP = "simulate a periodic array until it synchronizes, analyse it, write a figure"


def add_parser(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    """Register ``demo``."""
    p = subparsers.add_parser(
        "demo",
        help=HELP,
        description="The main job: simulate N_c flagella on a ring (Eq. 1, paper parameters) "
        "from random phases, measure the delays tau_j(t), the frequency and the state, and write "
        "OUT/run.nc, OUT/analysis.json and OUT/array.png (snapshot and kymograph).",
    )
    p.add_argument(
        "--out", type=Path, default=Path("demo-output"), help="output folder (default demo-output)"
    )
    p.add_argument("--n-flagella", type=int, default=30, help="number of flagella (default 30)")
    p.add_argument(
        "--t-end",
        type=float,
        default=80.0,
        help="simulated time, in the nondimensional time units of Eq. (1); in-phase states "
        "settle by t ~ 10, metachronal waves by t ~ 80 (default 80)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=4,
        help="seed of the initial phases (default 4: a metachronal wave, n = 1)",
    )
    p.add_argument("--dt", type=float, default=4e-3,
                   help="sbdf2 time step (default 4e-3, as in ensemble: half the cost of "
                   "simulate's 2e-3, accuracy in docs/benchmarks.md)")
    p.add_argument("--json", action="store_true", help="print the analysis as one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``demo``."""
    params = ModelParams(n_flagella=args.n_flagella, bc="periodic", seed=args.seed)
    out: Path = args.out
    RunSettings(t_end=args.t_end, dt=args.dt)  # finite and > 0, before any output
    from metachron.model import ArrayModel
    from metachron.observables import analyze
    from metachron.schemes import get_scheme
    from metachron.simulate import simulate
    from metachron.timegrid import check_recording

    get_scheme(DEFAULT_SCHEME).check_dt(ArrayModel(params), args.dt)
    if args.t_end < 5 * args.dt:  # it records every 5 steps: fewer would leave one frame
        raise ParameterError("--t-end", args.t_end, f"must be at least 5 dt = {5 * args.dt:g}")
    check_recording(args.t_end, args.dt, 5 * args.dt)  # before the folder is made
    check_writable(out / "run.nc")
    print(
        f"simulating N_c = {params.n_flagella} flagella on a ring to t = {args.t_end:g} ...",
        file=sys.stderr,
    )
    result = simulate(params, args.t_end, dt=args.dt, record_every=5 * args.dt, progress=None)
    ds = result.to_dataset()
    analysis = analyze(ds)
    write_run(ds, out / "run.nc")
    summary = {**analysis.to_dict(), "wall_seconds": result.diagnostics["wall_seconds"]}
    with atomic_path(out / "analysis.json") as tmp:
        tmp.write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
    from metachron.plotting.array import array_figure

    fig = array_figure(ds, snapshot=min(40.0, float(ds.time[-1])), delays=analysis.delays)
    with atomic_path(out / "array.png") as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    if args.json:
        print_json(summary)
    else:
        n = analysis.winding_number
        print(
            f"state: {analysis.state}"
            + (f" (winding number n = {n})" if n else "")
            + f"; omega = {analysis.omega:.4f}; tau_s = {analysis.tau_s:.5f}"
            + (f" (Eq. 7 predicts {analysis.predicted_tau_s:.5f})" if n else "")
            + f"; converged: {analysis.converged}"
            + (f" at t = {analysis.t_converged:.1f}" if analysis.converged else "")
        )
        print(
            f"wrote {out}/run.nc, {out}/analysis.json, {out}/array.png "
            f"({result.diagnostics['wall_seconds']:.1f} s of simulation)"
        )
    return 0
