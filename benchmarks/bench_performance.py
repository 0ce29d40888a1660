"""Performance targets of issues 7 and 21: long runs, scaling with N_c and grid size, Dask
speed-up, a ring of 100,000 flagella.

    python benchmarks/bench_performance.py [--out docs/figures] [--skip-dask]
    python benchmarks/bench_performance.py --issue21 [--large 100000]

1. One periodic N_c = 100 run to t = 200 on the paper's grid (sbdf2, dt = 4e-3), wall time.
2. Wall time per step against N_c (grid fixed) and against the number of grid points
   (N_c fixed), with log-log slopes; a log-log plot ``scaling.png``.
3. The same small ensemble on a Dask LocalCluster with 1 and with 2 worker processes.
4. Samples batched into one state array against one sample at a time.

With ``--issue21`` instead: a periodic N_c = 100 run to t = 200 recorded every 0.1, through
the Python API (simulation and run-file writing timed apart) and through
``metachron simulate --out`` (whole process); and one ring of ``--large`` flagella: seconds
per step and memory per flagellum (resident set and traced Python allocations).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from bench_schemes import seconds_per_step, time_advance  # benchmarks/ is on sys.path
from metachron import transforms
from metachron.coupling import HartleyBasis, SineBasis
from metachron.io import write_run
from metachron.model import ArrayModel
from metachron.params import ModelParams
from metachron.schemes import embedding, get_scheme
from metachron.simulate import simulate


def per_step(params: ModelParams, dt: float = 4e-3, steps: int | None = None) -> float:
    """Best-of-seven seconds per sbdf2 step (by default over ``max(30, 50000 / N_c)`` steps)."""
    if steps is None:
        steps = max(30, 50_000 // params.n_flagella)
    return seconds_per_step(params, "sbdf2", dt, steps)


def per_sample_step_batched(n: int, batch: int, steps: int = 300) -> float:
    """Seconds per sample and step when ``batch`` samples share one state array."""
    model = ArrayModel(ModelParams(n_flagella=n))
    rng = np.random.default_rng(0)
    h0 = np.stack([model.initial_condition(rng.uniform(0, 2 * np.pi, n)) for _ in range(batch)])
    return time_advance(get_scheme("sbdf2")(model, 4e-3, h0), steps) / batch


def batching() -> None:
    print("\n4. batching samples into one array (sbdf2, us per sample-step)")
    print("| N_c | 1 sample | 8 samples batched | ratio |\n|---:|---:|---:|---:|")
    for n in (10, 30, 100):
        one = per_sample_step_batched(n, 1)
        many = per_sample_step_batched(n, 8)
        print(f"| {n} | {one * 1e6:.1f} | {many * 1e6:.1f} | {one / many:.2f} |")


def long_run() -> None:
    params = ModelParams(n_flagella=100, bc="periodic", seed=1)
    t0 = time.perf_counter()
    result = simulate(params, 200.0, dt=4e-3, record_every=0.5)
    wall = time.perf_counter() - t0
    print(
        f"1. periodic N_c = 100, t = 0..200, sbdf2 dt = 4e-3: {result.steps} steps, "
        f"{wall:.1f} s wall (loop {result.diagnostics['wall_seconds']:.1f} s); target 20 s"
    )


@contextlib.contextmanager
def plain_dense() -> Iterator[None]:
    """Force plain dense ``N_c x N_c`` mode transforms and no ring embedding (the first
    session's method, the reference)."""
    saved = {cls: cls.__dict__["transform_code"] for cls in (HartleyBasis, SineBasis)}
    for cls in saved:
        cls.transform_code = property(lambda self: transforms.DENSE)  # type: ignore[assignment,method-assign]
    try:
        with no_embedding():
            yield
    finally:
        for cls, prop in saved.items():
            cls.transform_code = prop  # type: ignore[method-assign]


@contextlib.contextmanager
def no_embedding() -> Iterator[None]:
    """Keep every array on its own mode transform (folded, FFT or dense)."""
    names = ("MIN_CHAIN", "MIN_RING", "MIN_RING_CORRECTED")
    saved = {name: getattr(embedding, name) for name in names}
    for name in names:
        setattr(embedding, name, 10**9)
    try:
        yield
    finally:
        for name, value in saved.items():
            setattr(embedding, name, value)


def path_name(params: ModelParams) -> str:
    """Which transform or solve the fused sbdf2 kernel uses for ``params``."""
    model = ArrayModel(params)
    if embedding.applies(model):
        ring = embedding.ring_length(params.n_flagella)
        if params.bc == "periodic" and ring == params.n_flagella:
            return "physical, ring FFT"
        return f"physical, in ring of {ring}"
    code = model.basis.transform_code  # type: ignore[attr-defined]
    return {transforms.DENSE: "dense", transforms.HARTLEY: "Hartley FFT",
            transforms.DST1: "DST-I FFT", transforms.HARTLEY_FOLDED: "folded dense",
            transforms.DST1_FOLDED: "folded dense"}[code]


def scaling(out: Path) -> None:
    ns = [10, 20, 50, 100, 200, 400, 800]
    print("\n2. scaling (sbdf2, us per step; 'dense' forces plain dense mode transforms, "
          "'own basis' keeps the array on its own mode transform instead of the physical path)")
    print("| N_c (80 points) | bc | path | us/step | us per flagellum-step | dense us/step "
          "| dense / used | own basis / used |\n|---:|---|---|---:|---:|---:|---:|---:|")
    t_n: dict[str, list[float]] = {}
    for bc in ("periodic", "open"):
        t_n[bc] = []
        for n in ns:
            params = ModelParams(n_flagella=n, bc=bc)
            used = per_step(params)
            with plain_dense():
                dense = per_step(params)
            own = ""
            if embedding.applies(ArrayModel(params)):
                with no_embedding():
                    own = f"{per_step(params) / used:.2f}"
            t_n[bc].append(used)
            print(f"| {n} | {bc} | {path_name(params)} | {used * 1e6:.1f} | "
                  f"{used * 1e6 / n:.2f} | {dense * 1e6:.1f} | {dense / used:.2f} | {own} |")
    odd = [(n, bc) for bc in ("periodic", "open") for n in (97, 101, 150, 199, 401)]
    print("\nN_c whose FFT length has a large prime factor (folded dense below 200 flagella "
          "for a ring, 128 for a chain, then solved inside a longer ring):")
    print("| N_c | bc | path | us per flagellum-step |\n|---:|---|---|---:|")
    for n, bc in odd:
        params = ModelParams(n_flagella=n, bc=bc)
        print(f"| {n} | {bc} | {path_name(params)} | {per_step(params) * 1e6 / n:.2f} |")
    dxs = [0.3, 0.15, 0.1, 0.075]
    points = [round(12.0 / dx) for dx in dxs]
    t_x = [per_step(ModelParams(n_flagella=30, dx=dx)) for dx in dxs]
    print("\n| grid points (N_c = 30) | us/step |\n|---:|---:|")
    for p, t in zip(points, t_x, strict=True):
        print(f"| {p} | {t * 1e6:.1f} |")
    slopes = {bc: np.polyfit(np.log(ns[1:]), np.log(t_n[bc][1:]), 1)[0] for bc in t_n}
    slope_x = np.polyfit(np.log(points), np.log(t_x), 1)[0]
    print(f"\nlog-log slopes in N_c (20..800): periodic {slopes['periodic']:.2f}, open "
          f"{slopes['open']:.2f}; in grid points {slope_x:.2f}")
    fig = Figure(figsize=(8, 3.5), layout="constrained")
    a, b = fig.subplots(1, 2)
    for bc, marker in (("periodic", "o-"), ("open", "^-")):
        a.loglog(ns, np.array(t_n[bc]) * 1e6, marker, label=f"sbdf2, {bc}")
    a.loglog(ns, t_n["periodic"][0] * 1e6 * np.array(ns) / ns[0], "k--", lw=0.8,
             label="linear")
    a.set(xlabel="N_c (80 grid points)", ylabel="us per step")
    a.legend()
    b.loglog(points, np.array(t_x) * 1e6, "s-", label="sbdf2 (N_c = 30)")
    b.loglog(points, t_x[0] * 1e6 * np.array(points) / points[0], "k--", lw=0.8, label="linear")
    b.set(xlabel="grid points per flagellum", ylabel="us per step")
    b.legend()
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "scaling.png", dpi=110)


