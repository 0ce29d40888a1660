"""The Stuart-Landau oscillator: a test system with a closed-form phase sensitivity.

``dz/dt = (1 + i w0) z - (1 + i b) |z|^2 z`` written as a real system ``x = (Re z, Im z)``. Its
limit cycle is ``r = 1`` with ``omega = w0 - b``, ``X_0(theta) = (cos theta, sin theta)``. The
asymptotic phase is ``Theta(z) = arg z - b ln |z|`` (``dTheta/dt = w0 - b`` everywhere), so the
phase sensitivity (Euclidean gradient of ``Theta`` on the cycle) is

    Z(theta) = (-sin theta - b cos theta,  cos theta - b sin theta),

normalised by ``Z . dX_0/dtheta = 1`` (Nakao, Contemp. Phys. 57, 188 (2016), Sec. 3.3). In a
weighted inner product ``<u, v> = u^T W v`` the adjoint zero mode is ``W^{-1} Z``. The other
Floquet exponent is ``-2`` (multiplier ``exp(-2 T)``). This exercises exactly the code path of
the flagellum's reduction (:func:`metachron.phase.reduction.reduce_system`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from metachron.phase.limit_cycle import OscillatorSystem
from metachron.types import FloatArray


def stuart_landau_system(
    w0: float = 2.0, b: float = 0.5, weights: ArrayLike = (1.0, 1.0)
) -> OscillatorSystem:
    """The Stuart-Landau oscillator as an :class:`OscillatorSystem` (real 2-D form)."""

    def rhs(x: FloatArray) -> FloatArray:
        r2 = x[0] ** 2 + x[1] ** 2
        return np.array(
            [
                x[0] - w0 * x[1] - r2 * (x[0] - b * x[1]),
                x[1] + w0 * x[0] - r2 * (x[1] + b * x[0]),
            ]
        )

    def jacobian(x: FloatArray) -> FloatArray:
        u, v = x
        r2 = u * u + v * v
        return np.array(
            [
                [1.0 - r2 - 2.0 * u * (u - b * v), -w0 + b * r2 - 2.0 * v * (u - b * v)],
                [w0 - b * r2 - 2.0 * u * (v + b * u), 1.0 - r2 - 2.0 * v * (v + b * u)],
            ]
        )

    return OscillatorSystem(
        rhs=rhs, jacobian=jacobian, weights=np.asarray(weights, dtype=float), name="Stuart-Landau"
    )


def exact_omega(w0: float = 2.0, b: float = 0.5) -> float:
    """Angular frequency ``w0 - b`` of the limit cycle."""
    return w0 - b


def exact_cycle(theta: ArrayLike, phase0: float = 0.0) -> FloatArray:
    """``X_0(theta) = (cos(theta + phase0), sin(theta + phase0))``, shape ``(..., 2)``."""
    t = np.asarray(theta, dtype=float) + phase0
    return np.stack([np.cos(t), np.sin(t)], axis=-1)


def exact_sensitivity(
    theta: ArrayLike, b: float = 0.5, phase0: float = 0.0, weights: ArrayLike = (1.0, 1.0)
) -> FloatArray:
    """Adjoint zero mode ``W^{-1} Z(theta)`` with ``Z = grad Theta`` on the cycle."""
    t = np.asarray(theta, dtype=float) + phase0
    z = np.stack([-np.sin(t) - b * np.cos(t), np.cos(t) - b * np.sin(t)], axis=-1)
    result: FloatArray = z / np.asarray(weights, dtype=float)
    return result


def exact_floquet_multiplier(w0: float = 2.0, b: float = 0.5) -> float:
    """Non-trivial Floquet multiplier ``exp(-2 T)``, ``T = 2 pi/(w0 - b)``."""
    return math.exp(-2.0 * 2.0 * math.pi / (w0 - b))
