"""Observables of a noisy run: time spent in each state, phase slips, order, correlation length.

Under noise the delays ``tau_j(t)`` of Eq. 5 never settle, so the convergence criterion of
:mod:`metachron.observables.states` is the wrong question; these observables are time
averages over the analysed stretch ``t_burn <= t <= t_end`` instead (by default the last three
quarters of the run, as the noisy phase model of :mod:`metachron.phase.stochastic` averages).
Each is defined on the samples of ``tau_j(t)`` at the analysis cadence (every recorded frame
whose Eq. 5 window is recorded), with the wrapped phase differences
``psi_j(t) = omega tau_j(t)`` in ``(-pi, pi]`` (the search window of Eq. 5 is
``(-T/2, T/2]``):

``time_fraction``
    The share of the analysed samples spent in each instantaneous state. Ring: keyed
    ``"n=<n>"`` by the instantaneous winding number ``n(t) = round(sum_j psi_j(t) / 2 pi)``
    (Eq. 7, :func:`metachron.angles.winding_number`); it changes only when some ``psi_j``
    crosses ``pi``, so the jitter of the delays does not move it. Open chain: keyed by the
    state of :func:`metachron.observables.states.classify_state` (``tol_phase`` neutral band)
    of the beat-averaged delays (:func:`beat_averaged_delays`: the two moving averages over
    one beat period of the convergence criterion, of ``psi_j`` unwrapped in time; without
    them the signs of the near-zero delays around a chevron's interface flip with the noise
    and most instants would count as unsynchronized): ``"in-phase"``, ``"metachronal"``
    (every non-neutral pair of one sign), ``"chevron@<k>"`` (two domains, the second
    starting at pair ``k``, 1-based: the chevron position) or ``"unsynchronized"`` (more
    than one sign change). The chain loses about one beat period at each end of its delays.
``state``, ``state_label``, ``state_share``
    The key of ``time_fraction`` with the largest share (``state_label``), its share, and its
    state name: ``"in-phase"`` for ``n = 0`` and ``"metachronal"`` for ``n != 0`` on a ring,
    the label's state on a chain. On a ring ``n = 0`` also holds incoherent instants (random
    phases have ``n = 0`` most often): read it with ``order_parameter`` and the slip rate.
``twisted_share``
    Ring: the share of the analysed samples with ``n(t) != 0``.
``phase_slip_rate``
    Slips per pair per unit time, from the free-end phases ``theta_j(t)`` (below), which are
    continuous in time: with ``Psi_j = theta_{j+1} - theta_j``, a slip of pair ``j`` is
    counted each time ``Psi_j`` has moved by ``2 pi``, either way, from its value at the last
    counted slip (at ``t_burn`` to start with): the rule of the noisy phase model, so jitter
    about ``psi = pi`` does not count, and each slip is one crossing of ``pi`` by the wrapped
    difference. The rate is the number of slips over all pairs divided by ``(number of
    pairs) x`` the analysed span of the phase samples. (Not from ``tau_j``: where the two
    waveforms of a pair differ, as at the ends of an open chain, the minimum of Eq. 5 hops
    by up to ``+-pi`` from frame to frame, and unwrapping those hops counts spurious slips:
    16 on the last pair of a noisy open chain of 12 whose free-end phases show none.)
``order_parameter``
    The time average of the Kuramoto ``|(1 / N_c) sum_j exp(i theta_j(t))|``, with
    ``theta_j`` the phase of flagellum ``j``'s free-end displacement demodulated at the beat
    frequency (:func:`metachron.observables.carpet_run.free_end_phases`, the carpet
    analysis's phase; it starts one beat period after the record and ends one before its
    end), over its samples in the analysed stretch.
``mean_cos_psi``
    The time average of ``mean_j cos psi_j(t)`` over the delay samples (as the noisy phase
    model reports it).
``correlation_length``
    With ``delta_j(t) = tau_j(t) - <tau(t)>_j`` (the mean over pairs at each sample), the
    autocorrelation along the array ``C(r) = <delta_j delta_{j+r}> / <delta_j^2>``, averaged
    over the samples and over every pair ``j`` whose partner ``j + r`` exists (ring: modulo
    the number of pairs, lags up to half of it; chain: lags up to half the pairs). The
    correlation length is the lag at which ``C`` first falls below ``1/e``, interpolated
    linearly between the two integer lags around the crossing, in pair spacings (one
    flagellum spacing). ``None`` (NaN) when ``C`` stays above ``1/e`` up to the largest lag,
    when the delays do not vary along the array (``<delta^2> = 0``), or for a single pair.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from metachron.angles import winding_number, wrap_phase
from metachron.errors import ParameterError, RunFileError
from metachron.observables.delays import pair_indices
from metachron.observables.states import (
    AVERAGE_PASSES,
    TOL_PHASE,
    classify_state,
    period_average,
)
from metachron.types import FloatArray

TWO_PI = 2.0 * math.pi
#: Default burn-in: the fraction of the run's duration left out at its start.
BURN_FRACTION = 0.25
#: Order of the chain's instantaneous state labels in ``time_fraction``.
_CHAIN_ORDER = ("in-phase", "metachronal", "chevron", "unsynchronized")


def instantaneous_labels(tau: ArrayLike, omega: float, bc: str,
                         tol_phase: float = TOL_PHASE) -> list[str]:
    """The instantaneous state of each sample of ``tau_j(t)`` (module docstring).

    Parameters
    ----------
    tau
        Delays, shape ``(n_time, n_pairs)``, NaN-free.
    omega
        Beat angular frequency.
    bc
        ``"periodic"`` (label ``"n=<n>"``) or ``"open"`` (``"in-phase"``, ``"metachronal"``,
        ``"chevron@<k>"``, ``"unsynchronized"``).
    tol_phase
        Neutral band (rad) of an open chain's signs.

    Returns
    -------
    list of str
        One label per sample.
    """
    delays = np.atleast_2d(np.asarray(tau, dtype=float))
    if bc == "periodic":
        return [f"n={int(n)}" for n in winding_number(omega * delays)]
    if bc != "open":
        raise ParameterError("bc", bc, "'periodic' or 'open'")
    labels = []
    for row in delays:
        info = classify_state(row, omega, "open", tol_phase=tol_phase)
        labels.append(info.state if info.chevron_index is None
                      else f"chevron@{info.chevron_index}")
    return labels


def _label_key(label: str) -> tuple[int, int]:
    """Natural order of labels: by winding number, or by chain state then chevron position."""
    if label.startswith("n="):
        return (0, int(label[2:]))
    state, _, position = label.partition("@")
    return (_CHAIN_ORDER.index(state), int(position) if position else 0)


def time_fractions(labels: list[str]) -> dict[str, float]:
    """Share of the samples carrying each label, in the labels' natural order.

    Parameters
    ----------
    labels
        One label per sample (:func:`instantaneous_labels`), uniformly spaced in time.

    Returns
    -------
    dict
        ``label -> count / len(labels)``; the shares add up to 1.
    """
    if not labels:
        raise ParameterError("labels", "[]", "at least one sample")
    names, counts = np.unique(np.asarray(labels), return_counts=True)
    order = sorted(range(names.size), key=lambda i: _label_key(str(names[i])))
    return {str(names[i]): int(counts[i]) / len(labels) for i in order}


def dominant_state(fractions: dict[str, float]) -> tuple[str, str, float]:
    """``(state, label, share)`` of the label with the largest share (first one on a tie)."""
    label = max(fractions, key=lambda key: fractions[key])
    if label.startswith("n="):
        state = "in-phase" if label == "n=0" else "metachronal"
    else:
        state = label.partition("@")[0]
    return state, label, fractions[label]


def slip_counts(psi: ArrayLike) -> NDArray[np.int64]:
    """Number of phase slips of each pair (module docstring).

    Parameters
    ----------
    psi
        Phase differences ``psi_j(t)``, shape ``(n_time, n_pairs)``, wrapped or not: they are
        unwrapped along time first.

    Returns
    -------
    numpy.ndarray of int64
        Slips per pair, shape ``(n_pairs,)``.
    """
    path = np.unwrap(np.atleast_2d(np.asarray(psi, dtype=float)), axis=0)
    ref = path[0].copy()
    counts = np.zeros(path.shape[1], dtype=np.int64)
    for row in path[1:]:
        # one slip per sample at most: between two samples psi moves by less than pi
        up, down = row - ref >= TWO_PI, row - ref <= -TWO_PI
        ref += TWO_PI * (up.astype(float) - down.astype(float))
        counts += up | down
    return counts


def phase_slip_rate(times: ArrayLike, psi: ArrayLike) -> float:
    """Slips per pair per unit time: ``sum_j slips_j / (n_pairs (t_last - t_first))``."""
    t = np.asarray(times, dtype=float)
    if t.size < 2 or not t[-1] > t[0]:
        raise ParameterError("times", f"{t.size} samples", "at least two increasing times")
    counts = slip_counts(psi)
    return float(np.sum(counts)) / (counts.size * float(t[-1] - t[0]))


def order_parameter(theta: ArrayLike) -> float:
    """Time average of the Kuramoto ``|(1 / N_c) sum_j exp(i theta_j)|``.

    Parameters
    ----------
    theta
        Phases, shape ``(n_time, N_c)``.

    Returns
    -------
    float
        In ``[0, 1]``: 1 for an in-phase array, 0 for a splay state ``theta_j = theta + 2 pi
        n j / N_c`` (``n`` not a multiple of ``N_c``).
    """
    phases = np.atleast_2d(np.asarray(theta, dtype=float))
    return float(np.mean(np.abs(np.mean(np.exp(1j * phases), axis=1))))


def autocorrelation(tau: ArrayLike, bc: str) -> FloatArray:
    """``C(r)``, ``r = 0 .. r_max``, of ``tau_j - <tau>_j`` along the array (module docstring).

    Parameters
    ----------
    tau
        Delays, shape ``(n_time, n_pairs)``.
    bc
        ``"periodic"`` (lags taken modulo ``n_pairs``) or ``"open"``.

    Returns
    -------
    numpy.ndarray
        ``C(0) = 1``; all NaN if the delays do not vary along the array.
    """
    delays = np.atleast_2d(np.asarray(tau, dtype=float))
    if bc not in ("periodic", "open"):
        raise ParameterError("bc", bc, "'periodic' or 'open'")
    n_pairs = delays.shape[1]
    if n_pairs < 2:
        raise ParameterError("tau", f"{n_pairs} pair", "at least two pairs along the array")
    delta = delays - delays.mean(axis=1, keepdims=True)
    lags = np.arange(n_pairs // 2 + 1)
    if bc == "periodic":
        cov = np.array([np.mean(delta * np.roll(delta, -r, axis=1)) for r in lags])
    else:
        cov = np.array([np.mean(delta[:, : n_pairs - r] * delta[:, r:]) for r in lags])
    if not cov[0] > 0:
        return np.full(lags.size, np.nan)
    out: FloatArray = cov / cov[0]
    return out


def correlation_length(tau: ArrayLike, bc: str) -> float:
    """The lag (pair spacings) at which :func:`autocorrelation` first falls below ``1/e``.

    Linear interpolation between the two integer lags around the crossing; NaN if there is
    none up to the largest lag or the delays do not vary along the array.
    """
    corr = autocorrelation(tau, bc)
    below = np.flatnonzero(corr < math.exp(-1.0))
    if below.size == 0:
        return math.nan
    r = int(below[0])
    c0, c1 = corr[r - 1], corr[r]
    return float(r - 1 + (c0 - math.exp(-1.0)) / (c0 - c1))


@dataclasses.dataclass(frozen=True)
class NoisyObservables:
    """The time-averaged observables of a noisy run (module docstring).

    Attributes
    ----------
    time_fraction
        ``label -> share`` of the analysed delay samples.
    state, state_label, state_share
        The dominant instantaneous state, its label and share.
    twisted_share
        Ring: share of samples with winding number ``n != 0``; ``None`` on a chain.
    phase_slip_rate, slips
        Slips per pair per unit time of the phases theta_j, and their total number.
    order_parameter
        Time-averaged Kuramoto order parameter of the free-end phases (or of the phases given).
    mean_cos_psi
        Time average of ``mean_j cos(omega tau_j)``.
    correlation_length
        ``1/e`` lag of the autocorrelation of ``tau_j - <tau>_j`` (pair spacings; NaN: none).
    burn_in, t_start, t_end, samples
        The analysed stretch: ``t_start = t_burn`` (run start plus ``burn_in``) to ``t_end``,
        and the number of delay samples in it.
    """

    time_fraction: dict[str, float]
    state: str
    state_label: str
    state_share: float
    twisted_share: float | None
    phase_slip_rate: float
    slips: int
    order_parameter: float
    mean_cos_psi: float
    correlation_length: float
    burn_in: float
    t_start: float
    t_end: float
    samples: int

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (NaN -> ``None``); ``t_start``/``t_end`` become ``noisy_t_start``/``_end``
        so that they do not shadow the delays' span of :class:`~metachron.observables.Analysis`."""
        out = dataclasses.asdict(self)
        out["noisy_t_start"], out["noisy_t_end"] = out.pop("t_start"), out.pop("t_end")
        return {key: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for key, v in out.items()}


