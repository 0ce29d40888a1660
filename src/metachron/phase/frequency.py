"""Beat frequencies of twisted (metachronal) states of a ring: weak coupling and the gain formulas.

A twisted state ``h_j(xi, t) = H(xi, t + j tau)`` of a ring has the phase lag
``psi_0 = Omega tau_s = 2 pi n / N_c`` between neighbours (Eq. 7). Its frequency ``Omega``:

* weak coupling (Eq. 46): ``Omega_1(psi_0) = omega + eps omega [Gamma(psi_0) + Gamma(-psi_0)]``;
  at ``psi_0 = 0`` it is ``omega (1 + 2 eps)`` because ``Gamma(0) = 1`` (the normalisation of
  Eq. 17);
* the *gain* formula: the coupling ``(I - eps A)`` of Eq. 1 multiplies harmonic ``m`` of the
  beat of a twisted state by ``g_m(psi_0) = 1 - 2 eps cos(m psi_0)``. If the beat were one
  harmonic, ``Omega g_1 dh_0/dtheta = N(h_0)`` would be the isolated cycle, so
  ``Omega = omega / (1 - 2 eps cos psi_0)``; exact at ``psi_0 = 0`` (Eq. 8);
* harmonic-weighted gains ``Omega = omega / sum_m w_m g_m(psi_0)`` with ``sum_m w_m = 1``.
  Projecting the remainder ``Omega (g_1 - G) dh_0/dtheta`` onto the adjoint zero mode
  ``U_0^*`` (first order in the *differences* of the gains) gives ``w_m = a_m``, the cosine
  coefficients of ``Gamma`` (``sum_m a_m = Gamma(0) = 1``), i.e. the resummed
  ``Omega = omega / (1 - eps [Gamma(psi_0) + Gamma(-psi_0)])``, whose first order in ``eps``
  is ``Omega_1``. :func:`beat_harmonic_weights` gives the alternatives ``w_m ~ |c_m|^2``
  (harmonics of ``h_0``) and ``w_m ~ m^2 |c_m|^2`` (of ``U_0 = dh_0/dtheta``).

:class:`TheoryInputs` collects what these formulas need from the phase reduction;
:func:`frequency_predictions` evaluates all of them (the columns of :data:`FORMULAS`).
docs/theory.md compares them with the simulations.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from metachron.errors import ParameterError
from metachron.operators import FlagellumGrid
from metachron.phase.continuum import collective_frequency
from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.reduction import PhaseReduction
from metachron.types import FloatArray

#: The paper's reported frequencies (Sec. III A): synchronized, and N_c = 50 at tau ~ 0.05.
PAPER_OMEGA_SYNC = 5.4
PAPER_OMEGA_META = 4.8
PAPER_TAU_META = 0.05
#: Prediction columns of :func:`frequency_predictions` and their labels.
FORMULAS: dict[str, str] = {
    "omega_weak": "weak coupling, Eq. 46",
    "omega_gain": "gain omega/(1 - 2 eps cos psi0)",
    "omega_gain_gamma": "gain, harmonics weighted by Gamma's a_m",
    "omega_gain_h0": "gain, weights |c_m|^2 of h0",
    "omega_gain_u0": "gain, weights m^2 |c_m|^2 (U0)",
}


@dataclasses.dataclass(frozen=True)
class TheoryInputs:
    """What the frequency formulas need from the phase reduction of the isolated flagellum.

    Attributes
    ----------
    omega
        Intrinsic angular frequency ``omega`` of the isolated flagellum.
    gamma
        The coupling function ``Gamma`` of the phase model, Eq. 24:
        ``dtheta_j/dt = omega + eps omega [Gamma(theta_j - theta_{j-1})
        + Gamma(theta_j - theta_{j+1})]``.
    eps
        Coupling strength of the simulations (0.4).
    weights_h0, weights_u0
        Normalised harmonic weights ``w_m``, ``m = 1, 2, ...`` of the beat (``|c_m|^2`` of
        ``h_0`` and ``m^2 |c_m|^2`` of ``U_0``), see :func:`beat_harmonic_weights`.
    limit_cycle
        ``h_0(xi, theta_k)`` on ``theta_k = 2 pi k / M``, shape ``(M, n_xi)`` (optional; the
        limit-cycle starts of the targeted runs and the linear stage need it).
    """

    omega: float
    gamma: CouplingFunction
    eps: float = 0.4
    weights_h0: tuple[float, ...] = (1.0,)
    weights_u0: tuple[float, ...] = (1.0,)
    limit_cycle: FloatArray | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.omega) and self.omega > 0):
            raise ParameterError("omega", self.omega, "must be a finite number > 0")
        if not 0 < self.eps < 0.5:
            raise ParameterError("eps", self.eps, "0 < eps < 1/2 (periodic array, Eq. 1)")

    @property
    def gamma_weights(self) -> tuple[float, ...]:
        """``a_m``, ``m >= 1``: the cosine coefficients of ``Gamma`` (they sum to ``Gamma(0)``)."""
        return tuple(self.gamma.cos_coeffs[1:])

    @classmethod
    def from_reduction(cls, red: PhaseReduction, eps: float = 0.4,
                       n_harmonics: int = 8) -> TheoryInputs:
        """Inputs from :func:`metachron.phase.reduction.phase_reduce`'s result."""
        w = FlagellumGrid(float(red.meta.get("length", 12.0)),
                          float(red.meta.get("dx", 0.15))).quadrature_weights()
        return cls(
            omega=float(red.omega), gamma=red.coupling, eps=eps,
            weights_h0=tuple(beat_harmonic_weights(red.states, w, n_harmonics)),
            weights_u0=tuple(beat_harmonic_weights(red.states, w, n_harmonics,
                                                   derivative=True)),
            limit_cycle=np.asarray(red.states, dtype=float),
        )


