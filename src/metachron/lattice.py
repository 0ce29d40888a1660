"""The array's geometry: chains, rings and 2D carpets (square and hexagonal lattices).

A :class:`Lattice` owns everything that depends on where the flagella sit: the flat site index
and each site's ``(row, col)``, the coupled pairs with their weights, the adjacency ``A`` of
Eq. 1 (``(I - eps A) dh/dt = N(h)``), its exact eigenbasis, the largest admissible coupling
``1/lambda_max(A)`` and the coupling solve ``(I - eps A)^{-1} x``.

Geometry
--------
Sites are numbered row-major, ``site = row * cols + col``, so a lattice with one row numbers its
flagella exactly as the 1D array does. A ``chain`` has the shape ``(1, N)`` and *is* today's 1D
array (ring or open chain; its adjacency, eigenvalues and basis are those of
:mod:`metachron.coupling`, bit for bit). A ``square`` lattice couples ``(r, c)`` to
``(r +- 1, c)`` and ``(r, c +- 1)``; a ``hex`` (triangular Bravais) lattice, in axial
coordinates, also couples ``(r + 1, c - 1)`` and ``(r - 1, c + 1)``: six neighbours. Each axis
(rows first) is ``periodic`` or ``open``. On a square lattice an axis of length 1 carries no
coupling (a single row is the 1D array, not a row coupled to its own images).

Coupling kernel. Displacements ``d = (dr, dc)`` are measured by their Euclidean length in the
lattice's true geometry (unit spacing; on the hexagonal lattice ``|d|^2 = dr^2 + dc^2 + dr dc``)
and every ``d`` with ``0 < |d| <= R`` couples with weight ``|d|^-p``. ``R = 1`` is
nearest-neighbour with weight 1 (the paper's ``eps`` keeps its meaning); on a chain the kernel
is exactly the 1D ``w_r = r^-p`` of :func:`metachron.coupling.kernel_weights`. On a periodic axis
displacements wrap (as on the 1D ring, where ``A[j, j +- r mod N] += w_r``); on an open axis
pairs that leave the lattice are dropped.

Eigenbasis (real, orthonormal, along the site axis ``-2`` of arrays ``(..., n_sites, n)``):

* every coupled axis periodic: the 2D discrete Hartley transform
  ``cas(2 pi (k1 r / R + k2 c / C)) / sqrt(R C)``, which diagonalises every symmetric
  translation-invariant coupling on the torus, with
  ``lambda(k1, k2) = sum_d w_d cos(2 pi (k1 dr / R + k2 dc / C))``: ``2 cos a + 2 cos b`` for the
  square and ``2 [cos a + cos b + cos(a - b)]`` for the hexagonal lattice (``a = 2 pi k1 / R``,
  ``b = 2 pi k2 / C``) -- the hexagonal modes are not products of 1D modes;
* a square lattice with nearest-neighbour coupling and an open axis: the product of the 1D
  bases (Hartley along a periodic axis, the sine transform DST-I along an open one), with
  ``lambda = lambda_row(k1) + lambda_col(k2)``;
* a square lattice with an open axis and ``R > 1``: a dense eigenbasis (at most
  :data:`MAX_DENSE_SITES` sites).

Hexagonal lattices need both axes periodic and at least 3 sites along each: an open axis cuts the
torus into a rhombus, whose modes have no closed form (they are refused, in one line).

Asymmetric (tilted) coupling, ``asymmetry = a`` in ``(-1, 1)``, tilts the nearest-neighbour
coupling along the rows' direction only: site ``(r, c)`` couples to ``(r, c + 1)`` with weight
``1 + a`` and to ``(r, c - 1)`` with ``1 - a``, to ``(r +- 1, c)`` with 1, so

    (A_a h)_(r, c) = (1 + a) h_(r, c + 1) + (1 - a) h_(r, c - 1) + h_(r + 1, c) + h_(r - 1, c)

(on a chain, the 1D ``A[j, j + 1] = 1 + a``, ``A[j, j - 1] = 1 - a``; every row sum is that of
``a = 0``). On a square lattice whose column axis is periodic (the row axis periodic or open)
``A_a`` pairs the 2D Hartley mode ``(k1, k2)`` with ``(-k1, -k2)`` (the product mode with
``(k1, -k2)`` when the row axis is open) and acts on the pair as multiplication by
``mu = lambda(k1, k2) + 2 i a sin(2 pi k2 / C)`` (:class:`AsymmetricLatticeBasis`, the 2D
form of the asymmetric ring's :class:`metachron.coupling.AsymmetricRingBasis`); the largest
admissible ``eps`` is ``1 / max Re(mu)``, where ``I - eps A_a`` becomes singular. A tilt on a
hexagonal lattice, along an open column axis, or with ``R > 1`` is refused in one line.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from metachron import coupling
from metachron.errors import ParameterError
from metachron.types import FloatArray, IntArray

if TYPE_CHECKING:  # scipy is imported where it is used: the command line's start-up
    import scipy.sparse

KINDS: tuple[str, ...] = ("chain", "square", "hex")
BOUNDARIES: tuple[str, ...] = ("periodic", "open")
#: Nearest-neighbour directions of each kind (rows first): name -> displacement (dr, dc).
#: ``row`` steps down a column (row + 1), ``col`` along a row (col + 1), ``diag`` is the
#: hexagonal lattice's third axial direction (row + 1, col - 1).
DIRECTIONS: dict[str, dict[str, tuple[int, int]]] = {
    "chain": {"col": (0, 1)},
    "square": {"row": (1, 0), "col": (0, 1)},
    "hex": {"row": (1, 0), "col": (0, 1), "diag": (1, -1)},
}
#: Largest number of sites (a guard against typos; the 1D array's limit).
MAX_SITES = 100_000
#: Largest lattice whose eigenbasis is computed densely (open square lattice with ``R > 1``).
MAX_DENSE_SITES = 1000
#: Smallest side of a hexagonal torus (shorter sides would couple a site twice to one neighbour).
MIN_HEX_SIDE = 3


def _int_field(name: str, value: Any, low: int, high: int) -> int:
    """``value`` as an ``int`` in ``[low, high]``, or a one-line :class:`ParameterError`."""
    ok = isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)
    if not ok or not low <= int(value) <= high:
        raise ParameterError(name, value, f"must be an integer in [{low}, {high}]")
    return int(value)


def parse_shape(text: str) -> tuple[int, int]:
    """``"ROWSxCOLS"`` (e.g. ``"8x16"``) as ``(rows, cols)``, each an integer >= 1."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", str(text))
    if match is None:
        raise ParameterError("shape", text, "must be ROWSxCOLS with integers >= 1, e.g. 8x16")
    rows, cols = int(match.group(1)), int(match.group(2))
    for name, size in (("shape rows", rows), ("shape cols", cols)):
        if not 1 <= size <= MAX_SITES:
            raise ParameterError(name, size, f"must be in [1, {MAX_SITES}] (shape {text!r})")
    return rows, cols


