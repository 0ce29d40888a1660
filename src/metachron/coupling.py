"""The array's hydrodynamic coupling: adjacency ``A``, its eigenbasis and the coupling solve.

Eq. (1) is implicit in the time derivative: ``(I - eps A) dh/dt = N(h)``, where ``A`` is the
nearest-neighbour adjacency of the array (a symmetric circulant for a periodic ring, the
tridiagonal path matrix for an open chain). ``A`` acts along the flagellum index and the
operators of :mod:`metachron.operators` along ``xi``, so the two commute and every mode ``k`` of
``A`` (eigenvalue ``lambda_k``) evolves on its own with the *gain* ``g_k = 1/(1 - eps lambda_k)``.

The mode transforms are real and orthonormal, so the field stays real (no stray imaginary parts
to grow: the complex-basis round-off trap of docs/guide/model.md, "Choices the paper leaves
open"):

* periodic ring: the discrete Hartley transform ``cas(2 pi j k / N) / sqrt(N)``, which
  diagonalises every symmetric circulant (``lambda_k = 2 cos(2 pi k / N)``); via one FFT;
* open chain: the orthonormal DST-I, ``sqrt(2/(N+1)) sin(pi (j+1)(k+1)/(N+1))``
  (``lambda_k = 2 cos(pi (k+1)/(N+1))``);
* any other symmetric coupling (a chain with longer-range kernels): a dense eigenbasis.

The Hartley and sine transforms run as compiled FFTs (:mod:`metachron.transforms`) where that
is faster (:func:`metachron.transforms.prefers_fft`: large arrays whose FFT length factors
well), otherwise as dense products, folded by symmetry from 64 flagella on; the fused
time-stepping kernels make the same choice through :attr:`MatrixBasis.transform_code`. (The
default scheme solves long open chains without the sine transform, inside a periodic ring:
:mod:`metachron.schemes.embedding`.)

This module imports only the leaf :mod:`metachron.transforms` from metachron.

All transforms act on axis ``-2`` (the flagellum axis) of arrays shaped ``(..., N_c, n)``.
"""

from __future__ import annotations

import abc
import dataclasses
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from metachron.types import FloatArray

# metachron.transforms is imported where a transform is applied: it loads numba, which
# validating parameters (metachron.params) must not need.


def kernel_weights(coupling_range: int, coupling_decay: float) -> FloatArray:
    """Coupling weights ``w_r = r^(-p)`` for neighbour distances ``r = 1..R``.

    ``R = 1`` is the paper's nearest-neighbour coupling (``w_1 = 1``, so ``eps`` keeps its
    meaning); ``R > 1`` extends it to longer range with a power-law decay of exponent ``p``
    (the paper's first "future direction").
    """
    r = np.arange(1, coupling_range + 1, dtype=float)
    result: FloatArray = r ** (-float(coupling_decay))
    return result


def adjacency(
    n_flagella: int, bc: str, coupling_range: int = 1, coupling_decay: float = 1.0
) -> FloatArray:
    """Coupling matrix ``A`` of Eq. (1), nearest-neighbour by default.

    For a periodic ring ``A[j, j +- r mod N] += w_r`` (so with ``R = 1``, ``N = 1`` gives
    ``A = [[2]]``, a flagellum coupled to its two images, and ``N = 2`` gives
    ``[[0, 2], [2, 0]]``). For an open chain the flagella near the ends have fewer neighbours.
    """
    n = n_flagella
    A = np.zeros((n, n))
    idx = np.arange(n)
    for r, w in enumerate(kernel_weights(coupling_range, coupling_decay), start=1):
        if bc == "periodic":
            np.add.at(A, (idx, (idx + r) % n), w)
            np.add.at(A, (idx, (idx - r) % n), w)
        elif bc == "open":
            if r < n:
                A[idx[:-r], idx[r:]] += w
                A[idx[r:], idx[:-r]] += w
        else:
            raise ValueError(f"unknown array boundary {bc!r}")
    return A


