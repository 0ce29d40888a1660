"""Noise, frequency disorder and asymmetric coupling of the phase model: parameters and draws.

The extended phase model (docs/guide/phase-model.md, "Noise, frequency disorder and asymmetry") is

``d theta_j = [omega_j + eps omega ((1 - a) Gamma(theta_j - theta_{j-1})
+ (1 + a) Gamma(theta_j - theta_{j+1}))] dt + sqrt(2 D) dW_j``,
``omega_j = omega (1 + s eta_j)``,

with ``D >= 0`` (noise intensity), ``s >= 0`` (frequency spread) and ``-1 < a < 1``
(asymmetry); ``a = s = D = 0`` is Eq. 24. This module validates ``(D, s, a)`` and makes the
random draws, all from the sample's seed ``seed_k = derive_seed(seed, N_c, bc, k)`` (the seed
of its initial phases), through numpy ``SeedSequence`` spawn keys:

* ``eta_j``: ``N_c`` standard normals from ``SeedSequence(seed_k, spawn_key=(1,))``
  (:func:`metachron.seeding.frequency_deviates`);
* the Wiener increments: the counter-based stream of :mod:`metachron.noise` with the key
  ``SeedSequence(seed_k, spawn_key=(2,)).generate_state(2, uint64)`` (``N_c`` standard
  normals per step, blocks of :data:`NOISE_BLOCK` steps). The noise of step ``i`` is thus a
  pure function of ``(seed, N_c, bc, k, i)``: a run split at any step, resumed, or batched
  with other samples draws the same numbers.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from metachron.errors import ParameterError
from metachron.noise import MAX_NOISE, NOISE_BLOCK, standard_increments, stream_key
from metachron.seeding import frequency_deviates
from metachron.types import FloatArray

__all__ = ["BRIDGE_SUP_MEAN", "NOISE_BLOCK", "check_robustness", "frequency_deviates",
           "intrinsic_frequencies", "locking_threshold", "noise_key", "standard_increments"]

_NOISE_STREAM = 2


def _real(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ParameterError(name, value, "must be a real number")
    return float(value)


def check_robustness(noise: float, freq_spread: float, asymmetry: float) -> None:
    """Validate ``D``, ``s`` and ``a``; raises :class:`ParameterError` naming the range.

    Parameters
    ----------
    noise
        ``D``, ``0 <= D <=`` :data:`MAX_NOISE`.
    freq_spread
        ``s``, ``0 <= s < 1``.
    asymmetry
        ``a``, with ``-1 < a < 1``.
    """
    d = _real("noise", noise)
    if not (math.isfinite(d) and 0.0 <= d <= MAX_NOISE):
        raise ParameterError("noise", noise,
                             f"the noise intensity D must be in [0, {MAX_NOISE:g}]")
    s = _real("freq_spread", freq_spread)
    if not (math.isfinite(s) and 0.0 <= s < 1.0):
        raise ParameterError("freq_spread", freq_spread,
                             "the frequency spread s must satisfy 0 <= s < 1")
    a = _real("asymmetry", asymmetry)
    if not -1.0 < a < 1.0:
        raise ParameterError("asymmetry", asymmetry, "the asymmetry a must satisfy -1 < a < 1")


def intrinsic_frequencies(sample_seed: int, n: int, omega: float,
                          freq_spread: float) -> FloatArray:
    """``omega_j = omega (1 + s eta_j)`` (exactly ``omega`` for every ``j`` when ``s = 0``)."""
    if freq_spread == 0.0:
        return np.full(n, float(omega))
    return omega * (1.0 + freq_spread * frequency_deviates(sample_seed, n))


def noise_key(sample_seed: int) -> NDArray[np.uint64]:
    """The 128-bit Philox key of one sample's Wiener increments (:mod:`metachron.noise`)."""
    return stream_key(sample_seed, _NOISE_STREAM)


def locking_threshold(frequencies: ArrayLike) -> FloatArray:
    """``max_i |sum_{j <= i} (omega_j - mean omega)|`` along the last axis.

    An open chain with ``Gamma(psi) = -A sin psi`` and coupling ``K = eps omega A`` has a
    phase-locked state iff ``K`` is at least this value (Strogatz & Mirollo 1988): in a
    locked state ``K sin psi_i = -sum_{j <= i} (omega_j - Omega)`` with ``Omega`` the mean
    frequency.
    """
    w = np.asarray(frequencies, dtype=float)
    partial = np.cumsum(w - w.mean(axis=-1, keepdims=True), axis=-1)[..., :-1]
    threshold: FloatArray = np.max(np.abs(partial), axis=-1)
    return threshold


#: ``E sup_t |B(t)|`` of a standard Brownian bridge, ``sqrt(pi / 2) ln 2``: the large-``N_c``
#: limit of ``mean locking_threshold / (omega s sqrt(N_c))``.
BRIDGE_SUP_MEAN = math.sqrt(math.pi / 2.0) * math.log(2.0)
