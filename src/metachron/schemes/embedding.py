"""Arrays solved inside a periodic ring of FFT-friendly length: the capacitance-matrix solve.

The open chain's mode transform, the DST-I, is an FFT of length ``2 (N_c + 1)``; for most
``N_c`` (101, 201 = 3 x 67, 401, ...) that length has a large prime factor, and the transform
falls back on an ``O(N_c^2)`` product; so does a ring's Hartley transform when ``N_c`` itself
has one (97, 101, 199, 401). Here the array is instead placed in a ring of ``M >= N_c``
flagella whose Hartley FFT is fast (``M`` 7-smooth), and the links in which the ring differs
from the array are corrected exactly by a low-rank update: the capacitance-matrix method of
Buzbee, Dorr, George & Golub, SIAM J. Numer. Anal. 8, 722 (1971), i.e. the
Sherman-Morrison-Woodbury formula.

With ``B = a (I - eps A_M) - b L`` (diagonal in the ring's Hartley modes) and ``E = A_M - A``
the difference between the ring's adjacency and the array's, padded by ``M - N_c`` flagella
that are decoupled from it (:func:`link_corrections`: for a chain, the ring's links between
flagella ``N_c - 1`` and ``N_c`` and between ``M - 1`` and ``0``; for a ring of ``N_c``, also
the link from ``N_c - 1`` back to ``0``), the array's padded operator is ``D = B + a eps E``,
and

    D^{-1} = B^{-1} - B^{-1} U T U^T B^{-1},     T = (I + C G)^{-1} C,

where ``U`` selects the ``F <= 4`` flagella that ``E`` touches, ``C = a eps E_F`` and
``G = U^T B^{-1} U``. A right-hand side that is zero on the padding flagella has a solution
that is zero there too, so the first ``N_c`` rows are the array's solution. A solve costs two
Hartley FFTs, two banded sweeps and ``O(F N_c n)`` for the correction (none at all for a ring
whose own length is 7-smooth): linear in ``N_c``.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
from numpy.typing import NDArray

from metachron import transforms
from metachron.coupling import HartleyBasis, SineBasis
from metachron.model import ArrayModel
from metachron.schemes.kernels import (
    SBDF2_A,
    SBDF2_B,
    banded_factors,
    interleave_bands,
    inverse_modes,
    sbdf2_physical_advance,
)
from metachron.schemes.sbdf3_kernels import SBDF3_A, SBDF3_B, sbdf3_physical_advance
from metachron.types import FloatArray

IntArray = NDArray[np.int64]

#: Largest prime factor of a ring length (pocketfft has fast passes for 2, 3, 4, 5 and 7).
RING_PRIME = 7
#: Largest ``eps`` for which the ring is embedded: the ring's ``I - eps A`` loses definiteness
#: at ``eps = 1/2`` (the chain's only at ``1 / (2 cos(pi / (N_c + 1)))``), and near it the
#: correction would cancel large terms. Above it the chain keeps its own sine transform.
MAX_EPS = 0.45


#: Smallest ring whose factors are kept once per mirror pair of modes (half the memory; below
#: it every mode's are kept, as the sweep over modes read in reverse order is slower: 0.15
#: against 0.09 us per flagellum-step for a ring of 100, the same at 800).
MIRRORED_FROM = 2048


def ring_length(n_flagella: int) -> int:
    """Smallest ``M >= n_flagella`` with no prime factor above :data:`RING_PRIME`."""
    m = n_flagella
    while transforms.largest_prime_factor(m) > RING_PRIME:
        m += 1
    return m


def link_corrections(n_flagella: int, ring: int, bc: str) -> list[tuple[int, int, float]]:
    """The links ``(i, j, w)`` of ``E = A_M - A``: ``w = 1`` for a link of the ring of
    ``ring`` flagella that the array ``0..N_c - 1`` (bc ``"open"`` or ``"periodic"``) lacks,
    ``w = -1`` for a link of the array that the ring lacks."""
    n = n_flagella
    if bc == "open":
        return [(n - 1, 0, 1.0)] if ring == n else [(n - 1, n, 1.0), (ring - 1, 0, 1.0)]
    if bc == "periodic":
        return [] if ring == n else [(n - 1, n, 1.0), (ring - 1, 0, 1.0), (n - 1, 0, -1.0)]
    raise ValueError(f"unknown array boundary {bc!r}")


@dataclasses.dataclass(frozen=True)
class RingEmbedding:
    """What the compiled solve needs to solve ``[a (I - eps A) - b L] x = r`` on an array.

    Attributes
    ----------
    n_flagella
        ``N_c`` of the array.
    periodic
        Whether the array is a ring (else an open chain).
    ring
        ``M``, the ring's length.
    cut
        Indices of the ``F`` flagella that ``E`` touches.
    cas_cut
        Rows ``cut`` of the ring's orthonormal Hartley matrix, shape ``(F, M)``.
    bands_t
        Banded LU factors of ``a (1 - eps lambda_k) I - b L``, interleaved
        (:func:`metachron.schemes.kernels.interleave_bands`): of every ring mode,
        ``(n, 5, M)``, below :data:`MIRRORED_FROM` flagella, else of modes ``k = 0..M//2``
        only, ``(n, 5, M//2 + 1)`` (mode ``M - k`` shares mode ``k``'s; the solve reads it
        there). The values, and so the results, are the same either way.
    correction
        ``T``, shape ``(F n, F n)``.
    """

    n_flagella: int
    periodic: bool
    ring: int
    cut: IntArray
    cas_cut: FloatArray
    bands_t: FloatArray
    correction: FloatArray

    @classmethod
    def build(
        cls, n_flagella: int, bc: str, linear: FloatArray, eps: float, a: float, b: float
    ) -> RingEmbedding:
        """Factorise the ring's mode systems and form the capacitance correction ``T``.

        ``linear`` is ``L`` (``n x n``), ``a`` and ``b`` the scheme's coefficients (SBDF2:
        ``a = 3``, ``b = 2 dt``; SBDF3: ``a = 11``, ``b = 6 dt``).
        """
        if bc == "open" and not 0.0 <= eps <= MAX_EPS:
            raise ValueError(f"ring embedding of a chain needs 0 <= eps <= {MAX_EPS}, got {eps}")
        n = linear.shape[0]
        ring = ring_length(n_flagella)
        links = link_corrections(n_flagella, ring, bc)
        cut = np.array(sorted({f for i, j, _ in links for f in (i, j)}), dtype=np.int64)
        position = {int(f): i for i, f in enumerate(cut)}
        F = len(cut)
        arg = 2.0 * np.pi * np.outer(cut, np.arange(ring)) / ring
        cas_cut = (np.cos(arg) + np.sin(arg)) / math.sqrt(ring)
        half = ring // 2 + 1  # modes k and ring - k share lambda_k, so one system per pair
        lam = 2.0 * np.cos(2.0 * np.pi * np.arange(half) / ring)
        diag = np.round(a * (1.0 - eps * lam), 14)
        unique, index = np.unique(diag, return_inverse=True)
        factors = interleave_bands(banded_factors(unique, b, linear))
        if ring < MIRRORED_FROM:  # every mode's factors, mode k > ring // 2 a copy of ring - k's
            k = np.arange(ring)
            index = index[np.minimum(k, ring - k)]
        bands_h = np.ascontiguousarray(factors[:, :, index])
        if F == 0:  # a ring of a 7-smooth length: nothing to correct
            return cls(n_flagella, bc == "periodic", ring, cut, np.zeros((0, ring)), bands_h,
                       np.zeros((0, 0)))
        G = capacitance(cas_cut, factors, index[:half])
        E = np.zeros((F, F))
        for i, j, w in links:
            E[position[i], position[j]] += w
            E[position[j], position[i]] += w
        C = np.kron(a * eps * E, np.eye(n))
        correction = np.linalg.solve(np.eye(F * n) + C @ G, C)
        return cls(n_flagella, bc == "periodic", ring, cut, np.ascontiguousarray(cas_cut),
                   bands_h, np.ascontiguousarray(correction))


#: Distinct systems inverted at a time when the capacitance matrix is formed: bounds the
#: set-up memory to ``CAPACITANCE_CHUNK n^2`` doubles whatever the ring's length.
CAPACITANCE_CHUNK = 64


def capacitance(cas_cut: FloatArray, factors: FloatArray, index: IntArray) -> FloatArray:
    """``G = U^T B^{-1} U`` (shape ``(F n, F n)``), accumulated per distinct system.

    Mode ``k`` of the ring (and its mirror ``M - k``) has the system ``u = index[k]``
    (``index`` over modes ``0..M//2``), whose banded factors are ``factors[:, :, u]``
    (:func:`metachron.schemes.kernels.interleave_bands`), so
    ``G_fg = sum_u (sum_{k: u} cas_f,k cas_g,k) B_u^{-1}``: one inverse per distinct system,
    from its banded factors (``O(n^2)``), :data:`CAPACITANCE_CHUNK` at a time (not one
    ``n x n`` inverse per ring mode, which for ``M = 10^5`` would be 5 GB).
    """
    F, ring = cas_cut.shape
    n, _, systems = factors.shape
    k = np.arange(ring)
    mode_system = index[np.minimum(k, ring - k)]
    weights = np.zeros((F * F, systems))
    pair = np.einsum("fk,gk->fgk", cas_cut, cas_cut).reshape(F * F, ring)
    for row in range(F * F):
        np.add.at(weights[row], mode_system, pair[row])
    G = np.zeros((F * F, n * n))
    for start in range(0, systems, CAPACITANCE_CHUNK):
        chunk = np.ascontiguousarray(factors[:, :, start:start + CAPACITANCE_CHUNK])
        inverses = np.empty((chunk.shape[2], n, n))
        inverse_modes(chunk, inverses)
        G += weights[:, start:start + len(inverses)] @ inverses.reshape(len(inverses), n * n)
    return G.reshape(F, F, n, n).transpose(0, 2, 1, 3).reshape(F * n, F * n)


def ring_embedding(n_flagella: int, bc: str, linear: FloatArray, eps: float, a: float,
                   b: float) -> RingEmbedding:
    """:meth:`RingEmbedding.build`, made once per set of arguments and shared (its arrays are
    read-only): the start-up probe and the run, and the samples of an ensemble, use the same
    one."""
    n = linear.shape[0]
    return _shared_embedding(n_flagella, bc, n, np.ascontiguousarray(linear, float).tobytes(),
                             float(eps), float(a), float(b))


@functools.lru_cache(maxsize=8)
def _shared_embedding(n_flagella: int, bc: str, n: int, linear: bytes, eps: float, a: float,
                      b: float) -> RingEmbedding:
    embedding = RingEmbedding.build(n_flagella, bc, np.frombuffer(linear).reshape(n, n), eps,
                                    a, b)
    for array in (embedding.cut, embedding.cas_cut, embedding.bands_t, embedding.correction):
        array.setflags(write=False)
    return embedding


#: Smallest open chain that the fused SBDF2 kernel solves inside a ring. Measured per sbdf2
#: step on the paper's grid: below it the chain's own dense or folded sine transform is
#: faster; at N_c = 400 the ring is 2x faster (docs/benchmarks.md).
MIN_CHAIN = 128
#: Smallest ring of 7-smooth length stepped in physical space (no correction needed): from it
#: the physical path (flagella last in memory) beats the modal Hartley-FFT path, 1.3x at 64.
MIN_RING = 64
#: Smallest ring of any length stepped in physical space inside a longer ring: below it the
#: folded Hartley product is faster than the corrected solve (break-even at N_c = 199).
MIN_RING_CORRECTED = 200

#: Names of the physical state arrays of :class:`PhysicalSBDF2` (its checkpoint keys).
STATE_KEYS = ("h", "h_prev", "cubic_prev")
#: Names of the physical state arrays of :class:`PhysicalSBDF3` (its checkpoint keys).
SBDF3_STATE_KEYS = ("h", "h_prev", "h_prev2", "cubic_prev", "cubic_prev2")


def applies(model: ArrayModel) -> bool:
    """Whether SBDF2 (SBDF3) on ``model`` runs as :class:`PhysicalSBDF2`
    (:class:`PhysicalSBDF3`): a nearest-neighbour array
    (Hartley or sine basis, coupling range 1) that is a chain of at least :data:`MIN_CHAIN`
    flagella with ``eps <= MAX_EPS``, or a ring of at least :data:`MIN_RING` flagella if its
    length is 7-smooth and :data:`MIN_RING_CORRECTED` otherwise.

    Depends only on the parameters, never on timings."""
    params = model.params
    n = params.n_flagella
    if params.coupling_range != 1:
        return False
    if params.geometry.is_open_chain:
        return type(model.basis) is SineBasis and n >= MIN_CHAIN and params.eps <= MAX_EPS
    smooth = ring_length(n) == n
    return type(model.basis) is HartleyBasis and n >= (MIN_RING if smooth
                                                         else MIN_RING_CORRECTED)


class PhysicalState:
    """A physical state held flagella-last by key, stepped inside a ring (:class:`RingEmbedding`).

    Holds the arrays named by :attr:`keys` (its checkpoint keys, the first ``h^n``), each of
    the state's shape ``(..., N_c, n)``, stored as ``(S, n, N_c)`` so that every stencil and
    substitution runs along contiguous flagella; a subclass builds :attr:`embedding` and
    advances the arrays with its compiled kernel.
    """

    #: Names of the state arrays (the checkpoint keys); the first is ``h^n``.
    keys: tuple[str, ...] = ()
    #: The key of ``h^n``, the first of every physical state's (and of no modal state's).
    state_key = "h"
    #: The read-only view of ``h^n`` that :meth:`flagella_last` hands out.
    _view: FloatArray | None = None

    def __init__(self, model: ArrayModel, dt: float, a: float, b: float) -> None:
        params = model.params
        self.embedding = ring_embedding(params.n_flagella, params.bc, model.linear, params.eps,
                                        a, b)
        self.eps = float(params.eps)
        self.dt = float(dt)
        self.inv_dx2 = 1.0 / model.grid.dx**2
        self.shape: tuple[int, ...] = ()
        self._arrays: dict[str, FloatArray] = {}  # each (S, n, N_c): flagella last

    @property
    def started(self) -> bool:
        """Whether the physical state is set."""
        return bool(self._arrays)

    def clear(self) -> None:
        """Drop the state (the stepper went back to modal)."""
        self._arrays = {}
        self._view = None

    def set(self, arrays: dict[str, FloatArray]) -> None:
        """Set the state from :attr:`keys` arrays of one shape ``(..., N_c, n)`` (copied)."""
        self.shape = np.shape(arrays[self.state_key])
        self._arrays = {}  # one at a time, so that a large state is not held twice over
        self._view = None
        for key in self.keys:
            value = np.asarray(arrays[key], dtype=float).reshape(-1, *self.shape[-2:])
            self._arrays[key] = np.array(value.transpose(0, 2, 1), order="C")  # a copy

    def _physical(self, key: str) -> FloatArray:
        """A copy of state array ``key`` in the state's shape ``(..., N_c, n)``."""
        return np.ascontiguousarray(self._arrays[key].transpose(0, 2, 1)).reshape(self.shape)

    def get(self) -> dict[str, FloatArray]:
        """Copies of the state arrays, in the state's shape."""
        return {key: self._physical(key) for key in self.keys}

    @property
    def h(self) -> FloatArray:
        """A copy of ``h^n``."""
        return self._physical(self.state_key)

    def flagella_last(self) -> FloatArray | None:
        """``h^n`` of an unbatched state in its own layout, shape ``(n, N_c)``: a read-only
        view (no copy; made once per state, the steps write in place), valid until the state
        next changes; None for a batch."""
        if len(self.shape) != 2:
            return None
        h = self._arrays[self.state_key]
        view = self._view
        if view is None or view.base is not h:
            view = h[0]
            view.flags.writeable = False
            self._view = view
        return view

    def is_finite(self) -> bool:
        """Whether the state holds no NaN or infinity."""
        return all(bool(np.isfinite(v).all()) for v in self._arrays.values())

    def advance(self, n_steps: int) -> None:
        """Advance the state by ``n_steps`` steps of the scheme."""
        raise NotImplementedError


class PhysicalSBDF2(PhysicalState):
    """SBDF2 in physical space, each implicit solve done inside a ring (:class:`RingEmbedding`).

    Holds ``h^n``, ``h^{n-1}`` and the cubic term ``N^{n-1}`` (:data:`STATE_KEYS`), each of
    the state's shape ``(..., N_c, n)``, and advances them with the compiled
    :func:`metachron.schemes.kernels.sbdf2_physical_advance`, whatever the chunking the same
    arithmetic step after step.
    """

    keys = STATE_KEYS

    def __init__(self, model: ArrayModel, dt: float) -> None:
        super().__init__(model, dt, SBDF2_A, SBDF2_B * dt)

    def advance(self, n_steps: int) -> None:
        """Advance the state by ``n_steps`` SBDF2 steps."""
        emb = self.embedding
        a = self._arrays
        sbdf2_physical_advance(a["h"], a["h_prev"], a["cubic_prev"], self.eps, emb.periodic,
                               emb.ring, emb.bands_t, emb.cas_cut, emb.correction, self.dt,
                               self.inv_dx2, n_steps)


class PhysicalSBDF3(PhysicalState):
    """SBDF3 in physical space, each implicit solve done inside a ring (:class:`RingEmbedding`
    with ``a = 11``, ``b = 6 dt``).

    Holds ``h^n, h^{n-1}, h^{n-2}`` and the cubic terms ``N^{n-1}, N^{n-2}``
    (:data:`SBDF3_STATE_KEYS`), advanced by the compiled
    :func:`metachron.schemes.sbdf3_kernels.sbdf3_physical_advance`.
    """

    keys = SBDF3_STATE_KEYS

    def __init__(self, model: ArrayModel, dt: float) -> None:
        super().__init__(model, dt, SBDF3_A, SBDF3_B * dt)

    def advance(self, n_steps: int) -> None:
        """Advance the state by ``n_steps`` SBDF3 steps."""
        emb = self.embedding
        a = self._arrays
        sbdf3_physical_advance(a["h"], a["h_prev"], a["h_prev2"], a["cubic_prev"],
                               a["cubic_prev2"], self.eps, emb.periodic, emb.ring, emb.bands_t,
                               emb.cas_cut, emb.correction, self.dt, self.inv_dx2, n_steps)
