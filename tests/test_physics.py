"""Physics of Eq. (1) the simulator must reproduce (Sec. III A, Eq. 8).

* The isolated flagellum (N_c = 1, open) beats with a steady period; the paper quotes
  omega = 1.1. This discretisation (L = 12, dx = 0.15) gives omega = 1.1179.
* A ring of N_c = 10 from random phases ends in phase, beating at
  omega_sync = omega_iso / (1 - 2 eps) = 5 omega_iso (Eq. 8).
* N_c = 1 on a ring is the in-phase state itself: (1 - 2 eps) dh/dt = N(h) holds exactly.
* An open pair ends in phase (the only stable state of a pair, Sec. IV B), at
  omega_iso / (1 - eps).

Frequencies come from upward zero crossings of h at mid-flagellum (xi = L/2), located by linear
interpolation between time steps.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from metachron.observers import Observer, RunContext
from metachron.params import ModelParams
from metachron.simulate import simulate

DT = 2e-3
EPS = 0.4
MID = 39  # xi = 40 dx = 6 = L/2


class MidTrace(Observer):
    """h_j(L/2, t) of every flagellum, every time step."""

    def __init__(self, dt: float) -> None:
        self.interval = dt
        self.t: list[float] = []
        self.h: list[np.ndarray] = []

    def observe(self, run: RunContext) -> None:
        self.t.append(run.t)
        self.h.append(run.stepper.h[:, MID].copy())


@dataclasses.dataclass
class Beat:
    """A run in two legs: to ``t_settle`` (frames every 0.1), then a traced window."""

    frames: np.ndarray
    final: np.ndarray
    t: np.ndarray  # window times (from t_settle)
    mid: np.ndarray  # (T, N_c)

    def periods(self, j: int = 0) -> np.ndarray:
        y = self.mid[:, j]
        up = np.nonzero((y[:-1] < 0) & (y[1:] >= 0))[0]
        crossings = self.t[up] - y[up] * (self.t[up + 1] - self.t[up]) / (y[up + 1] - y[up])
        return np.diff(crossings)

    def omega(self, j: int = 0) -> float:
        return float(2 * np.pi / self.periods(j).mean())


def beat(params: ModelParams, t_settle: float, window: float, dt: float = DT) -> Beat:
    first = simulate(params, t_settle, dt=dt, record_every=dt * round(0.1 / dt))
    trace = MidTrace(dt)
    simulate(params, window, dt=dt, initial_state=first.final_state, observers=[trace],
             record_every=window)
    return Beat(first.h, first.final_state, t_settle + np.asarray(trace.t),
                np.asarray(trace.h))


@pytest.fixture(scope="module")
def isolated() -> Beat:
    return beat(ModelParams(n_flagella=1, bc="open"), 100.0, 35.0)


def test_isolated_flagellum_beats_with_a_steady_period(isolated: Beat) -> None:
    periods = isolated.periods()
    assert len(periods) >= 4
    assert periods.std() / periods.mean() < 1e-4  # measured 3e-8
    omega = isolated.omega()
    assert 1.05 < omega < 1.2  # paper: 1.1; measured 1.1179
    assert omega == pytest.approx(1.1179, abs=2e-3)
    # a finite beat, grown from |h| ~ 3e-3 and saturated by the cubic term
    amplitude = np.abs(isolated.mid).max()
    assert 0.5 < amplitude < 10


def test_ring_of_ten_synchronizes_in_phase_at_the_eq8_frequency(isolated: Beat) -> None:
    ring = beat(ModelParams(n_flagella=10, bc="periodic", seed=3), 30.0, 10.0)
    spread0 = np.abs(ring.frames[0] - ring.frames[0].mean(axis=0)).max()
    assert spread0 > 0.3 * np.abs(ring.frames[0]).max()  # random phases at t = 0
    h = ring.final
    assert np.abs(h - h.mean(axis=0)).max() < 1e-3 * np.abs(h).max()  # in phase at t = 30
    # every flagellum at mid-length identical over the window t = 30 .. 40
    assert np.abs(ring.mid - ring.mid[:, :1]).max() < 1e-3 * np.abs(ring.mid).max()
    ratio = ring.omega() / isolated.omega()
    assert ratio == pytest.approx(1 / (1 - 2 * EPS), rel=1e-2)  # Eq. 8: 5; measured 4.9998


def test_single_flagellum_ring_obeys_eq8(isolated: Beat) -> None:
    ring = beat(ModelParams(n_flagella=1, bc="periodic"), 20.0, 6.0)
    periods = ring.periods()
    assert periods.std() / periods.mean() < 1e-4
    assert ring.omega() / isolated.omega() == pytest.approx(5.0, rel=1e-3)  # measured 4.99979


def test_single_flagellum_ring_is_the_isolated_flagellum_in_time_scaled_by_5() -> None:
    # (1 - 2 eps) dh/dt = N(h): h_ring(t) = h_iso(5 t). Every scheme step depends on dt only
    # through dt g, so the ring at dt = 4e-4 repeats the isolated run at 2e-3 step for step.
    iso = simulate(ModelParams(n_flagella=1, bc="open"), 60.0, dt=2e-3, record_every=0.2)
    ring = simulate(ModelParams(n_flagella=1, bc="periodic"), 12.0, dt=4e-4, record_every=0.04)
    np.testing.assert_allclose(ring.times * 5, iso.times, rtol=1e-12)
    assert np.abs(iso.h).max() > 1.0  # through growth into saturated beating
    assert np.abs(ring.h - iso.h).max() < 1e-9 * np.abs(iso.h).max()


def test_open_pair_ends_in_phase() -> None:
    pair = beat(ModelParams(n_flagella=2, bc="open"), 60.0, 14.0)
    single = beat(ModelParams(n_flagella=1, bc="open"), 60.0, 14.0)
    h = pair.final
    assert np.abs(h[0] - h[1]).max() < 1e-3 * np.abs(h).max()  # measured 2e-6 at t = 60
    # in phase, the pair obeys (1 - eps) dh/dt = N(h): omega_pair = omega_iso / (1 - eps)
    assert pair.omega() / single.omega() == pytest.approx(1 / (1 - EPS), rel=1e-3)