def dask_speedup() -> None:
    from distributed import Client, LocalCluster

    from metachron.ensemble import EnsembleSpec, run_ensemble

    spec = EnsembleSpec(n_flagella=(30,), samples=8, master_seed=3, t_max=40.0)
    walls = {}
    for n_workers in (1, 2):
        with (
            LocalCluster(
                n_workers=n_workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
            ) as cluster,
            Client(cluster),
            tempfile.TemporaryDirectory() as tmp,
        ):
            t0 = time.perf_counter()
            run_ensemble(
                spec, Path(tmp) / "ens", scheduler=cluster.scheduler_address, progress=False
            )
            walls[n_workers] = time.perf_counter() - t0
    print(
        f"\n3. Dask LocalCluster, 8 samples N_c = 30 to convergence: 1 worker "
        f"{walls[1]:.1f} s, 2 workers {walls[2]:.1f} s, speed-up {walls[1] / walls[2]:.2f}"
    )


def long_run_with_file(dt: float) -> None:
    """Issue 21 item 4: N_c = 100 ring to t = 200, every 0.1, API and CLI, with the file."""
    params = ModelParams(n_flagella=100, bc="periodic", seed=1)
    simulate(params, 1.0, dt=dt, record_every=0.1)  # compiled kernels loaded
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        result = simulate(params, 200.0, dt=dt, record_every=0.1)
        t1 = time.perf_counter()
        write_run(result.to_dataset(), Path(tmp) / "api.nc")
        t2 = time.perf_counter()
        print(f"| API, dt = {dt:g} | {result.steps} | {t1 - t0:.2f} (loop "
              f"{result.diagnostics['wall_seconds']:.2f}) | {t2 - t1:.2f} | {t2 - t0:.2f} |")
        exe = shutil.which("metachron") or "metachron"
        cmd = [exe, "simulate", "--n-flagella", "100", "--t-end", "200", "--dt", str(dt),
               "--record-every", "0.1", "--seed", "1", "--out", str(Path(tmp) / "cli.nc")]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, env=dict(os.environ))
        wall = time.perf_counter() - t0
        size = (Path(tmp) / "cli.nc").stat().st_size / 1e6
        print(f"| `metachron simulate --out`, dt = {dt:g} | {result.steps} | | | {wall:.2f} "
              f"(file {size:.0f} MB) |")


