"""Convergence criterion and state classification (in-phase, metachronal, chevron)."""

from __future__ import annotations

import numpy as np
import pytest

from metachron.errors import ParameterError
from metachron.observables import classify_state, convergence, period_average

OMEGA = 5.4


def test_in_phase_periodic() -> None:
    info = classify_state(np.full(10, 1e-4), OMEGA, "periodic")
    assert info.state == "in-phase"
    assert info.winding_number == 0
    assert info.predicted_tau_s == 0.0
    assert info.chevron_index is None


@pytest.mark.parametrize("n", [1, -1, 4])
def test_metachronal_periodic(n: int) -> None:
    n_fl = 30
    tau = np.full(n_fl, 2 * np.pi * n / (OMEGA * n_fl)) + 1e-4 * np.sin(np.arange(n_fl))
    info = classify_state(tau, OMEGA, "periodic")
    assert info.state == "metachronal"
    assert info.winding_number == n
    assert info.predicted_tau_s == pytest.approx(2 * np.pi * n / (OMEGA * n_fl), rel=1e-12)


def test_nonuniform_twist_is_unsynchronized() -> None:
    # winding 1, but the lag is concentrated on half the ring (levels 2 and 0)
    n_fl = 20
    step = 2 * np.pi / (OMEGA * n_fl)
    tau = np.concatenate([np.full(10, 2 * step), np.zeros(10)])
    info = classify_state(tau, OMEGA, "periodic")
    assert info.winding_number == 1
    assert info.state == "unsynchronized"


def test_not_converged_is_unsynchronized() -> None:
    info = classify_state(np.zeros(10), OMEGA, "periodic", converged=False)
    assert info.state == "unsynchronized"


def test_open_chevron_index_and_domains() -> None:
    # +0.04 for pairs j < 26, -0.04 for j >= 26 (1-based); N_c = 50 -> 49 pairs
    tau = np.where(np.arange(1, 50) < 26, 0.04, -0.04)
    info = classify_state(tau, OMEGA, "open")
    assert info.state == "chevron"
    assert info.chevron_index == 26
    assert (info.n_positive, info.n_negative, info.n_neutral) == (25, 24, 0)
    assert info.winding_number is None
    assert info.predicted_tau_s is None


def test_balanced_open_chevron_is_not_in_phase() -> None:
    # N_c = 10, tau_s = mean tau_j = 0 exactly, with a small (neutral) pair at the interface
    tau = np.array([0.03, 0.03, 0.03, 0.03, 1e-3, -0.03, -0.03, -0.03, -0.03])
    assert np.mean(tau) == pytest.approx(1e-3 / 9)
    info = classify_state(tau, OMEGA, "open")
    assert info.state == "chevron"
    assert info.chevron_index == 6
    assert (info.n_positive, info.n_negative, info.n_neutral) == (4, 4, 1)


def test_open_negative_first_and_single_domain() -> None:
    assert classify_state(np.array([-0.02, -0.02, 0.02]), OMEGA, "open").chevron_index == 3
    assert classify_state(np.full(5, 0.02), OMEGA, "open").state == "metachronal"
    assert classify_state(np.full(5, 1e-4), OMEGA, "open").state == "in-phase"
    three_domains = np.array([0.02, -0.02, 0.02, 0.02])
    assert classify_state(three_domains, OMEGA, "open").state == "unsynchronized"


def test_exponential_relaxation_converges_at_analytic_time() -> None:
    # tau_j(t) = tau_s + a_j exp(-t/lam); suffix band width a exp(-t/lam) - a exp(-t_end/lam)
    dt, t_end, lam, tol = 0.01, 60.0, 4.0, 1e-3
    t = np.arange(0.0, t_end + dt / 2, dt)
    amps = np.array([0.02, -0.05, 0.01])
    tau = 0.03 + amps[None, :] * np.exp(-t[:, None] / lam)
    a = np.abs(amps).max()
    t_star = -lam * np.log(tol / a + np.exp(-t_end / lam))
    result = convergence(t, tau, window=10.0, tol=tol)
    assert result.converged
    assert result.t_converged == pytest.approx(t_star, abs=dt)
    assert result.spread < tol


