"""The harmonic-balance equations of a ring's twisted state and their analytic Jacobian.

A twisted state of a ring of ``N_c`` flagella, ``h_{j+1}(xi, t) = h_j(xi, t + tau)`` with
``psi_0 = omega tau = 2 pi n / N_c``, is one flagellum's periodic orbit ``H(xi, s)`` with

    omega G dH/dtheta = N(H),     N(h) = -c h_xi - 2 h_xixi - h_xixixixi + (h_xixi)^3,

(Eq. 1 with every neighbour a time shift; ``G`` multiplies harmonic ``m`` by the gain ``g_m``
of :func:`metachron.finite.harmonic.gains`). In harmonics (:mod:`metachron.finite.harmonic`)
the residual of harmonic ``m`` is

    R_m = i m omega g_m c_m - [L H + (D_2 H)^3]_m ,

with ``L`` the model's linear operator and ``D_2`` its second difference (Eqs. 2-3 closures).
Its Jacobian is banded in ``xi`` and dense in the harmonics: the cubic term contributes
``Q_{m-l} D_2`` with ``Q_p`` the harmonics of ``3 (D_2 H)^2``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from metachron.finite.harmonic import (
    ComplexArray,
    HarmonicBasis,
    gain_derivative_eps,
    gains,
)
from metachron.operators import FlagellumGrid
from metachron.types import FloatArray


class TwistedEquations:
    """Residual and Jacobian of the harmonic-balance equations (module docstring).

    Parameters
    ----------
    grid
        The flagellum's grid (:class:`~metachron.operators.FlagellumGrid`).
    c
        Advection speed of Eq. (1).
    psi0
        Phase difference of neighbours, ``2 pi n / N_c``.
    n_harmonics
        Highest harmonic ``K`` kept.
    coupling_range, coupling_decay
        The coupling kernel (``R = 1``: the paper's nearest neighbours).
    """

    def __init__(
        self,
        grid: FlagellumGrid,
        c: float,
        psi0: float,
        n_harmonics: int,
        coupling_range: int = 1,
        coupling_decay: float = 1.0,
    ) -> None:
        self.grid = grid
        self.c = float(c)
        self.psi0 = float(psi0)
        self.coupling_range = int(coupling_range)
        self.coupling_decay = float(coupling_decay)
        self.basis = HarmonicBasis(int(n_harmonics), grid.n)
        self.linear = grid.linear_operator(self.c)
        self.harmonics = np.arange(self.basis.n_harmonics + 1)
        self._linear_coo = sp.coo_matrix(self.linear)
        self._d2_coo = sp.coo_matrix(grid.d2)

    @property
    def size(self) -> int:
        """Number of real harmonic unknowns, ``n (2K + 1)``."""
        return self.basis.size

    def gains(self, eps: float) -> FloatArray:
        """Gains ``g_m``, ``m = 0..K``, of the state's own harmonics."""
        return gains(self.harmonics, self.psi0, eps, 0.0, self.coupling_range,
                     self.coupling_decay)

    # ------------------------------------------------------------------ evaluations
    def force(self, coeffs: ComplexArray) -> ComplexArray:
        """Harmonics ``0..K`` of ``N(H) = L H + (D_2 H)^3`` (dealiased, exact in time)."""
        h = self.basis.synthesize(coeffs)
        d2 = self.grid.second_derivative(h)
        f = h @ self.linear.T + d2 * d2 * d2
        return self.basis.analyse(f)

    def cubic_harmonics(self, coeffs: ComplexArray) -> ComplexArray:
        """Harmonics ``Q_p``, ``p = 0..2K + 1``, of ``3 (D_2 H)^2`` (``Q_{-p} = conj Q_p``)."""
        h = self.basis.synthesize(coeffs)
        d2 = self.grid.second_derivative(h)
        return self.basis.analyse(3.0 * d2 * d2, n_keep=2 * self.basis.n_harmonics + 2)

    def residual(self, x: FloatArray, omega: float, eps: float) -> FloatArray:
        """Packed real residual ``R_m``, ``m = 0..K`` (``Im R_0 = 0`` is left out)."""
        coeffs = self.basis.unpack(x)
        g = self.gains(eps)
        res = 1j * omega * (self.harmonics * g)[:, None] * coeffs - self.force(coeffs)
        return self.basis.pack(res)

    def d_omega(self, x: FloatArray, eps: float) -> FloatArray:
        """``dR/d omega``."""
        coeffs = self.basis.unpack(x)
        return self.basis.pack(1j * (self.harmonics * self.gains(eps))[:, None] * coeffs)

    def d_eps(self, x: FloatArray, omega: float) -> FloatArray:
        """``dR/d eps``."""
        coeffs = self.basis.unpack(x)
        dg = gain_derivative_eps(self.harmonics, self.psi0, self.coupling_range,
                                 self.coupling_decay)
        return self.basis.pack(1j * omega * (self.harmonics * dg)[:, None] * coeffs)

    def jacobian(self, x: FloatArray, omega: float, eps: float) -> sp.csc_matrix:
        """``dR/dx`` as a sparse matrix (analytic; module docstring)."""
        k = self.basis.n_harmonics
        dof = self.basis.dofs_per_point
        coeffs = self.basis.unpack(x)
        qp = self.cubic_harmonics(coeffs)  # p = 0..2K+1
        q_full = np.concatenate([np.conj(qp[:0:-1]), qp])  # p = -(2K+1)..2K+1

        def q(p: np.ndarray) -> ComplexArray:
            result: ComplexArray = q_full[p + 2 * k + 1]
            return result

        m = np.arange(k + 1)[:, None]
        ell = np.arange(1, k + 1)[None, :]
        cplx = np.zeros((k + 1, dof, self.grid.n), dtype=complex)  # d N_m / d (col dof)
        cplx[:, 0] = q(np.arange(k + 1))
        cplx[:, 1::2] = q(m - ell) + q(m + ell)
        cplx[:, 2::2] = 1j * (q(m - ell) - q(m + ell))
        real = np.empty((dof, dof, self.grid.n))  # (row dof, col dof, xi)
        real[0] = cplx[0].real
        real[1::2] = cplx[1:].real
        real[2::2] = cplx[1:].imag
        d2 = self._d2_coo
        a, b = np.meshgrid(np.arange(dof), np.arange(dof), indexing="ij")
        rows_nl = (d2.row[None, None, :] * dof + a[:, :, None]).ravel()
        cols_nl = (d2.col[None, None, :] * dof + b[:, :, None]).ravel()
        vals_nl = (-real[:, :, d2.row] * d2.data[None, None, :]).ravel()

        lin = self._linear_coo
        idx = np.arange(dof)
        rows_l = (lin.row[:, None] * dof + idx[None, :]).ravel()
        cols_l = (lin.col[:, None] * dof + idx[None, :]).ravel()
        vals_l = np.repeat(-lin.data, dof)

        mg = omega * np.arange(1, k + 1) * self.gains(eps)[1:]
        pts = np.arange(self.grid.n)[:, None] * dof
        re, im = pts + 2 * np.arange(1, k + 1) - 1, pts + 2 * np.arange(1, k + 1)
        rows_t = np.concatenate([re.ravel(), im.ravel()])
        cols_t = np.concatenate([im.ravel(), re.ravel()])
        vals_t = np.concatenate([np.broadcast_to(-mg, re.shape).ravel(),
                                 np.broadcast_to(mg, re.shape).ravel()])
        n = self.size
        jac = sp.coo_matrix(
            (np.concatenate([vals_nl, vals_l, vals_t]),
             (np.concatenate([rows_nl, rows_l, rows_t]),
              np.concatenate([cols_nl, cols_l, cols_t]))),
            shape=(n, n),
        )
        return jac.tocsc()

    def phase_row(self, reference: ComplexArray) -> FloatArray:
        """Row ``p`` of the phase condition ``sum_i w_i Im(c_{1,i} conj(r_i)) = 0``.

        It fixes the origin of time (a shift ``c_m -> c_m e^{i m phi}`` moves it at the rate
        ``sum_i w_i |r_i|^2 > 0`` when ``c_1 = r``); ``reference`` = ``c_1`` of a nearby state.
        """
        w = self.grid.quadrature_weights()
        row = np.zeros((self.grid.n, self.basis.dofs_per_point))
        row[:, 1] = -w * reference.imag
        row[:, 2] = w * reference.real
        return row.ravel()
