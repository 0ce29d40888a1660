"""Open chains solved inside a periodic ring: the capacitance-matrix form of the implicit solve.

The open chain's mode transform, the DST-I, is an FFT of length ``2 (N_c + 1)``; for most
``N_c`` (101, 201 = 3 x 67, 401, ...) that length has a large prime factor, and the transform
falls back on an ``O(N_c^2)`` product. Here the chain is instead placed in a ring of
``M >= N_c`` flagella whose Hartley FFT is fast (``M`` 7-smooth), and the ring's links that do
not belong to the chain are removed exactly by a low-rank correction: the capacitance-matrix
method of Buzbee, Dorr, George & Golub, SIAM J. Numer. Anal. 8, 722 (1971), i.e. the
Sherman-Morrison-Woodbury formula.

With ``B = a (I - eps A_ring) - b L`` (diagonal in the ring's Hartley modes) and ``E`` the
adjacency of the cut links (between flagella ``N_c - 1`` and ``N_c`` and between ``M - 1``
and ``0``, or between ``N_c - 1`` and ``0`` when ``M = N_c``), the chain's operator padded by
decoupled ring flagella is ``D = B + a eps E``, and

    D^{-1} = B^{-1} - B^{-1} U T U^T B^{-1},     T = (I + C G)^{-1} C,

where ``U`` selects the ``F <= 4`` flagella touched by the cut links, ``C = a eps E_F`` and
``G = U^T B^{-1} U``. A right-hand side that is zero on the padding flagella has a solution
that is zero there too, so the first ``N_c`` rows are the chain's solution. A solve costs two
Hartley FFTs, two banded sweeps and ``O(F N_c n)`` for the correction: linear in ``N_c``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from metachron import transforms
from metachron.coupling import SineBasis
from metachron.model import ArrayModel
from metachron.schemes.kernels import banded_lu, interleave_bands, sbdf2_chain_advance

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Largest prime factor of a ring length (pocketfft has fast passes for 2, 3, 4, 5 and 7).
RING_PRIME = 7
#: Largest ``eps`` for which the ring is embedded: the ring's ``I - eps A`` loses definiteness
#: at ``eps = 1/2`` (the chain's only at ``1 / (2 cos(pi / (N_c + 1)))``), and near it the
#: correction would cancel large terms. Above it the chain keeps its own sine transform.
MAX_EPS = 0.45


def ring_length(n_flagella: int) -> int:
    """Smallest ``M >= n_flagella`` with no prime factor above :data:`RING_PRIME`."""
    m = n_flagella
    while transforms.largest_prime_factor(m) > RING_PRIME:
        m += 1
    return m


def cut_links(n_flagella: int, ring: int) -> list[tuple[int, int]]:
    """Links of a ring of ``ring`` flagella that are not links of the chain ``0..N_c - 1``."""
    n = n_flagella
    if ring == n:
        return [(n - 1, 0)]
    return [(n - 1, n), (ring - 1, 0)]


@dataclasses.dataclass(frozen=True)
class RingEmbedding:
    """What the compiled solve needs to solve ``[a (I - eps A) - b L] x = r`` on a chain.

    Attributes
    ----------
    n_flagella
        ``N_c`` of the chain.
    ring
        ``M``, the ring's length.
    cut
        Indices of the ``F`` flagella touched by the cut links.
    cas_cut
        Rows ``cut`` of the ring's orthonormal Hartley matrix, shape ``(F, M)``.
    bands_t
        Banded LU factors of ``a (1 - eps lambda_k) I - b L`` for every ring mode ``k``,
        interleaved (:func:`metachron.schemes.kernels.interleave_bands`), ``(n, 5, M)``.
    correction
        ``T``, shape ``(F n, F n)``.
    """

    n_flagella: int
    ring: int
    cut: IntArray
    cas_cut: FloatArray
    bands_t: FloatArray
    correction: FloatArray

    @classmethod
    def build(
        cls, n_flagella: int, linear: FloatArray, eps: float, a: float, b: float
    ) -> RingEmbedding:
        """Factorise the ring's mode systems and form the capacitance correction ``T``.

        ``linear`` is ``L`` (``n x n``), ``a`` and ``b`` the scheme's coefficients (SBDF2:
        ``a = 3``, ``b = 2 dt``).
        """
        if not 0.0 <= eps <= MAX_EPS:
            raise ValueError(f"ring embedding needs 0 <= eps <= {MAX_EPS}, got {eps}")
        n = linear.shape[0]
        ring = ring_length(n_flagella)
        links = cut_links(n_flagella, ring)
        cut = np.array(sorted({f for link in links for f in link}), dtype=np.int64)
        position = {int(f): i for i, f in enumerate(cut)}
        F = len(cut)
        arg = 2.0 * np.pi * np.outer(cut, np.arange(ring)) / ring
        cas_cut = (np.cos(arg) + np.sin(arg)) / math.sqrt(ring)
        lam = 2.0 * np.cos(2.0 * np.pi * np.arange(ring) / ring)
        diag = np.round(a * (1.0 - eps * lam), 14)
        unique, index = np.unique(diag, return_inverse=True)
        eye = np.eye(n)
        systems = [d * eye - b * linear for d in unique]
        factors = np.stack([banded_lu(m) for m in systems])[index]
        bands_t = interleave_bands(np.ascontiguousarray(factors))
        inverses = np.stack([np.linalg.inv(m) for m in systems])[index]  # (M, n, n)
        weights = np.einsum("fk,gk->fgk", cas_cut, cas_cut).reshape(F * F, ring)
        G = (weights @ inverses.reshape(ring, n * n)).reshape(F, F, n, n)
        G = G.transpose(0, 2, 1, 3).reshape(F * n, F * n)
        E = np.zeros((F, F))
        for i, j in links:
            E[position[i], position[j]] += 1.0
            E[position[j], position[i]] += 1.0
        C = np.kron(a * eps * E, eye)
        correction = np.linalg.solve(np.eye(F * n) + C @ G, C)
        return cls(n_flagella, ring, cut, np.ascontiguousarray(cas_cut), bands_t,
                   np.ascontiguousarray(correction))


#: Smallest open chain that the fused SBDF2 kernel solves inside a ring. Below it the chain's
#: own (dense or folded) sine transform is faster; measured per sbdf2 step on the paper's grid:
#: the two break even at N_c = 128, and the ring is 1.8x faster at N_c = 400.
MIN_FLAGELLA = 128

#: Names of the physical state arrays of :class:`PhysicalChain` (its checkpoint keys).
STATE_KEYS = ("h", "h_prev", "cubic_prev")


def applies(model: ArrayModel) -> bool:
    """Whether SBDF2 on ``model`` runs as :class:`PhysicalChain`: a nearest-neighbour open
    chain (sine basis) of at least :data:`MIN_FLAGELLA` flagella with ``eps <= MAX_EPS``.

    Depends only on the parameters, never on timings."""
    params = model.params
    return (
        type(model.basis) is SineBasis
        and params.n_flagella >= MIN_FLAGELLA
        and params.eps <= MAX_EPS
    )


class PhysicalChain:
    """SBDF2 on an open chain in physical space, each implicit solve done inside a ring.

    Holds ``h^n``, ``h^{n-1}`` and the cubic term ``N^{n-1}``, each of shape
    ``(S, N_c, n)``, and advances them with the compiled
    :func:`metachron.schemes.kernels.sbdf2_chain_advance`, whatever the chunking the same
    arithmetic step after step.
    """

    def __init__(self, model: ArrayModel, dt: float) -> None:
        params = model.params
        self.embedding = RingEmbedding.build(params.n_flagella, model.linear, params.eps,
                                             3.0, 2.0 * dt)
        self.eps = float(params.eps)
        self.dt = float(dt)
        self.inv_dx2 = 1.0 / model.grid.dx**2
        self.arrays: dict[str, FloatArray] = {}

    @property
    def started(self) -> bool:
        """Whether the physical state is set."""
        return bool(self.arrays)

    def set(self, arrays: dict[str, FloatArray]) -> None:
        """Set the state from arrays of any shape ``(..., N_c, n)`` (copied)."""
        first = np.shape(arrays[STATE_KEYS[0]])
        self.arrays = {
            key: np.ascontiguousarray(np.array(arrays[key], dtype=float).reshape(-1, *first[-2:]))
            for key in STATE_KEYS
        }

    def advance(self, n_steps: int) -> None:
        """Advance the state by ``n_steps`` SBDF2 steps."""
        emb = self.embedding
        a = self.arrays
        sbdf2_chain_advance(a["h"], a["h_prev"], a["cubic_prev"], self.eps, emb.bands_t,
                            emb.cas_cut, emb.correction, self.dt, self.inv_dx2, n_steps)
