"""Beat angular frequency ``omega`` of a (steady) run, from its Fourier transform.

Sec. III A of the paper computes ``omega`` "via Fourier transform" of the steady beating. Here
a Hann-windowed, zero-padded FFT of a few signals ``h_j(xi_k, t)`` (several flagella, several
points along the flagellum) locates the spectral peak; the peak is then refined below the
frequency resolution by a nonlinear least-squares fit: ``omega`` maximises the energy of the
signals explained by a periodic model ``a_0 + sum_{m=1..K} [a_m cos(m omega t) + b_m sin(m
omega t)]`` (one set of coefficients per signal, fitted jointly). For a signal that is exactly
periodic with at most ``K`` harmonics the fit is exact, however few periods are recorded.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import minimize_scalar

from metachron.errors import MetachronError, ParameterError
from metachron.types import FloatArray

#: Zero-padding factor of the coarse FFT.
_PAD = 8
#: Most flagella and points along each flagellum used as signals.
_MAX_FLAGELLA = 8
_XI_FRACTIONS = (0.25, 0.5, 0.75, 1.0)
#: Most secant steps of the warm-started refinement.
_WARM_STEPS = 8


def _signals(h: FloatArray) -> FloatArray:
    """A few columns ``h_j(xi_k, t)`` of a ``(time, flagellum, xi)`` array, mean removed."""
    n_fl, n_xi = h.shape[1], h.shape[2]
    flagella = np.unique(np.linspace(0, n_fl - 1, min(n_fl, _MAX_FLAGELLA)).round().astype(int))
    points = np.unique([max(0, round(f * n_xi) - 1) for f in _XI_FRACTIONS])
    x = h[:, flagella][:, :, points].reshape(h.shape[0], -1)
    return x - x.mean(axis=0)


def _unexplained(omega: float, t: FloatArray, x: FloatArray, n_harmonics: int) -> float:
    """Energy of ``x`` left after its least-squares fit by harmonics of ``omega``."""
    m = np.arange(1, n_harmonics + 1)
    phase = np.outer(t, omega * m)
    design = np.hstack([np.ones((t.size, 1)), np.cos(phase), np.sin(phase)])
    q, _ = np.linalg.qr(design)
    explained = q.T @ x
    return float(np.sum(x * x) - np.sum(explained * explained))


def _slope(omega: float, t: FloatArray, x: FloatArray, n_harmonics: int) -> float:
    """Derivative in ``omega`` of :func:`_unexplained` (the envelope theorem).

    With the design ``D`` of the fit, its derivative ``D'`` in ``omega`` and the
    least-squares coefficients ``beta = (D^T D)^{-1} D^T x``, the residual ``r = x - D
    beta`` gives ``d/d omega |r|^2 = -2 r^T D' beta = -2 (x^T D' beta - beta^T D^T D'
    beta)``: all from one product of ``[D, D']^T`` with ``[D, x]``.
    """
    m = np.arange(1, n_harmonics + 1)
    phase = np.outer(t, omega * m)
    cos, sin = np.cos(phase), np.sin(phase)
    tm = t[:, None] * m
    n, p = t.size, 2 * n_harmonics + 1
    design = np.hstack([np.ones((n, 1)), cos, sin, np.zeros((n, 1)), -tm * sin, tm * cos])
    products = design.T @ np.hstack([design[:, :p], x])
    beta = np.linalg.solve(products[:p, :p], products[:p, p:])
    moved = products[p:, :p] @ beta  # D'^T D beta
    return float(-2.0 * (np.sum(products[p:, p:] * beta) - np.sum(beta * moved)))


def _warm_minimum(start: float, t: FloatArray, x: FloatArray, n_harmonics: int,
                  bounds: tuple[float, float]) -> float | None:
    """The minimum of :func:`_unexplained` nearest ``start``: secant steps on its slope.

    None if the steps leave ``bounds``, do not settle to ``1e-13`` relative within
    :data:`_WARM_STEPS`, or end on a maximum.
    """
    a, b = start, start * (1.0 + 1e-7)
    slope_a, slope_b = _slope(a, t, x, n_harmonics), _slope(b, t, x, n_harmonics)
    for _ in range(_WARM_STEPS):
        if slope_b == slope_a:
            break
        curvature = (slope_b - slope_a) / (b - a)
        if not curvature > 0:
            return None
        a, slope_a = b, slope_b
        b = b - slope_b / curvature
        if not bounds[0] < b < bounds[1]:
            return None
        if abs(b - a) <= 1e-13 * abs(b):
            return b
        slope_b = _slope(b, t, x, n_harmonics)
    return b if slope_b == 0.0 or slope_b == slope_a else None


def coarse_frequency(x: ArrayLike, record_interval: float) -> float:
    """Angular frequency of the highest peak of the summed Hann-windowed power spectrum.

    Parameters
    ----------
    x
        Signals, shape ``(n_time,)`` or ``(n_time, n_signals)`` (mean removed or not).
    record_interval
        Sampling interval.

    Returns
    -------
    float
        The peak's angular frequency on a grid ``2 pi / (8 n_time dt)`` (zero-padding 8);
        peaks below two cycles per record (the mean and any slow drift) are ignored.
    """
    data = np.asarray(x, dtype=float)
    data = data.reshape(data.shape[0], -1)
    data = data - data.mean(axis=0)
    n = data.shape[0]
    spectrum = np.fft.rfft(data * np.hanning(n)[:, None], n=_PAD * n, axis=0)
    power = np.sum(np.abs(spectrum) ** 2, axis=1)
    power[: 2 * _PAD] = 0.0  # below two cycles per record: the mean and the drift
    if not np.any(power > 0):
        raise MetachronError("no beating: the signal has no spectral peak (is h constant?)")
    k = int(np.argmax(power))
    return 2.0 * np.pi * k / (_PAD * n * record_interval)


def beat_frequency(h: ArrayLike, record_interval: float, *, n_harmonics: int = 3,
                   start: float | None = None) -> float:
    """Angular frequency ``omega`` of the beating in a steady stretch of a run.

    Parameters
    ----------
    h
        Waveforms of the steady stretch, shape ``(n_time, N_c, n_xi)`` (or ``(n_time,)`` /
        ``(n_time, n_signals)`` for plain signals), sampled every ``record_interval``.
    record_interval
        Sampling interval.
    n_harmonics
        ``K``, the harmonics of the fitted periodic model (reduced to stay below Nyquist).
    start
        A nearby ``omega`` (e.g. that of an overlapping, earlier stretch of the same run):
        instead of a bounded Brent search over the spectral peak's bin, the minimum of the
        same least-squares objective is found by secant steps on its exact derivative from
        ``start``, a few fits instead of about ten. It is the objective's stationary point
        to about ``1e-13`` relative, where the Brent search stops once its bracket is below
        ``sqrt(machine epsilon)`` relative, so the two agree to about ``1e-8`` relative (the
        Brent result's own accuracy). Ignored (the Brent search is used) where ``start`` is
        outside the peak's bin or the steps leave it. Must be positive and finite.

    Returns
    -------
    float
        ``omega``; the period is ``2 pi / omega``. Exact (to round-off) for exactly periodic
        signals with at most ``K`` harmonics.

    Raises
    ------
    MetachronError
        If the signals have no spectral peak.
    """
    data = np.asarray(h, dtype=float)
    if not record_interval > 0:
        raise ParameterError("record_interval", record_interval, "positive")
    if start is not None and not (math.isfinite(start) and start > 0):
        raise ParameterError("start", start, "a positive, finite angular frequency, or None")
    x = _signals(data) if data.ndim == 3 else data.reshape(data.shape[0], -1)
    x = x - x.mean(axis=0)
    omega0 = coarse_frequency(x, record_interval)
    t = record_interval * (np.arange(x.shape[0]) - 0.5 * (x.shape[0] - 1))
    nyquist = np.pi / record_interval
    harmonics = max(1, min(n_harmonics, int(0.95 * nyquist / omega0)))
    bin_width = 2.0 * np.pi / (x.shape[0] * record_interval)
    bounds = (max(omega0 - bin_width, 0.5 * omega0), omega0 + bin_width)
    if start is not None and bounds[0] < start < bounds[1]:
        omega = _warm_minimum(start, t, x, harmonics, bounds)
        if omega is not None:
            return float(omega)
    result = minimize_scalar(
        _unexplained,
        bounds=bounds,
        args=(t, x, harmonics),
        method="bounded",
        options={"xatol": 1e-12 * omega0},
    )
    return float(result.x)
