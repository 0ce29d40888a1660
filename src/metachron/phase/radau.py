"""Radau IIA time integration of an :class:`~metachron.phase.system.OscillatorSystem`.

The 3-stage Radau IIA collocation method (order 5, L-stable, so the stiff bending modes of the
flagellum, eigenvalues down to about ``-3e4``, are damped without a step-size limit) with a
*fixed* step, ``dt = T / n_steps``. Each step is solved by full Newton iteration with the
analytic Jacobian, and the exact derivative of the discrete step map (``Phi_k = d x_{k+1} /
d x_k``, and its derivative with respect to ``dt``) follows from the implicit-function theorem
at no extra factorisation. The product of the ``Phi_k`` is the monodromy matrix; its
eigenvalues are the Floquet multipliers (:mod:`metachron.phase.shooting`).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import scipy.linalg
import scipy.linalg.lapack
from numpy.typing import NDArray

from metachron.errors import NotConvergedError
from metachron.phase.system import OscillatorSystem
from metachron.types import FloatArray

_S6 = math.sqrt(6.0)
#: Radau IIA (3 stages, order 5) Butcher tableau (Hairer & Wanner, Solving ODEs II, IV.5).
RADAU_A: FloatArray = np.array(
    [
        [(88.0 - 7.0 * _S6) / 360.0, (296.0 - 169.0 * _S6) / 1800.0, (-2.0 + 3.0 * _S6) / 225.0],
        [(296.0 + 169.0 * _S6) / 1800.0, (88.0 + 7.0 * _S6) / 360.0, (-2.0 - 3.0 * _S6) / 225.0],
        [(16.0 - _S6) / 36.0, (16.0 + _S6) / 36.0, 1.0 / 9.0],
    ]
)
RADAU_C: FloatArray = np.array([(4.0 - _S6) / 10.0, (4.0 + _S6) / 10.0, 1.0])


@dataclasses.dataclass(frozen=True)
class RadauStep:
    """One converged Radau IIA step: the new state and the step map's derivatives."""

    x_new: FloatArray
    increments: FloatArray
    phi: FloatArray | None
    dx_ddt: FloatArray | None


@functools.lru_cache(maxsize=8)
def _band_layout(n: int, bandwidth: int) -> tuple[NDArray[np.intp], ...]:
    """Gather/scatter indices of the banded Radau IIA stage matrix (see :class:`_StageSolver`).

    Returns ``(stage, stage', i, j, band_row, band_col)`` for every entry of the stage matrix
    with ``|i - j| <= bandwidth``, in LAPACK ``gbtrf`` storage with ``kl = ku = 3 b + 2``.
    """
    k = 3 * bandwidth + 2
    s, sp, i, d = np.meshgrid(
        np.arange(3),
        np.arange(3),
        np.arange(n),
        np.arange(-bandwidth, bandwidth + 1),
        indexing="ij",
    )
    j = i + d
    keep = (j >= 0) & (j < n)
    s, sp, i, j = s[keep], sp[keep], i[keep], j[keep]
    row, col = 3 * i + s, 3 * j + sp
    return s, sp, i, j, 2 * k + row - col, col


class _StageSolver:
    """LU factorisation of the Radau IIA Newton matrix ``I - dt (A kron J)``.

    Unknowns are ordered component-major (``index = 3 i + stage``), so that a Jacobian of
    bandwidth ``b`` gives a stage matrix of bandwidth ``3 b + 2``, factored by LAPACK ``gbtrf``;
    without a bandwidth a dense LU is used.
    """

    def __init__(self, jacobians: FloatArray, dt: float, bandwidth: int | None) -> None:
        n_stages, n, _ = jacobians.shape
        self.size = n_stages * n
        self.half: int | None = None
        if bandwidth is not None and 3 * (3 * bandwidth + 2) + 1 < self.size:
            k = 3 * bandwidth + 2
            s, sp, i, j, band_row, band_col = _band_layout(n, bandwidth)
            ab = np.zeros((3 * k + 1, self.size))
            ab[band_row, band_col] = -dt * RADAU_A[s, sp] * jacobians[sp, i, j]
            ab[2 * k] += 1.0
            lu, piv, info = scipy.linalg.lapack.dgbtrf(ab, k, k)
            if info != 0:
                raise NotConvergedError(f"singular Radau IIA stage matrix (gbtrf info = {info})")
            self.half = k
            self._band = (lu, piv)
            return
        blocks = -dt * RADAU_A[:, :, None, None] * jacobians[None, :, :, :]
        blocks[np.arange(n_stages), np.arange(n_stages)] += np.eye(n)
        # (stage, stage', i, j) -> rows (i, stage), columns (j, stage')
        dense = blocks.transpose(2, 0, 3, 1).reshape(self.size, self.size)
        self._lu = scipy.linalg.lu_factor(dense, check_finite=False)

    def solve(self, rhs: FloatArray) -> FloatArray:
        """Solve for stage-major ``rhs`` of shape ``(3, n)`` or ``(3, n, m)``; same shape back."""
        shape = rhs.shape
        b = np.moveaxis(rhs, 0, 1).reshape(self.size, -1)
        if self.half is None:
            x = scipy.linalg.lu_solve(self._lu, b, check_finite=False)
        else:
            lu, piv = self._band
            x, _info = scipy.linalg.lapack.dgbtrs(lu, self.half, self.half, b, piv)
        out: FloatArray = np.moveaxis(x.reshape(shape[1], shape[0], *shape[2:]), 0, 1)
        return out.reshape(shape)


