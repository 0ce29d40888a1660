"""Right-hand side of Eq. (1) and its pieces, for an array of ``N_c`` flagella.

Eq. (1) reads ``(I - eps A) dh/dt = N(h)`` with, per flagellum,

    N(h) = -c h_xi - 2 h_xixi - h_xixixixi + (h_xixi)^3          (Eq. 9)

split here into the stiff linear part ``L h`` (:attr:`ArrayModel.linear`, an ``n x n`` matrix
acting along ``xi``) and the cubic saturation ``(h_xixi)^3`` (:meth:`ArrayModel.nonlinear`).
Fields have shape ``(..., N_c, n)``: any leading batch axes, the flagellum axis, then ``xi``.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from metachron.coupling import ModeBasis, PairedBasis
from metachron.explicit_term import cubic_rows
from metachron.operators import FlagellumGrid
from metachron.params import ModelParams
from metachron.seeding import initial_phases
from metachron.types import FloatArray


class ArrayModel:
    """The discretised Eq. (1) for given parameters.

    Parameters
    ----------
    params
        Model parameters (validated on construction of :class:`ModelParams`).
    basis
        Eigenbasis of the coupling matrix; by default the lattice's
        (:attr:`metachron.params.ModelParams.geometry`): Hartley modes for a ring, sine modes
        for a nearest-neighbour chain, dense otherwise (:func:`metachron.coupling.mode_basis`),
        a carpet's :class:`~metachron.lattice.LatticeBasis`, and with a tilt (``asymmetry``)
        the paired or scaled bases of :mod:`metachron.coupling` and
        :class:`~metachron.lattice.AsymmetricLatticeBasis`.
    """

    def __init__(self, params: ModelParams, basis: ModeBasis | None = None) -> None:
        self.params = params
        self.grid = FlagellumGrid(params.length, params.dx)
        self.basis = basis if basis is not None else params.geometry.basis
        if self.basis.n_flagella != params.n_flagella:
            raise ValueError("basis size does not match n_flagella")

    @property
    def shape(self) -> tuple[int, int]:
        """Shape ``(N_c, n)`` of one state."""
        return (self.params.n_flagella, self.grid.n)

    @cached_property
    def linear(self) -> FloatArray:
        """Matrix ``L = -c D1 - 2 D2 - D4`` of the linear part of ``N``."""
        return self.grid.linear_operator(self.params.c)

    @cached_property
    def gains(self) -> FloatArray:
        """Mode gains ``g_k = 1/(1 - eps lambda_k)`` of the coupling solve."""
        return self.basis.gains(self.params.eps)

    def nonlinear(self, h: FloatArray) -> FloatArray:
        """The explicit term ``(h_xixi)^3`` of Eq. 1 (:mod:`metachron.explicit_term`), any
        leading shape."""
        h = np.asarray(h, dtype=float)
        rows = np.ascontiguousarray(h.reshape(-1, h.shape[-1]))
        out = np.empty_like(rows)
        cubic_rows(rows, 1.0 / self.grid.dx**2, out)
        return out.reshape(h.shape)

    @cached_property
    def detuned_speeds(self) -> FloatArray:
        """``c s eta_j``: each flagellum's advection speed minus the common ``c``."""
        p = self.params
        result: FloatArray = p.c * p.freq_spread * p.eta
        return result

    def explicit(self, h: FloatArray) -> FloatArray:
        """Every explicitly treated term: ``(h_xixi)^3``, plus ``-c s eta_j h_xi`` (upwind)
        with a frequency spread ``s > 0`` (that part of the advection is not stiff)."""
        cubic = self.nonlinear(h)
        if self.params.freq_spread == 0.0:
            return cubic
        slope = np.asarray(h, dtype=float) @ self.grid.d1_upwind.T
        result: FloatArray = cubic - self.detuned_speeds[:, None] * slope
        return result

    @property
    def paired_gains(self) -> bool:
        """Whether the coupling solve mixes modes pairwise (a tilted ring or carpet,
        :class:`metachron.coupling.PairedBasis`)."""
        return isinstance(self.basis, PairedBasis)

    def apply_gains(self, modal: FloatArray, scale: float) -> FloatArray:
        """``scale g_k x_k``: the coupling solve of modal ``x`` times ``scale``."""
        if isinstance(self.basis, PairedBasis):
            return self.basis.apply_gains(self.params.eps, modal, scale)
        result: FloatArray = scale * self.gains[:, None] * modal
        return result

    def modal_nonlinear(self, u: FloatArray) -> FloatArray:
        """Mode coefficients ``P (h_xixi)^3`` of the explicit term for the modal state
        ``u = P h`` (with the frequency disorder's advection, :meth:`explicit`)."""
        basis = self.basis
        return basis.to_modes(self.explicit(basis.from_modes(u)))

    def single_rhs(self, h: FloatArray) -> FloatArray:
        """``N(h) = L h + (h_xixi)^3`` of one or more flagella, without coupling."""
        result: FloatArray = h @ self.linear.T + self.explicit(h)
        return result

    def modal_rhs(self, u: FloatArray) -> FloatArray:
        """``P N(h)`` for the modal state ``u = P h``: ``L`` acts along ``xi`` and ``P`` across
        the array, so this is ``L u + P (h_xixi)^3``."""
        result: FloatArray = u @ self.linear.T + self.modal_nonlinear(u)
        return result

    def jacobian(self, h: FloatArray) -> FloatArray:
        """Jacobian ``dN/dh = L + 3 diag((h_xixi)^2) D_2`` of one flagellum's ``N`` at ``h``
        (shape ``(n,)``; the phase reduction's linearisation, Appendix A)."""
        d2 = self.grid.d2
        result: FloatArray = self.linear + (3.0 * (d2 @ h) ** 2)[:, None] * d2
        return result

    def time_derivative(self, h: FloatArray) -> FloatArray:
        """``dh/dt = (I - eps A)^{-1} N(h)``, the coupling solved exactly (Eq. 1)."""
        return self.basis.solve(self.params.eps, self.single_rhs(h))

    def initial_condition(self, phases: FloatArray | None = None) -> FloatArray:
        """Initial state of Eq. (4): ``A xi^3 (xi - L)^4 sin(4 pi xi / L + theta_j)``.

        Parameters
        ----------
        phases
            Phases ``theta_j^0``; by default drawn uniformly on ``[0, 2 pi)`` from
            ``params.seed`` (:func:`metachron.seeding.initial_phases`).
        """
        p = self.params
        if phases is None:
            phases = initial_phases(p.seed, p.n_flagella)
        phases = np.asarray(phases, dtype=float)
        xi = self.grid.xi
        envelope = p.amplitude * xi**3 * (xi - p.length) ** 4
        result: FloatArray = envelope * np.sin(4.0 * np.pi * xi / p.length + phases[..., :, None])
        return result
