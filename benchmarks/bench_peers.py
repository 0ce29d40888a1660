"""metachron against what a user would otherwise run, side by side in one process (issue 21).

    python benchmarks/bench_peers.py [--n-flagella 10,30] [--spin-up 10] [--span 10]
                                     [--phase-n 100,10000]

1. **scipy ``solve_ivp``** (BDF, Radau, LSODA) on the method-of-lines form of Eq. 1,
   ``dh/dt = (I - eps A)^{-1} [L h + (h_xixi)^3]``, with the coupling applied as a
   precomputed dense inverse of ``I - eps A`` and the analytic Jacobian
   ``J = [(I - eps A)^{-1} (x) I_n] blockdiag(L + 3 diag((D2 h_j)^2) D2)`` (sparse for BDF and
   Radau; LSODA's wrapper takes only dense or banded Jacobians, so it gets ``J`` dense).
   The start is a saturated, beating state: Eq. 4 (seed 1) run with sbdf2 (dt = 4e-3) to
   ``t = spin_up``; every method then integrates the same state over ``span``. The reference
   is sbdf2 at dt/8 and dt/16 combined by Richardson extrapolation
   (``(4 h_{dt/16} - h_{dt/8}) / 3``); the error is ``max |h - h_ref| / max |h_ref|`` at
   the end. Each scipy method runs at rtol 1e-3 .. 1e-7 (atol = rtol * max |h0|), and the
   loosest rtol whose error is at most sbdf2's is the matched one.
2. **The paper's explicit Euler** (dt = 1e-5) on the same start, over a shortened span: its
   seconds per step (best of seven) give the extrapolated wall time of the whole span; its
   error is measured at the end of the short span.
3. **The phase model against the ``kuramoto`` PyPI package** (0.4.0) on a ring with the
   paper's sinusoidal Gamma at A = 1, alpha = 0 (``Gamma(psi) = -sin psi``), eps = 0.4,
   omega = 1.1, i.e. ``d theta_j/dt = omega + (K/2) sum_{nb} sin(theta_nb - theta_j)`` with
   ``K = 2 eps omega`` in kuramoto's units. metachron integrates with fixed-step RK4 at its
   default step (``integrate_phase_model``, ``tol = 0`` so it runs the whole span);
   kuramoto calls ``scipy.integrate.odeint`` (LSODA, rtol = atol = 1.49e-8) on a dense
   ``N_c x N_c`` adjacency and returns the phases on an output grid, given here the same step.

sbdf2 and Euler are timed with :func:`bench_schemes.time_advance` (best of seven); the scipy
and kuramoto runs, which take seconds each, with the best of ``--repeats`` whole runs.
"""

from __future__ import annotations

import argparse
import math
import platform
import subprocess
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy
import scipy.sparse as sp
from scipy.integrate import solve_ivp

from bench_schemes import time_advance  # benchmarks/ is on sys.path
from metachron.coupling import adjacency
from metachron.model import ArrayModel
from metachron.params import ModelParams
from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.phase_model import default_time_step, integrate_phase_model
from metachron.schemes import get_scheme
from metachron.seeding import initial_phases
from metachron.simulate import single_threaded_blas
from metachron.types import FloatArray

SBDF2_DT = 4e-3
PAPER_DT = 1e-5
RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7)
METHODS = ("BDF", "Radau", "LSODA")
#: A scipy run taking longer than this many seconds is stopped and reported as such.
WALL_CAP = 150.0


class WallCapExceeded(RuntimeError):
    """Raised inside a right-hand side when a run exceeds :data:`WALL_CAP`."""


def machine() -> str:
    """``lscpu`` model name and core count, Python and library versions."""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        model = next(line.split(":", 1)[1].strip() for line in out.splitlines()
                     if line.startswith("Model name"))
    except (OSError, subprocess.CalledProcessError, StopIteration):
        model = platform.processor() or platform.machine()
    import os

    return (f"{model}, {os.cpu_count()} cores, python {platform.python_version()}, "
            f"numpy {np.__version__}, scipy {scipy.__version__}")