def beat_harmonic_weights(states: ArrayLike, weights: ArrayLike, n_harmonics: int = 8, *,
                          derivative: bool = False) -> FloatArray:
    """Normalised power ``w_m`` of harmonic ``m = 1 .. n_harmonics`` of a periodic beat.

    ``h_0(xi, theta) = sum_m c_m(xi) e^{i m theta}`` sampled at ``M`` uniform ``theta``
    (``states``, shape ``(M, n_xi)``); ``w_m ~ int |c_m|^2 dxi`` (quadrature ``weights``), or
    ``m^2 int |c_m|^2`` for ``U_0 = dh_0/dtheta`` if ``derivative``; ``sum_m w_m = 1``.
    """
    h = np.asarray(states, dtype=float)
    if h.ndim != 2 or h.shape[0] < 2 * n_harmonics + 1:
        raise ParameterError("states", f"shape {h.shape}",
                             f"(M, n_xi) with M >= {2 * n_harmonics + 1}")
    c = np.fft.rfft(h, axis=0)[1:n_harmonics + 1] / h.shape[0]
    power = np.abs(c) ** 2 @ np.asarray(weights, dtype=float)
    if derivative:
        power = power * np.arange(1, power.size + 1) ** 2
    out: FloatArray = power / np.sum(power)
    return out


def gain_frequency(omega: float, psi0: ArrayLike, eps: float) -> FloatArray:
    """``Omega = omega / (1 - 2 eps cos psi_0)``: the first-harmonic gain of ``(I - eps A)``.

    At ``psi_0 = 0`` it is Eq. 8's ``Omega = omega / (1 - 2 eps)``; module docstring.
    """
    p = np.asarray(psi0, dtype=float)
    return np.asarray(omega / (1.0 - 2.0 * eps * np.cos(p)))


def weighted_gain_frequency(omega: float, psi0: ArrayLike, eps: float,
                            weights: Sequence[float]) -> FloatArray:
    """``Omega = omega / sum_m w_m (1 - 2 eps cos(m psi_0))``, ``w`` normalised to sum 1.

    ``weights[m - 1]`` is ``w_m``. With ``w_m = a_m`` (Gamma's cosine coefficients) this is
    ``omega / (1 - eps [Gamma(psi_0) + Gamma(-psi_0)])`` (module docstring).
    """
    w = np.asarray(weights, dtype=float)
    if w.ndim != 1 or w.size == 0 or not np.all(np.isfinite(w)) or np.sum(w) == 0:
        raise ParameterError("weights", list(w), "a non-empty finite sequence, sum != 0")
    w = w / np.sum(w)
    p = np.asarray(psi0, dtype=float)
    m = np.arange(1, w.size + 1)
    gain = 1.0 - 2.0 * eps * (np.cos(p[..., None] * m) @ w)
    return np.asarray(omega / gain)


def frequency_predictions(theory: TheoryInputs, psi0: ArrayLike) -> pd.DataFrame:
    """All predicted ``Omega(psi_0)`` (columns of :data:`FORMULAS`) and ``tau = psi_0/Omega``."""
    p = np.atleast_1d(np.asarray(psi0, dtype=float))
    w, e = theory.omega, theory.eps
    cols: dict[str, Any] = {
        "psi0": p,
        "omega_weak": collective_frequency(theory.gamma, p, e, w),
        "omega_gain": gain_frequency(w, p, e),
        "omega_gain_gamma": weighted_gain_frequency(w, p, e, theory.gamma_weights),
        "omega_gain_h0": weighted_gain_frequency(w, p, e, theory.weights_h0),
        "omega_gain_u0": weighted_gain_frequency(w, p, e, theory.weights_u0),
    }
    return pd.DataFrame(cols)
