"""``metachron phase-model``: ensembles of the phase model (Eq. 24), in :data:`DESCRIPTION`."""

from __future__ import annotations

import argparse
import math
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from metachron.cli._common import (
    add_lattice_arguments,
    lattice_from_args,
    output_file,
    print_json,
)
from metachron.cli.phase_model_robust import (
    add_robustness_arguments,
    check_robustness_options,
    is_stochastic,
    run_stochastic,
)
from metachron.cli.stability import add_gamma_arguments, check_coupling_options, gamma_from_args
from metachron.config import MAX_SAMPLES
from metachron.errors import ParameterError
from metachron.io import check_distinct, check_writable, write_dataset
from metachron.params import MAX_FLAGELLA

if TYPE_CHECKING:
    import xarray as xr

    from metachron.phase.coupling_function import CouplingFunction

PER_SAMPLE = ("winding", "state", "converged", "t_final", "chevron_position", "seed")

#: What ``metachron phase-model --help`` says (plain text: the help shows it as written).
DESCRIPTION = """\
Run SAMPLES random initial conditions of the phase model (Eq. 24) for each --n-flagella value
and report the final states: winding numbers q on a ring (psi_0 = 2 pi q / N_c; q is the
paper's n of Eq. 7) or chevrons on a chain. With --out, the per-sample results and the
statistics per N_c (share of q != 0 with 95 % Wilson bounds, Gaussian fit P(q) ~ exp(-k q^2))
are written to one netCDF file. With --lattice square|hex --shape RxC[,RxC...]: the carpet
phase model from the initial phases of `metachron ensemble --lattice` with the same --seed,
the final state of every sample (in-phase, plane-wave, defects, unsynchronized), the counts of
its wave vectors [m, n] and the linearly stable ones (docs/guide/carpets.md). Exit status 0,
or 1 if some sample did not converge by --t-max."""

#: One-line summary in ``metachron --help``.
HELP = "phase-model ensembles from random initial phases"


def add_parser(subparsers: Any) -> None:
    """Register ``metachron phase-model``."""
    p = subparsers.add_parser(
        "phase-model", help=HELP,
        description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n-flagella", type=int, nargs="+", metavar="N",
                   help="one or more array sizes N_c >= 2")
    add_lattice_arguments(p, "the basin statistics of the wave vectors (m, n)")
    p.add_argument("--samples", type=int, default=100, help="samples per N_c (default 100)")
    p.add_argument("--seed", type=int, default=0, help="master seed (default 0)")
    p.add_argument("--bc", choices=("periodic", "open"), default="periodic",
                   help="array boundary (default periodic)")
    add_gamma_arguments(p)
    p.add_argument("--eps", type=float, default=0.4, help="coupling strength (default 0.4)")
    p.add_argument("--omega", type=float, default=1.1,
                   help="intrinsic angular frequency (default 1.1, the paper's; phase-reduce "
                   "measures 1.117935 on the default grid)")
    p.add_argument("--t-max", type=float, default=20000.0,
                   help="largest integration time, nondimensional (default 20000)")
    p.add_argument("--tol", type=float, default=1e-6,
                   help="converged when max|dpsi/dt| < tol*eps*omega (default 1e-6)")
    add_robustness_arguments(p)
    p.add_argument("--out", type=output_file, default=None, metavar="FILE.nc",
                   help="write per-sample results and statistics to this netCDF file")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=run)


def _check(args: argparse.Namespace) -> None:
    if args.lattice != "chain":
        _check_carpet(args)
        return
    lattice_from_args(args, args.n_flagella)
    repeated = sorted({n for n in args.n_flagella if args.n_flagella.count(n) > 1})
    if repeated:  # as ensemble refuses 10,10: a silent merge would hide a typo
        raise ParameterError("--n-flagella", repeated[0], "each N_c may be given only once")
    bad = [n for n in args.n_flagella if not 2 <= n <= MAX_FLAGELLA]
    if bad:
        raise ParameterError("--n-flagella", bad[0], f"every N_c must be in [2, {MAX_FLAGELLA}]")
    _check_run_options(args, robustness=True)


