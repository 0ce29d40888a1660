"""Floquet zero mode ``U_0`` and adjoint zero mode ``U_0^*`` along a limit cycle (Appendix A).

With ``L(theta) = J(theta) - omega d/dtheta`` the Floquet operator of Appendix A, the zero mode
is ``U_0 = d h_0/d theta = f(h_0)/omega`` (Eq. 13 differentiated), and the
adjoint zero mode solves ``L^* U_0^* = omega dU_0^*/dtheta + J^*(theta) U_0^* = 0`` with
``J^* = W^{-1} J^T W`` the adjoint in the *same* weighted inner product ``<u, v> = u^T W v``
that defines the normalisation ``<U_0^*, U_0> = 1`` (Eq. 17; ``W`` = trapezoid
weights in ``xi`` for the flagellum).

Discretely, ``U_0^*`` is the adjoint of the step maps ``Phi_k`` of the converged cycle
(:mod:`metachron.phase.limit_cycle`): ``W Z_k = Phi_k^T W Z_{k+1}``, periodic, i.e. ``W Z_0`` is
the left eigenvector of the monodromy matrix for the multiplier 1, propagated backward along
the cycle. Backward propagation is stable because every other Floquet mode of the adjoint
decays backward in time at the same rates as the forward modes decay forward.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from metachron.errors import NotConvergedError
from metachron.phase.limit_cycle import LimitCycle, OscillatorSystem, spectral_derivative
from metachron.types import FloatArray


def zero_mode(system: OscillatorSystem, cycle: LimitCycle) -> FloatArray:
    """``U_0(theta_k) = f(x_0(theta_k)) / omega`` (= ``d x_0/d theta``), shape ``(M, dim)``."""
    result: FloatArray = np.stack([system.rhs(x) for x in cycle.states]) / cycle.omega
    return result


def left_unit_eigenvector(monodromy: FloatArray) -> tuple[FloatArray, float]:
    """Left eigenvector ``v`` (``M^T v = mu v``) of the multiplier ``mu`` closest to 1.

    Returns ``v`` (real, unit 2-norm) and ``|mu - 1|``.
    """
    mu, vecs = np.linalg.eig(monodromy.T)
    i = int(np.argmin(np.abs(mu - 1.0)))
    v = np.real(vecs[:, i])
    return v / np.linalg.norm(v), float(abs(mu[i] - 1.0))


def propagate_adjoint_backward(
    step_jacobians: FloatArray, v_end: FloatArray, n_cycles: int = 1
) -> FloatArray:
    """Backward adjoint recursion ``v_k = Phi_k^T v_{k+1}`` over ``n_cycles`` cycles.

    Parameters
    ----------
    step_jacobians
        ``Phi_k``, shape ``(M, dim, dim)``.
    v_end
        ``v_M`` (the weighted adjoint ``W Z`` at the end of the cycle).
    n_cycles
        Number of backward sweeps; the samples of the last sweep are returned.

    Returns
    -------
    numpy.ndarray
        ``v_k``, ``k = 0..M`` of the last sweep, shape ``(M + 1, dim)``.
    """
    m = step_jacobians.shape[0]
    v = np.empty((m + 1, v_end.size))
    v[m] = v_end
    for _ in range(n_cycles):
        for k in range(m - 1, -1, -1):
            v[k] = step_jacobians[k].T @ v[k + 1]
        if n_cycles > 1:
            v[m] = v[0] / np.linalg.norm(v[0])
    return v


@dataclasses.dataclass(frozen=True)
class AdjointZeroMode:
    """``U_0`` and the normalised ``U_0^*`` on the cycle's samples, with their diagnostics.

    Attributes
    ----------
    u0, u0_star
        ``U_0(theta_k)`` and ``U_0^*(theta_k)``, shape ``(M, dim)``; ``<U_0^*, U_0> = 1`` at every
        sample (Eq. 17), enforced pointwise after the diagnostics below.
    normalization_deviation
        ``max_k |<Z_k, U_0(theta_k)> - 1|`` of the adjoint before pointwise rescaling, with
        ``Z`` scaled so that the ``theta``-average is 1 (Eq. 18): how constant the
        invariant ``<U_0^*, U_0>`` is along the computed cycle.
    periodicity_error
        Relative mismatch of one backward sweep, ``|v_0 - M^T v_0| / |v_0|``.
    multiplier_error
        ``|mu - 1|`` of the monodromy eigenvalue used.
    residual
        ``max_k |omega dU_0^*/dtheta + J^* U_0^*|_W / max_k |omega dU_0^*/dtheta|_W`` with a
        spectral ``theta`` derivative: the discrete residual of ``L^* U_0^* = 0`` (Appendix A).
    """

    u0: FloatArray
    u0_star: FloatArray
    normalization_deviation: float
    periodicity_error: float
    multiplier_error: float
    residual: float


def adjoint_residual(system: OscillatorSystem, cycle: LimitCycle, u0_star: FloatArray) -> float:
    """Relative residual of ``omega dU_0^*/dtheta + J^*(theta) U_0^* = 0`` (Appendix A)."""
    dz = cycle.omega * spectral_derivative(u0_star)
    jz = np.stack(
        [system.adjoint_jacobian(x) @ z for x, z in zip(cycle.states, u0_star, strict=True)]
    )
    res = np.sqrt(system.inner(dz + jz, dz + jz))
    ref = np.sqrt(system.inner(dz, dz))
    return float(np.max(res) / np.max(ref))


def adjoint_zero_mode(system: OscillatorSystem, cycle: LimitCycle) -> AdjointZeroMode:
    """Compute ``U_0`` and ``U_0^*`` on the converged cycle (Appendix A, Eq. 17).

    Raises
    ------
    NotConvergedError
        If the monodromy matrix has no multiplier near 1 (not a limit cycle), or if
        ``<U_0^*, U_0>`` vanishes somewhere.
    """
    u0 = zero_mode(system, cycle)
    v0, mu_err = left_unit_eigenvector(cycle.monodromy)
    if mu_err > 1e-6:
        raise NotConvergedError(
            f"the monodromy matrix has no Floquet multiplier 1 (closest differs by {mu_err:.3g})"
        )
    v = propagate_adjoint_backward(cycle.step_jacobians, v0)
    sign = np.sign(np.dot(v[0], v0))
    periodicity = float(np.linalg.norm(v[0] - sign * v0) / np.linalg.norm(v0))
    z = v[:-1] / system.weights[None, :]
    products = system.inner(z, u0)
    if np.any(np.abs(products) < 1e-12 * np.max(np.abs(products))) or np.any(
        np.sign(products) != np.sign(products[0])
    ):
        raise NotConvergedError("<U0*, U0> changes sign along the cycle: adjoint is not periodic")
    z = z / np.mean(products)
    products = products / np.mean(products)
    deviation = float(np.max(np.abs(products - 1.0)))
    z = z / products[:, None]
    return AdjointZeroMode(
        u0=u0,
        u0_star=z,
        normalization_deviation=deviation,
        periodicity_error=periodicity,
        multiplier_error=mu_err,
        residual=adjoint_residual(system, cycle, z),
    )