def ratio(x: float) -> str:
    """A ratio to two decimals below 10, to the unit above."""
    return f"{x:.2f}" if x < 10 else f"{x:.0f}"


def rel_error(h: FloatArray, ref: FloatArray) -> float:
    """``max |h - h_ref| / max |h_ref|``."""
    return float(np.max(np.abs(h - ref)) / np.max(np.abs(ref)))


def sbdf2_run(model: ArrayModel, h0: FloatArray, dt: float, span: float) -> FloatArray:
    """sbdf2 from ``h0`` over ``span`` (a whole number of steps of ``dt``)."""
    stepper = get_scheme("sbdf2")(model, dt, h0)
    with single_threaded_blas():
        stepper.advance(round(span / dt))
    return stepper.h


class MethodOfLines:
    """Eq. 1 as one ODE system of ``N_c n`` unknowns, for scipy's ``solve_ivp``."""

    def __init__(self, model: ArrayModel) -> None:
        p = model.params
        self.shape = model.shape
        n_c, n = self.shape
        M = np.eye(n_c) - p.eps * adjacency(n_c, p.bc)
        self.m_inv = np.linalg.inv(M)
        self.linear_t = np.ascontiguousarray(model.linear.T)
        self.grid = model.grid
        self.d2 = sp.csr_matrix(model.grid.d2)
        self.coupling = sp.kron(sp.csr_matrix(self.m_inv), sp.identity(n), format="csr")
        self.linear_blocks = sp.kron(sp.identity(n_c), sp.csr_matrix(model.linear), format="csr")
        self.d2_blocks = sp.kron(sp.identity(n_c), self.d2, format="csr")
        self.deadline = math.inf
        self.n_jac = 0

    def fun(self, t: float, y: FloatArray) -> FloatArray:
        if time.perf_counter() > self.deadline:
            raise WallCapExceeded
        h = y.reshape(self.shape)
        d2 = self.grid.second_derivative(h)
        rhs = h @ self.linear_t + d2 * d2 * d2
        out: FloatArray = (self.m_inv @ rhs).ravel()
        return out

    def jac_sparse(self, t: float, y: FloatArray) -> sp.csr_matrix:
        self.n_jac += 1
        d2 = self.grid.second_derivative(y.reshape(self.shape)).ravel()
        inner = self.linear_blocks + sp.diags(3.0 * d2 * d2) @ self.d2_blocks
        return (self.coupling @ inner).tocsc()

    def jac_dense(self, t: float, y: FloatArray) -> FloatArray:
        dense: FloatArray = self.jac_sparse(t, y).toarray()
        return dense