def beat_averaged_delays(times: ArrayLike, tau: ArrayLike, omega: float) -> FloatArray:
    """``tau_j(t)`` averaged over one beat period twice, through the phases unwrapped in time.

    ``psi_j = omega tau_j`` is unwrapped along time, smoothed by
    :func:`~metachron.observables.states.period_average` (:data:`AVERAGE_PASSES` centred
    moving averages of ``round(T / dt)`` samples, those of the convergence criterion), wrapped
    back into ``(-pi, pi]`` and divided by ``omega``; NaN where a window is incomplete.
    """
    t = np.asarray(times, dtype=float)
    delays = np.asarray(tau, dtype=float).reshape(t.size, -1)
    step = float(np.mean(np.diff(t))) if t.size > 1 else 1.0
    psi = omega * delays
    finite = np.isfinite(psi).all(axis=1)
    path = np.full_like(psi, np.nan)
    path[finite] = np.unwrap(psi[finite], axis=0)
    frames = max(1, round(2.0 * math.pi / omega / step))
    smooth: FloatArray = wrap_phase(period_average(path, frames, AVERAGE_PASSES)) / omega
    return smooth


def noisy_observables(times: ArrayLike, tau: ArrayLike, omega: float, bc: str, *,
                      theta_times: ArrayLike, theta: ArrayLike, t_burn: float,
                      burn_in: float, tol_phase: float = TOL_PHASE) -> NoisyObservables:
    """The observables of the module docstring from ``tau_j(t)`` and the phases ``theta_j(t)``.

    Parameters
    ----------
    times, tau
        Sample times ``(n_time,)`` (uniform) and delays ``(n_time, n_pairs)`` of Eq. 5; rows
        with NaN are left out.
    omega
        Beat angular frequency (``psi_j = omega tau_j``).
    bc
        ``"periodic"`` or ``"open"``.
    theta_times, theta
        Phases per flagellum, ``(n_theta, N_c)``, unwrapped in time, and their times: the
        order parameter and the phase slips.
    t_burn, burn_in
        Samples before ``t_burn`` are left out; ``burn_in`` is recorded as given.
    tol_phase
        Neutral band of an open chain's instantaneous state.

    Returns
    -------
    NoisyObservables

    Raises
    ------
    RunFileError
        If fewer than two delay samples, or phase samples, lie in the analysed stretch.
    """
    t = np.asarray(times, dtype=float)
    delays = np.asarray(tau, dtype=float).reshape(t.size, -1)
    # an open chain's instantaneous state is that of the beat-averaged delays
    states = beat_averaged_delays(t, delays, omega) if bc == "open" else delays
    keep = (t >= t_burn) & np.isfinite(delays).all(axis=1) & np.isfinite(states).all(axis=1)
    th_t = np.asarray(theta_times, dtype=float)
    phases = np.asarray(theta, dtype=float).reshape(th_t.size, -1)
    inside = th_t >= t_burn
    if np.count_nonzero(keep) < 2 or np.count_nonzero(inside) < 2:
        raise RunFileError(f"{np.count_nonzero(keep)} delay and {np.count_nonzero(inside)} "
                           f"phase samples after t_burn = {t_burn:g}; the noisy observables "
                           "need at least two of each (a shorter --burn-in or a longer run)")
    t, delays, states = t[keep], delays[keep], states[keep]
    fractions = time_fractions(instantaneous_labels(states, omega, bc, tol_phase))
    state, label, share = dominant_state(fractions)
    twisted = (None if bc != "periodic"
               else float(sum(v for k, v in fractions.items() if k != "n=0")))
    lower, upper = pair_indices(phases.shape[1], bc)
    links = phases[inside][:, upper] - phases[inside][:, lower]
    return NoisyObservables(
        time_fraction=fractions, state=state, state_label=label, state_share=share,
        twisted_share=twisted, phase_slip_rate=phase_slip_rate(th_t[inside], links),
        slips=int(np.sum(slip_counts(links))), order_parameter=order_parameter(phases[inside]),
        mean_cos_psi=float(np.mean(np.cos(omega * delays))),
        correlation_length=(correlation_length(delays, bc) if delays.shape[1] >= 2
                            else math.nan), burn_in=float(burn_in),
        t_start=float(t[0]), t_end=float(t[-1]), samples=int(t.size))