def _check_carpet(args: argparse.Namespace) -> None:
    """Validate ``--lattice square|hex --shape RxC[,RxC...]`` and the options a carpet takes."""
    from metachron.ensemble.parsing import parse_shape_list

    if args.n_flagella is not None:
        raise ParameterError("--n-flagella", " ".join(map(str, args.n_flagella)),
                             f"not with --lattice {args.lattice}: give --shape ROWSxCOLS")
    if args.shape is None:
        raise ParameterError("--shape", None, f"is required with --lattice {args.lattice}")
    for flag in ("noise", "freq_spread", "asymmetry"):
        if getattr(args, flag) != 0:
            raise ParameterError(f"--{flag.replace('_', '-')}", getattr(args, flag),
                                 "must be 0 on a carpet (implemented for 1D arrays)")
    for shape in parse_shape_list(args.shape):  # each carpet, and eps below its limit
        lattice_from_args(argparse.Namespace(**{**vars(args), "shape": f"{shape[0]}x{shape[1]}"}),
                          None)
    _check_run_options(args, robustness=False)


def _check_run_options(args: argparse.Namespace, *, robustness: bool) -> None:
    """The options of a run shared by 1D arrays and carpets: samples, seed, times, coupling,
    (1D only) noise/disorder/asymmetry, and the output file."""
    if not 1 <= args.samples <= MAX_SAMPLES:
        raise ParameterError("--samples", args.samples, f"must be in [1, {MAX_SAMPLES}]")
    if not 0 <= args.seed < 2**63:
        raise ParameterError("--seed", args.seed, "must be an integer in [0, 2**63)")
    if not (math.isfinite(args.t_max) and args.t_max > 0):
        raise ParameterError("--t-max", args.t_max, "must be a finite number > 0")
    if not (math.isfinite(args.tol) and args.tol > 0):
        raise ParameterError("--tol", args.tol, "must be a finite number > 0")
    check_coupling_options(args)
    if robustness:
        check_robustness_options(args)
    if args.out is not None:
        check_distinct("--out", args.out, None if args.gamma == "sinusoidal" else args.gamma)
        check_writable(args.out)


def _run_carpets(args: argparse.Namespace, gamma: CouplingFunction) -> int:
    """``phase-model --lattice square|hex``: every shape's basin, from the ensemble's seeds."""
    import pandas as pd

    from metachron.ensemble.carpet_stats import carpet_statistics
    from metachron.ensemble.parsing import parse_shape_list
    from metachron.ensemble.spec import carpet_seed
    from metachron.lattice import Lattice
    from metachron.phase.carpet import carpet_basin, carpet_stability

    rows, results = [], []
    for shape in parse_shape_list(args.shape):
        lattice = Lattice(args.lattice, shape, args.bc)
        seeds = [carpet_seed(args.seed, shape, args.bc, k) for k in range(args.samples)]
        basin = carpet_basin(lattice, gamma, seeds, eps=args.eps, omega=args.omega,
                             t_max=args.t_max, tol=args.tol)
        text = f"{shape[0]}x{shape[1]}"
        for k in range(args.samples):
            m, n = basin.wave_vectors[k]
            rows.append({"lattice": args.lattice, "shape": text, "bc": args.bc, "sample": k,
                         "seed": int(basin.seeds[k]), "status": "done",
                         "state": basin.states[k], "wave_vector_m": m, "wave_vector_n": n,
                         "n_defects": int(basin.n_defects[k]),
                         "converged": bool(basin.converged[k]),
                         "t_converged": float(basin.t_final[k]) if basin.converged[k]
                         else math.nan, "t_final": float(basin.t_final[k])})
        entry: dict[str, Any] = {"shape": text, "max_t_final": float(basin.t_final.max())}
        if lattice.periodic:
            stability = carpet_stability(lattice, gamma, args.eps, args.omega)
            entry["stable_wave_vectors"] = stability.stable_wave_vectors
        results.append(entry)
    frame = pd.DataFrame(rows)
    for entry, stats in zip(results, carpet_statistics(frame), strict=True):
        entry.update(stats)
    if args.out is not None:
        import xarray as xr

        ds = xr.Dataset({name: ("run", frame[name].to_numpy()) for name in frame.columns
                         if name not in ("lattice", "bc", "status")},
                        attrs={"lattice": args.lattice, "bc": args.bc, "eps": args.eps,
                               "omega": args.omega, "seed": args.seed, "gamma": gamma.name,
                               "seed_rule": "derive_seed(seed, R C, bc, R, C, k); 1 x C: "
                               "derive_seed(seed, C, bc, k)"})
        _write(ds, args.out)
    if args.json:
        print_json({"lattice": args.lattice, "bc": args.bc, "samples": args.samples,
                    "seed": args.seed, "results": results})
    else:
        for entry in results:
            print({k: entry[k] for k in ("shape", "states", "wave_vectors")})
    return 0 if bool(frame["converged"].all()) else 1


