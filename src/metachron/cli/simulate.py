"""``metachron simulate``: run Eq. (1) and write a run file."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from metachron.cli._common import (
    add_model_arguments,
    complete_geometry,
    model_overrides,
    output_file,
    print_json,
)
from metachron.config import DEFAULT_SCHEME, SCHEME_NAMES, RunSettings, load_config
from metachron.errors import MetachronError
from metachron.io import (
    check_distinct,
    check_writable,
    checkpoint_path_for,
    frame_log_path_for,
    read_run,
    write_run,
)
from metachron.params import ModelParams

#: One-line summary in ``metachron --help``.
HELP = "simulate an array of flagella (Eq. 1) and write a netCDF run file"


def add_parser(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    """Register ``simulate``."""
    p = subparsers.add_parser(
        "simulate",
        help=HELP,
        description="Simulate Eq. (1) for N_c coupled flagella and write a netCDF run file. "
        "Options override a --config TOML file, which overrides the paper's defaults.",
    )
    add_model_arguments(p)
    r = p.add_argument_group("run")
    d = RunSettings()
    r.add_argument(
        "--t-end",
        type=float,
        help=f"final time, in the nondimensional time units of Eq. (1) (default {d.t_end:g})",
    )
    r.add_argument(
        "--dt",
        type=float,
        help="time step, same units (default: the scheme's; paper 1e-5, sbdf2 2e-3, the "
        "accurate choice for a single run; demo and ensemble use 4e-3, half the cost, "
        "accuracy in docs/benchmarks.md)",
    )
    r.add_argument(
        "--scheme", choices=SCHEME_NAMES, help=f"time-stepper (default {DEFAULT_SCHEME})"
    )
    r.add_argument(
        "--record-every",
        type=float,
        help="recording interval in time units, a multiple of dt (default: nearest 0.05)",
    )
    r.add_argument(
        "--checkpoint-every",
        type=float,
        help="write a checkpoint RUN.checkpoint.npz this often (time units)",
    )
    r.add_argument(
        "--resume",
        action="store_true",
        help="continue from the checkpoint beside --out, if there is one",
    )
    r.add_argument(
        "--initial",
        type=Path,
        metavar="RUN.nc",
        help="start from the last frame of this run file instead of Eq. (4)",
    )
    p.add_argument(
        "--config", type=Path, metavar="FILE.toml", help="TOML file with [model] and [run] tables"
    )
    p.add_argument(
        "--out",
        "-o",
        type=output_file,
        required=True,
        metavar="RUN.nc",
        help="output run file (written when the run is complete)",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object with parameters, scheme, dt, steps, wall_seconds",
    )
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="show a progress bar (default: on a terminal)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``simulate``."""
    model_fields, run_fields = load_config(args.config) if args.config else ({}, {})
    model_fields.update(model_overrides(args))
    for key in ("t_end", "dt", "scheme", "record_every", "checkpoint_every"):
        if getattr(args, key) is not None:
            run_fields[key] = getattr(args, key)
    params = ModelParams.from_dict(complete_geometry(model_fields))
    settings = RunSettings(**run_fields)
    if args.resume and settings.checkpoint_every is None:
        raise MetachronError("--resume needs --checkpoint-every (the checkpoint interval)")
    check_distinct("--out", args.out, args.initial, args.config)
    # the numerical stack, once the options are valid
    from metachron.simulate import simulate
    from metachron.timegrid import check_recording, default_record_every

    dt = settings.resolved_dt
    check_recording(settings.t_end, dt, settings.record_every or default_record_every(dt))
    check_writable(args.out)
    initial = None
    if args.initial is not None:
        initial = read_run(args.initial)["h"].values[-1]
    checkpoint = checkpoint_path_for(args.out) if settings.checkpoint_every else None

    result = simulate(
        params,
        settings.t_end,
        scheme=settings.scheme,
        dt=settings.dt,
        record_every=settings.record_every,
        initial_state=initial,
        checkpoint=checkpoint,
        checkpoint_every=settings.checkpoint_every,
        resume=args.resume,
        progress=args.progress,
    )
    write_run(result.to_dataset(), args.out)
    if checkpoint is not None:
        checkpoint.unlink(missing_ok=True)
        frame_log_path_for(checkpoint).unlink(missing_ok=True)
    if args.json:
        print_json(
            {
                "params": params.to_dict(),
                "scheme": result.scheme,
                "dt": result.dt,
                "steps": result.steps,
                "t_end": result.steps * result.dt,
                "record_every": result.record_every,
                "frames": len(result.times),
                "resumed_from_step": result.diagnostics["resumed_from_step"],
                "wall_seconds": result.diagnostics["wall_seconds"],
                "out": str(args.out),
            }
        )
    else:
        print(
            f"wrote {args.out}: N_c = {params.n_flagella} ({params.geometry.describe()}), "
            f"t = 0..{result.steps * result.dt:g}, "
            f"{result.steps} steps of {result.scheme} dt = {result.dt:g}, "
            f"{result.diagnostics['wall_seconds']:.1f} s",
            file=sys.stderr,
        )
    return 0
