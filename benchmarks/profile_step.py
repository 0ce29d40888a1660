"""Profile of one sbdf2 step on the paper's grid: transforms, banded sweeps, explicit terms.

    python benchmarks/profile_step.py [--n-flagella 10,100,800] [--bc periodic,open]

The fused kernels (:func:`metachron.schemes.kernels.sbdf2_advance` in the coupling's mode
basis, :func:`metachron.schemes.kernels.sbdf2_physical_advance` in physical space inside a
ring) cannot be split from outside, so each of their component kernels is timed on its own,
on arrays of the step's shapes, in a compiled loop (no Python call per repetition):

- modal path (rings below 64 flagella, chains below 128): the two mode transforms
  (dense product, folded product or FFT, as the step uses), the cubic term
  ``(h_xixi)^3`` (:func:`~metachron.schemes.kernels.cubic_of_second_derivative`) and the
  banded sweeps (:func:`~metachron.schemes.kernels.solve_modes`); the rest of the step
  (right-hand-side assembly, the transposed copies and the history shift) by difference;
- physical path: the two Hartley FFTs (:func:`~metachron.transforms.hartley_last`), the
  banded sweeps (one, or two for an array that differs from its ring), the capacitance
  correction (the rest of :func:`~metachron.schemes.kernels.embedded_solve`), and the
  explicit terms (stencil, cubic, coupling of the right-hand side, history shift) by
  difference.

Beside them: the transforms alone as numpy would do them from Python, ``np.fft.rfft`` and
``np.fft.irfft`` of the ``80 x N_c`` field (call overhead included). Every number is the best
of 3 x 7 short intervals (:data:`ROUNDS` calls of :func:`bench_schemes.time_advance`, the
whole step timed the same way), in us per flagellum-step.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import numba
import numpy as np

from bench_peers import machine  # benchmarks/ is on sys.path
from bench_performance import path_name
from bench_schemes import time_advance
from metachron.model import ArrayModel
from metachron.params import ModelParams
from metachron.schemes import get_scheme
from metachron.schemes.imex import SBDF2
from metachron.schemes.kernels import cubic_of_second_derivative, embedded_solve, solve_modes
from metachron.transforms import DENSE, hartley_last, transform_rows
from metachron.types import FloatArray

DT = 4e-3
#: Flagellum-steps per timed interval: a few milliseconds each, so that the best of seven has
#: a chance to miss the other jobs' time slices on this shared machine.
REPS_FLAGELLA = 4000
#: Calls of :func:`time_advance` per number (one after another): the best of
#: 3 x 7 intervals.
ROUNDS = 3


class Piece:
    """A component run ``n`` times by :meth:`advance`, so that :func:`time_advance` times it
    exactly like a stepper."""

    def __init__(self, run: Callable[[int], None]) -> None:
        self.run = run

    def advance(self, n_steps: int) -> None:
        self.run(n_steps)


@numba.njit(nogil=True)
def modal_transforms(code: int, first: FloatArray, second: FloatArray, u: FloatArray,
                     h: FloatArray, n_hat: FloatArray, reps: int) -> None:
    """The two mode transforms of one modal step (to physical space and back)."""
    for _ in range(reps):
        if code == DENSE:
            np.dot(second, u, h)
            np.dot(first, h, n_hat)
        else:
            transform_rows(code, first, second, u, h)
            transform_rows(code, first, second, h, n_hat)


@numba.njit(nogil=True)
def cubic_term(h3: FloatArray, inv_dx2: float, out3: FloatArray, reps: int) -> None:
    for _ in range(reps):
        cubic_of_second_derivative(h3, inv_dx2, out3)


@numba.njit(nogil=True)
def sweeps(bands_t: FloatArray, r_t: FloatArray, out_t: FloatArray, count: int,
           reps: int) -> None:
    """``count`` banded forward/back substitutions over every mode."""
    for _ in range(reps):
        for _ in range(count):
            solve_modes(bands_t, r_t, out_t)


@numba.njit(nogil=True)
def ring_ffts(x: FloatArray, work: FloatArray, reps: int) -> None:
    """The two Hartley FFTs of one embedded solve."""
    for _ in range(reps):
        hartley_last(x, work)
        hartley_last(work, x)


@numba.njit(nogil=True)
def solve_in_ring(bands_t: FloatArray, cas_cut: FloatArray, correction: FloatArray,
                  x0: FloatArray, x: FloatArray, work: FloatArray, y: FloatArray,
                  reps: int) -> None:
    """The whole embedded solve (on a fresh copy of the same right-hand side each time)."""
    for _ in range(reps):
        x[:, :] = x0
        embedded_solve(bands_t, cas_cut, correction, x, work, y)


@numba.njit(nogil=True)
def copy_only(x0: FloatArray, x: FloatArray, reps: int) -> None:
    for _ in range(reps):
        x[:, :] = x0


def numpy_ffts(field: FloatArray) -> Callable[[int], None]:
    """``rfft`` and ``irfft`` of the ``n x N_c`` field along the flagella, from Python."""
    n_c = field.shape[1]

    def run(reps: int) -> None:
        for _ in range(reps):
            np.fft.irfft(np.fft.rfft(field, axis=1), n=n_c, axis=1)

    return run


def us(seconds_per_step: float, n_c: int) -> float:
    return seconds_per_step * 1e6 / n_c


def profile(n_c: int, bc: str) -> dict[str, float | str]:
    """Component times (us per flagellum-step) of one sbdf2 step on ``n_c`` flagella."""
    params = ModelParams(n_flagella=n_c, bc=bc)
    model = ArrayModel(params)
    rng = np.random.default_rng(0)
    stepper = get_scheme("sbdf2")(model, DT, model.initial_condition())
    assert isinstance(stepper, SBDF2)
    n = model.grid.n
    reps = max(3, REPS_FLAGELLA // n_c)
    t = lambda run: us(min(time_advance(Piece(run), reps) for _ in range(ROUNDS)), n_c)  # noqa: E731
    row: dict[str, float | str] = {"path": path_name(params), "step": t(stepper.advance)}
    row["numpy_fft"] = t(numpy_ffts(rng.standard_normal((n, n_c))))
    ring = stepper._ring
    if ring is None:  # the modal path
        code, first, second = stepper._transform  # type: ignore[misc]
        u = rng.standard_normal((n_c, n))
        h, n_hat = np.empty_like(u), np.empty_like(u)
        row["transforms"] = t(lambda r: modal_transforms(code, first, second, u, h, n_hat, r))
        h3 = u.reshape(1, n_c, n)
        row["cubic"] = t(lambda r: cubic_term(h3, 1.0 / model.grid.dx**2, np.empty_like(h3),
                                              r))
        bands_t = stepper._solver.bands_t
        r_t = rng.standard_normal((n, n_c))
        row["sweeps"] = t(lambda r: sweeps(bands_t, r_t, np.empty_like(r_t), 1, r))
        row["correction"] = 0.0
        parts = row["transforms"] + row["cubic"] + row["sweeps"]
        row["rest"] = row["step"] - parts  # type: ignore[operator]
        row["rest_is"] = "rhs assembly and copies"
    else:
        emb = ring.embedding
        m = emb.ring
        x0 = np.zeros((n, m))
        x0[:, :n_c] = rng.standard_normal((n, n_c))
        x, work, y = np.empty_like(x0), np.empty_like(x0), np.empty_like(x0)
        row["transforms"] = t(lambda r: ring_ffts(x0.copy(), work, r))
        count = 1 if emb.cas_cut.shape[0] == 0 else 2
        row["sweeps"] = t(lambda r: sweeps(emb.bands_t, x0, y, count, r))
        solve = t(lambda r: solve_in_ring(emb.bands_t, emb.cas_cut, emb.correction, x0, x,
                                          work, y, r))
        solve -= t(lambda r: copy_only(x0, x, r))
        row["correction"] = solve - row["transforms"] - row["sweeps"]  # type: ignore[operator]
        row["cubic"] = float("nan")
        row["rest"] = row["step"] - solve  # type: ignore[operator]
        row["rest_is"] = "explicit terms (stencil, cubic, rhs, shift)"
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n-flagella", default="10,100,800")
    parser.add_argument("--bc", default="periodic,open")
    args = parser.parse_args()
    print(f"machine: {machine()}")
    print("us per flagellum-step, sbdf2 dt = 4e-3, 80 grid points, best of 3 x 7 short intervals")
    print("| N_c | bc | path | whole step | transforms | banded sweeps | cubic | correction "
          "| rest (by difference) | rest is | sum of timed parts | numpy rfft+irfft alone |")
    print("|---:|---|---|---:|---:|---:|---:|---:|---:|---|---:|---:|")
    for bc in args.bc.split(","):
        for n_c in (int(v) for v in args.n_flagella.split(",")):
            r = profile(n_c, bc)
            parts = sum(float(r[k]) for k in ("transforms", "sweeps", "correction"))
            if r["cubic"] == r["cubic"]:  # not NaN
                parts += float(r["cubic"])
            cubic = "" if r["cubic"] != r["cubic"] else f"{r['cubic']:.3f}"
            print(f"| {n_c} | {bc} | {r['path']} | {r['step']:.3f} | {r['transforms']:.3f} | "
                  f"{r['sweeps']:.3f} | {cubic} | {r['correction']:.3f} | {r['rest']:.3f} | "
                  f"{r['rest_is']} | {parts:.3f} | {r['numpy_fft']:.3f} |", flush=True)


if __name__ == "__main__":
    main()
