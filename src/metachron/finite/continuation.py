"""Pseudo-arclength continuation of a twisted state in the coupling ``eps``.

The branch ``(x(s), omega(s), eps(s))`` of harmonic-balance solutions
(:mod:`metachron.finite.equations`) is followed in its arclength ``s`` (Keller's method), so
that folds in ``eps`` are passed: predictor along the tangent, corrector by Newton on the
residual, the phase condition and ``t . W (y - y_pred) = 0``. The norm ``W`` weighs the
coefficients by ``1 / size``, ``omega`` by ``1 / omega_start^2`` and ``eps`` by 1 (a step
``ds`` is a relative change of the state). Each requested ``eps`` that a step
crosses is then solved at fixed ``eps`` from the interpolated point (so the stored values sit
exactly on the grid); a sign change of ``d eps / ds`` is recorded as a fold.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from metachron.errors import NotConvergedError, ParameterError
from metachron.finite.equations import TwistedEquations
from metachron.finite.twisted import TwistedState, harmonic_tail, newton_solve, twisted_state
from metachron.operators import FlagellumGrid
from metachron.types import FloatArray


@dataclasses.dataclass(frozen=True)
class Branch:
    """A continued branch: the states at the requested ``eps`` and the folds passed."""

    winding: int
    eps: FloatArray
    states: tuple[TwistedState, ...]
    folds: tuple[float, ...]
    steps: int


def _augmented(eqs: TwistedEquations, y: FloatArray, prow: FloatArray) -> sp.csc_matrix:
    n = eqs.size
    x, omega, eps = y[:n], float(y[n]), float(y[n + 1])
    return sp.bmat(
        [[eqs.jacobian(x, omega, eps), sp.csc_matrix(eqs.d_omega(x, eps)[:, None]),
          sp.csc_matrix(eqs.d_eps(x, omega)[:, None])],
         [sp.csr_matrix(prow[None, :]), None, None]],
        format="csc",
    )


def _tangent(aug: sp.csc_matrix, previous: FloatArray) -> FloatArray:
    """Unit null vector of the ``(size + 1) x (size + 2)`` augmented Jacobian, oriented like
    ``previous``."""
    mat = sp.vstack([aug, sp.csr_matrix(previous[None, :])], format="csc")
    rhs = np.zeros(mat.shape[0])
    rhs[-1] = 1.0
    t = spla.splu(mat).solve(rhs)
    t /= np.linalg.norm(t)
    result: FloatArray = t if float(t @ previous) >= 0 else -t
    return result


def continue_in_eps(
    start: TwistedState,
    eps_values: FloatArray,
    ds: float = 0.2,
    max_steps: int = 400,
) -> Branch:
    """Follow ``start``'s branch through every ``eps`` in ``eps_values`` (increasing, the first
    at or above ``start``'s ``eps``), at the harmonic count ``K`` of ``start``.

    Raises
    ------
    NotConvergedError
        If the corrector fails even at the smallest step.
    """
    targets = np.sort(np.asarray(eps_values, dtype=float))
    p = start.params
    eqs = TwistedEquations(FlagellumGrid(p.length, p.dx), p.c, start.psi0, start.n_harmonics,
                           p.coupling_range, p.coupling_decay)
    n = eqs.size
    scale = np.ones(n + 2)
    scale[:n] = 1.0 / n
    scale[n] = 1.0 / start.omega**2
    x0 = eqs.basis.pack(start.coefficients)
    prow = eqs.phase_row(start.coefficients[1].copy())
    y = np.concatenate([x0, [start.omega, p.eps]])
    t = np.zeros(n + 2)
    t[n + 1] = 1.0
    t = _tangent(_augmented(eqs, y, prow), t)
    found: dict[int, TwistedState] = {}
    folds: list[float] = []
    h = ds
    steps = 0

    def solve_fixed(guess: FloatArray, e: float) -> TwistedState:
        sol = newton_solve(eqs, guess[:n], float(guess[n]), e, start.coefficients[1].copy())
        coeffs = eqs.basis.unpack(sol.x)
        return TwistedState(dataclasses.replace(p, eps=e), start.winding, coeffs, sol.omega,
                            sol.residual, sol.iterations, harmonic_tail(coeffs),
                            start.omega_isolated)

    for i, e in enumerate(targets):
        if abs(e - p.eps) <= 1e-14:
            found[i] = start
    while len(found) < targets.size and steps < max_steps:
        steps += 1
        y_pred = y + h * t
        ok = False
        y_new = y_pred.copy()
        for _ in range(12):
            x, omega, eps = y_new[:n], float(y_new[n]), float(y_new[n + 1])
            try:
                dataclasses.replace(p, eps=eps)  # validates eps (I - eps A positive definite)
            except ParameterError:
                break
            res = np.concatenate([eqs.residual(x, omega, eps), [float(prow @ x)],
                                  [float((t * scale) @ (y_new - y_pred))]])
            mat = sp.vstack([_augmented(eqs, y_new, prow), sp.csr_matrix((t * scale)[None, :])],
                            format="csc")
            delta = spla.splu(mat).solve(-res)
            y_new = y_new + delta
            if float(np.max(np.abs(delta[:n]))) <= 1e-11 * max(float(np.max(np.abs(x))), 1e-300) \
                    and abs(delta[n]) <= 1e-11 * abs(omega) and abs(delta[n + 1]) <= 1e-13:
                ok = True
                break
        if not ok:
            h *= 0.5
            if h < 1e-6 * ds:
                raise NotConvergedError(
                    f"continuation of n = {start.winding} stalled at eps = {y[n + 1]:.6g}"
                )
            continue
        t_new = _tangent(_augmented(eqs, y_new, prow), t)
        if t_new[n + 1] * t[n + 1] < 0:
            folds.append(float(y_new[n + 1]))
        lo, hi = sorted((float(y[n + 1]), float(y_new[n + 1])))
        for i, e in enumerate(targets):
            if i not in found and lo <= e <= hi:
                frac = (e - y[n + 1]) / (y_new[n + 1] - y[n + 1]) if hi > lo else 0.0
                found[i] = solve_fixed(y + frac * (y_new - y), float(e))
        y, t = y_new, t_new
        h = min(1.3 * h, ds)
        if float(y[n + 1]) > targets[-1] + ds and t[n + 1] > 0:
            break
    missing = [float(targets[i]) for i in range(targets.size) if i not in found]
    if missing:
        raise NotConvergedError(
            f"continuation of n = {start.winding} did not reach eps = {missing[0]:.6g} "
            f"in {steps} steps"
        )
    return Branch(start.winding, targets, tuple(found[i] for i in range(targets.size)),
                  tuple(folds), steps)


def branch(
    n_flagella: int,
    winding: int,
    eps_values: FloatArray,
    c: float = 1.5,
    length: float = 12.0,
    dx: float = 0.15,
    n_harmonics: int | None = None,
    coupling_range: int = 1,
    coupling_decay: float = 1.0,
    ds: float = 0.2,
) -> Branch:
    """The branch of winding ``n`` over ``eps_values``: solved at the first ``eps``
    (:func:`~metachron.finite.twisted.twisted_state`, ``K`` the larger of its convergence
    test's choices at the first and the last ``eps``), then continued
    (:func:`continue_in_eps`)."""
    targets = np.sort(np.asarray(eps_values, dtype=float))
    if targets.size == 0 or not np.all(np.isfinite(targets)):
        raise ParameterError("eps", eps_values, "must be one or more finite numbers")
    def solve(e: float, k: int | None) -> TwistedState:
        return twisted_state(n_flagella, winding, eps=e, c=c, length=length, dx=dx,
                             n_harmonics=k, coupling_range=coupling_range,
                             coupling_decay=coupling_decay)

    k = n_harmonics
    if k is None:
        k = max(solve(float(e), None).n_harmonics for e in (targets[0], targets[-1]))
    first = solve(float(targets[0]), k)
    if not math.isfinite(first.omega):
        raise NotConvergedError("no state at the first eps")
    return continue_in_eps(first, targets, ds=ds)