def coupling_eigenvalues(
    n_flagella: int, bc: str, coupling_range: int = 1, coupling_decay: float = 1.0
) -> FloatArray:
    """Eigenvalues of :func:`adjacency`, in the order of the fast basis's modes.

    Ring: ``lambda_k = sum_r 2 w_r cos(2 pi k r / N)`` (a circulant); chain with ``R = 1``:
    ``2 cos(pi k / (N + 1))``, ``k = 1..N``; otherwise from a dense symmetric eigensolver.
    """
    n = n_flagella
    if bc == "periodic":
        k = np.arange(n)[:, None]
        r = np.arange(1, coupling_range + 1)[None, :]
        w = kernel_weights(coupling_range, coupling_decay)[None, :]
        result: FloatArray = (2.0 * w * np.cos(2.0 * np.pi * k * r / n)).sum(axis=1)
        return result
    if bc == "open" and coupling_range == 1:
        chain: FloatArray = 2.0 * np.cos(np.pi * np.arange(1, n + 1) / (n + 1))
        return chain
    dense = np.asarray(np.linalg.eigvalsh(adjacency(n, bc, coupling_range, coupling_decay)), float)
    return dense


class ModeBasis(abc.ABC):
    """An orthonormal real eigenbasis of a symmetric coupling matrix ``A``."""

    n_flagella: int

    @property
    @abc.abstractmethod
    def eigenvalues(self) -> FloatArray:
        """Eigenvalues ``lambda_k`` of ``A``, in the order of the mode index."""

    @abc.abstractmethod
    def to_modes(self, x: FloatArray) -> FloatArray:
        """Coefficients of ``x`` (shape ``(..., N_c, n)``) in the basis, along axis -2."""

    @abc.abstractmethod
    def from_modes(self, x: FloatArray) -> FloatArray:
        """Inverse of :meth:`to_modes`."""

    def gains(self, eps: float) -> FloatArray:
        """Gains ``g_k = 1 / (1 - eps lambda_k)`` of the coupling solve, mode by mode."""
        result: FloatArray = 1.0 / (1.0 - eps * self.eigenvalues)
        return result

    def solve(self, eps: float, rhs: FloatArray) -> FloatArray:
        """Solve ``(I - eps A) y = rhs`` exactly (along axis -2)."""
        g = self.gains(eps)[:, None]
        return self.from_modes(g * self.to_modes(rhs))


class MatrixBasis(ModeBasis):
    """A basis applied as a dense orthonormal product ``Q^T x`` (``Q``: eigenvectors)."""

    @property
    @abc.abstractmethod
    def vectors(self) -> FloatArray:
        """Orthonormal eigenvectors of ``A`` as columns, ``Q[j, k]``."""

    @property
    def transform_code(self) -> int:
        """How the transform is applied: :data:`metachron.transforms.DENSE` (the default),
        ``HARTLEY``/``DST1`` (FFTs) or ``HARTLEY_FOLDED``/``DST1_FOLDED`` (dense products
        folded by symmetry)."""
        from metachron import transforms

        return transforms.DENSE

    @property
    def transform_matrices(self) -> tuple[FloatArray, FloatArray]:
        """The matrices the compiled transform uses: ``(Q^T, Q)`` for ``DENSE``, the folded
        halves (:func:`metachron.transforms.folded_matrices`), or none for an FFT."""
        from metachron import transforms

        code = self.transform_code
        if code == transforms.DENSE:
            return self._dense_pair
        if code in (transforms.HARTLEY_FOLDED, transforms.DST1_FOLDED):
            return transforms.folded_matrices_cached(code, self.n_flagella)
        return (transforms.NO_MATRIX, transforms.NO_MATRIX)

    @cached_property
    def _dense_pair(self) -> tuple[FloatArray, FloatArray]:
        """``(Q^T, Q)`` as C-contiguous arrays, made once (the kernel gets them every chunk)."""
        return (np.ascontiguousarray(self.vectors.T), np.ascontiguousarray(self.vectors))

    def _apply(self, x: FloatArray) -> FloatArray:
        """The transform by :attr:`transform_code` (the Hartley and sine bases are their own
        inverse)."""
        from metachron import transforms

        code = self.transform_code
        if code == transforms.DENSE:
            return self._dense_to(x)
        return transforms.apply(code, x, *self.transform_matrices)

    def _dense_to(self, x: FloatArray) -> FloatArray:
        result: FloatArray = np.matmul(self.vectors.T, x)
        return result

    def _dense_from(self, x: FloatArray) -> FloatArray:
        result: FloatArray = np.matmul(self.vectors, x)
        return result


