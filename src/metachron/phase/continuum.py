"""Continuum limit of the phase-difference dynamics (Sec. IV C) and wave velocity (Sec. IV D).

Taylor-expanding ``psi_{j +- 1} = psi +- d psi_nu + (d^2/2) psi_nunu`` in Eq. 25
to ``O(d^2)`` gives Eq. 39,
``psi_t = -V(psi) psi_nu + D(psi) psi_nunu + S(psi) psi_nu^2``, with, for any ``Gamma``,

* ``V(psi) = eps omega d [Gamma'(-psi) - Gamma'(psi)]``
* ``D(psi) = -(eps omega d^2 / 2) [Gamma'(psi) + Gamma'(-psi)]``
* ``S(psi) = (eps omega d^2 / 2) [Gamma''(-psi) - Gamma''(psi)]``

For ``Gamma = -A sin(psi + alpha)`` these are exactly the paper's
``V = -2 A eps omega d sin(alpha) sin(psi)``, ``D = A eps omega d^2 cos(alpha) cos(psi)`` and
``S = -A eps omega d^2 cos(alpha) sin(psi)``. Since ``Re Lambda(q) = -(2/d^2)(1 - cos q) D``,
``D(psi_0) > 0`` exactly where the twisted state is linearly stable.

A twisted state ``theta_j = Omega t + j psi_0`` rotates at ``Omega = omega + eps omega
[Gamma(psi_0) + Gamma(-psi_0)]`` (Eq. 47); its phase travels at
``v_m = -d Omega / psi_0`` (Eq. 50), toward ``-nu`` for ``psi_0 > 0``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import ArrayLike

from metachron.phase.coupling_function import CouplingFunction
from metachron.types import FloatArray


@dataclasses.dataclass(frozen=True)
class ContinuumCoefficients:
    """``V``, ``D``, ``S`` of Eq. 39 evaluated at ``psi``."""

    psi: FloatArray
    V: FloatArray
    D: FloatArray
    S: FloatArray


def continuum_coefficients(
    gamma: CouplingFunction, psi: ArrayLike, eps: float = 0.4, omega: float = 1.1,
    d: float = 1.0,
) -> ContinuumCoefficients:
    """``V(psi)``, ``D(psi)``, ``S(psi)`` for any ``Gamma`` (module docstring)."""
    p = np.asarray(psi, dtype=float)
    g1p, g1m = gamma.derivative(p, 1), gamma.derivative(-p, 1)
    g2p, g2m = gamma.derivative(p, 2), gamma.derivative(-p, 2)
    rate = eps * omega
    return ContinuumCoefficients(
        psi=p,
        V=rate * d * (g1m - g1p),
        D=-0.5 * rate * d**2 * (g1p + g1m),
        S=0.5 * rate * d**2 * (g2m - g2p),
    )


def sinusoidal_continuum_coefficients(
    A: float, alpha: float, psi: ArrayLike, eps: float = 0.4, omega: float = 1.1,
    d: float = 1.0,
) -> ContinuumCoefficients:
    """The paper's closed forms of ``V``, ``D``, ``S`` for ``Gamma = -A sin(psi + alpha)``."""
    p = np.asarray(psi, dtype=float)
    rate = A * eps * omega
    return ContinuumCoefficients(
        psi=p,
        V=-2.0 * rate * d * math.sin(alpha) * np.sin(p),
        D=rate * d**2 * math.cos(alpha) * np.cos(p),
        S=-rate * d**2 * math.cos(alpha) * np.sin(p),
    )


def continuum_rate(
    coeffs: ContinuumCoefficients, psi_nu: ArrayLike, psi_nunu: ArrayLike
) -> FloatArray:
    """Right-hand side of Eq. 39 given the field's derivatives."""
    g1 = np.asarray(psi_nu, dtype=float)
    g2 = np.asarray(psi_nunu, dtype=float)
    return np.asarray(-coeffs.V * g1 + coeffs.D * g2 + coeffs.S * g1**2)


def collective_frequency(
    gamma: CouplingFunction, psi0: ArrayLike, eps: float = 0.4, omega: float = 1.1
) -> FloatArray:
    """``Omega(psi_0) = omega + eps omega [Gamma(psi_0) + Gamma(-psi_0)]``.

    Eq. 47; for the sinusoidal ``Gamma`` it is
    ``omega - 2 A eps omega sin(alpha) cos(psi_0)``.
    """
    p = np.asarray(psi0, dtype=float)
    return np.asarray(omega + eps * omega * (gamma(p) + gamma(-p)))


def wave_velocity(
    gamma: CouplingFunction, psi0: ArrayLike, eps: float = 0.4, omega: float = 1.1,
    d: float = 1.0,
) -> FloatArray:
    """Phase velocity ``v_m = -d Omega(psi_0) / psi_0``, Eq. 51.

    Negative (toward ``-nu``) for ``psi_0 > 0`` when ``Omega > 0``; ``NaN`` at ``psi_0 = 0``
    (the in-phase state has no travelling wave).
    """
    p = np.asarray(psi0, dtype=float)
    big_omega = collective_frequency(gamma, p, eps, omega)
    out = np.full(np.broadcast(p, big_omega).shape, math.nan)
    np.divide(-d * big_omega, p, out=out, where=p != 0)
    return out