#: One size's ensemble as plain arrays: ``phase.phase_model.ensemble_arrays``'s
#: ``(data, coords, attrs)``.
Arrays = tuple[dict[str, tuple[Any, Any]], dict[str, Any], dict[str, Any]]


def _combined(ensembles: dict[int, Arrays], bc: str) -> xr.Dataset:
    """Per-sample results of every size on dim ``run``; statistics on dim ``size``."""
    import xarray as xr

    from metachron.phase.twisted import winding_statistics

    datasets = {n: xr.Dataset(*arrays) for n, arrays in ensembles.items()}
    parts = []
    for n, ds in datasets.items():
        data = {name: ("run", ds[name].values) for name in (*PER_SAMPLE, "sample")}
        data["n_flagella"] = ("run", np.full(ds.sizes["sample"], n))
        parts.append(xr.Dataset(data))
    out = xr.concat(parts, dim="run")
    if bc == "periodic":
        out = out.merge(winding_statistics(datasets).rename({"n_flagella": "size"}))
    first = next(iter(datasets.values()))
    out.attrs = {k: v for k, v in first.attrs.items() if k != "n_flagella"}
    return out


def _write(ds: xr.Dataset, path: Path) -> None:
    try:
        write_dataset(ds, path)
    except OSError as exc:
        raise ParameterError("--out", str(path), f"cannot write: {exc}") from exc


def _summary(n: int, arrays: Arrays) -> dict[str, Any]:
    data, _, attrs = arrays
    state, winding, position = (np.asarray(data[name][1]) for name in
                                ("state", "winding", "chevron_position"))
    entry: dict[str, Any] = {"n_flagella": n, "states": dict(Counter(state.tolist())),
                             "max_t_final": float(np.max(data["t_final"][1]))}
    if attrs["bc"] == "periodic":
        from metachron.phase.twisted import winding_row

        entry["winding_counts"] = {str(k): v for k, v in sorted(Counter(winding.tolist()).items())}
        names = ("share_nonzero", "share_low", "share_high", "k", "k_stderr")
        for name, value in zip(names, winding_row(winding, state)[1:], strict=True):
            entry[name] = value if math.isfinite(value) else None
    else:
        entry["mean_chevron_position"] = float(np.nanmean(position)) \
            if np.isfinite(position).any() else None
    return entry


def run(args: argparse.Namespace) -> int:
    """Run the ensembles; returns 0 (1 if some sample did not converge)."""
    _check(args)
    gamma = gamma_from_args(args)
    if args.lattice != "chain":
        return _run_carpets(args, gamma)
    if is_stochastic(args):
        return run_stochastic(args, gamma, _write)
    from metachron.phase.phase_model import ensemble_arrays

    ensembles = {
        n: ensemble_arrays(n, args.samples, gamma, bc=args.bc, eps=args.eps, omega=args.omega,
                           seed=args.seed, t_max=args.t_max, tol=args.tol,
                           asymmetry=args.asymmetry)
        for n in args.n_flagella
    }
    if args.out is not None:
        _write(_combined(ensembles, args.bc), args.out)
    summary = [_summary(n, arrays) for n, arrays in ensembles.items()]
    if args.json:
        print_json({"bc": args.bc, "samples": args.samples, "seed": args.seed,
                    "results": summary})
    else:
        for entry in summary:
            print(entry)
    converged = all(bool(np.all(data["converged"][1])) for data, _, _ in ensembles.values())
    return 0 if converged else 1
