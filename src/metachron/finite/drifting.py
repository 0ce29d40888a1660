"""Diagnostics of a ring's non-uniform (drifting) states from a simulation: frequencies,
spectral lines, Poincare section, largest Lyapunov exponent.

A state that is neither a twisted state nor in phase can be a relative periodic orbit
(:mod:`metachron.finite.relative`), a quasi-periodic torus (two incommensurate frequencies
``f1``, ``f2``: every spectral line of every signal at a combination ``m1 f1 + m2 f2``, and a
Poincare section on a closed curve) or chaotic (largest Lyapunov exponent > 0). This module
measures the ingredients from trajectories of Eq. (1) stepped with a scheme of
:mod:`metachron.schemes`:

- :func:`record_ring`: the free-end displacement ``h_j(L, t)`` of every flagellum, sampled;
- :func:`spectral_lines`: the strongest lines of a signal (Hann window, the frequency refined
  by a parabola through the log-power of the three bins around each peak);
- :func:`mean_frequencies`, :func:`hilbert_phases`: each flagellum's mean frequency and
  phase (the phase differences of neighbours are the signals of the modulation);
- :func:`combination`: the integers ``(m1, m2)`` whose ``m1 f1 + m2 f2`` is nearest a line;
- :func:`section`: the samples of signals where one flagellum's free end crosses zero upward;
- :func:`lyapunov`: Benettin's method on two nearby trajectories, with the error of the mean
  from blocks of renormalisation intervals.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from metachron.errors import ParameterError
from metachron.model import ArrayModel
from metachron.params import ModelParams
from metachron.schemes.base import Stepper
from metachron.types import FloatArray


def _require(name: str, value: object, ok: bool, allowed: str) -> None:
    if not ok:
        raise ParameterError(name, value, allowed)


def _stepper(model: ArrayModel, h0: FloatArray, dt: float, scheme: str) -> Stepper:
    from metachron.schemes import get_scheme

    return get_scheme(scheme)(model, dt, np.asarray(h0, dtype=float))


def record_ring(params: ModelParams, h0: FloatArray, dt: float, t_end: float, every: int = 5,
                scheme: str = "sbdf2") -> tuple[FloatArray, FloatArray, FloatArray]:
    """Step Eq. (1) from ``h0`` to ``t_end`` and record the free ends ``h_j(L, t)`` every
    ``every`` steps; returns ``(times, ends (n_times, N_c), final state)``."""
    _require("dt", dt, dt > 0, "dt > 0")
    _require("t_end", t_end, 0 < t_end <= 1e6, "0 < t_end <= 1e6")
    _require("every", every, every >= 1, "every >= 1")
    stepper = _stepper(ArrayModel(params), h0, dt, scheme)
    n = int(t_end / (every * dt))
    ends = np.empty((n, params.n_flagella))
    for i in range(n):
        stepper.advance(every)
        ends[i] = stepper.h[:, -1]
    times: FloatArray = every * dt * np.arange(1, n + 1, dtype=float)
    return times, ends, stepper.h


@dataclasses.dataclass(frozen=True)
class Line:
    """A spectral line: angular frequency and power relative to the strongest line."""

    omega: float
    power: float


def spectral_lines(signal: FloatArray, dt: float, count: int = 8,
                   min_power: float = 1e-4) -> list[Line]:
    """The ``count`` strongest local maxima of the Hann-windowed power spectrum of ``signal``
    (mean removed) above ``min_power`` of the strongest, strongest first; each frequency
    refined by a parabola through the log-power of its three bins (the error is then far
    below the bin width ``2 pi / (n dt)`` for an isolated line)."""
    s = np.asarray(signal, dtype=float)
    s = s - s.mean()
    power = np.abs(np.fft.rfft(s * np.hanning(s.size))) ** 2
    dw = 2.0 * math.pi / (s.size * dt)
    idx = [i for i in range(1, power.size - 1)
           if power[i] > power[i - 1] and power[i] >= power[i + 1]]
    idx = sorted(idx, key=lambda i: -power[i])
    top = power[idx[0]] if idx else 1.0
    lines = []
    for i in idx[:count]:
        if power[i] < min_power * top:
            break
        a, b, c = np.log(power[i - 1 : i + 2])
        off = 0.5 * (a - c) / (a - 2.0 * b + c) if a - 2.0 * b + c != 0 else 0.0
        lines.append(Line(float((i + off) * dw), float(power[i] / top)))
    return lines


def combination(omega: float, f1: float, f2: float, max_order: int = 6,
                ) -> tuple[int, int, float]:
    """``(m1, m2, residual)`` with ``|m1|, |m2| <= max_order`` minimising
    ``|omega - m1 f1 - m2 f2|`` (ties: smallest ``|m1| + |m2|``)."""
    best = (0, 0, math.inf)
    for m1 in range(-max_order, max_order + 1):
        for m2 in range(-max_order, max_order + 1):
            r = abs(omega - m1 * f1 - m2 * f2)
            if r < best[2] - 1e-12 or (abs(r - best[2]) <= 1e-12
                                       and abs(m1) + abs(m2) < abs(best[0]) + abs(best[1])):
                best = (m1, m2, r)
    return best


def mean_frequencies(times: FloatArray, ends: FloatArray) -> FloatArray:
    """Mean angular frequency of each column: ``2 pi`` per upward zero crossing (mean
    removed, crossings linearly interpolated)."""
    out = []
    for j in range(ends.shape[1]):
        s = ends[:, j] - ends[:, j].mean()
        up = np.flatnonzero((s[:-1] < 0) & (s[1:] >= 0))
        if up.size < 2:
            out.append(math.nan)
            continue
        tc = times[up] + (times[up + 1] - times[up]) * s[up] / (s[up] - s[up + 1])
        out.append(2.0 * math.pi * (tc.size - 1) / (tc[-1] - tc[0]))
    return np.asarray(out)


def hilbert_phases(ends: FloatArray) -> FloatArray:
    """Unwrapped phase of each column (mean removed) from its analytic signal (Hilbert
    transform along axis 0), shape of ``ends``: the phase of each flagellum's free end."""
    from scipy.signal import hilbert

    x = np.asarray(ends, dtype=float)
    result: FloatArray = np.unwrap(np.angle(hilbert(x - x.mean(axis=0), axis=0)), axis=0)
    return result


