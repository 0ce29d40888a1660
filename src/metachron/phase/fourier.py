"""Fourier calculus of periodic samples on a uniform ``theta`` grid: the spectral derivative
and the trigonometric interpolant. This module is a leaf."""

from __future__ import annotations

import math

import numpy as np

from metachron.types import FloatArray


def spectral_derivative(samples: FloatArray, period: float = 2.0 * math.pi) -> FloatArray:
    """Derivative of periodic samples along axis 0 (uniform grid over ``period``) by FFT."""
    m = samples.shape[0]
    k = np.fft.rfftfreq(m, d=period / m) * 2.0 * np.pi
    spec = np.fft.rfft(samples, axis=0)
    factor = 1j * k
    if m % 2 == 0:
        factor[-1] = 0.0  # the Nyquist mode has no well-defined derivative
    result: FloatArray = np.fft.irfft(
        spec * factor.reshape(-1, *([1] * (samples.ndim - 1))), n=m, axis=0
    )
    return result


class FourierInterpolant:
    """Trigonometric interpolant of samples on a uniform ``theta`` grid (axis 0) over ``2 pi``.

    ``interp(theta)`` returns values of shape ``theta.shape + samples.shape[1:]``;
    ``interp(theta, derivative=1)`` the ``theta`` derivative.
    """

    def __init__(self, samples: FloatArray) -> None:
        m = samples.shape[0]
        spec = np.fft.rfft(samples, axis=0) / m
        weight = np.full(spec.shape[0], 2.0)
        weight[0] = 1.0
        if m % 2 == 0:
            weight[-1] = 1.0
        self._spec = spec * weight.reshape(-1, *([1] * (samples.ndim - 1)))
        self._k = np.arange(spec.shape[0])

    def __call__(self, theta: FloatArray | float, derivative: int = 0) -> FloatArray:
        """Values (or ``derivative``-th derivative) at ``theta`` (any shape)."""
        t = np.asarray(theta, dtype=float)
        phase = np.exp(1j * np.multiply.outer(t, self._k)) * (1j * self._k) ** derivative
        result: FloatArray = np.real(np.tensordot(phase, self._spec, axes=(-1, 0)))
        return result
