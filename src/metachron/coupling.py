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

import numpy as np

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
