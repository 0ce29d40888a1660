"""Start-up latency of the command line (issue 20), and the phase model beside ``kuramoto``.

Every case runs the command in a fresh interpreter (what a user or a script pays), several
times, and reports the best wall time and the CPU time (user + system) of that best run; on a
shared machine the CPU time is the steadier of the two. Cases:

* ``metachron --version``, ``--help`` and ``COMMAND --help`` for every command;
* commands refused for bad input (validation runs before the numerical stack is imported);
* ``metachron simulate`` of a short run with an empty numba cache (first run: the kernels are
  compiled and written to the cache) and again with the cache filled;
* ``metachron phase-model --n-flagella 100 --samples 1 --t-max 1000`` (sinusoidal Gamma) beside
  the ``kuramoto`` package from PyPI (pinned in the ``bench`` extra) on the same ring of 100
  identical oscillators with nearest-neighbour sine coupling, to the same time, started from
  random phases; the ratio is printed.

Run: ``python benchmarks/bench_startup.py [--repeat 5] [--markdown]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

COMMANDS = ("demo", "simulate", "analyze", "plot", "stability", "phase-model", "phase-reduce",
            "ensemble", "reproduce")

#: The ring of issue 20: 100 identical oscillators (omega = 1.1, eps = 0.4) to t = 1000.
RING, T_MAX, OMEGA, EPS = 100, 1000.0, 1.1, 0.4

KURAMOTO = """
import sys
import numpy as np
from kuramoto import Kuramoto
n, t_max, omega, eps = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
adj = np.zeros((n, n))
j = np.arange(n)
adj[j, (j + 1) % n] = adj[j, (j - 1) % n] = 1.0   # the ring's nearest neighbours
theta0 = np.random.default_rng(0).uniform(0.0, 2.0 * np.pi, n)
# d theta_i/dt = omega + (K / 2) sum_j A_ij sin(theta_j - theta_i): K / 2 = eps omega A, A = 1
model = Kuramoto(coupling=2.0 * eps * omega, dt=1.0, T=t_max, natfreqs=np.full(n, omega))
model.run(adj_mat=adj, angles_vec=theta0)
"""


def metachron_command() -> list[str]:
    """The ``metachron`` console script beside this interpreter, or ``python -m``."""
    script = Path(sys.executable).with_name("metachron")
    if script.exists():
        return [str(script)]
    return [sys.executable, "-m", "metachron.cli.main"]


def timed(argv: list[str], env: dict[str, str] | None = None, cwd: str | None = None,
          ok: tuple[int, ...] = (0,)) -> tuple[float, float]:
    """``(wall, cpu)`` seconds of one run of ``argv``; raises on an exit status not in ``ok``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(argv, env=env, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode not in ok:
        raise RuntimeError(f"{argv}: exit {proc.returncode}\n{proc.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def best(argv: list[str], repeat: int, **kwargs: object) -> tuple[float, float]:
    """The run with the smallest wall time among ``repeat``: ``(wall, cpu)``."""
    return min((timed(argv, **kwargs) for _ in range(repeat)), key=lambda r: r[0])  # type: ignore[arg-type]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="runs per case (best is kept)")
    ap.add_argument("--markdown", action="store_true", help="print tables in markdown")
    args = ap.parse_args()
    mc = metachron_command()
    rows: list[tuple[str, float, float, str]] = []
    cpus: dict[str, float] = {}

    def case(label: str, argv: list[str], target: float | None, **kwargs: object) -> float:
        wall, cpu = best(argv, args.repeat, **kwargs)
        verdict = ""
        if target is not None:  # on a shared machine the CPU time is what an idle one waits
            verdict = (f"<= {target:g} s: wall {'yes' if wall <= target else 'NO'}, "
                       f"CPU {'yes' if cpu <= target else 'NO'}")
        rows.append((label, wall, cpu, verdict))
        cpus[label] = cpu
        return wall

    case("metachron --version", [*mc, "--version"], 0.3)
    case("metachron --help", [*mc, "--help"], 0.3)
    for command in COMMANDS:
        case(f"metachron {command} --help", [*mc, command, "--help"], 0.3)
    with tempfile.TemporaryDirectory() as tmp:
        refused = {
            "simulate --eps 5 (refused)": ["simulate", "--eps", "5", "--out", "x.nc"],
            "simulate --scheme rk45 (refused)": ["simulate", "--scheme", "rk45", "--out", "x.nc"],
            "phase-model --n-flagella 1 (refused)": ["phase-model", "--n-flagella", "1"],
            "ensemble --samples 0 (refused)": ["ensemble", "--n-flagella", "10", "--samples",
                                               "0", "--out", "e"],
        }
        for label, argv in refused.items():
            case(f"metachron {label}", [*mc, *argv], 0.3, cwd=tmp, ok=(2,))

        # compiled kernels: an empty cache directory, then the same directory filled
        cache = Path(tmp) / "numba-cache"
        env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
        short = [*mc, "simulate", "--n-flagella", "10", "--t-end", "0.2", "--out", "s.nc"]
        first = timed(short, env=env, cwd=tmp)
        rows.append(("simulate N_c = 10 to t = 0.2, empty numba cache (compiles)", *first, ""))
        case("simulate N_c = 10 to t = 0.2, numba cache filled", short, None, env=env, cwd=tmp)

        # the phase model beside the kuramoto package, same ring and time span
        pm = [*mc, "phase-model", "--n-flagella", str(RING), "--samples", "1",
              "--t-max", f"{T_MAX:g}", "--eps", f"{EPS:g}", "--omega", f"{OMEGA:g}"]
        ours = case(f"metachron phase-model, ring of {RING} to t = {T_MAX:g}", pm, 0.6,
                    cwd=tmp, ok=(0, 1))
        theirs = None
        try:
            theirs = case(f"kuramoto 0.4.0 (scipy odeint), ring of {RING} to t = {T_MAX:g}",
                          [sys.executable, "-c", KURAMOTO, str(RING), f"{T_MAX:g}",
                           f"{OMEGA:g}", f"{EPS:g}"], None, cwd=tmp)
        except RuntimeError as exc:  # kuramoto not installed: pip install .[bench]
            print(f"kuramoto not run: {exc}", file=sys.stderr)

    load = os.getloadavg()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, load average {load[0]:.1f}; best of "
          f"{args.repeat} runs (wall) with its CPU time")
    if args.markdown:
        print("\n| case | wall (s) | CPU (s) | target |\n|---|---:|---:|---|")
        for label, wall, cpu, target in rows:
            print(f"| {label} | {wall:.3f} | {cpu:.3f} | {target} |")
    else:
        for label, wall, cpu, target in rows:
            print(f"{label:<66s} {wall:7.3f} s wall {cpu:7.3f} s CPU  {target}")
    if theirs is not None:
        cpu_ours, cpu_theirs = (cpus[label] for label in list(cpus)[-2:])
        print(f"\nphase model: kuramoto / metachron ratio = {theirs / ours:.2f} (wall), "
              f"{cpu_theirs / cpu_ours:.2f} (CPU)")


if __name__ == "__main__":
    main()
