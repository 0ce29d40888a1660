"""Pseudo-arclength continuation through a fold (metachron.finite.continuation).

No twisted-state branch at the paper's parameters has a fold in eps, so the fold passage is
tested on a problem with a known quadratic fold through the same routines
(:func:`arclength`, :func:`locate_fold`) that :func:`continue_in_eps` uses.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from metachron.errors import ParameterError
from metachron.finite.continuation import ArclengthStep, arclength, locate_fold
from metachron.types import FloatArray


class SaddleNode:
    """Equilibria of ``x1' = x1^2 + x2 + mu - 1``, ``x2' = x1 - 2 x2``: ``x2 = x1 / 2`` and
    ``mu = 1 - x1^2 - x1 / 2``, a fold at ``x1 = -1/4``, ``mu = 17/16``. The Jacobian
    ``[[2 x1, 1], [1, -2]]`` has determinant ``-4 x1 - 1``: stable node for ``x1 < -1/4``,
    saddle (one real exponent > 0) beyond."""

    calls = 0

    def residual(self, y: FloatArray) -> FloatArray:
        x1, x2, mu = y
        return np.array([x1 * x1 + x2 + mu - 1.0, x1 - 2.0 * x2])

    def state_jacobian(self, y: FloatArray) -> FloatArray:
        return np.array([[2.0 * y[0], 1.0], [1.0, -2.0]])

    def jacobian(self, y: FloatArray) -> sp.csc_matrix:
        self.calls += 1
        return sp.csc_matrix(np.hstack([self.state_jacobian(y), [[1.0], [0.0]]]))

    def admissible(self, y: FloatArray) -> bool:
        return bool(abs(y[2]) < 10.0)

    def converged(self, delta: FloatArray, y: FloatArray) -> bool:
        return bool(np.max(np.abs(delta)) < 1e-13)


def _walk(ds: float = 0.1) -> tuple[SaddleNode, list[ArclengthStep]]:
    """From the stable point at mu = 1/2 (x1 = -1) with mu increasing, until mu is back at
    1/2 on the saddle side."""
    prob = SaddleNode()
    steps = []
    for step in arclength(prob, np.array([-1.0, -0.5, 0.5]), np.array([0.0, 0.0, 1.0]),
                          np.ones(3), ds, max_steps=200):
        steps.append(step)
        if step.y[0] > 0 and step.y[2] < 0.5:
            break
    return prob, steps


def test_the_branch_passes_the_fold() -> None:
    """mu rises along the arclength to the fold and falls after it; every point is on the
    exact curve; exactly one step brackets the fold."""
    prob, steps = _walk()
    mu = np.array([s.y[2] for s in steps])
    x1 = np.array([s.y[0] for s in steps])
    for s in steps:
        assert np.max(np.abs(prob.residual(s.y))) < 1e-12
        assert np.linalg.norm(s.tangent) == pytest.approx(1.0, abs=1e-14)
    assert np.all(np.diff(x1) > 0)  # the walk goes one way along the curve
    top = int(np.argmax(mu))
    assert np.all(np.diff(mu[: top + 1]) > 0)
    assert np.all(np.diff(mu[top:]) < 0)
    assert [s.fold for s in steps].count(True) == 1
    assert x1[-1] > 0.0
    assert mu[-1] < 0.5


def test_fold_location_and_the_exponent_through_zero() -> None:
    """locate_fold puts the fold at (x1, mu) = (-1/4, 17/16) to 1e-9; the state Jacobian's
    exponents change from two negative (stable) before it to one positive real one after."""
    prob, steps = _walk()
    step = next(s for s in steps if s.fold)
    y = locate_fold(prob, step, np.ones(3))
    assert abs(y[0] + 0.25) < 1e-9
    assert abs(y[2] - 17.0 / 16.0) < 1e-12
    before = np.linalg.eigvals(prob.state_jacobian(step.previous))
    after = np.linalg.eigvals(prob.state_jacobian(step.y))
    assert np.all(before.real < 0)
    assert np.all(np.abs(after.imag) == 0)
    assert np.sum(after.real > 0) == 1
    at = np.sort(np.linalg.eigvals(prob.state_jacobian(y)).real)
    assert abs(at[-1]) < 1e-8  # the exponent passing through 0 sits at 0 at the fold


def test_the_step_length_does_not_change_the_fold() -> None:
    """Coarser steps bracket the fold elsewhere but locate it at the same point."""
    found = []
    for ds in (0.05, 0.3):
        prob, steps = _walk(ds)
        found.append(locate_fold(prob, next(s for s in steps if s.fold), np.ones(3)))
    np.testing.assert_allclose(found[0], found[1], atol=1e-9)


def test_locate_fold_refuses_a_step_without_a_fold() -> None:
    prob, steps = _walk()
    with pytest.raises(ParameterError):
        locate_fold(prob, steps[0], np.ones(3))
