"""Analysis of a simulated carpet's run file: a phase per flagellum, then the carpet observables.

The phase of flagellum ``j`` is the phase of its free-end displacement ``h_j(L, t)`` at the
beat's fundamental frequency, by complex demodulation: with ``omega`` the measured beat
frequency (:func:`metachron.observables.analysis.omega_of_tail`, as for a 1D run),

    z_j(t) = sum_s w(s - t + T) h_j(L, s) exp(-i omega s) / sum_s w(s - t + T),
    theta_j(t) = omega t + unwrap_t(arg z_j(t)),

where ``T = 2 pi / omega`` and ``w(s) = sin^2(pi s / 2T)`` on ``0 <= s <= 2T`` is a Hann
window two beat periods long centred on ``t``, sampled at the frames ``s``. For a beat
``h_j(L, t) = sum_k a_k cos(k (omega t + phi_j) + b_k)`` (a limit cycle of any waveform),
``theta_j = omega t + phi_j + b_1``: the Hann window of two periods has its zeros at every
harmonic ``k >= 2`` and at ``-omega``, so the other harmonics do not leak into it (measured:
``4e-7`` rad on a three-harmonic beat sampled 58 times per period), and a slow drift of
``omega`` is followed. ``theta`` advances by ``2 pi`` per beat and
``theta_{j'} - theta_j = omega tau`` for neighbours ``h_{j'}(t) = h_j(t + tau)``: the sign
convention of Eq. 5 (``tau > 0``: ``j'`` leads). The phase field starts one period after the
record and ends one period before its end.

The phase field then goes to :func:`metachron.observables.carpet.analyze_phase_field`
(delays per direction, wave vector, defects, state, convergence).
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from metachron.errors import ParameterError, RunFileError
from metachron.lattice import Lattice, run_lattice
from metachron.observables.analysis import omega_of_tail
from metachron.observables.carpet import CarpetAnalysis, analyze_phase_field
from metachron.observables.states import TOL_PERIOD_FRACTION, TOL_PHASE, WINDOW_PERIODS
from metachron.runfile import validate_run_dataset
from metachron.types import FloatArray

#: What ``metachron analyze`` reports as the phase used (``phase_definition`` in its JSON).
PHASE_DEFINITION = ("free-end displacement h_j(L, t) demodulated at the beat frequency "
                    "(Hann window of two periods)")


def free_end_phases(h_end: FloatArray, times: FloatArray,
                    omega: float) -> tuple[FloatArray, FloatArray]:
    """Phases ``theta_j(t)`` of free-end signals (module docstring).

    Parameters
    ----------
    h_end
        ``h_j(L, t)``, shape ``(n_time, n_sites)``.
    times
        Uniform record times, shape ``(n_time,)``.
    omega
        Beat angular frequency.

    Returns
    -------
    times, theta
        The window centres, shape ``(n_out,)``, and the unwrapped phases there,
        ``(n_out, n_sites)``.
    """
    t = np.asarray(times, dtype=float)
    x = np.asarray(h_end, dtype=float)
    if x.ndim != 2 or x.shape[0] != t.size:
        raise ParameterError("h_end", f"shape {x.shape}", f"(n_time = {t.size}, n_sites)")
    if not (math.isfinite(omega) and omega > 0):
        raise ParameterError("omega", omega, "must be a finite number > 0")
    step = float(t[1] - t[0])
    span = 4.0 * math.pi / omega  # two periods
    width = math.floor(span / step) + 1
    if width < 4 or t.size < width + 2:
        raise RunFileError(f"run holds {t.size} frames; the phase needs {max(width, 4) + 2} "
                           f"(two beat periods, sampled, and two more)")
    window = np.sin(np.pi * step * np.arange(width) / span) ** 2
    window /= window.sum()
    import scipy.signal  # here: with scipy.stats it took 0.7 s of every ensemble import

    rotated = x * np.exp(-1j * omega * t)[:, None]
    z = scipy.signal.fftconvolve(rotated, window[::-1, None], mode="valid", axes=0)
    centres = t[: z.shape[0]] + 0.5 * span
    theta: FloatArray = omega * centres[:, None] + np.unwrap(np.angle(z), axis=0)
    return centres, theta


def analyze_carpet_run(ds: xr.Dataset, *, window: float | None = None,
                       tol: float | None = None, tol_phase: float = TOL_PHASE,
                       omega: float | None = None,
                       tail_fraction: float = 0.25) -> tuple[CarpetAnalysis, Lattice]:
    """Frequency, delays per direction, wave vector, defects and state of a carpet run.

    Parameters
    ----------
    ds
        A run-file dataset of any lattice (a chain too).
    window, tol
        Convergence: every delay stays in a band of width ``tol`` (default ``2e-3 T``) over at
        least ``window`` (default ``10 T``), as in 1D.
    tol_phase
        Phase below which a difference counts as zero (open axes).
    omega
        Beat frequency for the demodulation, if known; measured otherwise.
    tail_fraction
        Fraction of the run over which ``omega`` is measured.

    Returns
    -------
    analysis, lattice
    """
    validate_run_dataset(ds)
    lattice = run_lattice(ds.attrs)
    time = np.asarray(ds["time"].values, dtype=float)
    record = float(np.mean(np.diff(time)))
    if omega is None:
        omega = omega_of_tail(ds, record, tail_fraction)
    period = 2.0 * math.pi / omega
    window = WINDOW_PERIODS * period if window is None else window
    tol = TOL_PERIOD_FRACTION * period if tol is None else tol
    for name, value in (("window", window), ("tol", tol)):
        if not 0 < value < math.inf:
            raise ParameterError(name, value, "positive and finite (time units)")
    centres, theta = free_end_phases(ds["h"].values[:, :, -1], time, omega)
    result = analyze_phase_field(centres, theta, lattice, window=window, tol=tol,
                                 tail=tail_fraction, tol_phase=tol_phase)
    return result, lattice


def carpet_phase_field(ds: xr.Dataset, time: float | None = None) -> tuple[float, FloatArray]:
    """The phase field of the frame nearest ``time`` (default: the last with a phase), as
    ``(time, theta)`` with ``theta`` on the flat site index."""
    validate_run_dataset(ds)
    t = np.asarray(ds["time"].values, dtype=float)
    omega = omega_of_tail(ds, float(np.mean(np.diff(t))), 0.25)
    centres, theta = free_end_phases(ds["h"].values[:, :, -1], t, omega)
    k = centres.size - 1 if time is None else int(np.argmin(np.abs(centres - time)))
    return float(centres[k]), theta[k]
