"""The online analysis against the one it replaced, sample by sample, in one process.

Runs ensemble samples of the reproduction (master seed 0, the ensemble's defaults) twice, with
this code's :class:`metachron.ensemble.online.OnlineAnalysis` and with the former one, read
from git at ``--reference`` (by default the commit before the compiled delay search and the
warm-started omega; ``edd4438`` is the one before the tracked search), and compares their
results: state, winding number, chevron index, step count, ``tau_s``, ``omega``,
``t_converged`` and the stored ``tau_j(t)`` (the former analysis takes its verdict with the
former ``steady_state`` of ``observables/states.py``, read from ``--reference`` as well). It
also splits each sample's CPU time (``time.process_time``, so that other processes on a
loaded machine do not count) into the online analysis (everything the observer does: the
physical state it asks for, buffering, omega, delays, verdict) and the rest (stepping), and
this code's online analysis into omega, delays, verdict and the per-frame rest.

Usage: ``python benchmarks/bench_online.py [--samples 10:periodic:0,1 ...] [--reference REV]
[--scheme sbdf3 --dt 0.01]`` (``N:BC:k,k,...``; the default is the 25 samples of
docs/benchmarks.md, with the ensemble's default scheme and step).
"""

from __future__ import annotations

import argparse
import contextlib
import subprocess
import sys
import time
import types
from pathlib import Path
from typing import Any

import numpy as np

from metachron.ensemble import online, sample
from metachron.ensemble.spec import EnsembleSpec

DEFAULT_SAMPLES = (
    "10:periodic:0,1", "10:open:0,1", "30:periodic:0,6,12,38", "30:open:0,3",
    "50:periodic:0,2,5", "50:open:0,1", "70:periodic:0,1,17", "70:open:0,1",
    "100:periodic:0,2,45", "100:open:0,1",
)
#: The code before the compiled delay search and the warm-started omega (issue 21, second
#: round); the first round compared against ``edd4438``, before the tracked search.
REFERENCE = "42a0ced"


def _module_at(rev: str, path: str, name: str) -> types.ModuleType:
    """The module of file ``path`` as it was at ``rev`` (imports resolve to this code).

    Its compiled functions are not cached (the text has no file for numba's cache).
    """
    root = Path(__file__).resolve().parents[1]
    text = subprocess.run(["git", "show", f"{rev}:{path}"],
                          cwd=root, check=True, capture_output=True, text=True).stdout
    text = text.replace("cache=True", "cache=False")
    module = types.ModuleType(name)
    sys.modules[name] = module  # dataclasses look their module up there
    exec(compile(text, f"{rev}:{path}", "exec"), module.__dict__)
    return module


def reference_class(rev: str) -> type:
    """The former ``OnlineAnalysis``, from ``src/metachron/ensemble/online.py`` at ``rev``.

    Its verdict is the former one too: ``steady_state`` from
    ``src/metachron/observables/states.py`` at ``rev``, and so are its compiled loops
    (``src/metachron/ensemble/delay_search.py`` at ``rev``, where it has that file).
    """
    states = _module_at(rev, "src/metachron/observables/states.py",
                        "metachron.observables._states_reference")
    name = "metachron.ensemble.delay_search"
    current = sys.modules.get(name)
    with contextlib.suppress(subprocess.CalledProcessError):  # none before the compiled search
        sys.modules[name] = _module_at(rev, "src/metachron/ensemble/delay_search.py",
                                       "metachron.ensemble._delay_search_reference")
    try:
        module = _module_at(rev, "src/metachron/ensemble/online.py",
                            "metachron.ensemble._online_reference")
    finally:
        if current is not None:
            sys.modules[name] = current
    module.steady_state = states.steady_state
    cls: type = module.OnlineAnalysis
    return cls


PARTS = ("current_omega", "_delays_at", "verdict")


def timed(cls: type) -> type:
    """``cls`` with the CPU time of its ``observe`` calls added up in ``cls.cpu``.

    ``cls.parts`` splits it: the time inside ``current_omega``, ``_delays_at`` and
    ``verdict`` during ``observe`` (the rest is the per-frame work and the analysis's glue).
    """

    class Timed(cls):  # type: ignore[misc, valid-type]
        cpu = 0.0
        parts: dict[str, float] = dict.fromkeys(PARTS, 0.0)
        inside = False

        def observe(self, run: Any) -> None:
            start = time.process_time()
            Timed.inside = True
            super().observe(run)
            Timed.inside = False
            Timed.cpu += time.process_time() - start

    def part(name: str) -> Any:
        method = getattr(cls, name)

        def wrapped(self: Any, *args: Any, **kwargs: Any) -> Any:
            if not Timed.inside:
                return method(self, *args, **kwargs)
            start = time.process_time()
            try:
                return method(self, *args, **kwargs)
            finally:
                Timed.parts[name] += time.process_time() - start

        return wrapped

    for name in PARTS:
        setattr(Timed, name, part(name))
    return Timed


def run(spec: Any, cls: type) -> tuple[dict[str, Any], float, float]:
    """One sample with ``cls`` as the online analysis: attributes, tau, CPU total and online."""
    sample.OnlineAnalysis = cls  # type: ignore[attr-defined]
    cls.cpu = 0.0  # type: ignore[attr-defined]
    cls.parts = dict.fromkeys(PARTS, 0.0)  # type: ignore[attr-defined]
    start = time.process_time()
    ds = sample.simulate_sample(spec).dataset
    total = time.process_time() - start
    attrs = dict(ds.attrs)
    attrs["tau_history"] = np.asarray(ds["tau"].values, dtype=float)
    attrs["cpu_parts"] = dict(cls.parts)  # type: ignore[attr-defined]
    return attrs, total, float(cls.cpu)  # type: ignore[attr-defined]