@dataclasses.dataclass(frozen=True)
class HartleyBasis(MatrixBasis):
    """Periodic ring: orthonormal discrete Hartley transform (real, self-inverse).

    It diagonalises every symmetric circulant, so it serves any ring coupling kernel.
    """

    n_flagella: int
    coupling_range: int = 1
    coupling_decay: float = 1.0

    @cached_property
    def eigenvalues(self) -> FloatArray:
        return coupling_eigenvalues(
            self.n_flagella, "periodic", self.coupling_range, self.coupling_decay
        )

    @cached_property
    def vectors(self) -> FloatArray:
        n = self.n_flagella
        arg = 2.0 * np.pi * np.outer(np.arange(n), np.arange(n)) / n
        return (np.cos(arg) + np.sin(arg)) / np.sqrt(n)

    @property
    def transform_code(self) -> int:
        from metachron import transforms

        return transforms.transform_for(transforms.HARTLEY, self.n_flagella)

    def to_modes(self, x: FloatArray) -> FloatArray:
        return self._apply(x)

    def from_modes(self, x: FloatArray) -> FloatArray:
        return self.to_modes(x)


@dataclasses.dataclass(frozen=True)
class SineBasis(MatrixBasis):
    """Open chain: orthonormal DST-I (real, self-inverse)."""

    n_flagella: int

    @cached_property
    def eigenvalues(self) -> FloatArray:
        k = np.arange(1, self.n_flagella + 1)
        return 2.0 * np.cos(np.pi * k / (self.n_flagella + 1))

    @cached_property
    def vectors(self) -> FloatArray:
        n = self.n_flagella
        j = np.arange(1, n + 1)
        return np.sqrt(2.0 / (n + 1)) * np.sin(np.pi * np.outer(j, j) / (n + 1))

    @property
    def transform_code(self) -> int:
        from metachron import transforms

        return transforms.transform_for(transforms.DST1, self.n_flagella)

    def to_modes(self, x: FloatArray) -> FloatArray:
        return self._apply(x)

    def from_modes(self, x: FloatArray) -> FloatArray:
        return self.to_modes(x)


class DenseBasis(MatrixBasis):
    """Any symmetric coupling matrix, through its dense eigendecomposition.

    Parameters
    ----------
    matrix
        Symmetric ``N_c x N_c`` coupling matrix ``A``.
    """

    def __init__(self, matrix: FloatArray) -> None:
        matrix = np.asarray(matrix, dtype=float)
        if matrix.ndim != 2 or matrix.shape[0] != matrix.shape[1]:
            raise ValueError(f"coupling matrix must be square, got shape {matrix.shape}")
        if not np.allclose(matrix, matrix.T, atol=1e-12):
            raise ValueError("coupling matrix must be symmetric")
        self.n_flagella = matrix.shape[0]
        self._eigenvalues, self._vectors = np.linalg.eigh(matrix)

    @property
    def eigenvalues(self) -> FloatArray:
        return self._eigenvalues

    @property
    def vectors(self) -> FloatArray:
        return self._vectors

    def to_modes(self, x: FloatArray) -> FloatArray:
        return self._dense_to(x)

    def from_modes(self, x: FloatArray) -> FloatArray:
        return self._dense_from(x)


def mode_basis(
    n_flagella: int, bc: str, coupling_range: int = 1, coupling_decay: float = 1.0
) -> ModeBasis:
    """The fast real eigenbasis of the coupling: Hartley (ring), sine (chain, ``R = 1``), or
    a dense eigenbasis (chain with longer-range coupling)."""
    if bc == "periodic":
        return HartleyBasis(n_flagella, coupling_range, coupling_decay)
    if bc == "open" and coupling_range == 1:
        return SineBasis(n_flagella)
    if bc == "open":
        return DenseBasis(adjacency(n_flagella, bc, coupling_range, coupling_decay))
    raise ValueError(f"unknown array boundary {bc!r}")


