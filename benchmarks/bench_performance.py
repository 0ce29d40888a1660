"""Performance targets of issue 7: one long run, scaling with N_c and grid size, Dask speed-up.

    python benchmarks/bench_performance.py [--out docs/figures] [--skip-dask]

1. One periodic N_c = 100 run to t = 200 on the paper's grid (sbdf2, dt = 4e-3), wall time.
2. Wall time per step against N_c (grid fixed) and against the number of grid points
   (N_c fixed), with log-log slopes; a log-log plot ``scaling.png``.
3. The same small ensemble on a Dask LocalCluster with 1 and with 2 worker processes.
4. Samples batched into one state array against one sample at a time.
"""

from __future__ import annotations

import argparse
import contextlib
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from bench_schemes import seconds_per_step, time_advance  # benchmarks/ is on sys.path
from metachron import transforms
from metachron.coupling import HartleyBasis, SineBasis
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("docs/figures"))
    parser.add_argument("--skip-dask", action="store_true")
    parser.add_argument("--only-scaling", action="store_true")
    args = parser.parse_args()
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
