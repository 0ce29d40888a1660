"""Harmonic balance in time for one flagellum of a twisted state (Eq. 1 at finite coupling).

A time-periodic field ``H(xi, s)`` of angular frequency ``omega`` is stored as its complex
Fourier coefficients ``c_m(xi)``, ``m = 0..K``, with

    H(xi, s) = c_0 + sum_{m=1}^{K} (c_m e^{i m omega s} + conj(c_m) e^{-i m omega s}).

Products are evaluated pseudo-spectrally: the coefficients are zero-padded onto ``M >= 4K + 2``
equally spaced phases, where the cubic term of Eq. (1) is formed pointwise; ``M > 4K`` makes
the harmonics ``0..K`` of the cubic (whose spectrum reaches ``3K``) free of aliasing, so the
method is Galerkin-exact in time. The spatial operators are the model's finite differences
with the closures of Eqs. (2)-(3) (:class:`metachron.operators.FlagellumGrid`).

On a ring each flagellum is a time shift of its neighbour, ``h_{j+r}(s) = H(s + r tau)``, so
the coupling ``(I - eps A)`` of Eq. (1) multiplies harmonic ``m`` of ``dH/ds`` by the *gain*

    g_m = 1 - eps sum_r w_r 2 cos(m r psi_0),      psi_0 = omega tau,

(``w_r`` the coupling weights; ``R = 1``: ``g_m = 1 - 2 eps cos(m psi_0)``, docs/theory.md
Sec. 2), and for a perturbation of Bloch wave number ``q = 2 pi k / N_c`` by
``1 - eps sum_r w_r 2 cos(r (m psi_0 + q))`` (:func:`gains`).

The real unknown vector packs, per grid point ``xi_i``, the ``2K + 1`` reals
``Re c_0, Re c_1, Im c_1, ..., Re c_K, Im c_K`` (grid-point-major, so that the Jacobians, banded
in ``xi``, stay banded).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from metachron.coupling import kernel_weights
from metachron.types import FloatArray

ComplexArray = NDArray[np.complex128]


def gains(
    harmonics: FloatArray | NDArray[np.int64],
    psi0: float,
    eps: float,
    q: float = 0.0,
    coupling_range: int = 1,
    coupling_decay: float = 1.0,
) -> FloatArray:
    """Coupling gains ``g_m = 1 - eps sum_r w_r 2 cos(r (m psi_0 + q))`` (module docstring).

    Parameters
    ----------
    harmonics
        Harmonic numbers ``m`` (any integers, negative ones for Bloch blocks).
    psi0
        Phase difference of neighbours, ``2 pi n / N_c``.
    eps
        Coupling strength.
    q
        Bloch wave number of a perturbation, ``2 pi k / N_c`` (0 for the state itself).
    coupling_range, coupling_decay
        Range ``R`` and power-law decay of the coupling kernel (:func:`kernel_weights`).
    """
    m = np.asarray(harmonics, dtype=float)
    w = kernel_weights(coupling_range, coupling_decay)
    r = np.arange(1, coupling_range + 1, dtype=float)
    arg = np.multiply.outer(m * psi0 + q, r)
    result: FloatArray = 1.0 - 2.0 * eps * (np.cos(arg) @ w)
    return result


def gain_derivative_eps(
    harmonics: FloatArray | NDArray[np.int64], psi0: float, coupling_range: int = 1,
    coupling_decay: float = 1.0,
) -> FloatArray:
    """``d g_m / d eps`` of :func:`gains` at ``q = 0``."""
    return gains(harmonics, psi0, 1.0, 0.0, coupling_range, coupling_decay) - 1.0


@dataclasses.dataclass(frozen=True)
class HarmonicBasis:
    """Packing and pseudo-spectral evaluation of ``K`` harmonics on ``n`` grid points.

    Parameters
    ----------
    n_harmonics
        Highest harmonic ``K`` kept (``K >= 1``).
    n_space
        Number of spatial unknowns ``n`` per harmonic.
    """

    n_harmonics: int
    n_space: int

    @property
    def n_phases(self) -> int:
        """Number ``M`` of collocation phases, the smallest even number above ``4K + 1``."""
        return 4 * self.n_harmonics + 2

    @property
    def dofs_per_point(self) -> int:
        """Reals per grid point, ``2K + 1``."""
        return 2 * self.n_harmonics + 1

    @property
    def size(self) -> int:
        """Length ``n (2K + 1)`` of the packed real vector."""
        return self.n_space * self.dofs_per_point

    def pack(self, coeffs: ComplexArray) -> FloatArray:
        """Real vector from coefficients ``c_m``, shape ``(K + 1, n)``."""
        k = self.n_harmonics
        out = np.empty((self.n_space, self.dofs_per_point))
        out[:, 0] = coeffs[0].real
        out[:, 1::2] = coeffs[1 : k + 1].real.T
        out[:, 2::2] = coeffs[1 : k + 1].imag.T
        return out.ravel()

    def unpack(self, x: FloatArray) -> ComplexArray:
        """Inverse of :meth:`pack`: coefficients of shape ``(K + 1, n)``."""
        y = x.reshape(self.n_space, self.dofs_per_point)
        k = self.n_harmonics
        out = np.empty((k + 1, self.n_space), dtype=complex)
        out[0] = y[:, 0]
        out[1:] = (y[:, 1::2] + 1j * y[:, 2::2]).T
        return out

    def synthesize(self, coeffs: ComplexArray, n_phases: int | None = None) -> FloatArray:
        """Samples ``H(s_j)``, ``omega s_j = 2 pi j / M``, shape ``(M, ...)`` (default M:
        :attr:`n_phases`); ``coeffs`` has shape ``(K + 1, ...)``."""
        m = self.n_phases if n_phases is None else n_phases
        if m < 2 * coeffs.shape[0]:
            raise ValueError(f"{m} phases cannot hold {coeffs.shape[0] - 1} harmonics")
        spec = np.zeros((m // 2 + 1, *coeffs.shape[1:]), dtype=complex)
        spec[: coeffs.shape[0]] = coeffs * m
        result: FloatArray = np.fft.irfft(spec, n=m, axis=0)
        return result

    def analyse(self, samples: FloatArray, n_keep: int | None = None) -> ComplexArray:
        """Coefficients ``c_0..c_{n_keep - 1}`` (default ``K + 1``) of uniform samples."""
        keep = self.n_harmonics + 1 if n_keep is None else n_keep
        result: ComplexArray = np.fft.rfft(samples, axis=0)[:keep] / samples.shape[0]
        return result


def coefficients_from_samples(samples: FloatArray, n_harmonics: int) -> ComplexArray:
    """``c_0..c_K`` of a periodic orbit sampled at ``M`` equally spaced phases (axis 0)."""
    m = samples.shape[0]
    if m < 2 * n_harmonics + 2:
        raise ValueError(f"{m} samples cannot resolve {n_harmonics} harmonics")
    result: ComplexArray = np.fft.rfft(samples, axis=0)[: n_harmonics + 1] / m
    return result