def same(a: Any, b: Any) -> bool:
    return bool(a == b or (isinstance(a, float) and isinstance(b, float)
                           and np.isnan(a) and np.isnan(b)))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", nargs="*", default=list(DEFAULT_SAMPLES))
    parser.add_argument("--reference", default=REFERENCE)
    parser.add_argument("--scheme", default=None, help="the samples' scheme (the ensemble's "
                        "default if not given; sbdf3 at --dt 0.01 is the fast setting)")
    parser.add_argument("--dt", type=float, default=None, help="the samples' time step")
    args = parser.parse_args(argv)
    numerics = {key: value for key, value in (("scheme", args.scheme), ("dt", args.dt))
                if value is not None}
    new_cls, old_cls = timed(online.OnlineAnalysis), timed(reference_class(args.reference))
    warm = EnsembleSpec(n_flagella=(10,), bcs=("open",), samples=1, t_max=4.0,
                        **numerics).sample_specs()
    for cls in (new_cls, old_cls):  # imports and compiled kernels: not in the first row's time
        run(warm[0], cls)
    print("| N_c | bc | k | state (n / chevron) | same state, n, chevron, steps | "
          "abs d tau_s | rel d omega | d t_conv | max abs d tau(t) | online CPU before / now "
          "| sample CPU before / now |")
    print("| ---: | --- | ---: | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    totals = np.zeros(4)
    splits: list[str] = []
    split_totals = np.zeros(7)
    worst = {"tau_s": 0.0, "omega": 0.0, "tau": 0.0}
    agree = count = 0
    for item in args.samples:
        n, bc, ks = item.split(":")
        indices = [int(k) for k in ks.split(",")]
        specs = EnsembleSpec(n_flagella=(int(n),), bcs=(bc,), samples=max(indices) + 1,
                             master_seed=0, **numerics).sample_specs()
        for k in indices:
            spec = specs[k]
            new, new_total, new_online = run(spec, new_cls)
            old, old_total, old_online = run(spec, old_cls)
            keys = ("state", "winding_number", "chevron_index", "steps", "converged")
            ok = all(same(old[key], new[key]) for key in keys)
            agree += ok
            count += 1
            d_tau = abs(new["tau_s"] - old["tau_s"])
            d_omega = abs(new["omega"] / old["omega"] - 1.0)
            d_tc = abs(new["t_converged"] - old["t_converged"])
            hist_new, hist_old = new["tau_history"], old["tau_history"]
            d_hist = (float(np.nanmax(np.abs(hist_new - hist_old)))
                      if hist_new.shape == hist_old.shape else float("inf"))
            worst["tau_s"] = max(worst["tau_s"], d_tau)
            worst["omega"] = max(worst["omega"], d_omega)
            worst["tau"] = max(worst["tau"], d_hist)
            totals += (old_online, new_online, old_total, new_total)
            parts = [new["cpu_parts"][name] for name in PARTS]
            frame = new_online - sum(parts)
            split_totals += (new_total, new_total - new_online, new_online, *parts, frame)
            splits.append(f"| {n} | {bc} | {k} | {new['steps']} | {new_total:.3f} | "
                          f"{new_total - new_online:.3f} | {new_online:.3f} "
                          f"({new_online / new_total:.0%}) | {parts[0]:.3f} | {parts[1]:.3f} | "
                          f"{parts[2]:.3f} | {frame:.3f} |")
            label = new["state"]
            if bc == "periodic":
                label += f" ({new['winding_number']})"
            elif new["state"] == "chevron":
                label += f" ({new['chevron_index']})"
            print(f"| {n} | {bc} | {k} | {label} | {'yes' if ok else 'NO'} | {d_tau:.1e} | "
                  f"{d_omega:.1e} | {d_tc:.2g} | {d_hist:.1e} | {old_online:.3f} / "
                  f"{new_online:.3f} s ({old_online / old_total:.0%} / "
                  f"{new_online / new_total:.0%}) | {old_total:.3f} / {new_total:.3f} s |",
                  flush=True)
    print(f"\n{agree} of {count} samples agree in state, winding number, chevron index, "
          f"convergence and steps; max abs d tau_s {worst['tau_s']:.1e}, max rel d omega "
          f"{worst['omega']:.1e}, max abs d tau_j(t) (float32 store) {worst['tau']:.1e}.")
    print(f"Summed CPU: online {totals[0]:.2f} s before, {totals[1]:.2f} s now "
          f"({totals[0] / totals[2]:.0%} and {totals[1] / totals[3]:.0%} of the samples); "
          f"samples {totals[2]:.2f} s before, {totals[3]:.2f} s now.")
    print("\nThis code's CPU split, seconds per sample (per frame = observe minus the three):")
    print("| N_c | bc | k | steps | sample | stepping | online | omega | delays | verdict "
          "| per frame |")
    print("| ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    print("\n".join(splits))
    sample_cpu, *rest = split_totals
    print("| all | | | | " + " | ".join(f"{v:.2f}" for v in split_totals) + " |")
    print("shares of the summed sample CPU: " + ", ".join(
        f"{name} {v / sample_cpu:.1%}" for name, v in zip(
            ("stepping", "online", "omega", "delays", "verdict", "per frame"), rest,
            strict=True)))
    return 0 if agree == count else 1


if __name__ == "__main__":
    sys.exit(main())
