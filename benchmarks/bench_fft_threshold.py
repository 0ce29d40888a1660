"""Where the FFT mode transform beats the dense (plain or folded) product: the crossover
behind :data:`metachron.transforms.FFT_MIN_SMOOTH` and :data:`~metachron.transforms.FFT_MIN_ANY`.

For each array size, scheme and transform, the same state is advanced by the scheme's own
``advance`` with the basis forced to one transform code (``DENSE``, the folded product, or
the FFT), the three in turn, best of 5. It prints the wall time per flagellum-step and the
ratio FFT / the product the rule would otherwise use (plain below ``FOLD_MIN``, folded from
it). The schemes are those that apply the transform every step: ``imex-euler``, ``sbdf3``
(Python steps) and ``sbdf2`` in the mode basis (fused kernel, ``embed=False``).
Run nice'd: ``nice python benchmarks/bench_fft_threshold.py``.
"""

from __future__ import annotations

import argparse
import platform
import time
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

from metachron import transforms
from metachron.model import ArrayModel
from metachron.params import ModelParams
from metachron.schemes import get_scheme
from metachron.simulate import single_threaded_blas

KINDS = {"periodic": transforms.HARTLEY, "open": transforms.DST1}
FOLDED = {transforms.HARTLEY: transforms.HARTLEY_FOLDED, transforms.DST1: transforms.DST1_FOLDED}
SIZES = {
    "periodic": (32, 48, 64, 80, 100, 128, 160, 200, 256, 400, 101, 211, 401, 509, 601),
    "open": (31, 63, 99, 127, 159, 199, 255, 399, 100, 200, 400, 600, 800),
}


@contextmanager
def forced_transform(code: int) -> Iterator[None]:
    """Make every basis use transform ``code`` (the rule is looked up at each call)."""
    original = transforms.transform_for
    transforms.transform_for = lambda kind, n: code  # type: ignore[assignment]
    try:
        yield
    finally:
        transforms.transform_for = original


def per_flagellum_step(bc: str, n: int, scheme: str, codes: tuple[int, ...],
                       steps: int, repeats: int = 5) -> list[float]:
    """Best of ``repeats`` wall seconds per flagellum-step of ``scheme`` with each transform
    in ``codes``, the codes timed in turn within every repeat (so that a slow spell of this
    shared machine weighs on all of them alike)."""
    params = ModelParams(n_flagella=n, bc=bc, eps=0.3)
    model = ArrayModel(params)
    kwargs = {"embed": False} if scheme == "sbdf2" else {}
    steppers = []
    for code in codes:
        with forced_transform(code):
            stepper = get_scheme(scheme)(model, 2e-3, model.initial_condition(), **kwargs)
            stepper.advance(4)  # compile, and leave the start-up steps behind
        steppers.append(stepper)
    best = [np.inf] * len(codes)
    with single_threaded_blas():
        for _ in range(repeats):
            for i, (code, stepper) in enumerate(zip(codes, steppers, strict=True)):
                with forced_transform(code):
                    t0 = time.perf_counter()
                    stepper.advance(steps)
                    best[i] = min(best[i], time.perf_counter() - t0)
    return [float(b / (steps * n)) for b in best]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--schemes", default="imex-euler,sbdf3,sbdf2")
    parser.add_argument("--bc", default="periodic,open")
    parser.add_argument("--sizes", nargs="*", metavar="BC:N,N,...", default=(),
                        help="array sizes per boundary instead of the default lists")
    parser.add_argument("--work", type=float, default=1e5,
                        help="flagellum-steps per timing (steps = work / N_c)")
    args = parser.parse_args()
    print(f"# {platform.processor() or platform.machine()}, numpy {np.__version__}")
    print("bc        N_c  fft_len  smooth  scheme       dense_us  folded_us  fft_us  "
          "fft/product  rule")
    sizes = dict(SIZES)
    for item in args.sizes:
        bc, _, ns = item.partition(":")
        sizes[bc] = tuple(int(v) for v in ns.split(","))
    for bc in args.bc.split(","):
        kind = KINDS[bc]
        for n in sizes[bc]:
            length = transforms.fft_length(kind, n)
            smooth = transforms.largest_prime_factor(length) <= transforms.SMOOTH_PRIME
            steps = max(20, int(args.work / n))
            for scheme in args.schemes.split(","):
                codes = (transforms.DENSE, FOLDED[kind], kind)
                times = per_flagellum_step(bc, n, scheme, codes, steps)
                t = {name: 1e6 * v for name, v in zip(("dense", "folded", "fft"), times,
                                                      strict=True)}
                product = t["folded"] if n >= transforms.FOLD_MIN else t["dense"]
                rule = "fft" if transforms.prefers_fft(kind, n) else "product"
                print(f"{bc:8s} {n:4d}  {length:7d}  {smooth!s:6s}  {scheme:11s} "
                      f"{t['dense']:9.3f}  {t['folded']:9.3f}  {t['fft']:6.3f}  "
                      f"{t['fft'] / product:11.2f}  {rule}", flush=True)


if __name__ == "__main__":
    main()