def resident_kb() -> tuple[int, int]:
    """Resident set and its peak (``VmRSS``, ``VmHWM``) of this process, in kB."""
    lines = Path("/proc/self/status").read_text().splitlines()
    fields = dict(line.split(":", 1) for line in lines)
    return int(fields["VmRSS"].split()[0]), int(fields["VmHWM"].split()[0])


def large_ring(n: int, steps: int = 5) -> None:
    """Issue 21 item 5: one sbdf2 ring of ``n`` flagella, time per step and memory (above the
    interpreter with every kernel loaded, by a ring of 64 first)."""
    small = ArrayModel(ModelParams(n_flagella=64, bc="periodic"))
    get_scheme("sbdf2")(small, 4e-3, small.initial_condition()).advance(3)
    base, _ = resident_kb()
    tracemalloc.start()
    model = ArrayModel(ModelParams(n_flagella=n, bc="periodic", amplitude=1e-6))
    h0 = model.initial_condition(np.random.default_rng(0).uniform(0.0, 2.0 * np.pi, n))
    stepper = get_scheme("sbdf2")(model, 4e-3, h0)
    del h0
    stepper.advance(2)  # the start-up step and one on the physical path (compiles)
    traced, traced_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss, _ = resident_kb()
    t0 = time.perf_counter()
    stepper.advance(steps)
    per = (time.perf_counter() - t0) / steps
    rss_steps, hwm = resident_kb()
    state = 3 * model.grid.n * 8  # h, h_prev, cubic_prev
    # the peak (VmHWM) can include the small ring's and the interpreter's own earlier peak
    print(f"ring of {n}: {per:.3f} s per step ({per * 1e6 / n:.2f} us per flagellum-step); "
          f"bytes per flagellum: traced after start-up {traced / n:.0f} (peak during set-up "
          f"{traced_peak / n:.0f}), resident above the interpreter "
          f"{(rss - base) * 1e3 / n:.0f} after start-up, "
          f"{(rss_steps - base) * 1e3 / n:.0f} while stepping, peak "
          f"{(hwm - base) * 1e3 / n:.0f}; target 3 x the state's {state} = {3 * state}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("docs/figures"))
    parser.add_argument("--skip-dask", action="store_true")
    parser.add_argument("--only-scaling", action="store_true")
    parser.add_argument("--issue21", action="store_true")
    parser.add_argument("--large", type=int, default=100_000)
    args = parser.parse_args()
    if args.issue21:
        print(f"python {sys.version.split()[0]}; N_c = 100 ring, t = 0..200, record every 0.1")
        print("| run | steps | simulate s | write s | total s |\n|---|---:|---:|---:|---:|")
        for dt in (4e-3, 2e-3):
            long_run_with_file(dt)
        large_ring(args.large)
        return
    if args.only_scaling:
        scaling(args.out)
        return
    long_run()
    scaling(args.out)
    batching()
    if not args.skip_dask:
        dask_speedup()


if __name__ == "__main__":
    main()
