"""Cost of noise, frequency disorder and the tilt on a periodic carpet (sbdf2).

A 32 x 32 periodic square carpet (eps = 0.2, the paper's grid), stepped 200 steps after 20
warm-up steps (the compile and the start-up step), with each extension alone, all on the
physical torus path (metachron.schemes.torus); the tilt also on the modal path (its pairwise
solve). Prints microseconds per flagellum-step.

    PYTHONPATH=src python benchmarks/bench_carpet_extensions.py
"""

from __future__ import annotations

import time

from metachron.model import ArrayModel
from metachron.params import ModelParams
from metachron.schemes import get_scheme
from metachron.seeding import initial_phases
from metachron.simulate import single_threaded_blas


def per_flagellum_step(params: ModelParams, steps: int,
                       embed: bool = True) -> tuple[float, str]:
    """Microseconds per flagellum-step of sbdf2 on ``params``, and the path it took."""
    model = ArrayModel(params)
    h0 = model.initial_condition(initial_phases(params.seed, params.n_flagella))
    stepper = get_scheme("sbdf2")(model, 2e-3, h0, embed=embed)
    with single_threaded_blas():
        stepper.advance(20)
        start = time.perf_counter()
        stepper.advance(steps)
        elapsed = time.perf_counter() - start
    path = "physical torus" if stepper._ring is not None else "modal"
    return elapsed / steps / params.n_flagella * 1e6, path


def main() -> None:
    base = ModelParams.carpet("square", (32, 32), eps=0.2, amplitude=1e-5, seed=1)
    cases = [("paper", {}, 200), ("freq_spread 0.1", {"freq_spread": 0.1}, 200),
             ("noise 1e-4", {"noise": 1e-4}, 200),
             ("noise 1e-4, freq_spread 0.1", {"noise": 1e-4, "freq_spread": 0.1}, 200),
             ("asymmetry 0.2", {"asymmetry": 0.2}, 200)]
    print("| 32x32 periodic carpet | path | us per flagellum-step |")
    print("|---|---|---|")
    for name, fields, steps in cases:
        us, path = per_flagellum_step(base.replace(**fields), steps)
        print(f"| {name} | {path} | {us:.2f} |")
    us, path = per_flagellum_step(base.replace(asymmetry=0.2), 50, embed=False)
    print(f"| asymmetry 0.2 | {path} | {us:.2f} |")


if __name__ == "__main__":
    main()
