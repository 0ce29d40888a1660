"""``metachron phase-model``: ensembles of the phase model Eq. (phase-main-2).

Runs ``--samples`` random initial conditions for each ``--n-flagella`` value and reports the
final states: winding numbers ``q`` (ring; ``psi_0 = 2 pi q / N_c``, i.e. the paper's ``n``
in Eq. 7) or chevrons (chain). With ``--out`` the per-sample results and the per-``N_c``
statistics (share of ``q != 0`` with 95 % Wilson bounds, Gaussian fit ``P(q) ~ exp(-k q^2)``)
are written to one netCDF file.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from metachron.cli.phase_model_robust import (
    add_robustness_arguments,
    check_robustness_options,
    is_stochastic,
    run_stochastic,
)
from metachron.cli.stability import add_gamma_arguments, check_coupling_options, gamma_from_args
from metachron.ensemble.spec import MAX_SAMPLES
from metachron.errors import ParameterError
from metachron.io import check_writable
from metachron.params import MAX_FLAGELLA
from metachron.phase.phase_model import run_ensemble
from metachron.phase.twisted import winding_statistics

PER_SAMPLE = ("winding", "state", "converged", "t_final", "chevron_position", "seed")


def add_parser(subparsers: Any) -> None:
    """Register ``metachron phase-model``."""
    p = subparsers.add_parser(
        "phase-model", help="phase-model ensembles from random initial phases",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n-flagella", type=int, nargs="+", required=True, metavar="N",
                   help="one or more array sizes N_c >= 2")
    p.add_argument("--samples", type=int, default=100, help="samples per N_c (default 100)")
    p.add_argument("--seed", type=int, default=0, help="master seed (default 0)")
    p.add_argument("--bc", choices=("periodic", "open"), default="periodic",
                   help="array boundary (default periodic)")
    add_gamma_arguments(p)
    p.add_argument("--eps", type=float, default=0.4, help="coupling strength (default 0.4)")
    p.add_argument("--omega", type=float, default=1.1, help="intrinsic frequency (default 1.1)")
    p.add_argument("--t-max", type=float, default=20000.0,
                   help="largest integration time, nondimensional (default 20000)")
    p.add_argument("--tol", type=float, default=1e-6,
                   help="converged when max|dpsi/dt| < tol*eps*omega (default 1e-6)")
    add_robustness_arguments(p)
    p.add_argument("--out", type=Path, default=None, metavar="FILE.nc",
                   help="write per-sample results and statistics to this netCDF file")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=run)


def _check(args: argparse.Namespace) -> None:
    bad = [n for n in args.n_flagella if not 2 <= n <= MAX_FLAGELLA]
    if bad:
        raise ParameterError("--n-flagella", bad[0], f"every N_c must be in [2, {MAX_FLAGELLA}]")
    if not 1 <= args.samples <= MAX_SAMPLES:
        raise ParameterError("--samples", args.samples, f"must be in [1, {MAX_SAMPLES}]")
    if not 0 <= args.seed < 2**63:
        raise ParameterError("--seed", args.seed, "must be an integer in [0, 2**63)")
    if not (math.isfinite(args.t_max) and args.t_max > 0):
        raise ParameterError("--t-max", args.t_max, "must be a finite number > 0")
    if not (math.isfinite(args.tol) and args.tol > 0):
        raise ParameterError("--tol", args.tol, "must be a finite number > 0")
    check_coupling_options(args)
    check_robustness_options(args)
    if args.out is not None:
        check_writable(args.out)


def _combined(ensembles: dict[int, xr.Dataset], bc: str) -> xr.Dataset:
    """Per-sample results of every size on dim ``run``; statistics on dim ``size``."""
    parts = []
    for n, ds in ensembles.items():
        data = {name: ("run", ds[name].values) for name in (*PER_SAMPLE, "sample")}
        data["n_flagella"] = ("run", np.full(ds.sizes["sample"], n))
        parts.append(xr.Dataset(data))
    out = xr.concat(parts, dim="run")
    if bc == "periodic":
        out = out.merge(winding_statistics(ensembles).rename({"n_flagella": "size"}))
    first = next(iter(ensembles.values()))
    out.attrs = {k: v for k, v in first.attrs.items() if k != "n_flagella"}
    return out


def _write(ds: xr.Dataset, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        ds.to_netcdf(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise ParameterError("--out", str(path), f"cannot write: {exc}") from exc


def _summary(n: int, ds: xr.Dataset) -> dict[str, Any]:
    entry: dict[str, Any] = {"n_flagella": n, "states": dict(Counter(ds["state"].values.tolist())),
                             "max_t_final": float(ds["t_final"].max())}
    if ds.attrs["bc"] == "periodic":
        entry["winding_counts"] = {str(k): v for k, v in
                                   sorted(Counter(ds["winding"].values.tolist()).items())}
    else:
        entry["mean_chevron_position"] = float(np.nanmean(ds["chevron_position"].values)) \
            if np.isfinite(ds["chevron_position"].values).any() else None
    return entry


def run(args: argparse.Namespace) -> int:
    """Run the ensembles; returns 0 (1 if some sample did not converge)."""
    _check(args)
    gamma = gamma_from_args(args)
    if is_stochastic(args):
        return run_stochastic(args, gamma, _write)
    ensembles = {
        n: run_ensemble(n, args.samples, gamma, bc=args.bc, eps=args.eps, omega=args.omega,
                        seed=args.seed, t_max=args.t_max, tol=args.tol,
                        asymmetry=args.asymmetry)
        for n in args.n_flagella
    }
    if args.out is not None:
        _write(_combined(ensembles, args.bc), args.out)
    summary = [_summary(n, ds) for n, ds in ensembles.items()]
    if args.bc == "periodic":
        stats = winding_statistics(ensembles)
        for entry in summary:
            row = stats.sel(n_flagella=entry["n_flagella"])
            for name in ("share_nonzero", "share_low", "share_high", "k", "k_stderr"):
                value = float(row[name])
                entry[name] = value if math.isfinite(value) else None
    if args.json:
        print(json.dumps({"bc": args.bc, "samples": args.samples, "seed": args.seed,
                          "results": summary}))
    else:
        for entry in summary:
            print(entry)
    converged = all(bool(ds["converged"].all()) for ds in ensembles.values())
    return 0 if converged else 1