def best_of(run: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """Best wall time of ``repeats`` calls of ``run`` and the last result (for the
    multi-second peer runs, too long for :func:`bench_schemes.time_advance`)."""
    best, result = math.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = run()
        best = min(best, time.perf_counter() - t0)
    return best, result


def scipy_run(mol: MethodOfLines, method: str, h0: FloatArray, span: float, rtol: float
              ) -> Any:
    """``solve_ivp`` over ``span``; None if it exceeded :data:`WALL_CAP`."""
    jac = mol.jac_dense if method == "LSODA" else mol.jac_sparse
    atol = rtol * float(np.max(np.abs(h0)))
    mol.deadline = time.perf_counter() + WALL_CAP
    mol.n_jac = 0
    try:
        with single_threaded_blas():
            sol = solve_ivp(mol.fun, (0.0, span), h0.ravel(), method=method, jac=jac,
                            rtol=rtol, atol=atol, t_eval=[span])
    except WallCapExceeded:
        return None
    finally:
        mol.deadline = math.inf
    return sol


def full_model(n_c: int, spin_up: float, span: float, repeats: int) -> None:
    model = ArrayModel(ModelParams(n_flagella=n_c, bc="periodic", seed=1))
    h0 = sbdf2_run(model, model.initial_condition(), SBDF2_DT, spin_up)
    fine8 = sbdf2_run(model, h0, SBDF2_DT / 8, span)
    fine16 = sbdf2_run(model, h0, SBDF2_DT / 16, span)
    ref = (4.0 * fine16 - fine8) / 3.0
    print(f"\n### periodic N_c = {n_c}, from sbdf2 t = {spin_up:g} (max |h0| = "
          f"{np.max(np.abs(h0)):.3f}) over t = {span:g}; reference error estimate "
          f"{rel_error(fine16, ref):.1e} (sbdf2 dt/16 vs extrapolated)")
    print("| method | setting | wall s | error at t_end | RHS evals | Jacobians | wall / sbdf2 |")
    print("|---|---|---:|---:|---:|---:|---:|")
    stepper = get_scheme("sbdf2")(model, SBDF2_DT, h0)
    steps = round(span / SBDF2_DT)
    wall_sbdf2 = time_advance(stepper, steps) * steps
    err_sbdf2 = rel_error(sbdf2_run(model, h0, SBDF2_DT, span), ref)
    print(f"| sbdf2 | dt = {SBDF2_DT:g} | {wall_sbdf2:.3f} | {err_sbdf2:.1e} | {steps} | 0 | 1 |")
    mol = MethodOfLines(model)
    for method in METHODS:
        for rtol in RTOLS:
            wall, sol = best_of(lambda m=method, r=rtol: scipy_run(mol, m, h0, span, r),
                                repeats)
            if sol is None:
                print(f"| {method} | rtol = {rtol:g} | > {WALL_CAP:g} (stopped) | | | | |")
                break
            err = rel_error(sol.y[:, -1].reshape(model.shape), ref)
            matched = " (matched)" if err <= err_sbdf2 else ""
            print(f"| {method} | rtol = {rtol:g}{matched} | {wall:.2f} | {err:.1e} | "
                  f"{sol.nfev} | {sol.njev} | {ratio(wall / wall_sbdf2)} |", flush=True)
            if err <= err_sbdf2:
                break
    short = min(span, 0.5)
    paper = get_scheme("paper")(model, PAPER_DT, h0)
    per_step = time_advance(paper, 2000)
    paper = get_scheme("paper")(model, PAPER_DT, h0)
    with single_threaded_blas():
        paper.advance(round(short / PAPER_DT))
    ref_short = (4.0 * sbdf2_run(model, h0, SBDF2_DT / 16, short)
                 - sbdf2_run(model, h0, SBDF2_DT / 8, short)) / 3.0
    err_short = rel_error(paper.h, ref_short)
    err_sbdf2_short = rel_error(sbdf2_run(model, h0, SBDF2_DT, short), ref_short)
    wall_paper = per_step * span / PAPER_DT
    print(f"| paper (explicit Euler) | dt = {PAPER_DT:g}, {per_step * 1e6:.1f} us/step | "
          f"{wall_paper:.1f} (extrapolated) | {err_short:.1e} at t = {short:g} "
          f"(sbdf2: {err_sbdf2_short:.1e}) | {round(span / PAPER_DT)} | 0 | "
          f"{ratio(wall_paper / wall_sbdf2)} |", flush=True)


#: Largest ring on which the kuramoto package runs its whole span here: one of its
#: right-hand sides at N_c = 10,000 builds five dense 10^4 x 10^4 arrays (4 GB, about 30 s).
KURAMOTO_MAX_FULL = 1000


def phase_models(sizes: list[int], t_spans: dict[int, float], repeats: int) -> None:
    from kuramoto import Kuramoto

    class CountingKuramoto(Kuramoto):  # type: ignore[misc]
        """kuramoto's model, counting its right-hand-side evaluations."""

        calls = 0

        def derivative(self, *args: Any) -> Any:
            self.calls += 1
            return super().derivative(*args)

    eps, omega = 0.4, 1.1
    gamma = CouplingFunction.sinusoidal(1.0, 0.0)  # Gamma(psi) = -sin(psi)
    dt = default_time_step(gamma, eps, omega)
    print(f"\n### phase model, ring, Gamma = -sin psi, eps = {eps}, omega = {omega}: "
          f"metachron RK4 dt = {dt:.4f}; kuramoto odeint output every dt")
    print("| N_c | t | metachron s | kuramoto s | kuramoto RHS evals | kuramoto / metachron "
          "| max abs difference of final phases |\n|---:|---:|---:|---:|---:|---:|---:|")
    for n_c in sizes:
        t_max = t_spans[n_c]
        wall_m, run = best_of(lambda n=n_c, t=t_max: integrate_phase_model(
            initial_phases(1, n), gamma, eps=eps, omega=omega, t_max=t, tol=0.0), repeats)
        steps = round(run.t[0] / dt)
        t_end = steps * dt
        full = n_c <= KURAMOTO_MAX_FULL
        n_k = n_c if full else KURAMOTO_MAX_FULL
        # kuramoto's grid is linspace(0, T, int(T / dt)): T = t_end and int(T / dt) =
        # steps + 1 points make its spacing metachron's step and its last point t_end.
        model = CountingKuramoto(coupling=2.0 * eps * omega, dt=t_end / (steps + 1.5),
                                 T=t_end, natfreqs=np.full(n_k, omega))
        theta_k = initial_phases(1, n_k)
        wall_k, series = best_of(lambda m=model, n=n_k, th=theta_k: m.run(
            adj_mat=adjacency(n, "periodic"), angles_vec=th.copy()), repeats if full else 1)
        evals = model.calls // (repeats if full else 1)
        if full:
            phi_k = series[:, -1] - omega * t_end
            diff = f"{np.max(np.abs(np.angle(np.exp(1j * (phi_k - run.phi[0]))))):.1e}"
            k_text = f"{wall_k:.2f}"
        else:  # one right-hand side at n_c, times the evaluations counted at n_k
            big = Kuramoto(coupling=2.0 * eps * omega, dt=dt, T=t_end,
                           natfreqs=np.full(n_c, omega))
            adj = adjacency(n_c, "periodic")
            theta = initial_phases(1, n_c)
            per_eval, _ = best_of(lambda b=big, a=adj, th=theta: b.derivative(
                th, 0.0, a, eps * omega), 1)
            del adj
            k_text = (f"{per_eval * evals:.0f} (estimated: {per_eval:.1f} s per RHS x "
                      f"{evals} RHS counted at N_c = {n_k})")
            wall_k = per_eval * evals
            diff = "(not run)"
        print(f"| {n_c} | {t_end:.1f} | {wall_m:.3f} | {k_text} | {evals} | "
              f"{ratio(wall_k / wall_m)} | {diff} |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n-flagella", default="10,30")
    parser.add_argument("--spin-up", type=float, default=10.0)
    parser.add_argument("--span", type=float, default=10.0)
    parser.add_argument("--phase-n", default="100,10000")
    parser.add_argument("--phase-t", default="1000,10",
                        help="phase-model time span per --phase-n entry")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--skip-full", action="store_true")
    args = parser.parse_args()
    print(f"machine: {machine()}")
    if not args.skip_full:
        for n_c in (int(x) for x in args.n_flagella.split(",")):
            full_model(n_c, args.spin_up, args.span, args.repeats)
    sizes = [int(x) for x in args.phase_n.split(",")]
    spans = dict(zip(sizes, (float(x) for x in args.phase_t.split(",")), strict=True))
    phase_models(sizes, spans, args.repeats)


if __name__ == "__main__":
    main()
