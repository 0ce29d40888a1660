"""Beat frequency omega from the Fourier transform, with sub-bin refinement."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from _synthetic_runs import make_run
from metachron.ensemble.online import refined_omega
from metachron.errors import MetachronError, ParameterError
from metachron.observables import beat_frequency, coarse_frequency, frequency
from metachron.params import ModelParams
from metachron.simulate import simulate


@pytest.mark.parametrize("omega", [1.1, 4.8, 5.4])
@pytest.mark.parametrize("dt", [0.01, 0.05])
@pytest.mark.parametrize("periods", [3.0, 4.3])
def test_pure_sinusoid(omega: float, dt: float, periods: float) -> None:
    # a few periods only: the FFT bin is omega / periods wide; demanded 1e-6 relative
    t = np.arange(0.0, periods * 2 * np.pi / omega, dt)
    x = 0.7 * np.sin(omega * t + 0.9) + 0.2
    assert beat_frequency(x, dt) == pytest.approx(omega, rel=1e-6)


def test_periodic_signal_with_harmonics_several_signals() -> None:
    omega, dt = 5.4, 0.03
    t = np.arange(0.0, 5 * 2 * np.pi / omega, dt)
    x = np.stack(
        [np.sin(omega * t) + 0.4 * np.cos(2 * omega * t + 1.0),
         np.cos(omega * t + 2.0) - 0.2 * np.sin(3 * omega * t)],
        axis=1,
    )
    assert beat_frequency(x, dt) == pytest.approx(omega, rel=1e-6)


def test_waveforms_of_a_metachronal_run() -> None:
    # h_j(xi, t) = f(xi, t + j tau0): every flagellum beats at omega = 5.4 (three harmonics)
    ds = make_run(0.05 * np.arange(10), t_end=6.0, record_every=0.04)
    assert beat_frequency(ds["h"].values, 0.04) == pytest.approx(5.4, rel=1e-6)


def test_coarse_frequency_within_a_padded_bin() -> None:
    dt, n = 0.05, 400
    t = dt * np.arange(n)
    bin_width = 2 * np.pi / (8 * n * dt)
    assert abs(coarse_frequency(np.sin(1.234 * t), dt) - 1.234) <= bin_width


def test_constant_signal_has_no_peak() -> None:
    with pytest.raises(MetachronError, match="no spectral peak"):
        beat_frequency(np.ones(200), 0.05)


def _drifting_signals(seed: int) -> tuple[np.ndarray, float]:
    """32 signals of three harmonics of omega, growing in time and with noise: not periodic."""
    rng = np.random.default_rng(seed)
    omega, dt = 5.4 + 0.1 * rng.standard_normal(), 0.02
    t = dt * np.arange(300)[:, None]
    phase, amp = rng.uniform(0, 6.3, 32), rng.uniform(0.2, 1.0, (3, 32))
    x = sum(amp[k] * 0.5**k * np.cos((k + 1) * (omega * t + phase)) for k in range(3))
    return x * (1 + 0.01 * t) + 1e-3 * rng.standard_normal(x.shape), omega


@pytest.mark.parametrize("seed", range(6))
def test_warm_start_finds_the_least_squares_optimum(seed: int) -> None:
    """From a start 1e-4 away, the secant steps reach the objective's stationary point.

    The reference is a root of the exact slope bracketed to 1e-15 (``brentq``); the bounded
    Brent search stops once its bracket is below sqrt(eps) relative, so it is within 1e-8 of
    that root, and its objective is not below the warm result's (to round-off).
    """
    x, omega = _drifting_signals(seed)
    brent = beat_frequency(x, 0.02)
    warm = beat_frequency(x, 0.02, start=brent * (1 + 1e-4))
    xc = x - x.mean(axis=0)
    t = 0.02 * (np.arange(300) - 149.5)
    root = brentq(frequency._slope, brent * (1 - 1e-6), brent * (1 + 1e-6), args=(t, xc, 3),
                  xtol=1e-15, rtol=1e-15)
    assert warm == pytest.approx(root, rel=1e-12, abs=0)
    assert warm == pytest.approx(brent, rel=1e-8, abs=0)
    assert warm == pytest.approx(omega, rel=1e-2)
    unexplained = frequency._unexplained
    # the objective is flat there: equal to its round-off (1e-14 of the signals' energy)
    assert unexplained(warm, t, xc, 3) <= unexplained(brent, t, xc, 3) + 1e-14 * np.sum(xc**2)


def test_warm_start_on_a_periodic_signal_is_exact() -> None:
    omega, dt = 5.4, 0.03
    t = np.arange(0.0, 5 * 2 * np.pi / omega, dt)
    x = np.stack([np.sin(omega * t) + 0.4 * np.cos(2 * omega * t + 1.0),
                  np.cos(omega * t + 2.0) - 0.2 * np.sin(3 * omega * t)], axis=1)
    assert beat_frequency(x, dt, start=5.41) == pytest.approx(omega, rel=1e-13)


def test_warm_start_outside_the_peak_bin_is_the_brent_search() -> None:
    x, _ = _drifting_signals(0)
    brent = beat_frequency(x, 0.02)
    assert beat_frequency(x, 0.02, start=2.0 * brent) == brent
    assert beat_frequency(x, 0.02, start=None) == brent


@pytest.mark.parametrize("start", [0.0, -5.4, float("nan"), float("inf")])
def test_warm_start_must_be_a_positive_finite_frequency(start: float) -> None:
    x, _ = _drifting_signals(0)
    with pytest.raises(ParameterError, match="start"):
        beat_frequency(x, 0.02, start=start)


# --- the beat under red noise (Eq. 1 with noise = D): the coarse peak is the beat's --------


def _highest_peak(x: np.ndarray, dt: float) -> float:
    """The coarse rule before the prewhitening: the highest bin of the summed spectrum."""
    x = x.reshape(x.shape[0], -1)
    x = x - x.mean(axis=0)
    n = x.shape[0]
    power = np.sum(np.abs(np.fft.rfft(x * np.hanning(n)[:, None], n=8 * n, axis=0)) ** 2, axis=1)
    power[:16] = 0.0
    return 2 * np.pi * int(np.argmax(power)) / (8 * n * dt)


def _red_noise(rng: np.random.Generator, shape: tuple[int, int], xi: np.ndarray, dt: float,
               sigma: float) -> np.ndarray:
    """An overdamped response to white noise: an OU process of rate 1 and standard deviation
    ``sigma`` in each of two smooth shapes along every flagellum (power ~ 1 / (1 + omega^2))."""
    n_time, n_flagella = shape
    decay = np.exp(-dt)
    z = np.empty((n_time, n_flagella, 2))
    z[0] = sigma * rng.standard_normal((n_flagella, 2))
    kicks = sigma * np.sqrt(1 - decay**2) * rng.standard_normal((n_time, n_flagella, 2))
    for i in range(1, n_time):
        z[i] = decay * z[i - 1] + kicks[i]
    return z @ np.stack([(xi / 12.0) ** 2, (xi / 12.0) ** 3])


def _noisy_beat(seed: int, t_end: float, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Waveforms of 8 flagella beating at omega = 5.4 (three harmonics), plus red noise."""
    rng = np.random.default_rng(seed)
    ds = make_run(rng.uniform(0.0, 1.2, 8), t_end=t_end, record_every=0.02, bc="periodic")
    h = ds["h"].values
    return h + _red_noise(rng, h.shape[:2], ds["xi"].values, 0.02, sigma), h


