"""Diagnostics of non-uniform ring states (metachron.finite.drifting): spectral lines and
their two-frequency combinations, mean frequencies, Poincare sections, Lyapunov exponents."""

from __future__ import annotations

import math

import numpy as np
import pytest

from metachron.errors import ParameterError
from metachron.finite.bloch import leading_exponents
from metachron.finite.drifting import (
    combination,
    hilbert_phases,
    lyapunov,
    mean_frequencies,
    section,
    spectral_lines,
)
from metachron.finite.twisted import twisted_state
from metachron.params import ModelParams

F1, F2 = 3.2792, 1.8544


def _torus_signal() -> tuple[np.ndarray, np.ndarray]:
    t = 0.01 * np.arange(1, 100001)
    x = (np.cos(F1 * t) + 0.3 * np.cos((F1 + F2) * t + 0.4) + 0.2 * np.cos((F1 - F2) * t)
         + 0.02 * np.cos((F1 + 2 * F2) * t))
    return t, x


def test_lines_of_a_two_frequency_signal_are_its_combinations() -> None:
    """Four lines at f1, f1 + f2, f1 - f2, f1 + 2 f2: found to 2e-4 (bin width 6.3e-3), with
    their relative powers to 15 % (the Hann window's scalloping), each assigned its (m1, m2)."""
    _, x = _torus_signal()
    lines = spectral_lines(x, 0.01, count=4)
    expected = [(F1, 1.0, (1, 0)), (F1 + F2, 0.09, (1, 1)), (F1 - F2, 0.04, (1, -1)),
                (F1 + 2 * F2, 4e-4, (1, 2))]
    assert len(lines) == 4
    for line, (omega, power, m) in zip(lines, expected, strict=True):
        assert abs(line.omega - omega) < 2e-4
        assert line.power == pytest.approx(power, rel=0.15)  # scalloping of the bins
        m1, m2, res = combination(line.omega, F1, F2)
        assert (m1, m2) == m
        assert res < 2e-4


def test_combination_prefers_the_lowest_order() -> None:
    assert combination(0.0, 1.0, 2.0) == (0, 0, 0.0)
    assert combination(2.0, 1.0, 2.0)[:2] == (0, 1)  # not (2, 0)... equal residual, lower order
    assert combination(5.5, 1.0, 0.5, max_order=2) == (2, 2, 2.5)


def test_mean_frequencies_and_section_of_sinusoids() -> None:
    """Columns sin(w_j t): mean frequencies to 1e-6, Hilbert phases advancing at w_j (on
    average to 3e-4, locally to 3 % away from the record's ends); the section of column 0
    crosses upward at t = 2 pi k / w_0 (to the interpolation error dt^2), where column 1 is
    sin(w_1 t_k)."""
    t = 1e-3 * np.arange(200001)
    w = np.array([1.3, 2.1])
    ends = np.sin(np.outer(t, w))
    np.testing.assert_allclose(mean_frequencies(t, ends), w, rtol=1e-6)
    phase = hilbert_phases(ends)
    inner = slice(20000, -20000)  # away from the ends of the record (the transform's edges)
    rate = np.diff(phase[inner], axis=0) / 1e-3
    np.testing.assert_allclose(rate.mean(axis=0), w, rtol=3e-4)
    np.testing.assert_allclose(rate, np.broadcast_to(w, rate.shape), rtol=0.03)
    tc, pts = section(t, ends, level=0.0)
    k = np.round(tc * w[0] / (2 * math.pi))
    np.testing.assert_allclose(tc, 2 * math.pi * k / w[0], atol=1e-6)
    np.testing.assert_allclose(pts[:, 1], np.sin(w[1] * tc), atol=1e-6)


def test_lyapunov_exponent_of_an_unstable_twisted_state_is_its_bloch_rate() -> None:
    """N_c = 10, n = 1 at eps = 0.4 (dx = 0.3): started on the exact orbit, the largest
    Lyapunov exponent over t = 10..40 is the Bloch growth rate of its critical block k = 2,
    0.0947, within 0.01 (the complex pair makes the local rate oscillate; measured 0.0937)."""
    st = twisted_state(10, 1, eps=0.4, dx=0.3)
    rate = float(leading_exponents(st, 2)[0].real)
    assert rate == pytest.approx(0.0947, abs=1e-4)
    est = lyapunov(st.params, st.array_state(0.0), st.period / 400, 40.0, discard=10.0,
                   blocks=3)
    assert abs(est.exponent - rate) < 0.01
    assert est.rates.shape == (30, 1)
    assert 0 < est.error < 0.05


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"dt": 0.0}, "dt"), ({"interval": -1.0}, "interval"), ({"discard": 50.0}, "discard"),
     ({"d0": 0.1}, "d0"), ({"blocks": 1}, "blocks"), ({"count": 0}, "count"),
     ({"t_end": 5.0}, "t_end")],
)
def test_lyapunov_refusals(kwargs: dict[str, float], name: str) -> None:
    params = ModelParams(n_flagella=6, bc="periodic", eps=0.1, dx=0.3)
    args: dict[str, float] = {"dt": 0.01, "t_end": 40.0, **kwargs}
    with pytest.raises(ParameterError) as info:
        lyapunov(params, np.ones((6, 40)), **args)  # type: ignore[arg-type]
    assert info.value.name == name