# -- asymmetric (tilted) nearest-neighbour coupling -----------------------------------------
def asymmetric_adjacency(n_flagella: int, bc: str, asymmetry: float) -> FloatArray:
    """``A_a``: ``A[j, j + 1] += 1 + a`` and ``A[j, j - 1] += 1 - a`` (ring: indices mod
    ``N_c``; chain: the missing neighbours omitted). ``a = 0`` is :func:`adjacency`."""
    n = n_flagella
    A = np.zeros((n, n))
    idx = np.arange(n)
    if bc == "periodic":
        np.add.at(A, (idx, (idx + 1) % n), 1.0 + asymmetry)
        np.add.at(A, (idx, (idx - 1) % n), 1.0 - asymmetry)
    elif bc == "open":
        A[idx[:-1], idx[1:]] += 1.0 + asymmetry
        A[idx[1:], idx[:-1]] += 1.0 - asymmetry
    else:
        raise ValueError(f"unknown array boundary {bc!r}")
    return A


def asymmetric_eigenvalues(n_flagella: int, bc: str, asymmetry: float) -> NDArray[Any]:
    """Eigenvalues ``mu_k`` of :func:`asymmetric_adjacency`, in the order of its basis's modes.

    Ring (a circulant, eigenvectors ``exp(2 pi i j k / N)``): ``mu_k = 2 cos q_k + 2 i a sin
    q_k``, ``q_k = 2 pi k / N_c`` (complex). Chain (``diag(r^j)`` times a symmetric tridiagonal
    matrix times ``diag(r^-j)``, ``r = sqrt((1 - a)/(1 + a))``): ``mu_k = 2 sqrt(1 - a^2) cos(pi
    k / (N_c + 1))``, ``k = 1..N_c`` (real).
    """
    n = n_flagella
    if bc == "periodic":
        if n <= 2:  # both neighbours are the same flagellum: the weights add up to 2
            return coupling_eigenvalues(n, bc).astype(complex)
        q = 2.0 * np.pi * np.arange(n) / n
        ring: NDArray[Any] = 2.0 * np.cos(q) + 2j * asymmetry * np.sin(q)
        return ring
    chain: NDArray[Any] = (2.0 * np.sqrt(1.0 - asymmetry**2)
                           * np.cos(np.pi * np.arange(1, n + 1) / (n + 1)))
    return chain


class AsymmetricChainBasis(MatrixBasis):
    """Open chain with asymmetric coupling: the sine modes scaled by ``diag(r^j)``.

    ``A_a = S T S^-1`` with ``S = diag(r^j)``, ``r = sqrt((1 - a)/(1 + a))`` and ``T`` the
    symmetric tridiagonal matrix of off-diagonal ``sqrt(1 - a^2)``, so ``A_a`` has the real
    eigenvectors ``V = S Q`` (``Q`` the orthonormal DST-I) and the real eigenvalues of
    :func:`asymmetric_eigenvalues`. The basis is real but not orthonormal: ``to_modes`` is
    ``V^-1 = Q^T S^-1`` and ``from_modes`` is ``V`` (its condition number, ``r^-(N_c - 1)``, is
    bounded by :data:`metachron.params.MAX_CHAIN_CONDITION`).
    """

    def __init__(self, n_flagella: int, asymmetry: float) -> None:
        self.n_flagella = n_flagella
        self.asymmetry = float(asymmetry)
        j = np.arange(n_flagella)
        scale = np.sqrt((1.0 - asymmetry) / (1.0 + asymmetry)) ** j
        q = SineBasis(n_flagella).vectors
        self._vectors = scale[:, None] * q
        self._inverse = q.T / scale[None, :]
        self._eigenvalues = asymmetric_eigenvalues(n_flagella, "open", asymmetry)

    @property
    def eigenvalues(self) -> FloatArray:
        return self._eigenvalues

    @property
    def vectors(self) -> FloatArray:
        return self._vectors

    @cached_property
    def _dense_pair(self) -> tuple[FloatArray, FloatArray]:
        return (np.ascontiguousarray(self._inverse), np.ascontiguousarray(self._vectors))

    def to_modes(self, x: FloatArray) -> FloatArray:
        result: FloatArray = np.matmul(self._inverse, x)
        return result

    def from_modes(self, x: FloatArray) -> FloatArray:
        return self._dense_from(x)