@pytest.mark.parametrize("seed", range(6))
def test_beat_under_red_noise_of_more_power(seed: int) -> None:
    """The red band holds the spectrum's highest bin (below 2); omega is the beat's, 1e-3.

    The noise's variance is 12.9-14.5 times the beat's; over 50 time units the least-squares fit
    at the beat's bin is within 5e-4 of the truth (measured over these seeds), the highest
    bin was the noise's (omega 0.25-1.24).
    """
    noisy, clean = _noisy_beat(seed, 50.0, 3.0)
    assert np.var(noisy - clean) > 10 * np.var(clean)
    assert _highest_peak(frequency._signals(noisy), 0.02) < 2.0  # the bug: the red band
    omega = beat_frequency(noisy, 0.02)
    assert omega == pytest.approx(5.4, rel=1e-3)
    assert beat_frequency(noisy, 0.02, start=5.4 * (1 + 1e-4)) == pytest.approx(5.4, rel=1e-3)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 5])
def test_online_buffer_under_red_noise_finds_the_beat(seed: int) -> None:
    """A 6-time-unit buffer (the online analysis'): the red band's slope at the dropped edge
    (two cycles per record, 2.09) was the highest bin; now omega is the beat's to 2e-2 (a
    bin is 1.05 wide there; measured: within 1.2e-2), cold and warm-started."""
    noisy, _ = _noisy_beat(seed, 6.0, 2.0)
    assert _highest_peak(frequency._signals(noisy), 0.02) == pytest.approx(2 * np.pi * 2 / 6.0,
                                                                          rel=1e-2)
    assert refined_omega(noisy, 0.02, []) == pytest.approx(5.4, rel=2e-2)
    assert refined_omega(noisy, 0.02, [5.3, 5.4]) == pytest.approx(5.4, rel=2e-2)


def _zero_crossing_omega(h: np.ndarray, dt: float) -> float:
    """Mean over the flagella of ``2 pi / (mean period of the upward zero crossings)`` of the
    free end's ``h_j(L, t)``, smoothed over 0.3 and less its moving average over 1.2 time
    units (a quarter and one noiseless period): an estimate independent of the spectrum."""

    def average(x: np.ndarray, width: int) -> np.ndarray:
        kernel = np.ones(width) / width
        return np.stack([np.convolve(c, kernel, mode="same") for c in x.T], axis=1)

    x = average(h[:, :, -1], 15) - average(h[:, :, -1], 60)
    x = x[60:-60]
    omegas = []
    for s in x.T:
        up = np.flatnonzero((s[:-1] < 0) & (s[1:] >= 0))
        times = dt * (up - s[up] / (s[up + 1] - s[up]))
        omegas.append(2 * np.pi * (up.size - 1) / (times[-1] - times[0]))
    return float(np.mean(omegas))


