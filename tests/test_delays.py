"""Time delays tau_j(t) of Eq. (5) on synthetic waves with exactly known delays."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from _synthetic_runs import DX, LENGTH, OMEGA, beat, make_run, offsets_from_delays
from metachron.errors import ParameterError
from metachron.observables import (
    delays_dataarray,
    pair_indices,
    predicted_delay,
    time_delays,
    winding_number,
)
from metachron.operators import FlagellumGrid

PERIOD = 2 * np.pi / OMEGA
GRID = FlagellumGrid(LENGTH, DX)
#: Accuracy demanded of tau_j, in units of the record interval (measured: < 3e-3).
TOL_FRAMES = 0.03
RECORD_INTERVALS = (0.01, 0.02, 0.05)


def _delays(ds, bc: str, period: float = PERIOD) -> np.ndarray:
    _, tau = time_delays(
        ds["h"].values, GRID.quadrature_weights(), ds.attrs["record_every"], period, bc
    )
    return tau


@pytest.mark.parametrize("dt", RECORD_INTERVALS)
@pytest.mark.parametrize("tau0", [0.0123, -0.031, 0.0037, -0.25])
def test_travelling_wave_open(dt: float, tau0: float) -> None:
    # h_j(xi, t) = f(xi, t + j tau0)  =>  h_{j+1}(t) = h_j(t + tau0)  =>  tau_j = tau0
    n = 6
    ds = make_run(tau0 * np.arange(n), t_end=6.0, record_every=dt)
    tau = _delays(ds, "open")
    assert tau.shape[1] == n - 1
    assert np.max(np.abs(tau - tau0)) < TOL_FRAMES * dt


@pytest.mark.parametrize("dt", RECORD_INTERVALS)
@pytest.mark.parametrize("n_wind", [1, -2, 3])
def test_periodic_ring_closes(dt: float, n_wind: int) -> None:
    # tau0 = 2 pi n / (omega N): the wrap pair (N, 1) has the same delay, Eq. (7)
    n = 10
    tau0 = 2 * np.pi * n_wind / (OMEGA * n)
    ds = make_run(tau0 * np.arange(n), t_end=5.0, record_every=dt, bc="periodic")
    tau = _delays(ds, "periodic")
    assert tau.shape[1] == n
    assert np.max(np.abs(tau - tau0)) < TOL_FRAMES * dt
    assert winding_number(tau[-1], OMEGA) == n_wind
    assert predicted_delay(n_wind, OMEGA, n) == pytest.approx(tau0, rel=1e-12)


@pytest.mark.parametrize("dt", RECORD_INTERVALS)
def test_chevron_delays(dt: float) -> None:
    # +tau0 for pairs j < J = 4, -0.8 tau0 for j >= 4 (1-based pair index)
    pair_tau = np.array([0.04, 0.04, 0.04, -0.032, -0.032, -0.032, -0.032])
    ds = make_run(offsets_from_delays(pair_tau), t_end=5.0, record_every=dt)
    tau = _delays(ds, "open")
    assert np.max(np.abs(tau - pair_tau)) < TOL_FRAMES * dt


def test_delay_near_half_period_wraps() -> None:
    dt = 0.02
    inside, outside = 0.45 * PERIOD, 0.55 * PERIOD
    tau_in = _delays(make_run(np.array([0.0, inside]), t_end=5.0, record_every=dt), "open")
    tau_out = _delays(make_run(np.array([0.0, outside]), t_end=5.0, record_every=dt), "open")
    assert np.max(np.abs(tau_in - inside)) < TOL_FRAMES * dt
    assert np.max(np.abs(tau_out - (outside - PERIOD))) < TOL_FRAMES * dt


def test_unequal_waveforms_match_brute_force_minimum() -> None:
    # h_2 is not a shifted copy of h_1: compare with a direct minimisation of Eq. (5)
    dt, tau0 = 0.05, 0.07
    xi, w = GRID.xi, GRID.quadrature_weights()
    time = dt * np.arange(200)

    def h1(t: np.ndarray) -> np.ndarray:
        return beat(xi, t)

    def h2(t: np.ndarray) -> np.ndarray:
        return 0.8 * beat(xi, t + tau0) + 0.05 * np.sin(xi)[None, :] * np.cos(OMEGA * t)[:, None]

    h = np.stack([h1(time), h2(time)], axis=1)
    frames, tau = time_delays(h, w, dt, PERIOD, "open")
    for k in (0, 17, 43):
        t = time[frames[k]]

        def objective(s: float, t: float = t) -> float:
            diff = h2(np.array([t]))[0] - h1(np.array([t + s]))[0]
            return float(diff**2 @ w)

        exact = minimize_scalar(objective, bounds=(-0.3, 0.3), method="bounded",
                                options={"xatol": 1e-10}).x
        assert abs(tau[k, 0] - exact) < TOL_FRAMES * dt


def test_output_times_cover_full_windows_only() -> None:
    dt = 0.05
    ds = make_run(np.zeros(3), t_end=6.0, record_every=dt)
    da = delays_dataarray(ds, PERIOD)
    margin = np.floor(0.5 * PERIOD / dt) + 3  # half-window plus the refinement stencil
    assert da.dims == ("time", "pair")
    assert da["time"].values[0] == pytest.approx(margin * dt)
    assert da["time"].values[-1] == pytest.approx(6.0 - margin * dt)
    assert list(da["pair"].values) == [1, 2]
    assert list(da["upper"].values) == [2, 3]


@pytest.mark.parametrize("dt", [0.02, 0.005])  # 0.005: shifts every 5th frame, 5 sub-records
def test_stride_gives_the_same_values(dt: float) -> None:
    ds = make_run(0.01 * np.arange(4), t_end=4.0, record_every=dt)
    full = delays_dataarray(ds, PERIOD)
    every_third = delays_dataarray(ds, PERIOD, stride=3)
    np.testing.assert_allclose(every_third.values, full.values[::3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(full.values, 0.01, rtol=0, atol=TOL_FRAMES * dt)


def test_vanishing_waveform_gives_nan() -> None:
    h = np.zeros((100, 2, GRID.n))
    _, tau = time_delays(h, GRID.quadrature_weights(), 0.05, PERIOD, "open")
    assert np.all(np.isnan(tau))


def test_pair_indices() -> None:
    lo, up = pair_indices(4, "periodic")
    assert list(lo) == [0, 1, 2, 3]
    assert list(up) == [1, 2, 3, 0]
    lo, up = pair_indices(4, "open")
    assert list(up) == [1, 2, 3]
    with pytest.raises(ParameterError, match="bc"):
        pair_indices(4, "ring")


def test_winding_number_wraps_each_pair() -> None:
    # omega tau = 2 pi (0.9): wrapped to -0.2 pi per pair, 10 pairs -> n = -1
    tau = np.full(10, 2 * np.pi * 0.9 / OMEGA)
    assert winding_number(tau, OMEGA) == -1
    assert winding_number(np.zeros(10), OMEGA) == 0
