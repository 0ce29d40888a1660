"""The oscillator protocol of the phase reduction: an autonomous ODE with an inner product.

Everything in the limit-cycle and adjoint code (:mod:`metachron.phase.radau`,
:mod:`metachron.phase.shooting`, :mod:`metachron.phase.adjoint`) is generic over an
:class:`OscillatorSystem`, so that the same code path can be checked on systems with known
answers (:mod:`metachron.phase.stuart_landau`); the flagellum is one instance
(:func:`metachron.phase.reduction.flagellum_system`). This module is a leaf.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from metachron.types import FloatArray


@dataclasses.dataclass(frozen=True)
class OscillatorSystem:
    """An autonomous ODE ``dx/dt = f(x)`` with an inner product ``<u, v> = sum_i w_i u_i v_i``.

    Parameters
    ----------
    rhs
        ``f(x)`` for a state of shape ``(dim,)``.
    jacobian
        ``J(x) = df/dx``, shape ``(dim, dim)``.
    weights
        Positive weights ``w`` of the inner product (for the flagellum the trapezoid weights in
        ``xi``, so that ``<u, v>`` is the integral of Eq. 17).
    name
        A label for reports.
    bandwidth
        If given, ``J[i, j] = 0`` for ``|i - j| > bandwidth`` (the flagellum's finite
        differences: 2); the stage equations are then solved with banded LU.
    """

    rhs: Callable[[FloatArray], FloatArray]
    jacobian: Callable[[FloatArray], FloatArray]
    weights: FloatArray
    name: str = "oscillator"
    bandwidth: int | None = None

    @property
    def dim(self) -> int:
        """Number of unknowns."""
        return int(self.weights.size)

    def inner(self, u: FloatArray, v: FloatArray) -> FloatArray:
        """Weighted inner product along the last axis, ``sum_i w_i u_i v_i``."""
        result: FloatArray = np.sum(u * v * self.weights, axis=-1)
        return result

    def adjoint_jacobian(self, x: FloatArray) -> FloatArray:
        """``J^* = W^{-1} J^T W``, the adjoint of ``J(x)`` in the weighted inner product."""
        w = self.weights
        result: FloatArray = (self.jacobian(x).T * w[None, :]) / w[:, None]
        return result
