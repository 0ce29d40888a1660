"""Validated, frozen parameters of the flagellar-array model, Eq. 1.

Defaults are the paper's (Sec. III): ``c = 1.5``, ``eps = 0.4``, ``dx = 0.15``, initial amplitude
``A = 1e-8`` (Eq. 4). The flagellum length is not stated in the paper; ``L = 12`` (80 grid
intervals), for the four reasons given in docs/guide/model.md ("Choices the paper leaves
open").
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from functools import cached_property
from typing import Any, Literal

import numpy as np

from metachron.coupling import asymmetric_eigenvalues, coupling_eigenvalues
from metachron.errors import ParameterError
from metachron.lattice import Lattice, parse_shape
from metachron.noise import MAX_NOISE
from metachron.seeding import frequency_deviates
from metachron.types import FloatArray

ArrayBoundary = Literal["periodic", "open"]
ARRAY_BOUNDARIES: tuple[str, ...] = ("periodic", "open")

#: Largest number of flagella accepted (a guard against typos such as 1e9).
MAX_FLAGELLA = 100_000
#: Largest number of grid intervals along one flagellum.
MAX_INTERVALS = 20_000
#: Longer-range coupling (R > 1): largest N_c * R, and largest open chain (dense eigensolver).
MAX_KERNEL_SIZE = 10**7
MAX_DENSE = 1000
#: Largest advection speed accepted (larger ones overflow the operators; the paper: 1.5).
MAX_SPEED = 1e3
#: The model extensions of issue 17 (zero: the paper's model).
EXTENSIONS = ("noise", "freq_spread", "asymmetry")
#: Largest condition number of an asymmetric open chain's mode transform (its eigenvectors
#: are ``diag(r^j)`` times the sine modes, ``r = sqrt((1 - a) / (1 + a))``).
MAX_CHAIN_CONDITION = 1e8
#: Largest flagellum length (the paper's L = 12); Eq. (4), ``A xi^3 (xi - L)^4``, grows as L^7.
MAX_LENGTH = 1e3


def _finite_number(name: str, value: Any) -> float:
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise ParameterError(name, value, "must be a real number")
    if not math.isfinite(value):
        raise ParameterError(name, value, "must be finite")
    return float(value)


def _integer(name: str, value: Any) -> int:
    if isinstance(value, bool | np.bool_):
        raise ParameterError(name, value, "must be an integer")
    if isinstance(value, numbers.Real) and not isinstance(value, numbers.Integral):
        as_float = float(value)
        if not (math.isfinite(as_float) and as_float.is_integer()):
            raise ParameterError(name, value, "must be an integer")
        value = int(as_float)
    if not isinstance(value, numbers.Integral):
        raise ParameterError(name, value, "must be an integer")
    return int(value)


def max_coupling(
    n_flagella: int, bc: str, coupling_range: int = 1, coupling_decay: float = 1.0
) -> float:
    """Largest coupling strength for which ``I - eps A`` is positive definite.

    Parameters
    ----------
    n_flagella
        Number of flagella ``N_c``.
    bc
        Array boundary, ``"periodic"`` or ``"open"``.
    coupling_range, coupling_decay
        Range ``R`` and decay exponent ``p`` of the coupling kernel (``R = 1``: the paper).

    Returns
    -------
    float
        ``1/lambda_max(A)``: ``1/2`` for a nearest-neighbour ring (``A`` has eigenvalues
        ``2 cos(2 pi k / N_c)``), ``1 / (2 cos(pi / (N_c + 1)))`` for an open chain, and
        infinity when ``A`` has no positive eigenvalue (a single open flagellum).
    """
    lam = float(np.max(coupling_eigenvalues(n_flagella, bc, coupling_range, coupling_decay)))
    return 1.0 / lam if lam > 1e-12 else math.inf


def max_asymmetric_coupling(n_flagella: int, bc: str, asymmetry: float) -> float:
    """Largest ``eps`` for which every gain ``1/(1 - eps mu_k)`` of the asymmetric coupling
    has a positive real part: ``1 / max_k Re(mu_k)`` (the ring's ``Re mu_k = 2 cos(2 pi k /
    N_c)`` do not depend on ``a``; the chain's ``mu_k = 2 sqrt(1 - a^2) cos(pi k / (N_c +
    1))`` do); at that ``eps`` ``I - eps A_a`` is singular."""
    lam = float(np.max(asymmetric_eigenvalues(n_flagella, bc, asymmetry).real))
    return 1.0 / lam if lam > 1e-12 else math.inf


@dataclasses.dataclass(frozen=True)
class ModelParams:
    """Parameters of Eq. (1) for an array of ``N_c`` flagella.

    Parameters
    ----------
    n_flagella
        Number of flagella ``N_c >= 1``. ``N_c = 1`` with ``bc="open"`` is the isolated
        flagellum; ``N_c = 1`` with ``bc="periodic"`` is a flagellum coupled to its own
        images, i.e. the in-phase state of Eq. (8).
    bc
        Boundary of the array along ``nu``: ``"periodic"`` (a ring) or ``"open"`` (a chain).
    c
        Advection speed of bending waves, ``c > 0`` (paper: 1.5).
    eps
        Hydrodynamic coupling strength, ``0 <= eps < 1/lambda_max(A)`` (paper: 0.4).
    length
        Flagellum length ``L`` (default 12, see module docstring).
    dx
        Grid spacing; ``L / dx`` must be an integer of at least 8 (paper: 0.15).
    amplitude
        Amplitude ``A`` of the initial condition Eq. (4) (paper: 1e-8).
    seed
        Seed of the initial phases ``theta_j^0`` (a non-negative integer).
    coupling_range
        Extension beyond the paper: each flagellum couples to neighbours up to ``R`` apart
        with weights ``r^(-p)`` (``R = 1``, the default, is the paper's Eq. 1).
    coupling_decay
        Decay exponent ``p >= 0`` of the longer-range coupling.
    noise
        Extension (docs/guide/robustness-model.md): intensity ``D >= 0`` of additive
        space-time white noise in Eq. 1 (``sqrt(2 D) dW`` through the coupling solve).
    freq_spread
        Extension: frequency disorder ``s >= 0``; flagellum ``j`` advects at
        ``c (1 + s eta_j)``, ``eta_j`` standard normals drawn from ``seed``
        (:func:`metachron.seeding.frequency_deviates`); every ``1 + s eta_j`` must be > 0.
    asymmetry
        Extension: ``-1 < a < 1``; flagellum ``j`` couples to ``j + 1`` with ``eps (1 + a)``
        and to ``j - 1`` with ``eps (1 - a)`` (``coupling_range = 1`` only). On a square
        carpet the tilt acts along the rows: site ``(r, c)`` couples to ``(r, c + 1)`` with
        ``eps (1 + a)``, to ``(r, c - 1)`` with ``eps (1 - a)`` and to ``(r +- 1, c)`` with
        ``eps`` (a periodic column axis only; :mod:`metachron.lattice`). Noise and frequency
        disorder act on carpets as on chains, per flat site index.
    lattice
        Geometry of the array (:class:`metachron.lattice.Lattice`): ``"chain"`` (the default,
        the paper's 1D array of ``n_flagella`` with boundary ``bc``), ``"square"`` or ``"hex"``
        (a 2D carpet; then ``shape`` is required, ``n_flagella`` must equal ``rows * cols`` and
        ``bc`` is one boundary for both axes or one per axis, rows first, e.g.
        ``"periodic,open"``). :meth:`carpet` builds a carpet's parameters.
    shape
        ``(rows, cols)`` of a carpet (or ``"ROWSxCOLS"``); ``None`` for a chain.
    """

    n_flagella: int = 30
    bc: ArrayBoundary = "periodic"
    c: float = 1.5
    eps: float = 0.4
    length: float = 12.0
    dx: float = 0.15
    amplitude: float = 1e-8
    seed: int = 0
    coupling_range: int = 1
    coupling_decay: float = 1.0
    noise: float = 0.0
    freq_spread: float = 0.0
    asymmetry: float = 0.0
    lattice: str = "chain"
    shape: tuple[int, int] | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        n = _integer("n_flagella", self.n_flagella)
        if not 1 <= n <= MAX_FLAGELLA:
            raise ParameterError("n_flagella", self.n_flagella, f"must be in [1, {MAX_FLAGELLA}]")
        set_(self, "n_flagella", n)
        carpet = self.lattice != "chain"
        if not carpet and self.shape is not None:  # a chain's shape is (1, N_c), if given
            shape = parse_shape(self.shape) if isinstance(self.shape, str) else self.shape
            if tuple(shape) != (1, n):
                raise ParameterError("shape", self.shape, f"a chain of N_c = {n} is 1x{n}")
            set_(self, "shape", None)
        if not carpet and self.bc not in ARRAY_BOUNDARIES:
            raise ParameterError("bc", self.bc, f"must be one of {', '.join(ARRAY_BOUNDARIES)}")
        c = _finite_number("c", self.c)
        if not 0 < c <= MAX_SPEED:
            raise ParameterError(
                "c", self.c, f"must be in (0, {MAX_SPEED:g}] (upwind advection towards +xi)"
            )
        set_(self, "c", c)
        length = _finite_number("length", self.length)
        if not 0 < length <= MAX_LENGTH:
            raise ParameterError("length", self.length, f"must be in (0, {MAX_LENGTH:g}]")
        set_(self, "length", length)
        dx = _finite_number("dx", self.dx)
        if dx <= 0:
            raise ParameterError("dx", self.dx, "must be > 0")
        set_(self, "dx", dx)
        ratio = length / dx
        if not ratio <= 2 * MAX_INTERVALS:  # also an overflow to infinity
            raise ParameterError(
                "length", length, f"L/dx = {ratio:.6g} intervals; must be in [8, {MAX_INTERVALS}]"
            )
        n_int = round(ratio)
        if abs(ratio - n_int) > 1e-9 * max(1.0, ratio):
            raise ParameterError(
                "length", length, f"must be an integer multiple of dx = {dx} (L/dx = {ratio:.6g})"
            )
        if not 8 <= n_int <= MAX_INTERVALS:
            raise ParameterError(
                "dx", dx, f"L/dx = {n_int} intervals; must be in [8, {MAX_INTERVALS}]"
            )
        if carpet:
            self._check_carpet()
        else:
            self._check_chain_coupling(n)
        amp = _finite_number("amplitude", self.amplitude)
        if not 0 < amp <= 1e3:
            raise ParameterError("amplitude", self.amplitude, "must be in (0, 1e3]")
        set_(self, "amplitude", amp)
        seed = _integer("seed", self.seed)
        if not 0 <= seed < 2**63:
            raise ParameterError("seed", self.seed, "must be an integer in [0, 2**63)")
        set_(self, "seed", seed)
        if self.freq_spread > 0:
            lowest = float(np.min(1.0 + self.freq_spread * self.eta))
            if lowest <= 0:
                raise ParameterError("freq_spread", self.freq_spread, "every advection speed "
                                     f"c (1 + s eta_j) must be > 0; min 1 + s eta_j = "
                                     f"{lowest:.4g}")

    def _check_chain_coupling(self, n: int) -> None:
        """Validate the coupling of the 1D array (range, decay, ``eps`` below its limit)."""
        set_ = object.__setattr__
        rng = _integer("coupling_range", self.coupling_range)
        if not 1 <= rng <= max(1, n // 2):
            raise ParameterError(
                "coupling_range",
                self.coupling_range,
                f"must be in [1, max(1, N_c // 2) = {max(1, n // 2)}]",
            )
        chain = Lattice.from_1d(n, self.bc)  # the geometry's questions (nearest-neighbour)
        if rng > 1 and (n * rng > MAX_KERNEL_SIZE or (chain.is_open_chain and n > MAX_DENSE)):
            raise ParameterError(  # the eigenvalues below would take hours or all memory
                "coupling_range", rng, f"R > 1 needs N_c * R <= {MAX_KERNEL_SIZE:.0e} and, "
                f"for an open chain (dense eigenbasis), N_c <= {MAX_DENSE}; N_c = {n}",
            )
        set_(self, "coupling_range", rng)
        decay = _finite_number("coupling_decay", self.coupling_decay)
        if not 0 <= decay <= 10:
            raise ParameterError("coupling_decay", self.coupling_decay, "must be in [0, 10]")
        set_(self, "coupling_decay", decay)
        self._check_extensions(n, rng)
        a = self.asymmetry
        if a != 0 and chain.is_open_chain and n > 1:
            cond = ((1 + abs(a)) / (1 - abs(a))) ** ((n - 1) / 2)
            if cond > MAX_CHAIN_CONDITION:
                raise ParameterError(
                    "asymmetry", a, f"an open chain's mode transform has condition number "
                    f"((1+|a|)/(1-|a|))^((N_c-1)/2) = {cond:.3g} > {MAX_CHAIN_CONDITION:.0e} "
                    f"(N_c = {n}); use a smaller |a| or N_c")
        eps = _finite_number("eps", self.eps)
        # the lattice's limit: max_coupling, or with a tilt max_asymmetric_coupling (the same
        # numbers, from the same eigenvalues)
        eps_max = self.geometry.max_coupling
        if self.asymmetry != 0.0 and not 0 <= eps < eps_max:
            raise ParameterError(
                "eps", self.eps, f"must satisfy 0 <= eps < {eps_max:.6g} so that I - eps A_a "
                f"is invertible with gains of positive real part ({self.bc} array, "
                f"N_c = {n}, asymmetry {self.asymmetry:g})")
        if not 0 <= eps < eps_max:
            raise ParameterError(
                "eps",
                self.eps,
                f"must satisfy 0 <= eps < {eps_max:.6g} so that I - eps A is positive definite "
                f"({self.bc} array, N_c = {n}, coupling range {rng})",
            )
        set_(self, "eps", eps)

    def _check_extensions(self, n: int, coupling_range: int) -> None:
        set_ = object.__setattr__
        noise = _finite_number("noise", self.noise)
        if not 0 <= noise <= MAX_NOISE:
            raise ParameterError("noise", self.noise,
                                 f"the noise intensity D must be in [0, {MAX_NOISE:g}]")
        set_(self, "noise", noise)
        spread = _finite_number("freq_spread", self.freq_spread)
        if not 0 <= spread < 1:
            raise ParameterError("freq_spread", self.freq_spread,
                                 "the frequency spread s must satisfy 0 <= s < 1")
        set_(self, "freq_spread", spread)
        a = _finite_number("asymmetry", self.asymmetry)
        if not -1 < a < 1:
            raise ParameterError("asymmetry", self.asymmetry,
                                 "the asymmetry a must satisfy -1 < a < 1")
        set_(self, "asymmetry", a)
        if a != 0 and coupling_range != 1:
            raise ParameterError("asymmetry", a, "needs coupling_range = 1 (nearest neighbours)")

    @property
    def extended(self) -> bool:
        """Whether any of ``noise``, ``freq_spread``, ``asymmetry`` is non-zero."""
        return bool(self.noise or self.freq_spread or self.asymmetry)

    @property
    def eta(self) -> FloatArray:
        """``eta_j`` of the frequency disorder (zeros when ``freq_spread = 0``)."""
        if self.freq_spread == 0:
            return np.zeros(self.n_flagella)
        return frequency_deviates(self.seed, self.n_flagella)

    def _check_carpet(self) -> None:
        """Validate a carpet's fields through its :class:`~metachron.lattice.Lattice`."""
        set_ = object.__setattr__
        shape = parse_shape(self.shape) if isinstance(self.shape, str) else self.shape
        if shape is None:
            raise ParameterError("shape", None, f"is required for lattice {self.lattice!r} "
                                 "(ROWSxCOLS)")
        rng = _integer("coupling_range", self.coupling_range)
        self._check_extensions(self.n_flagella, rng)
        lat = Lattice(self.lattice, shape, self.bc, rng,
                      _finite_number("coupling_decay", self.coupling_decay), self.asymmetry)
        if lat.n_sites != self.n_flagella:
            raise ParameterError(
                "n_flagella", self.n_flagella, f"must equal rows * cols = {lat.n_sites} for "
                f"shape {lat.rows}x{lat.cols} (ModelParams.carpet sets it)"
            )
        bc = lat.bc[0] if lat.bc[0] == lat.bc[1] else ",".join(lat.bc)
        for name, value in (("shape", lat.shape), ("bc", bc),
                            ("coupling_range", lat.coupling_range),
                            ("coupling_decay", lat.coupling_decay)):
            set_(self, name, value)
        set_(self, "eps", lat.check_eps(_finite_number("eps", self.eps)))
        self.__dict__["geometry"] = lat  # the cached property's value (its basis is reused)

    @cached_property
    def geometry(self) -> Lattice:
        """The array's :class:`~metachron.lattice.Lattice` (``Lattice.from_1d`` for a chain,
        whose basis is :func:`metachron.coupling.mode_basis`)."""
        return Lattice.from_1d(self.n_flagella, self.bc, self.coupling_range,
                               self.coupling_decay, self.asymmetry)

    @classmethod
    def carpet(cls, lattice: str, shape: tuple[int, int] | str, bc: str = "periodic",
               **fields: Any) -> ModelParams:
        """Parameters of a ``square`` or ``hex`` carpet of ``shape`` (``n_flagella`` set to
        ``rows * cols``); other fields as keywords."""
        rows, cols = parse_shape(shape) if isinstance(shape, str) else shape
        return cls(n_flagella=rows * cols, bc=bc, lattice=lattice,  # type: ignore[arg-type]
                   shape=(rows, cols), **fields)

    @property
    def n_intervals(self) -> int:
        """Number of grid intervals ``L / dx``; also the number of unknowns per flagellum."""
        return round(self.length / self.dx)

    def replace(self, **changes: Any) -> ModelParams:
        """Return a copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form, used for netCDF attributes and JSON output.

        The extensions ``noise``, ``freq_spread`` and ``asymmetry`` appear only when
        non-zero, so the paper's runs keep their files and checkpoints exactly; a chain's dict
        has no ``lattice`` and ``shape`` (it is the 1D form, as before the lattices); a
        carpet's ``shape`` is ``"ROWSxCOLS"``.
        """
        out = dataclasses.asdict(self)
        for name in EXTENSIONS:
            if out[name] == 0.0:
                del out[name]
        if self.shape is None:
            del out["lattice"], out["shape"]
        else:
            out["shape"] = f"{self.shape[0]}x{self.shape[1]}"
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ModelParams:
        """Build from a mapping, refusing unknown keys.

        Raises
        ------
        ParameterError
            For an unknown key or an invalid value.
        """
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            key = unknown[0]
            raise ParameterError(key, data[key], f"unknown key; known: {sorted(names)}")
        kwargs = dict(data)
        for key in ("n_flagella", "seed"):
            if key in kwargs and hasattr(kwargs[key], "item"):
                kwargs[key] = kwargs[key].item()
        return cls(**kwargs)