@pytest.fixture(scope="module")
def noisy_ring() -> np.ndarray:
    """A ring of 30 with noise D = 0.05 (seed 1), SBDF2, dt = 4e-3, to t = 100 every 0.02."""
    params = ModelParams(n_flagella=30, bc="periodic", noise=0.05, seed=1)
    return simulate(params, 100.0, scheme="sbdf2", dt=4e-3, record_every=0.02).h


def test_noisy_ring_beats_near_its_zero_crossing_frequency(noisy_ring: np.ndarray) -> None:
    """The last quarter, as ``analyze`` measures it: the highest bin was the red band's (below
    1.5, so the run's omega was ~1); omega now agrees with the zero crossings to 25%.

    At D = 0.05 the flagella's frequencies wander over a band (3.5-5.7 in the spectrum), so
    the spectral and the zero-crossing omega differ: measured 4.36 against 5.17 (16%).
    """
    tail = noisy_ring[3750:]
    reference = _zero_crossing_omega(tail, 0.02)
    assert 4.5 < reference < 5.8
    assert _highest_peak(frequency._signals(tail), 0.02) < 1.5
    assert beat_frequency(tail, 0.02) == pytest.approx(reference, rel=0.25)


# --- noiseless runs: today's bin and omega, bit for bit --------------------------------------


def _old_beat_frequency(h: np.ndarray, dt: float, monkeypatch: pytest.MonkeyPatch) -> float:
    """``beat_frequency`` refined from the plain highest bin (the rule before the fix)."""
    with monkeypatch.context() as patch:
        patch.setattr(frequency, "coarse_frequency", _highest_peak)
        return beat_frequency(h, dt)


@pytest.fixture(scope="module")
def noiseless_runs() -> dict[str, np.ndarray]:
    """Noiseless runs of Eq. 1 from the paper's initial condition, to t = 30 every 0.02."""
    cases = {"ring of 10": (10, "periodic", 3), "ring of 30": (30, "periodic", 0),
             "chain of 10": (10, "open", 5), "pair": (2, "open", 7)}
    return {name: simulate(ModelParams(n_flagella=n, bc=bc, seed=seed), 30.0, scheme="sbdf2",
                           dt=4e-3, record_every=0.02).h
            for name, (n, bc, seed) in cases.items()}


#: Windows (time units): the growth from the initial condition (amplitude x 1000 by t = 5),
#: online buffers of 6, ``analyze``'s last quarter and a last half.
_WINDOWS = [(0, 3), (0, 5), (1, 4), (0, 6), (2, 8), (10, 16), (24, 30), (22.5, 30), (15, 30)]


@pytest.mark.parametrize("name", ["ring of 10", "ring of 30", "chain of 10", "pair"])
def test_noiseless_runs_keep_the_highest_bin_and_omega(
        name: str, noiseless_runs: dict[str, np.ndarray], monkeypatch: pytest.MonkeyPatch) -> None:
    h = noiseless_runs[name]
    for start, end in _WINDOWS:
        window = h[round(start / 0.02) : round(end / 0.02) + 1]
        x = frequency._signals(window)
        assert coarse_frequency(x, 0.02) == _highest_peak(x, 0.02), (name, start, end)
        assert beat_frequency(window, 0.02) == _old_beat_frequency(window, 0.02, monkeypatch)


def test_a_harmonic_that_dominates_the_prewhitened_spectrum_keeps_the_fundamental() -> None:
    """A second harmonic of 0.9 the fundamental's amplitude: its prewhitened power is 3.2
    times the fundamental's, but the fundamental is a line, so it stays the peak."""
    omega, dt = 2.1, 0.02
    t = np.arange(0.0, 40.0, dt)
    x = np.stack([np.sin(omega * t + p) + 0.9 * np.sin(2 * omega * t + 2 * p + 0.5)
                  for p in (0.0, 1.0, 2.5)], axis=1)
    n = t.size
    power = np.sum(np.abs(np.fft.rfft(x * np.hanning(n)[:, None], n=8 * n, axis=0)) ** 2, axis=1)
    whitened = power * np.arange(power.size) ** 2.0
    assert 2 * np.pi * np.argmax(whitened) / (8 * n * dt) == pytest.approx(2 * omega, rel=1e-2)
    assert coarse_frequency(x, dt) == _highest_peak(x, dt)
    assert beat_frequency(x, dt) == pytest.approx(omega, rel=1e-6)


def test_synthetic_metachronal_windows_keep_the_highest_bin() -> None:
    ds = make_run(0.05 * np.arange(10), t_end=30.0, record_every=0.02)
    h = ds["h"].values
    for start, end in _WINDOWS:
        x = frequency._signals(h[round(start / 0.02) : round(end / 0.02) + 1])
        assert coarse_frequency(x, 0.02) == _highest_peak(x, 0.02)
