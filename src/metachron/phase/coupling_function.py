"""The phase-coupling function Gamma(psi) as a real Fourier series.

``Gamma(psi) = a_0 + sum_{m=1}^{M} [a_m cos(m psi) + b_m sin(m psi)]`` is the period-averaged
interaction function of Eq. 24. The paper approximates it by Eq. 26,
``Gamma(psi) = -A sin(psi + alpha)`` with ``A > 0`` and ``alpha ~ -0.3 pi``, i.e.
``a_1 = -A sin(alpha)``, ``b_1 = -A cos(alpha)``.

File format (``metachron stability --gamma FILE.nc``)
-----------------------------------------------------
A netCDF file holding two 1-D float variables on the dimension ``harmonic``:

``gamma_cos[m]``
    ``a_m``, the cosine coefficient of harmonic ``m = 0 .. M`` (``gamma_cos[0]`` is the mean).
``gamma_sin[m]``
    ``b_m``, the sine coefficient of harmonic ``m``; ``gamma_sin[0]`` multiplies
    ``sin(0) = 0`` and is ignored.

If a coordinate ``harmonic`` is present it must be ``0, 1, ..., M``. Further variables and
attributes (e.g. sampled ``Gamma`` values written by the phase reduction) are ignored.
``CouplingFunction.to_dataset()`` writes exactly this layout.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from metachron.errors import ParameterError, RunFileError
from metachron.interrupts import deferred_signals
from metachron.types import FloatArray

if TYPE_CHECKING:  # xarray (with pandas) is imported where a file is read or written
    import xarray as xr

#: Names of the two coefficient variables in a Gamma netCDF file.
COS_VARIABLE = "gamma_cos"
SIN_VARIABLE = "gamma_sin"
HARMONIC_DIM = "harmonic"


def _finite(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ParameterError(name, value, "must be a real number")
    if not math.isfinite(float(value)):
        raise ParameterError(name, value, "must be finite")
    return float(value)


def _coefficients(name: str, values: ArrayLike) -> tuple[float, ...]:
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1 or arr.size == 0:
        raise ParameterError(name, values, "must be a non-empty 1-D sequence of numbers")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise ParameterError(f"{name}[{bad[0]}]", float(arr[bad[0]]), "must be finite")
    return tuple(float(v) for v in arr)


@dataclasses.dataclass(frozen=True)
class CouplingFunction:
    """A 2 pi-periodic real coupling function ``Gamma`` (Eq. 24).

    Parameters
    ----------
    cos_coeffs
        ``(a_0, a_1, ..., a_M)``.
    sin_coeffs
        ``(b_0, b_1, ..., b_M)``, same length; ``b_0`` is ignored (stored as 0).
    name
        A label for plots and reports.
    """

    cos_coeffs: tuple[float, ...]
    sin_coeffs: tuple[float, ...]
    name: str = "Gamma"

    def __post_init__(self) -> None:
        a = _coefficients(COS_VARIABLE, self.cos_coeffs)
        b = _coefficients(SIN_VARIABLE, self.sin_coeffs)
        if len(a) != len(b):
            raise ParameterError(
                SIN_VARIABLE, f"{len(b)} coefficients", f"must match {COS_VARIABLE} ({len(a)})"
            )
        object.__setattr__(self, "cos_coeffs", a)
        object.__setattr__(self, "sin_coeffs", (0.0, *b[1:]))

    # ----------------------------------------------------------------- constructors
    @classmethod
    def sinusoidal(cls, A: float, alpha: float) -> CouplingFunction:
        """``Gamma(psi) = -A sin(psi + alpha)``, Eq. 26; ``A > 0``, ``alpha`` in rad."""
        A = _finite("A", A)
        alpha = _finite("alpha", alpha)
        if A <= 0.0:
            raise ParameterError("A", A, "the coupling amplitude must be > 0 (Eq. 26)")
        return cls(
            (0.0, -A * math.sin(alpha)),
            (0.0, -A * math.cos(alpha)),
            name=f"-{A:g} sin(psi + {alpha / math.pi:.4g} pi)",
        )

    @classmethod
    def from_samples(cls, psi: ArrayLike, gamma: ArrayLike, order: int) -> CouplingFunction:
        """Least-squares Fourier fit of order ``M = order`` to samples ``gamma(psi)``.

        On a uniform grid of ``n > 2 M`` points this equals the truncated discrete Fourier
        series. At least ``2 M + 1`` samples are required.
        """
        x = np.asarray(psi, dtype=float).ravel()
        y = np.asarray(gamma, dtype=float).ravel()
        if isinstance(order, bool) or not isinstance(order, int | np.integer) or order < 0:
            raise ParameterError("order", order, "must be an integer >= 0")
        if x.size != y.size:
            raise ParameterError("gamma", f"{y.size} samples", f"must match psi ({x.size})")
        if x.size < 2 * order + 1:
            raise ParameterError("psi", f"{x.size} samples", f"need >= {2 * order + 1}")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            raise ParameterError("gamma", "non-finite samples", "samples must be finite")
        m = np.arange(order + 1)
        design = np.hstack([np.cos(np.outer(x, m)), np.sin(np.outer(x, m[1:]))])
        coef, *_ = np.linalg.lstsq(design, y, rcond=None)
        return cls(tuple(coef[: order + 1]), (0.0, *coef[order + 1 :]), name="fitted Gamma")

    @classmethod
    def from_dataset(cls, ds: xr.Dataset, source: str = "dataset") -> CouplingFunction:
        """Read the ``gamma_cos``/``gamma_sin`` layout described in the module docstring."""
        missing = [v for v in (COS_VARIABLE, SIN_VARIABLE) if v not in ds.variables]
        if missing:
            raise RunFileError(f"{source}: missing variable(s) {', '.join(missing)}")
        a, b = ds[COS_VARIABLE], ds[SIN_VARIABLE]
        for var in (a, b):
            if var.dims != (HARMONIC_DIM,):
                raise RunFileError(
                    f"{source}: variable {var.name} has dims {var.dims}, expected ('harmonic',)"
                )
        if HARMONIC_DIM in ds.coords:
            harm = np.asarray(ds[HARMONIC_DIM].values)
            if not np.array_equal(harm, np.arange(harm.size)):
                raise RunFileError(f"{source}: coordinate harmonic must be 0, 1, ..., M")
        name = str(ds.attrs.get("name", Path(source).name))
        try:
            return cls(tuple(a.values.astype(float)), tuple(b.values.astype(float)), name=name)
        except ParameterError as exc:
            raise RunFileError(f"{source}: {exc}") from exc

    @classmethod
    def load(cls, path: str | Path) -> CouplingFunction:
        """Read a Gamma netCDF file; raises :class:`RunFileError` if unreadable or malformed."""
        p = Path(path)
        if not p.is_file():
            raise RunFileError(f"Gamma file {str(p)!r} does not exist or is not a file")
        import xarray as xr

        try:
            with deferred_signals(), xr.open_dataset(p, engine="netcdf4") as ds:  # one-line errors
                return cls.from_dataset(ds.load(), source=str(p))
        except RunFileError:
            raise
        except Exception as exc:  # xarray/netCDF raise many types for a bad file
            raise RunFileError(f"cannot read Gamma file {str(p)!r}: {exc}") from exc

    # ----------------------------------------------------------------- evaluation
    @property
    def order(self) -> int:
        """Highest harmonic ``M``."""
        return len(self.cos_coeffs) - 1

    def _polar(self) -> tuple[FloatArray, FloatArray]:
        """``R_m, phi_m`` with ``a_m cos + b_m sin = R_m sin(m psi + phi_m)``, ``m >= 1``."""
        return self._polar_coefficients

    @functools.cached_property
    def _polar_coefficients(self) -> tuple[FloatArray, FloatArray]:
        # made once: the phase model evaluates Gamma thousands of times
        a = np.asarray(self.cos_coeffs[1:])
        b = np.asarray(self.sin_coeffs[1:])
        return np.hypot(a, b), np.arctan2(a, b)

    def derivative(self, psi: ArrayLike, order: int = 1) -> FloatArray:
        """``d^order Gamma / d psi^order`` at ``psi`` (vectorised; ``order = 0`` is Gamma)."""
        if isinstance(order, bool) or not isinstance(order, int) or order < 0:
            raise ParameterError("order", order, "must be an integer >= 0")
        x = np.asarray(psi, dtype=float)
        out = np.full(x.shape, self.cos_coeffs[0] if order == 0 else 0.0)
        radius, phase = self._polar()
        shift = 0.5 * math.pi * order
        for m, (r, ph) in enumerate(zip(radius, phase, strict=True), start=1):
            if r != 0.0:
                out += (r * float(m) ** order) * np.sin(m * x + (ph + shift))
        return out

    def __call__(self, psi: ArrayLike) -> FloatArray:
        """``Gamma(psi)``, vectorised over any array shape."""
        return self.derivative(psi, 0)

    def lipschitz_bound(self) -> float:
        """``sum_m m R_m >= max |Gamma'|``; sets the phase model's time-step scale."""
        radius, _ = self._polar()
        return float(np.sum(np.arange(1, radius.size + 1) * radius))

    def first_harmonic(self) -> tuple[float, float]:
        """``(A, alpha)`` of the m = 1 part written as ``-A sin(psi + alpha)``, ``A >= 0``.

        ``alpha`` lies in ``(-pi, pi]``; for :meth:`sinusoidal` it returns its arguments
        (``alpha`` modulo 2 pi).
        """
        if self.order < 1:
            return 0.0, 0.0
        a1, b1 = self.cos_coeffs[1], self.sin_coeffs[1]
        return math.hypot(a1, b1), math.atan2(-a1, -b1)

    @property
    def first_harmonic_share(self) -> float:
        """Fraction of the squared L2 norm of ``Gamma - a_0`` carried by ``m = 1`` (NaN if 0)."""
        power = np.asarray(self.cos_coeffs[1:]) ** 2 + np.asarray(self.sin_coeffs[1:]) ** 2
        total = float(np.sum(power))
        return float(power[0]) / total if total > 0.0 else math.nan

    # ----------------------------------------------------------------- output
    def to_dataset(self) -> xr.Dataset:
        """The netCDF layout of the module docstring (``gamma_cos``, ``gamma_sin``)."""
        harm = np.arange(self.order + 1)
        definition = "Gamma(psi) = sum_m gamma_cos[m] cos(m psi) + gamma_sin[m] sin(m psi)"
        import xarray as xr

        return xr.Dataset(
            {
                COS_VARIABLE: (HARMONIC_DIM, np.asarray(self.cos_coeffs), {"units": "1"}),
                SIN_VARIABLE: (HARMONIC_DIM, np.asarray(self.sin_coeffs), {"units": "1"}),
            },
            coords={HARMONIC_DIM: harm},
            attrs={
                "name": self.name,
                "definition": definition,
                "reference": "Wakahara & Uchida, Eq. 24",
            },
        )
