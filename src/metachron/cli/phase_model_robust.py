"""The noise, frequency-disorder and asymmetry options of ``metachron phase-model``.

``--asymmetry a`` alone keeps the ensemble of final states (runs until converged). With
``--noise D > 0`` or ``--freq-spread s > 0`` the runs are fixed-horizon stochastic Heun
integrations (:mod:`metachron.phase.stochastic`) and the summary holds, per ``N_c``, the
time averages ``mean_cos_psi`` and ``order_parameter`` after ``--burn-in`` and the list
``samples`` (``seed``, ``intrinsic_frequencies``, ``locked``, ``mean_cos_psi``,
``phase_slips`` per pair per unit time, ...).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from metachron.cli._common import print_json
from metachron.errors import ParameterError

if TYPE_CHECKING:
    import xarray as xr


def add_robustness_arguments(p: argparse.ArgumentParser) -> None:
    """Register ``--noise``, ``--freq-spread``, ``--asymmetry`` and ``--burn-in``."""
    p.add_argument("--noise", type=float, default=0.0, metavar="D",
                   help="phase noise intensity 0 <= D <= 1000: + sqrt(2 D) dW_j (default 0)")
    p.add_argument("--freq-spread", type=float, default=0.0, metavar="S",
                   help="frequency spread 0 <= s < 1: omega_j = omega (1 + s eta_j) (default 0)")
    p.add_argument("--asymmetry", type=float, default=0.0, metavar="A",
                   help="coupling asymmetry -1 < a < 1: eps (1 -+ a) to j -+ 1 (default 0)")
    p.add_argument("--burn-in", type=float, default=None, metavar="T",
                   help="noisy/disordered runs: start of the time averages (default t-max/4)")


def is_stochastic(args: argparse.Namespace) -> bool:
    """Whether the run is noisy or frequency-disordered (fixed-horizon time averages)."""
    return bool(args.noise > 0.0 or args.freq_spread > 0.0)


def check_robustness_options(args: argparse.Namespace) -> None:
    """Validate the four options; one-line :class:`ParameterError` naming the range."""
    from metachron.noise import MAX_NOISE

    if not (math.isfinite(args.noise) and 0.0 <= args.noise <= MAX_NOISE):
        raise ParameterError("--noise", args.noise, f"must be a number D in [0, {MAX_NOISE:g}]")
    if not (math.isfinite(args.freq_spread) and 0.0 <= args.freq_spread < 1.0):
        raise ParameterError("--freq-spread", args.freq_spread,
                             "must be a number s with 0 <= s < 1")
    if not -1.0 < args.asymmetry < 1.0:
        raise ParameterError("--asymmetry", args.asymmetry, "must satisfy -1 < a < 1")
    if args.burn_in is not None:
        if not is_stochastic(args):
            raise ParameterError("--burn-in", args.burn_in,
                                 "only with --noise > 0 or --freq-spread > 0")
        if not (math.isfinite(args.burn_in) and 0.0 <= args.burn_in < args.t_max):
            raise ParameterError("--burn-in", args.burn_in,
                                 f"must satisfy 0 <= burn-in < t-max = {args.t_max:g}")


def _dataset(results: dict[int, Any]) -> xr.Dataset:
    """Per-sample results of every size on dim ``run`` (``intrinsic_frequencies`` NaN-padded)."""
    import numpy as np
    import xarray as xr

    n_max = max(results)
    fields = ("samples", "seeds", "locked", "mean_cos_psi", "order_parameter", "phase_slips",
              "winding")
    cols: dict[str, list[Any]] = {name: [] for name in (*fields, "n_flagella", "freqs")}
    for n, res in results.items():
        for name in fields:
            cols[name].append(getattr(res, name))
        cols["n_flagella"].append(np.full(res.samples.size, n))
        padded = np.full((res.samples.size, n_max), np.nan)
        padded[:, :n] = res.intrinsic_frequencies
        cols["freqs"].append(padded)
    renamed = {"samples": "sample", "seeds": "seed"}
    data: dict[str, tuple[Any, Any]] = {renamed.get(name, name): ("run", np.concatenate(cols[name]))
                                        for name in (*fields, "n_flagella")}
    data["intrinsic_frequencies"] = (("run", "flagellum"), np.concatenate(cols["freqs"]))
    first = next(iter(results.values()))
    attrs = {k: v for k, v in first.params.items() if k != "n_flagella"}
    return xr.Dataset(data, attrs={**attrs, "reference": "Wakahara & Uchida, Eq. 24, "
                                   "extended (docs/guide/phase-model.md)"})


def run_stochastic(args: argparse.Namespace, gamma: Any,
                   write: Callable[[xr.Dataset, Path], None]) -> int:
    """Noisy or disordered ensembles: print the time averages (``write`` writes ``--out``);
    returns 0."""
    from metachron.phase.stochastic import run_noisy_ensemble

    results = {
        n: run_noisy_ensemble(n, args.samples, gamma, bc=args.bc, eps=args.eps,
                              omega=args.omega, seed=args.seed, noise=args.noise,
                              freq_spread=args.freq_spread, asymmetry=args.asymmetry,
                              t_max=args.t_max, burn_in=args.burn_in, tol=args.tol)
        for n in args.n_flagella
    }
    if args.out is not None:
        write(_dataset(results), args.out)
    params = next(iter(results.values())).params
    summary = [{"n_flagella": n, **res.summary()} for n, res in results.items()]
    if args.json:
        head = {k: params[k] for k in ("noise", "freq_spread", "asymmetry", "t_max",
                                       "burn_in", "dt", "scheme")}
        print_json({"bc": args.bc, "samples": args.samples, "seed": args.seed, **head,
                    "results": summary})
    else:
        for entry in summary:
            print({k: v for k, v in entry.items() if k != "samples"})
    return 0