def radau_step(
    system: OscillatorSystem,
    x0: FloatArray,
    dt: float,
    guess: FloatArray | None = None,
    sensitivities: bool = False,
    tol: float = 1e-13,
    max_iter: int = 15,
) -> RadauStep:
    """Advance ``x' = f(x)`` by one Radau IIA step (full Newton on the stage equations).

    Parameters
    ----------
    system
        The ODE.
    x0
        State at the start of the step.
    dt
        Step size.
    guess
        Initial guess of the stage increments ``Y_i - x0``, shape ``(3, dim)`` (e.g. the
        previous step's); by default ``c_i dt f(x0)``.
    sensitivities
        Also return ``Phi = dx_new/dx0`` and ``dx_new/d dt`` (implicit-function theorem).
    tol, max_iter
        Newton stops when the update is below ``tol * max(1, |Y|_inf)``.

    Raises
    ------
    NotConvergedError
        If the stage equations do not converge.
    """
    n = x0.size
    Z = (
        np.array(guess, dtype=float)
        if guess is not None
        else np.outer(RADAU_C * dt, system.rhs(x0))
    )
    last = math.inf
    for _ in range(max_iter):
        Y = x0[None, :] + Z
        F = np.stack([system.rhs(y) for y in Y])
        jac = np.stack([system.jacobian(y) for y in Y])
        solver = _StageSolver(jac, dt, system.bandwidth)
        dZ = solver.solve(dt * (RADAU_A @ F) - Z)
        Z += dZ
        size = float(np.max(np.abs(dZ)))
        scale = max(1.0, float(np.max(np.abs(Y))))
        if size <= tol * scale or (size < 1e-9 * scale and size > 0.5 * last):
            break
        last = size
    else:
        raise NotConvergedError(
            f"Radau IIA stage equations did not converge in {max_iter} Newton iterations "
            f"(last update {size:.3g}, dt = {dt:.4g})"
        )
    x_new = x0 + Z[-1]
    phi = dx_ddt = None
    if sensitivities:
        F = np.stack([system.rhs(y) for y in x0[None, :] + Z])
        rhs = np.concatenate(
            [np.broadcast_to(np.eye(n), (3, n, n)), (RADAU_A @ F)[:, :, None]], axis=2
        )
        sol = solver.solve(rhs)[-1]
        phi, dx_ddt = sol[:, :n], sol[:, n]
    return RadauStep(x_new=x_new, increments=Z, phi=phi, dx_ddt=dx_ddt)


@dataclasses.dataclass(frozen=True)
class Orbit:
    """A trajectory of ``n_steps`` equal Radau steps over the time ``period``.

    Attributes
    ----------
    states
        ``x_k`` at ``t_k = k period / n_steps``, ``k = 0..n_steps``, shape ``(n_steps + 1, dim)``.
    step_jacobians
        ``Phi_k = d x_{k+1} / d x_k``, shape ``(n_steps, dim, dim)`` (or ``None``).
    monodromy
        ``Phi_{n-1} ... Phi_0`` (or ``None``).
    d_end_d_period
        ``d x_n / d period`` at fixed ``n_steps`` (or ``None``).
    """

    states: FloatArray
    period: float
    step_jacobians: FloatArray | None
    monodromy: FloatArray | None
    d_end_d_period: FloatArray | None


def integrate_orbit(
    system: OscillatorSystem,
    x0: FloatArray,
    period: float,
    n_steps: int,
    sensitivities: bool = True,
) -> Orbit:
    """Integrate ``x' = f(x)`` from ``x0`` over ``period`` in ``n_steps`` Radau IIA steps.

    With ``sensitivities`` the step Jacobians, the monodromy matrix and ``d x(T)/dT`` are
    accumulated (``dx_{k+1}/dT = Phi_k dx_k/dT + (1/n_steps) dx_{k+1}/d dt``).
    """
    dt = period / n_steps
    n = system.dim
    states = np.empty((n_steps + 1, n))
    states[0] = x0
    phis = np.empty((n_steps, n, n)) if sensitivities else None
    mono = np.eye(n)
    dxdT = np.zeros(n)
    guess = None
    for k in range(n_steps):
        st = radau_step(system, states[k], dt, guess=guess, sensitivities=sensitivities)
        states[k + 1] = st.x_new
        guess = st.increments
        if phis is not None and st.phi is not None and st.dx_ddt is not None:
            phis[k] = st.phi
            mono = st.phi @ mono
            dxdT = st.phi @ dxdT + st.dx_ddt / n_steps
    if phis is None:
        return Orbit(states, period, None, None, None)
    return Orbit(states, period, phis, mono, dxdT)


def integrate(system: OscillatorSystem, x0: FloatArray, t_end: float, dt: float) -> FloatArray:
    """States after equal Radau steps of about ``dt`` up to ``t_end`` (last row at ``t_end``)."""
    n_steps = max(1, math.ceil(t_end / dt))
    return integrate_orbit(system, x0, t_end, n_steps, sensitivities=False).states