class PairedBasis(ModeBasis):
    """A non-symmetric coupling ``A_a`` in a real, orthonormal, self-inverse basis whose modes
    pair up.

    ``A_a`` is the symmetric coupling of ``symmetric`` (a Hartley basis, or a product with
    one) plus an antisymmetric part that maps mode ``k`` onto its partner ``p(k)`` only, so
    that on a pair it acts as multiplication of ``z_k = u_k + i u_{p(k)}`` by the complex
    eigenvalue ``mu_k`` (``mu_{p(k)} = conj(mu_k)``). Any function of ``A_a``, e.g. the gains
    ``g_k = 1/(1 - eps mu_k)``, then acts as ``u'_k = Re(g_k) u_k - Im(g_k) u_{p(k)}`` on real
    arrays (:meth:`apply_gains`): the state stays real. Self-partnered modes have real
    ``mu_k``. The asymmetric ring (:class:`AsymmetricRingBasis`) and the tilted periodic
    carpet (:class:`metachron.lattice.AsymmetricLatticeBasis`) are the two instances.

    Parameters
    ----------
    symmetric
        The real orthonormal self-inverse basis (:meth:`to_modes`, :meth:`from_modes`).
    eigenvalues
        ``mu_k`` in the order of ``symmetric``'s modes (complex).
    partner
        ``p(k)`` for every mode ``k`` (an involution).
    """

    def __init__(self, symmetric: ModeBasis, eigenvalues: NDArray[Any],
                 partner: NDArray[np.int64]) -> None:
        self.n_flagella = symmetric.n_flagella
        self.symmetric = symmetric
        self._eigenvalues = eigenvalues
        #: The partner mode ``p(k)`` of each mode ``k``.
        self.partner = partner

    @property
    def eigenvalues(self) -> NDArray[Any]:
        return self._eigenvalues

    def to_modes(self, x: FloatArray) -> FloatArray:
        return self.symmetric.to_modes(x)

    def from_modes(self, x: FloatArray) -> FloatArray:
        return self.symmetric.from_modes(x)

    def complex_gains(self, eps: float) -> NDArray[Any]:
        """``g_k = 1/(1 - eps mu_k)`` (complex; ``g_{p(k)} = conj(g_k)``)."""
        result: NDArray[Any] = 1.0 / (1.0 - eps * self.eigenvalues)
        return result

    def gains(self, eps: float) -> FloatArray:
        """Real parts of :meth:`complex_gains` (the symmetric part of the coupling solve)."""
        result: FloatArray = self.complex_gains(eps).real
        return result

    def apply_gains(self, eps: float, modal: FloatArray, scale: float = 1.0) -> FloatArray:
        """``scale (I - eps A_a)^-1`` on a modal array (axis -2 the modes), real in, real out."""
        g = scale * self.complex_gains(eps)
        result: FloatArray = (g.real[:, None] * modal
                              - g.imag[:, None] * np.take(modal, self.partner, axis=-2))
        return result

    def solve(self, eps: float, rhs: FloatArray) -> FloatArray:
        """Solve ``(I - eps A_a) y = rhs`` exactly (along axis -2)."""
        return self.from_modes(self.apply_gains(eps, self.to_modes(rhs)))


class AsymmetricRingBasis(PairedBasis):
    """Periodic ring with asymmetric coupling, in the real Hartley modes.

    ``A_a`` is a non-symmetric circulant: its eigenvalues ``mu_k`` are complex and its
    eigenvectors complex exponentials. In the Hartley basis ``A_a`` couples mode ``k`` with
    its partner ``N_c - k`` only, acting on the pair as multiplication of
    ``z_k = u_k + i u_{N_c - k}`` by ``mu_k`` (with ``cas(x + q) + cas(x - q) = 2 cos q
    cas(x)`` and ``cas(x + q) - cas(x - q) = 2 sin q cas(-x)``): a :class:`PairedBasis`;
    ``k = 0`` and ``k = N_c / 2`` are their own partners with real ``mu_k``.
    """

    def __init__(self, n_flagella: int, asymmetry: float) -> None:
        self.asymmetry = float(asymmetry)
        super().__init__(HartleyBasis(n_flagella),
                         asymmetric_eigenvalues(n_flagella, "periodic", asymmetry),
                         (-np.arange(n_flagella)) % n_flagella)


def asymmetric_basis(n_flagella: int, bc: str, asymmetry: float) -> ModeBasis:
    """The real basis of the asymmetric coupling (:class:`AsymmetricRingBasis`,
    :class:`AsymmetricChainBasis`)."""
    if bc == "periodic":
        return AsymmetricRingBasis(n_flagella, asymmetry)
    if bc == "open":
        return AsymmetricChainBasis(n_flagella, asymmetry)
    raise ValueError(f"unknown array boundary {bc!r}")