def analyze_noisy(ds: Any, times: ArrayLike, tau: ArrayLike, omega: float, *,
                  burn_in: float | None = None,
                  tol_phase: float = TOL_PHASE) -> NoisyObservables:
    """:func:`noisy_observables` of a 1D run file, with its free-end phases.

    Parameters
    ----------
    ds
        The run-file dataset (``h`` gives the free-end phases).
    times, tau
        Its delays ``tau_j(t)`` (e.g. ``Analysis.delays``).
    omega
        Beat angular frequency (e.g. ``Analysis.omega``).
    burn_in
        Time left out at the start of the run (time units from its first frame); default
        :data:`BURN_FRACTION` of its duration.
    tol_phase
        Neutral band of an open chain's instantaneous state.

    Returns
    -------
    NoisyObservables
    """
    from metachron.observables.carpet_run import free_end_phases

    record = np.asarray(ds["time"].values, dtype=float)
    duration = float(record[-1] - record[0])
    if burn_in is None:
        burn_in = BURN_FRACTION * duration
    elif not 0 <= burn_in < duration:
        raise ParameterError("burn_in", burn_in, f"in [0, {duration:g}) (the run's duration)")
    centres, theta = free_end_phases(ds["h"].values[:, :, -1], record, omega)
    return noisy_observables(times, tau, omega, str(ds.attrs["bc"]), theta_times=centres,
                             theta=theta, t_burn=float(record[0]) + burn_in, burn_in=burn_in,
                             tol_phase=tol_phase)
