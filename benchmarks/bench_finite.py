"""Time one exact twisted state with its whole Bloch spectrum (issue 16's target: N_c = 100
in at most 60 s). Usage: ``python benchmarks/bench_finite.py [N_c] [n]``.

The isolated limit cycle (phase-reduce, the start of the harmonic balance) is cached per grid
by the library; it is timed separately, so that the target row counts a cold start.
"""

from __future__ import annotations

import sys
import time

from metachron.finite.bloch import bloch_spectrum
from metachron.finite.twisted import closure_error, isolated_cycle, twisted_state


def main(n_c: int = 100, n: int = 1) -> None:
    t0 = time.perf_counter()
    isolated_cycle(12.0, 1.5, 0.15)
    t1 = time.perf_counter()
    state = twisted_state(n_c, n, eps=0.4)
    t2 = time.perf_counter()
    spec = bloch_spectrum(state)
    t3 = time.perf_counter()
    closure = closure_error(state)
    t4 = time.perf_counter()
    print(f"N_c = {n_c}, n = {n}, eps = 0.4, L = 12, dx = 0.15: omega = {state.omega:.10g}, "
          f"K = {state.n_harmonics}, max growth rate = {spec.max_growth_rate:.6g} "
          f"(k = {spec.critical_k}), stable = {spec.stable}, closure error = {closure:.2e}")
    print(f"isolated cycle {t1 - t0:.1f} s | harmonic balance {t2 - t1:.1f} s | "
          f"Bloch spectrum ({n_c // 2 + 1} blocks) {t3 - t2:.1f} s | closure check "
          f"{t4 - t3:.1f} s | total {t4 - t0:.1f} s")


if __name__ == "__main__":
    args = [int(a) for a in sys.argv[1:3]]
    main(*args)