def section(times: FloatArray, ends: FloatArray, reference: int = 0,
            level: float | None = None) -> tuple[FloatArray, FloatArray]:
    """Poincare section ``h_ref(L, t) = level`` (default: the column's mean) crossed upward:
    the crossing times and every flagellum's free end there (linear interpolation), shape
    ``(n_cross, N_c)``."""
    s = ends[:, reference] - (ends[:, reference].mean() if level is None else level)
    up = np.flatnonzero((s[:-1] < 0) & (s[1:] >= 0))
    w = (s[up] / (s[up] - s[up + 1]))[:, None]
    tc: FloatArray = np.asarray(times[up] + (times[up + 1] - times[up]) * w[:, 0], dtype=float)
    pts: FloatArray = np.asarray(ends[up] + w * (ends[up + 1] - ends[up]), dtype=float)
    return tc, pts


@dataclasses.dataclass(frozen=True)
class LyapunovEstimate:
    """Leading Lyapunov exponents by Benettin's method.

    Attributes
    ----------
    exponents
        The ``count`` leading exponents, largest first: the mean of the local stretching rates
        over the measured intervals.
    errors
        Standard error of each mean from ``blocks`` equal blocks of intervals.
    rates
        Local rates, shape ``(n_intervals, count)``.
    interval
        Time between renormalisations.
    """

    exponents: FloatArray
    errors: FloatArray
    rates: FloatArray
    interval: float

    @property
    def exponent(self) -> float:
        """The largest exponent."""
        return float(self.exponents[0])

    @property
    def error(self) -> float:
        """Its standard error."""
        return float(self.errors[0])


def lyapunov(params: ModelParams, h0: FloatArray, dt: float, t_end: float,
             interval: float = 1.0, count: int = 1, discard: float = 0.0, d0: float = 1e-8,
             blocks: int = 10, seed: int = 2026, scheme: str = "sbdf2") -> LyapunovEstimate:
    """The ``count`` leading Lyapunov exponents of the trajectory from ``h0``.

    ``count`` companion trajectories start at relative distance ``d0`` (directions drawn from
    ``seed``); after each ``interval`` the differences are orthonormalised (QR, Gram-Schmidt),
    the logs of the diagonal of ``R`` give the local rates, and the companions restart at
    distance ``d0`` along the orthonormal directions. Every trajectory is restarted at each
    renormalisation, so all see the same discrete map (start-up steps included). Rates over
    the first ``discard`` time units (the directions still aligning) are left out; the errors
    are the standard errors over ``blocks`` blocks of the rest.
    """
    _require("dt", dt, dt > 0, "dt > 0")
    _require("interval", interval, interval > 0, "interval > 0")
    _require("discard", discard, 0 <= discard < t_end, "0 <= discard < t_end")
    _require("d0", d0, 0 < d0 < 1e-3, "0 < d0 < 1e-3")
    _require("blocks", blocks, blocks >= 2, "blocks >= 2")
    _require("count", count, 1 <= count <= 16, "1 <= count <= 16")
    steps = max(1, round(interval / dt))
    n_int = int(t_end / (steps * dt))
    n_skip = int(discard / (steps * dt))
    if n_int - n_skip < 2 * blocks:
        raise ParameterError("t_end", t_end,
                             f"at least {2 * blocks} intervals of {interval:g} after discard")
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    model = ArrayModel(params)
    h = np.asarray(h0, dtype=float)
    size = d0 * float(np.linalg.norm(h))
    basis, _ = np.linalg.qr(rng.standard_normal((h.size, count)))
    rates = np.empty((n_int, count))
    for i in range(n_int):
        a = _stepper(model, h, dt, scheme)
        a.advance(steps)
        diffs = np.empty((h.size, count))
        for c in range(count):
            b = _stepper(model, h + size * basis[:, c].reshape(h.shape), dt, scheme)
            b.advance(steps)
            diffs[:, c] = (b.h - a.h).ravel()
        basis, r = np.linalg.qr(diffs)
        sign = np.sign(np.diag(r))
        basis = basis * sign
        rates[i] = np.log(np.abs(np.diag(r)) / size) / (steps * dt)
        h = a.h
    kept = rates[n_skip:]
    means = np.asarray([np.mean(c, axis=0) for c in np.array_split(kept, blocks)])
    return LyapunovEstimate(kept.mean(axis=0), np.std(means, axis=0, ddof=1) / math.sqrt(blocks),
                            kept, steps * dt)
