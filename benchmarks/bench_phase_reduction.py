"""Benchmark of the numerical phase reduction (Sec. IV A): seconds per stage.

Run: ``python benchmarks/bench_phase_reduction.py``. Prints the wall time of each stage of
:func:`metachron.phase.reduction.phase_reduce` for the default parameters (L = 12, c = 1.5,
dx = 0.15, n_theta = 256) and of the two-flagellum check, and the main numbers.
"""

from __future__ import annotations

import time

from metachron.phase.reduction import phase_reduce
from metachron.phase.validation import default_psi0, pair_drift


def main() -> None:
    """Time the phase reduction and the pair validation."""
    t0 = time.perf_counter()
    red = phase_reduce()
    total = time.perf_counter() - t0
    print("phase reduction (L = 12, c = 1.5, dx = 0.15, n_theta = 256):")
    for stage, seconds in red.timings.items():
        print(f"  {stage:>14s}  {seconds:8.3f} s")
    print(f"  {'total':>14s}  {total:8.3f} s")
    d = red.to_dict()
    print(
        f"  omega = {d['omega']:.10f}, A = {d['A']:.6f}, alpha/pi = {d['alpha_over_pi']:.6f}, "
        f"closure = {d['closure_error']:.2e}, adjoint residual = {d['adjoint_residual']:.2e}"
    )
    for eps in (0.01, 0.02, 0.05):
        t0 = time.perf_counter()
        drift = pair_drift(red, eps, default_psi0(12), n_periods=3, skip=1)
        print(
            f"pair check eps = {eps:.2f}: relative error {drift.relative_error:.4f} "
            f"(/eps = {drift.relative_error / eps:.2f}), {time.perf_counter() - t0:.2f} s"
        )


if __name__ == "__main__":
    main()
