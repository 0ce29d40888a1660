"""Beat angular frequency ``omega`` of a (steady) run, from its Fourier transform.

Sec. III A of the paper computes ``omega`` "via Fourier transform" of the steady beating. Here
a Hann-windowed, zero-padded FFT of a few signals ``h_j(xi_k, t)`` (several flagella, several
points along the flagellum) locates the spectral peak; the peak is then refined below the
frequency resolution by a nonlinear least-squares fit: ``omega`` maximises the energy of the
signals explained by a periodic model ``a_0 + sum_{m=1..K} [a_m cos(m omega t) + b_m sin(m
omega t)]`` (one set of coefficients per signal, fitted jointly). For a signal that is exactly
periodic with at most ``K`` harmonics the fit is exact, however few periods are recorded.

With additive noise (``ModelParams(noise=D)``: Eq. 1 plus space-time white noise) the spectrum
of ``h`` has a red part, the overdamped flagellum's response to the forcing, whose broad
low-frequency band can hold more power than the beat (a ring of 30 at ``D = 0.05``); the
spectral peak is then taken from the prewhitened spectrum (:func:`_peak_bin`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import minimize_scalar

from metachron.errors import MetachronError, ParameterError
from metachron.types import FloatArray, IntArray

#: Zero-padding factor of the coarse FFT.
_PAD = 8
#: Most flagella and points along each flagellum used as signals.
_MAX_FLAGELLA = 8
_XI_FRACTIONS = (0.25, 0.5, 0.75, 1.0)
#: Most secant steps of the warm-started refinement.
_WARM_STEPS = 8
#: Half-width of the Hann window's main lobe, 2 unpadded bins, in padded bins: one peak.
_LOBE = 2 * _PAD
#: A spectral line exceeds the median power 2 to 22 unpadded bins below it, and above it, by
#: this factor (measured: steady noiseless beats of the model over 1e4, the beat growing out of
#: the initial condition over 13, the red band's highest bin at D = 0.03-0.08 below 5).
_LINE_CONTRAST = 100.0
_BACKGROUND = 22 * _PAD
#: The prewhitened peak is sought among the bins holding this share of the highest bin's power
#: (the beat's line under a red band: over 0.1; the noise floor near Nyquist: below 1e-3).
_BEAT_SHARE = 1e-2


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


def _local_maxima(power: FloatArray, bins: IntArray) -> IntArray:
    """Those ``bins`` (all >= 1) where ``power`` is not below either neighbour."""
    padded = np.append(power, 0.0)
    return bins[(padded[bins] >= padded[bins - 1]) & (padded[bins] >= padded[bins + 1])]


def _is_line(power: FloatArray, k: int, lowest: int) -> bool:
    """Whether bin ``k`` of ``power`` is a line: a local maximum standing out on both sides.

    A local maximum of the whole spectrum (so not the slope at the edge of the band dropped
    below ``lowest``) whose power is :data:`_LINE_CONTRAST` times the median of the bins 2 to
    22 unpadded bins below it, and that of those above it (its own main lobe excluded; on a
    red slope the side below is the higher). False where a side has no bins.
    """
    if not _local_maxima(power, np.array([k])).size:
        return False
    below = power[max(lowest, k - _BACKGROUND) : max(lowest, k - _LOBE)]
    above = power[k + _LOBE + 1 : k + _BACKGROUND + 1]
    if not (below.size and above.size):
        return False
    return bool(power[k] >= _LINE_CONTRAST * max(np.median(below), np.median(above)))


def _peak_bin(power: FloatArray, lowest: int) -> int:
    """The beat's bin of a power spectrum on the padded grid, bins below ``lowest`` dropped.

    The highest bin, where the prewhitened spectrum peaks in its main lobe too or where it is
    a line; otherwise the highest local maximum of the power within one unpadded bin of the
    prewhitened spectrum's peak.

    With additive noise the spectrum of ``h`` has a red band, the overdamped flagellum's
    response to white forcing (power ``~ 1 / (lambda^2 + omega^2)``), whose broad maximum
    below the beat can hold the highest bin (a ring of 30 at ``D = 0.05``: a band from 0.3 to
    3 above a beat at 4-5). The prewhitened spectrum ``power x omega^2`` is the time
    derivative's: the red band turns flat, a line stays a line, so its peak is the beat's. It
    is sought among the bins holding :data:`_BEAT_SHARE` of the highest power, which leaves
    out the noise floor near the Nyquist frequency that the ``omega^2`` lifts as well.

    The highest bin stays the peak wherever the prewhitened peak lies in its main lobe, as in
    every noiseless run checked (rings and chains of 2 to 30, from the growth out of the
    initial condition on), and wherever it is a line (:func:`_is_line`), as a beat whose
    second harmonic dominates the prewhitened spectrum is: there the bin is the plain highest
    peak's, bit for bit. Only a highest bin that is neither, a broad band or the slope at the
    dropped edge, gives way; the bin is then the line's maximum on ``power`` (without the
    ``omega^2`` tilt), not the prewhitened one.
    """
    kept = power.copy()
    kept[:lowest] = 0.0
    k = int(np.argmax(kept))
    whitened = np.where(kept >= _BEAT_SHARE * kept[k], kept, 0.0) * np.arange(kept.size) ** 2.0
    k_white = int(np.argmax(whitened))
    if abs(k_white - k) <= _LOBE or _is_line(power, k, lowest):
        return k
    near = np.arange(max(lowest, k_white - _PAD), min(kept.size, k_white + _PAD + 1))
    peaks = _local_maxima(power, near)
    return int(peaks[np.argmax(power[peaks])]) if peaks.size else k_white


def coarse_frequency(x: ArrayLike, record_interval: float) -> float:
    """Angular frequency of the beat's peak of the summed Hann-windowed power spectrum.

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
        peaks below two cycles per record (the mean and any slow drift) are ignored. The
        peak is the highest, unless it is a red-noise band rather than a line and the
        spectrum of the signals' time derivative peaks elsewhere: then it is that peak
        (:func:`_peak_bin`).
    """
    data = np.asarray(x, dtype=float)
    data = data.reshape(data.shape[0], -1)
    data = data - data.mean(axis=0)
    n = data.shape[0]
    spectrum = np.fft.rfft(data * np.hanning(n)[:, None], n=_PAD * n, axis=0)
    power = np.sum(np.abs(spectrum) ** 2, axis=1)
    lowest = 2 * _PAD  # below two cycles per record: the mean and the drift
    if not np.any(power[lowest:] > 0):
        raise MetachronError("no beating: the signal has no spectral peak (is h constant?)")
    k = _peak_bin(power, lowest)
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
