"""Beat frequency omega from the Fourier transform, with sub-bin refinement."""

from __future__ import annotations

import numpy as np
import pytest

from _synthetic_runs import make_run
from metachron.errors import MetachronError
from metachron.observables import beat_frequency, coarse_frequency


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