def parse_bc(text: str) -> tuple[str, str]:
    """``"periodic"``, ``"open"`` (both axes) or ``"periodic,open"`` (rows first)."""
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) not in (1, 2) or any(p not in BOUNDARIES for p in parts):
        raise ParameterError(
            "bc", text, "must be periodic, open, or one per axis (rows first), e.g. periodic,open"
        )
    return (parts[0], parts[-1])


@dataclasses.dataclass(frozen=True)
class Coupling:
    """One displacement ``(dr, dc)`` of the kernel and the site pairs it couples.

    ``A[lower, upper] += weight`` and ``A[upper, lower] += weight`` for every pair.
    """

    displacement: tuple[int, int]
    weight: float
    lower: IntArray
    upper: IntArray


@dataclasses.dataclass(frozen=True)
class Lattice:
    """The geometry of an array of flagella (module docstring).

    Parameters
    ----------
    kind
        ``"chain"`` (the 1D array, shape ``(1, N)``), ``"square"`` or ``"hex"``.
    shape
        ``(rows, cols)``.
    bc
        Boundary per axis, ``(rows, cols)``, each ``"periodic"`` or ``"open"``; one string
        applies to both axes. A chain's boundary is its column axis's.
    coupling_range, coupling_decay
        Range ``R`` (in lattice spacings) and decay exponent ``p`` of the kernel ``|d|^-p``.
    asymmetry
        Tilt ``a`` of the nearest-neighbour coupling along the rows' direction, ``-1 < a < 1``
        (module docstring; ``a = 0``, the default, is symmetric).
    """

    kind: str
    shape: tuple[int, int]
    bc: tuple[str, str] | str = ("periodic", "periodic")
    coupling_range: int = 1
    coupling_decay: float = 1.0
    asymmetry: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ParameterError("lattice", self.kind, f"must be one of {', '.join(KINDS)}")
        shape = tuple(self.shape) if isinstance(self.shape, tuple | list) else ()
        if len(shape) != 2:
            raise ParameterError("shape", self.shape, "must be (rows, cols)")
        rows = _int_field("shape rows", shape[0], 1, MAX_SITES)
        cols = _int_field("shape cols", shape[1], 1, MAX_SITES)
        if rows * cols > MAX_SITES:
            raise ParameterError("shape", f"{rows}x{cols}", f"at most {MAX_SITES} sites")
        bc = parse_bc(self.bc) if isinstance(self.bc, str) else tuple(self.bc)
        if len(bc) != 2 or any(b not in BOUNDARIES for b in bc):
            raise ParameterError("bc", self.bc, "must be periodic or open per axis (rows first)")
        if self.kind == "chain":
            if rows != 1:
                raise ParameterError("shape", f"{rows}x{cols}", "a chain has one row (1xN)")
            bc = (bc[1], bc[1])
        if self.kind == "hex":
            if bc != ("periodic", "periodic"):
                raise ParameterError(
                    "bc", ",".join(bc), "a hexagonal lattice needs periodic boundaries on both "
                    "axes (open hexagonal carpets are not supported)"
                )
            if min(rows, cols) < MIN_HEX_SIDE:
                raise ParameterError(
                    "shape", f"{rows}x{cols}", f"a hexagonal torus needs >= {MIN_HEX_SIDE} "
                    "rows and cols"
                )
        sizes = [s for s in (rows, cols) if s > 1] if self.kind != "chain" else [cols]
        top = max(1, min(sizes, default=1) // 2)
        rng = _int_field("coupling_range", self.coupling_range, 1, top)
        decay = self.coupling_decay
        if isinstance(decay, bool) or not isinstance(decay, int | float | np.number) or not (
            math.isfinite(float(decay)) and 0 <= float(decay) <= 10
        ):
            raise ParameterError("coupling_decay", decay, "must be in [0, 10]")
        if self.kind == "square" and rng > 1 and "open" in bc and rows * cols > MAX_DENSE_SITES:
            raise ParameterError(
                "coupling_range", rng, f"R > 1 on an open square lattice needs <= "
                f"{MAX_DENSE_SITES} sites (dense eigenbasis); shape {rows}x{cols}"
            )
        object.__setattr__(self, "shape", (rows, cols))
        object.__setattr__(self, "bc", bc)
        object.__setattr__(self, "coupling_range", rng)
        object.__setattr__(self, "coupling_decay", float(decay))
        object.__setattr__(self, "asymmetry", self._check_asymmetry())

    def _check_asymmetry(self) -> float:
        """The tilt ``a`` as a float, refused in one line where it is not supported."""
        a = self.asymmetry
        if isinstance(a, bool) or not isinstance(a, int | float | np.number) or not (
            math.isfinite(float(a)) and -1 < float(a) < 1
        ):
            raise ParameterError("asymmetry", a, "the asymmetry a must satisfy -1 < a < 1")
        if a == 0:
            return 0.0
        if self.coupling_range != 1:
            raise ParameterError("asymmetry", a, "needs coupling_range = 1 (nearest neighbours)")
        if self.kind == "hex":
            raise ParameterError("asymmetry", a, "is supported on chains and square lattices, "
                                 "not on a hexagonal one")
        if self.kind == "square" and self._coupled(1) and not self.periodic_axes[1]:
            raise ParameterError("asymmetry", a, "tilts the coupling along the rows (col -> "
                                 "col + 1): a square lattice needs a periodic column axis "
                                 f"({self.describe()})")
        return float(a)

    # ----------------------------------------------------------------- constructors
    @classmethod
    def from_1d(cls, n_flagella: int, bc: str, coupling_range: int = 1,
                coupling_decay: float = 1.0, asymmetry: float = 0.0) -> Lattice:
        """The 1D array of ``N_c`` flagella: a ring (``"periodic"``) or open chain."""
        if bc not in BOUNDARIES:
            raise ParameterError("bc", bc, "must be 'periodic' or 'open'")
        return cls("chain", (1, n_flagella), (bc, bc), coupling_range, coupling_decay,
                   asymmetry)

    # ----------------------------------------------------------------- sites
    @property
    def rows(self) -> int:
        """Number of rows."""
        return self.shape[0]

    @property
    def cols(self) -> int:
        """Number of columns."""
        return self.shape[1]

    @property
    def n_sites(self) -> int:
        """Number of flagella ``rows * cols``."""
        return self.shape[0] * self.shape[1]

    @cached_property
    def periodic_axes(self) -> tuple[bool, bool]:
        """Whether each axis (rows, cols) is periodic: the one reading of the boundary names
        that the other layers ask instead of testing strings."""
        return (self.bc[0] == "periodic", self.bc[1] == "periodic")

    @property
    def periodic(self) -> bool:
        """Whether every coupled axis is periodic (a torus, or a ring; an uncoupled axis of
        length 1 does not count)."""
        return all(self.periodic_axes[a] or not self._coupled(a) for a in (0, 1))

    @property
    def is_ring(self) -> bool:
        """Whether this is the 1D periodic array (a chain of kind ``"chain"``, periodic)."""
        return self.kind == "chain" and self.periodic_axes[1]

    @property
    def is_open_chain(self) -> bool:
        """Whether this is the 1D open array."""
        return self.kind == "chain" and not self.periodic_axes[1]

    def site(self, row: Any, col: Any) -> IntArray:
        """Flat index ``row * cols + col`` (row-major; vectorised)."""
        result: IntArray = np.asarray(row, dtype=np.int64) * self.cols + np.asarray(col,
                                                                                   np.int64)
        return result

    def row_col(self, site: Any) -> tuple[IntArray, IntArray]:
        """``(row, col)`` of flat indices (vectorised inverse of :meth:`site`)."""
        row, col = np.divmod(np.asarray(site, dtype=np.int64), self.cols)
        return row, col

    def positions(self) -> FloatArray:
        """Cartesian ``(x, y)`` of every site, unit spacing, rows going down (``y <= 0``).

        Square: ``(col, -row)``; hexagonal: ``col (1, 0) + row (1/2, -sqrt(3)/2)``, so the six
        axial neighbours lie at distance 1.
        """
        return self.cartesian(*self.row_col(np.arange(self.n_sites)))

    def cartesian(self, row: Any, col: Any) -> FloatArray:
        """Cartesian ``(x, y)`` (last axis) of (possibly fractional) lattice coordinates."""
        r, c = np.asarray(row, dtype=float), np.asarray(col, dtype=float)
        if self.kind == "hex":
            return np.stack([c + 0.5 * r, -0.5 * math.sqrt(3.0) * r], axis=-1)
        return np.stack([c, -r], axis=-1)

    def distance(self, dr: Any, dc: Any) -> FloatArray:
        """Euclidean length of displacements ``(dr, dc)`` in the lattice's geometry."""
        r, c = np.asarray(dr, dtype=float), np.asarray(dc, dtype=float)
        sq = r * r + c * c + (r * c if self.kind == "hex" else 0.0)
        result: FloatArray = np.sqrt(sq)
        return result

    # ----------------------------------------------------------------- coupling
    def _coupled(self, axis: int) -> bool:
        """Whether displacements along ``axis`` couple (a square lattice's length-1 axis
        does not; a chain's row axis is absent)."""
        if axis == 0:
            return self.kind != "chain" and self.rows > 1
        return self.kind == "chain" or self.cols > 1

    def displacements(self) -> tuple[list[tuple[int, int]], FloatArray]:
        """The half-set of kernel displacements (``dr > 0``, or ``dr = 0`` and ``dc > 0``)
        with ``0 < |d| <= R``, ordered by length then direction, and their weights ``|d|^-p``.

        On a chain these are ``(0, r)``, ``r = 1..R``, with exactly the 1D weights.
        """
        span = math.ceil(1.2 * self.coupling_range) + 1
        found = []
        for dr in range(0, span + 1 if self._coupled(0) else 1):
            for dc in range(-span if dr > 0 else 1, span + 1 if self._coupled(1) else 1):
                if (dr, dc) == (0, 0):
                    continue
                d2 = dr * dr + dc * dc + (dr * dc if self.kind == "hex" else 0)
                if d2 <= self.coupling_range**2:
                    found.append((d2, dr, -dc, (dr, dc)))
        found.sort()
        disp = [item[3] for item in found]
        length = np.sqrt(np.asarray([float(item[0]) for item in found]))
        weights: FloatArray = length ** (-float(self.coupling_decay))
        return disp, weights

    def shift_pairs(self, displacement: tuple[int, int]) -> tuple[IntArray, IntArray]:
        """Sites ``i`` and ``i + d`` for every site whose neighbour ``i + d`` exists (it wraps
        around a periodic axis and is dropped past an open one), as ``(lower, upper)``."""
        row, col = self.row_col(np.arange(self.n_sites))
        keep = np.ones(self.n_sites, dtype=bool)
        shifted = []
        for axis, (pos, step) in enumerate(zip((row, col), displacement, strict=True)):
            size = self.shape[axis]
            moved = pos + step
            if self.periodic_axes[axis]:
                moved = np.mod(moved, size)
            else:
                keep &= (moved >= 0) & (moved < size)
            shifted.append(moved)
        lower = np.flatnonzero(keep).astype(np.int64)
        upper = self.site(shifted[0][keep], shifted[1][keep])
        return lower, upper

    @cached_property
    def couplings(self) -> tuple[Coupling, ...]:
        """Every coupled displacement of the kernel with its weight and pairs."""
        disp, weights = self.displacements()
        return tuple(Coupling(d, float(w), *self.shift_pairs(d))
                     for d, w in zip(disp, weights, strict=True))

    def neighbour_pairs(self, direction: str) -> tuple[IntArray, IntArray]:
        """``(lower, upper)`` nearest-neighbour pairs along a direction of :data:`DIRECTIONS`
        (``upper = lower + d``; on a ring, as :func:`metachron.observables.delays.pair_indices`).
        """
        table = DIRECTIONS[self.kind]
        if direction not in table:
            raise ParameterError("direction", direction, f"must be one of {', '.join(table)}")
        if not self._coupled(0 if direction == "row" else 1):
            empty = np.zeros(0, dtype=np.int64)
            return empty, empty
        return self.shift_pairs(table[direction])

    @property
    def directions(self) -> tuple[str, ...]:
        """Names of the nearest-neighbour directions that couple (rows first)."""
        return tuple(name for name in DIRECTIONS[self.kind]
                     if self._coupled(0 if name == "row" else 1))

    @cached_property
    def coordination(self) -> float:
        """``sum_j A_ij`` of an interior site: 2 (chain), 4 (square), 6 (hex) for ``R = 1``."""
        _, weights = self.displacements()
        return 2.0 * float(np.sum(weights))

    def adjacency(self) -> scipy.sparse.csr_array:
        """The coupling matrix ``A`` (sparse; equals :func:`coupling.adjacency` on a chain),
        symmetric unless tilted: then ``A_a`` of the module docstring
        (:func:`coupling.asymmetric_adjacency` on a chain)."""
        import scipy.sparse

        rows, cols, data = [], [], []
        a = self.asymmetry
        for term in self.couplings:
            rows += [term.lower, term.upper]
            cols += [term.upper, term.lower]
            tilt = (1.0 + a, 1.0 - a) if term.displacement == (0, 1) else (1.0, 1.0)
            data += [np.full(term.lower.size, term.weight * tilt[0]),
                     np.full(term.lower.size, term.weight * tilt[1])]
        n = self.n_sites
        if not data:
            return scipy.sparse.csr_array((n, n))
        matrix = scipy.sparse.coo_array(
            (np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
        )
        return scipy.sparse.csr_array(matrix)

    # ----------------------------------------------------------------- eigenbasis
    @cached_property
    def basis(self) -> coupling.ModeBasis:
        """The exact real orthonormal eigenbasis of :meth:`adjacency` (module docstring).

        A chain returns :func:`metachron.coupling.mode_basis` itself (today's 1D object), or
        with a tilt :func:`metachron.coupling.asymmetric_basis`; a tilted square lattice, its
        :class:`AsymmetricLatticeBasis`.
        """
        if self.kind == "chain" and self.asymmetry != 0:
            return coupling.asymmetric_basis(self.cols, self.bc[1], self.asymmetry)
        if self.kind == "chain":
            return coupling.mode_basis(self.cols, self.bc[1], self.coupling_range,
                                       self.coupling_decay)
        if self.asymmetry != 0:
            return AsymmetricLatticeBasis(self)
        return self._symmetric_basis()

    def _symmetric_basis(self) -> coupling.ModeBasis:
        """The basis of a carpet's symmetric coupling (:attr:`basis` without a tilt)."""
        if self.periodic:
            return LatticeBasis(self, ("hartley2",))
        if self.coupling_range == 1:
            return LatticeBasis(self, tuple(
                "none" if not self._coupled(a) else
                ("hartley" if self.periodic_axes[a] else "dst1") for a in (0, 1)
            ))
        return coupling.DenseBasis(self.adjacency().toarray())

    @property
    def eigenvalues(self) -> FloatArray:
        """Eigenvalues of ``A`` in the order of :attr:`basis`'s modes (row-major ``(k1, k2)``;
        complex for a tilted ring or torus).

        On a chain, :func:`metachron.coupling.coupling_eigenvalues` (the numbers
        :func:`metachron.params.max_coupling` uses).
        """
        if self.kind == "chain" and self.asymmetry != 0:
            return coupling.asymmetric_eigenvalues(self.cols, self.bc[1], self.asymmetry)
        if self.kind == "chain":
            return coupling.coupling_eigenvalues(self.cols, self.bc[1], self.coupling_range,
                                                 self.coupling_decay)
        return self.basis.eigenvalues

    @cached_property
    def max_coupling(self) -> float:
        """``1/lambda_max(A)``, the largest ``eps`` with ``I - eps A`` positive definite.

        1/2 (ring), 1/4 (periodic square), 1/6 (periodic hexagonal), ``1/(2 cos(pi/(N+1)))``
        (open chain); infinite when ``A`` has no positive eigenvalue. On a chain it equals
        :func:`metachron.params.max_coupling`. With a tilt, ``1 / max Re(mu_k)``: every gain
        ``1/(1 - eps mu_k)`` keeps a positive real part below it, and ``I - eps A_a`` is
        singular at it (``Re mu`` of a ring or torus does not depend on ``a``; on a chain
        ``mu_k = 2 sqrt(1 - a^2) cos(pi k / (N + 1))``, as
        :func:`metachron.params.max_asymmetric_coupling`).
        """
        lam = float(np.max(np.real(self.eigenvalues)))
        return 1.0 / lam if lam > 1e-12 else math.inf

    def check_eps(self, eps: float) -> float:
        """``eps`` if ``0 <= eps < 1/lambda_max(A)``, else a one-line :class:`ParameterError`."""
        limit = self.max_coupling
        if isinstance(eps, bool) or not isinstance(eps, int | float | np.floating) or not (
            0 <= float(eps) < limit
        ):
            bound = "1/lambda_max(A)" if self.asymmetry == 0 else "1/max Re mu(A_a)"
            raise ParameterError(
                "eps", eps, f"must satisfy 0 <= eps < {limit:.6g} = {bound} ({self.describe()})"
            )
        return float(eps)

    def solve(self, eps: float, rhs: FloatArray) -> FloatArray:
        """``(I - eps A)^{-1} rhs`` through the eigenbasis; ``rhs`` is ``(..., n_sites, n)``."""
        return self.basis.solve(self.check_eps(eps), np.asarray(rhs, dtype=float))

    def describe(self) -> str:
        """A short label, e.g. ``square 8x16 periodic,open`` or ``chain 30 periodic`` (with
        ``asymmetry a`` appended when tilted)."""
        tilt = f" asymmetry {self.asymmetry:g}" if self.asymmetry != 0 else ""
        if self.kind == "chain":
            return f"chain {self.cols} {self.bc[1]}{tilt}"
        return f"{self.kind} {self.rows}x{self.cols} {','.join(self.bc)}{tilt}"

    def to_attrs(self) -> dict[str, Any]:
        """Attributes for a run file: ``lattice``, ``shape``, ``bc_rows``, ``bc_cols``, ..."""
        return {"lattice": self.kind, "shape": f"{self.rows}x{self.cols}",
                "bc_rows": self.bc[0], "bc_cols": self.bc[1],
                "coupling_range": self.coupling_range, "coupling_decay": self.coupling_decay}

    @classmethod
    def from_attrs(cls, attrs: Mapping[str, Any]) -> Lattice:
        """Inverse of :meth:`to_attrs` (validated again; a missing key is a one-line error);
        the tilt is the run's ``asymmetry`` attribute, written only when non-zero."""
        missing = [k for k in ("lattice", "shape", "bc_rows", "bc_cols") if k not in attrs]
        if missing:
            raise ParameterError("lattice attributes", sorted(attrs),
                                 f"missing {', '.join(missing)}")
        return cls(str(attrs["lattice"]), parse_shape(str(attrs["shape"])),
                   (str(attrs["bc_rows"]), str(attrs["bc_cols"])),
                   int(attrs.get("coupling_range", 1)), float(attrs.get("coupling_decay", 1.0)),
                   float(attrs.get("asymmetry", 0.0)))


def run_lattice(attrs: Mapping[str, Any]) -> Lattice:
    """The lattice of a run file from its attributes: :meth:`Lattice.from_attrs`, or for a
    file written before the lattices (no ``lattice`` attribute) the 1D array of its
    ``n_flagella`` and ``bc``."""
    if "lattice" in attrs:
        return Lattice.from_attrs(attrs)
    return Lattice.from_1d(int(attrs["n_flagella"]), str(attrs["bc"]),
                           int(attrs.get("coupling_range", 1)),
                           float(attrs.get("coupling_decay", 1.0)),
                           float(attrs.get("asymmetry", 0.0)))


def _hartley_axis(x: FloatArray, axis: int) -> FloatArray:
    """Orthonormal discrete Hartley transform (self-inverse) along ``axis``."""
    import scipy.fft

    f = scipy.fft.fft(x, axis=axis, norm="ortho")
    result: FloatArray = f.real - f.imag
    return result


class LatticeBasis(coupling.ModeBasis):
    """The exact eigenbasis of a square or hexagonal lattice, applied by FFTs.

    Parameters
    ----------
    lattice
        The lattice (square or hex).
    transforms
        ``("hartley2",)``: the 2D Hartley transform of a torus; otherwise one of ``"hartley"``,
        ``"dst1"`` or ``"none"`` per axis (a product basis, square lattices only).
    """

    def __init__(self, lattice: Lattice, transforms: tuple[str, ...]) -> None:
        self.lattice = lattice
        self.transforms = transforms
        self.n_flagella = lattice.n_sites

    @cached_property
    def eigenvalues(self) -> FloatArray:
        lat = self.lattice
        if self.transforms == ("hartley2",):
            k1 = np.arange(lat.rows)[:, None] / lat.rows
            k2 = np.arange(lat.cols)[None, :] / lat.cols
            lam = np.zeros(lat.shape)
            for term in lat.couplings:
                dr, dc = term.displacement
                lam = lam + 2.0 * term.weight * np.cos(2.0 * np.pi * (k1 * dr + k2 * dc))
            return lam.ravel()
        per_axis = []
        for axis, kind in enumerate(self.transforms):
            n = lat.shape[axis]
            if kind == "hartley":
                per_axis.append(2.0 * np.cos(2.0 * np.pi * np.arange(n) / n))
            elif kind == "dst1":
                per_axis.append(2.0 * np.cos(np.pi * np.arange(1, n + 1) / (n + 1)))
            else:
                per_axis.append(np.zeros(n))
        result: FloatArray = (per_axis[0][:, None] + per_axis[1][None, :]).ravel()
        return result

    def _grid(self, x: FloatArray) -> FloatArray:
        arr = np.asarray(x, dtype=float)
        return arr.reshape(*arr.shape[:-2], *self.lattice.shape, arr.shape[-1])

    def to_modes(self, x: FloatArray) -> FloatArray:
        import scipy.fft

        grid = self._grid(x)
        if self.transforms == ("hartley2",):
            f = scipy.fft.fft2(grid, axes=(-3, -2), norm="ortho")
            out = f.real - f.imag
        else:
            out = grid
            for axis, kind in zip((-3, -2), self.transforms, strict=True):
                if kind == "hartley":
                    out = _hartley_axis(out, axis)
                elif kind == "dst1":
                    out = scipy.fft.dst(out, type=1, axis=axis, norm="ortho")
        result: FloatArray = out.reshape(np.shape(x))
        return result

    def from_modes(self, x: FloatArray) -> FloatArray:
        # the Hartley and sine transforms, and their products, are their own inverses
        return self.to_modes(x)

    @cached_property
    def vectors(self) -> FloatArray:
        """Orthonormal eigenvectors as columns, ``Q[site, mode]`` (dense; small lattices)."""
        eye = np.eye(self.n_flagella)
        return self.from_modes(eye)


class AsymmetricLatticeBasis(coupling.PairedBasis):
    """A tilted square lattice (module docstring) in the real modes of its symmetric part.

    The antisymmetric part ``a (S - S^T)``, ``S`` the shift ``col -> col + 1``, maps the
    Hartley mode ``cas(x)``, ``x = 2 pi (k1 r / R + k2 c / C)``, onto
    ``2 a sin(2 pi k2 / C) cas(-x)`` (``cas(x + q) - cas(x - q) = 2 sin q cas(-x)``): onto the
    mode ``(-k1, -k2)`` of the 2D Hartley transform, or ``(k1, -k2)`` when the row axis carries
    sine modes (or none). So ``A_a`` acts on each pair as multiplication by
    ``mu = lambda(k1, k2) + 2 i a sin(2 pi k2 / C)`` and the coupling solve is the
    :class:`metachron.coupling.PairedBasis` one, as on the asymmetric ring; with ``C <= 2``
    both column neighbours are one site and ``mu`` is real.

    Parameters
    ----------
    lattice
        A square lattice with a periodic (or uncoupled) column axis and ``R = 1``.
    """

    def __init__(self, lattice: Lattice) -> None:
        symmetric = lattice._symmetric_basis()
        assert isinstance(symmetric, LatticeBasis)
        rows, cols = lattice.shape
        k1, k2 = np.divmod(np.arange(lattice.n_sites), cols)
        mirror_rows = symmetric.transforms == ("hartley2",)
        partner = ((-k1) % rows if mirror_rows else k1) * cols + (-k2) % cols
        tilt = (2.0 * lattice.asymmetry * np.sin(2.0 * np.pi * k2 / cols) if cols > 2
                else np.zeros(lattice.n_sites))
        tilt[partner == np.arange(lattice.n_sites)] = 0.0  # sin(pi) = 1.2e-16: exactly real
        super().__init__(symmetric, symmetric.eigenvalues + 1j * tilt, partner)
        self.lattice = lattice
