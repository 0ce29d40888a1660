"""Pseudo-arclength continuation (Keller's method), and its use for twisted states in ``eps``.

The generic part follows a curve ``F(y) = 0``, ``F: R^(N+1) -> R^N``, whose last unknown is
the parameter, in its arclength ``s`` (:func:`arclength`): predictor ``y + ds t`` along the unit
tangent ``t`` (the null vector of ``dF/dy``, oriented like the previous one), corrector by
Newton on ``F`` and the hyperplane ``t . W (y - y_pred) = 0`` (``W`` a diagonal weight), with
the step halved when the corrector fails and regrown by 1.3 up to ``ds`` when it succeeds. A
fold of the parameter is a sign change of the tangent's last component ``d p / ds``; it is
passed like any other point, and :func:`locate_fold` finds it between the two steps that
bracket it (regula falsi on ``d p / ds = 0`` along the first step's hyperplanes).

For a twisted state (:mod:`metachron.finite.equations`) ``y = (x, omega, eps)`` and ``F`` is
the harmonic-balance residual with the phase condition (:class:`TwistedBranchProblem`); the
norm ``W`` weighs the coefficients by ``1 / size``, ``omega`` by ``1 / omega_start^2`` and
``eps`` by 1 (a step ``ds`` is a relative change of the state). Each requested ``eps`` that a
step crosses is then solved at fixed ``eps`` from the interpolated point (so the stored values
sit exactly on the grid); the folds passed are recorded (:func:`continue_in_eps`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from typing import Protocol

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from metachron.errors import NotConvergedError, ParameterError
from metachron.finite.equations import TwistedEquations
from metachron.finite.twisted import TwistedState, harmonic_tail, newton_solve, twisted_state
from metachron.operators import FlagellumGrid
from metachron.params import ModelParams
from metachron.types import FloatArray

#: Most Newton iterations of one corrector.
CORRECTOR_ITERATIONS = 12


class ArclengthProblem(Protocol):
    """A curve ``F(y) = 0`` with the parameter as the last unknown of ``y`` (module docstring)."""

    def residual(self, y: FloatArray) -> FloatArray:
        """``F(y)``, length ``N`` for ``y`` of length ``N + 1``."""

    def jacobian(self, y: FloatArray) -> sp.spmatrix:
        """``dF/dy``, shape ``(N, N + 1)``."""

    def admissible(self, y: FloatArray) -> bool:
        """Whether ``F`` may be evaluated at ``y`` (e.g. the parameter in its range)."""

    def converged(self, delta: FloatArray, y: FloatArray) -> bool:
        """Whether a Newton update ``delta`` at ``y`` is small enough to stop."""


@dataclasses.dataclass(frozen=True)
class ArclengthStep:
    """One accepted step from ``previous`` to ``y``.

    Attributes
    ----------
    previous, y
        The points before and after the step.
    tangent_previous, tangent
        Unit tangents there (oriented alike).
    length
        Arclength ``ds`` of the step (in the weighted norm of the predictor).
    attempts
        Corrector attempts so far, failed ones included (the continuation's cost).
    """

    previous: FloatArray
    y: FloatArray
    tangent_previous: FloatArray
    tangent: FloatArray
    length: float
    attempts: int

    @property
    def fold(self) -> bool:
        """The parameter's direction ``d p / ds`` changed sign over the step."""
        return bool(self.tangent[-1] * self.tangent_previous[-1] < 0)


def tangent(jac: sp.spmatrix, previous: FloatArray) -> FloatArray:
    """Unit null vector of the ``N x (N + 1)`` Jacobian ``jac``, oriented like ``previous``."""
    mat = sp.vstack([jac, sp.csr_matrix(previous[None, :])], format="csc")
    rhs = np.zeros(mat.shape[0])
    rhs[-1] = 1.0
    t = spla.splu(mat).solve(rhs)
    t /= np.linalg.norm(t)
    result: FloatArray = t if float(t @ previous) >= 0 else -t
    return result


def correct(problem: ArclengthProblem, y_pred: FloatArray, normal: FloatArray,
            ) -> FloatArray | None:
    """Newton on ``F(y) = 0``, ``normal . (y - y_pred) = 0`` from ``y_pred``; ``None`` if it
    does not converge in :data:`CORRECTOR_ITERATIONS` or leaves the admissible set."""
    y = y_pred.copy()
    for _ in range(CORRECTOR_ITERATIONS):
        if not problem.admissible(y):
            return None
        res = np.concatenate([problem.residual(y), [float(normal @ (y - y_pred))]])
        mat = sp.vstack([problem.jacobian(y), sp.csr_matrix(normal[None, :])], format="csc")
        delta = spla.splu(mat).solve(-res)
        y = y + delta
        if problem.converged(delta, y - delta):
            return y
    return None


def arclength(problem: ArclengthProblem, y0: FloatArray, direction: FloatArray,
              scale: FloatArray, ds: float, max_steps: int = 400) -> Iterator[ArclengthStep]:
    """Steps along the curve through ``y0`` (a solution), leaving it along the tangent nearest
    ``direction``; stops after ``max_steps`` corrector attempts (the caller may stop earlier).

    Raises
    ------
    NotConvergedError
        If the corrector fails even at ``1e-6 ds``.
    """
    y = np.asarray(y0, dtype=float)
    t = tangent(problem.jacobian(y), np.asarray(direction, dtype=float))
    h = ds
    attempts = 0
    while attempts < max_steps:
        attempts += 1
        y_pred = y + h * t
        y_new = correct(problem, y_pred, t * scale)
        if y_new is None:
            h *= 0.5
            if h < 1e-6 * ds:
                raise NotConvergedError(f"continuation stalled at parameter {y[-1]:.6g}")
            continue
        t_new = tangent(problem.jacobian(y_new), t)
        yield ArclengthStep(y, y_new, t, t_new, h, attempts)
        y, t = y_new, t_new
        h = min(1.3 * h, ds)


def locate_fold(problem: ArclengthProblem, step: ArclengthStep, scale: FloatArray,
                tol: float = 1e-12, max_iter: int = 60) -> FloatArray:
    """The fold inside ``step`` (``step.fold``): the point ``y(s)``, ``0 < s < step.length``,
    on the curve (corrected on the hyperplane through ``previous + s t_previous``) where the
    tangent's last component vanishes, by regula falsi (Illinois) in ``s`` to ``|d p / ds| <
    tol``."""
    if not step.fold:
        raise ParameterError("step", "no fold", "a step whose d p / ds changes sign")
    t0 = step.tangent_previous
    normal = t0 * scale

    def at(s: float) -> tuple[FloatArray, float]:
        y = correct(problem, step.previous + s * t0, normal)
        if y is None:
            raise NotConvergedError(f"corrector failed while locating the fold (s = {s:.3g})")
        return y, float(tangent(problem.jacobian(y), t0)[-1])

    a, fa = 0.0, float(t0[-1])
    b, fb = step.length, float(step.tangent[-1])
    y_best = step.y
    for _ in range(max_iter):
        s = b - fb * (b - a) / (fb - fa)
        y_best, fs = at(s)
        if abs(fs) < tol:
            break
        if fs * fb < 0:  # the root lies between s and b
            a, fa = b, fb
        else:  # between a and s: halve the kept end's value (Illinois)
            fa *= 0.5
        b, fb = s, fs
    return y_best


class TwistedBranchProblem:
    """The harmonic-balance equations of a twisted state with the phase condition, as a curve
    in ``y = (x, omega, eps)`` (:class:`ArclengthProblem`)."""

    def __init__(self, eqs: TwistedEquations, params: ModelParams, prow: FloatArray) -> None:
        self.eqs = eqs
        self.params = params
        self.prow = prow

    def residual(self, y: FloatArray) -> FloatArray:
        n = self.eqs.size
        return np.concatenate([self.eqs.residual(y[:n], float(y[n]), float(y[n + 1])),
                               [float(self.prow @ y[:n])]])

    def jacobian(self, y: FloatArray) -> sp.spmatrix:
        eqs, n = self.eqs, self.eqs.size
        x, omega, eps = y[:n], float(y[n]), float(y[n + 1])
        return sp.bmat(
            [[eqs.jacobian(x, omega, eps), sp.csc_matrix(eqs.d_omega(x, eps)[:, None]),
              sp.csc_matrix(eqs.d_eps(x, omega)[:, None])],
             [sp.csr_matrix(self.prow[None, :]), None, None]],
            format="csc",
        )

    def admissible(self, y: FloatArray) -> bool:
        try:
            dataclasses.replace(self.params, eps=float(y[-1]))  # I - eps A positive definite
        except ParameterError:
            return False
        return True

    def converged(self, delta: FloatArray, y: FloatArray) -> bool:
        n = self.eqs.size
        return bool(float(np.max(np.abs(delta[:n])))
                    <= 1e-11 * max(float(np.max(np.abs(y[:n]))), 1e-300)
                    and abs(delta[n]) <= 1e-11 * abs(y[n]) and abs(delta[n + 1]) <= 1e-13)


@dataclasses.dataclass(frozen=True)
class Branch:
    """A continued branch: the states at the requested ``eps`` and the folds passed (their
    ``eps``, located by :func:`locate_fold`)."""

    winding: int
    eps: FloatArray
    states: tuple[TwistedState, ...]
    folds: tuple[float, ...]
    steps: int


def continue_in_eps(
    start: TwistedState,
    eps_values: FloatArray,
    ds: float = 0.2,
    max_steps: int = 400,
) -> Branch:
    """Follow ``start``'s branch through every ``eps`` in ``eps_values`` (increasing, the first
    at or above ``start``'s ``eps``), at the harmonic count ``K`` of ``start``
    (:func:`arclength` on :class:`TwistedBranchProblem`).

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
    problem = TwistedBranchProblem(eqs, p, eqs.phase_row(start.coefficients[1].copy()))
    y0 = np.concatenate([eqs.basis.pack(start.coefficients), [start.omega, p.eps]])
    direction = np.zeros(n + 2)
    direction[n + 1] = 1.0
    found: dict[int, TwistedState] = {}
    folds: list[float] = []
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
    walk = arclength(problem, y0, direction, scale, ds, max_steps)
    try:
        for step in walk if len(found) < targets.size else ():
            steps = step.attempts
            y, y_new = step.previous, step.y
            if step.fold:
                folds.append(float(locate_fold(problem, step, scale)[n + 1]))
            lo, hi = sorted((float(y[n + 1]), float(y_new[n + 1])))
            for i, e in enumerate(targets):
                if i not in found and lo <= e <= hi:
                    frac = (e - y[n + 1]) / (y_new[n + 1] - y[n + 1]) if hi > lo else 0.0
                    found[i] = solve_fixed(y + frac * (y_new - y), float(e))
            if len(found) == targets.size or (
                    float(y_new[n + 1]) > targets[-1] + ds and step.tangent[n + 1] > 0):
                break
    except NotConvergedError as exc:
        raise NotConvergedError(f"n = {start.winding}: {exc}") from None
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