def test_relaxation_with_period_average() -> None:
    # a centred average over P samples of exp(-t/lam) is exp(-t/lam) sinh(x)/x, x = P dt/(2 lam)
    dt, t_end, lam, tol, frames = 0.01, 60.0, 4.0, 1e-3, 117
    t = np.arange(0.0, t_end + dt / 2, dt)
    wobble = 0.004 * np.sin(2 * np.pi * np.arange(t.size) / frames)  # exactly one period
    tau = (0.05 * np.exp(-t / lam) + wobble)[:, None]
    half = (frames - 1) / 2 * dt
    # discrete centred mean of exp over 2*half: exp(-t/lam) * mean(exp(-k dt/lam)), k=-m..m
    k = np.arange(-(frames // 2), frames // 2 + 1)
    gain = np.mean(np.exp(-k * dt / lam))
    t_last = t_end - half
    t_star = -lam * np.log((tol / 0.05 + np.exp(-t_last / lam) * gain) / gain)
    result = convergence(t, tau, window=10.0, tol=tol, average_frames=frames)
    assert result.converged
    assert result.t_converged == pytest.approx(t_star, abs=dt)
    # without the average the within-period wobble (band 0.008) never fits into tol
    assert not convergence(t, tau, window=10.0, tol=tol).converged


def test_not_converged_when_drifting_or_too_short() -> None:
    t = np.arange(0.0, 30.0, 0.01)
    drifting = (1e-4 * t)[:, None]  # drift 1e-3 per 10 time units
    result = convergence(t, drifting, window=12.0, tol=1e-3)
    assert not result.converged
    assert result.t_converged is None
    assert result.spread == pytest.approx(1.2e-3, rel=1e-2)
    short = convergence(t, np.zeros((t.size, 2)), window=40.0, tol=1e-3)
    assert not short.converged
    assert np.isnan(short.spread)
    with pytest.raises(ParameterError, match="window"):
        convergence(t, drifting, window=0.0, tol=1e-3)


def test_period_average() -> None:
    x = np.sin(2 * np.pi * np.arange(100) / 10)[:, None] + 2.0
    avg = period_average(x, 10)
    assert np.all(np.isnan(avg[:5]))
    assert np.all(np.isnan(avg[-4:]))
    np.testing.assert_allclose(avg[5:-4], 2.0, atol=1e-12)


def test_period_average_two_passes_with_fractional_period() -> None:
    # period 24.27 samples, averaged over 24: one pass leaves sin(pi f 24)/(24 sin(pi f)) of
    # the oscillation (f = 1/24.27), two passes its square
    f = 1 / 24.27
    gain = np.sin(np.pi * f * 24) / (24 * np.sin(np.pi * f))
    x = np.sin(2 * np.pi * f * np.arange(600))[:, None]
    x[:3] = np.nan  # missing samples only blank the windows that contain them
    once, twice = period_average(x, 24), period_average(x, 24, passes=2)
    assert np.nanmax(np.abs(once)) == pytest.approx(abs(gain), rel=1e-3)
    assert np.nanmax(np.abs(twice)) == pytest.approx(gain**2, rel=1e-2)
    assert np.isnan(twice[:3 + 24]).all()
    assert np.isfinite(twice[3 + 24 + 12 : -30]).all()


def test_slowly_relaxing_ring_is_in_phase() -> None:
    # a large ring whose n = 0 state still carries |omega tau_j| ~ 0.027 (above tol_phase)
    # when its delays have become stationary: still the n = 0 twisted state, i.e. in phase,
    # as long as every |omega tau_j| < pi/N_c (here pi/100 = 0.0314)
    n_fl = 100
    phase = 0.027 * np.sin(2 * np.pi * np.arange(n_fl) / n_fl)
    info = classify_state(phase / OMEGA, OMEGA, "periodic")
    assert info.state == "in-phase"
    assert info.winding_number == 0
    # past the half-step it is no longer the n = 0 state
    phase[3] = 0.035
    assert classify_state(phase / OMEGA, OMEGA, "periodic").state == "unsynchronized"
