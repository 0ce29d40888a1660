"""The ensemble's online analysis: tracked delays, the beat frequency's columns, the verdict."""

from __future__ import annotations

import math
import types

import numpy as np
import pytest

from _synthetic_runs import OMEGA, make_run, offsets_from_delays
from metachron.ensemble import online
from metachron.ensemble.online import OnlineAnalysis, omega_columns
from metachron.ensemble.spec import AnalysisSettings
from metachron.observables import beat_frequency, time_delays
from metachron.observables.states import steady_state
from metachron.operators import FlagellumGrid
from metachron.params import ModelParams

PERIOD = 2 * np.pi / OMEGA
SETTINGS = AnalysisSettings(stop_on_convergence=False)


class _Frames:
    """A stepper that hands out the frame it is given (:attr:`h`, as a scheme's own)."""

    def __init__(self) -> None:
        self.h: np.ndarray | None = None

    def physical_view(self) -> tuple[np.ndarray | None, bool]:
        return self.h, False


def _observe(n: int, bc: str, offsets: np.ndarray, t_end: float,
             settings: AnalysisSettings = SETTINGS) -> OnlineAnalysis:
    """An online analysis fed the frames ``beat(xi, t + offsets_j(t))`` every record_every."""
    ds = make_run(offsets, t_end=t_end, record_every=settings.record_every, bc=bc)
    obs = OnlineAnalysis(ModelParams(n_flagella=n, bc=bc), settings)  # type: ignore[arg-type]
    stepper = _Frames()
    run = types.SimpleNamespace(stepper=stepper, request_stop=lambda reason: None)
    for frame in ds["h"].values:
        stepper.h = np.ascontiguousarray(frame)
        obs.observe(run)  # type: ignore[arg-type]
    return obs


def _drifting_offsets(n: int, t: np.ndarray) -> np.ndarray:
    """Pair delays that drift, one that crosses T/2 (wraps to -T/2) and one that jumps."""
    base = np.linspace(-0.3, 0.35, n - 1)
    delays = base[None, :] + 0.04 * np.sin(0.7 * t[:, None] + np.arange(n - 1))
    delays[:, 1] = 0.45 + 0.03 * t  # 0.45 .. 0.81: passes T/2 = 0.582 near t = 4.4
    delays[:, 3] = np.where(t < 7.013, 0.2, -0.3)  # a jump between two checks
    return np.stack([offsets_from_delays(row) for row in delays])


@pytest.mark.parametrize("bc", ["open", "periodic"])
def test_tracked_delays_equal_the_whole_window_search(bc: str,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    """Every output of the tracked search is the whole-window search's, to round-off.

    With ``CHECK_EVERY = 1`` every output is searched over the whole period window, as
    :func:`time_delays` does; the default tracks between checks 25 outputs apart.
    """
    n, t_end = 7, 12.0
    t = np.arange(round(t_end / 0.02) + 1) * 0.02
    offsets = _drifting_offsets(n, t)
    tracked = _observe(n, bc, offsets, t_end)
    monkeypatch.setattr(online, "CHECK_EVERY", 1)
    searched = _observe(n, bc, offsets, t_end)
    times, tau = tracked.delays()
    times_ref, tau_ref = searched.delays()
    # 6 analyses (the last at frame 599), outputs up to about T/2 + q = 32 frames before it
    assert times.size == times_ref.size
    assert 600 - 34 <= times.size <= 600 - 30
    np.testing.assert_array_equal(times, times_ref)
    finite = np.isfinite(tau_ref)
    assert finite.sum() > 0.9 * tau_ref.size
    np.testing.assert_array_equal(np.isfinite(tau), finite)
    assert np.max(np.abs(tau[finite] - tau_ref[finite])) < 1e-12
    # the wrapped pair and the jump are in the record: the tracking had to follow both
    assert np.nanmax(tau_ref[:, 1]) > 0.55
    assert np.nanmin(tau_ref[:, 1]) < -0.45
    assert np.nanmax(np.abs(np.diff(tau_ref[:, 3]))) > 0.4


@pytest.mark.parametrize(("record_every", "tau_every", "store_every", "analysis_every"), [
    (0.01, 0.02, 0.1, 2.0),  # two frames per shift of the search (c = 2), stride 2
    (0.02, 0.06, 0.12, 2.4),  # stride 3
])
def test_tracking_with_coarser_shifts_or_outputs(record_every: float, tau_every: float,
                                                 store_every: float, analysis_every: float,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    settings = AnalysisSettings(record_every=record_every, tau_every=tau_every,
                                store_every=store_every, analysis_every=analysis_every,
                                stop_on_convergence=False)
    n, t_end = 6, 10.0
    t = np.arange(round(t_end / record_every) + 1) * record_every
    offsets = _drifting_offsets(n, t)
    tracked = _observe(n, "open", offsets, t_end, settings)
    monkeypatch.setattr(online, "CHECK_EVERY", 1)
    searched = _observe(n, "open", offsets, t_end, settings)
    tau, tau_ref = tracked.delays()[1], searched.delays()[1]
    finite = np.isfinite(tau_ref)
    assert finite.sum() > 0.85 * tau_ref.size
    np.testing.assert_array_equal(np.isfinite(tau), finite)
    assert np.max(np.abs(tau[finite] - tau_ref[finite])) < 1e-12


@pytest.mark.parametrize("record_every", [0.02, 0.01])
def test_online_delays_equal_time_delays_on_a_steady_record(record_every: float) -> None:
    """On an exactly periodic record (omega exact) the delays are time_delays' to 1e-12.

    At ``record_every = 0.01`` the search steps two frames per shift (``c = 2``).
    """
    n, t_end = 6, 8.0
    settings = AnalysisSettings(record_every=record_every, stop_on_convergence=False)
    delays = np.array([0.05, -0.12, 0.31, -0.4, 0.2])
    obs = _observe(n, "open", offsets_from_delays(delays), t_end, settings)
    assert obs.omegas[-1] == pytest.approx(OMEGA, rel=1e-8)
    times, tau = obs.delays()
    ds = make_run(offsets_from_delays(delays), t_end=t_end, record_every=record_every)
    weights = FlagellumGrid(12.0, 0.15).quadrature_weights()
    frames, ref = time_delays(ds["h"].values, weights, record_every,
                              2 * np.pi / obs.omegas[-1], "open")
    rows = np.flatnonzero(np.isfinite(tau).all(axis=1))
    at = np.searchsorted(frames, np.round(times[rows] / record_every).astype(int))
    assert rows.size > 250
    np.testing.assert_array_equal(frames[at], np.round(times[rows] / record_every))
    assert np.max(np.abs(tau[rows] - ref[at])) < 1e-12
    assert np.max(np.abs(tau[rows] - delays)) < 1e-4


@pytest.mark.parametrize(("n", "n_xi"), [(2, 81), (5, 81), (50, 81), (9, 9)])
def test_beat_frequency_of_the_buffered_columns_is_that_of_the_frames(n: int, n_xi: int) -> None:
    rng = np.random.default_rng(n)
    t = 0.02 * np.arange(300)
    frames = (np.sin(5.1 * t[:, None, None] + rng.uniform(0, 6, (1, n, n_xi)))
              + 0.2 * np.sin(10.2 * t[:, None, None] + rng.uniform(0, 6, (1, n, n_xi))))
    flagella, points = omega_columns(n, n_xi)
    assert flagella.size == min(n, 8)
    assert beat_frequency(frames[:, flagella][:, :, points], 0.02) == beat_frequency(frames, 0.02)


def _history(t_c: float, t_end: float, gap: tuple[float, float] | None = None):
    """A tau_j(t) history that oscillates within each beat and settles from about t_c."""
    t = np.round(np.arange(0.0, t_end, 0.02), 10)
    settle = np.exp(-np.clip(t - t_c, 0.0, None) * 3.0)
    osc = 0.03 * np.sin(OMEGA * t)[:, None] * np.array([1.0, -0.5, 0.2])
    drift = np.where(t[:, None] < t_c, 0.05 * np.sin(0.9 * t)[:, None], 0.0)
    tau = 0.1 + osc + drift * settle[:, None] + 1e-3 * settle[:, None]
    if gap is not None:
        tau[(t >= gap[0]) & (t < gap[1])] = np.nan
    return t, tau


@pytest.mark.parametrize(("t_c", "t_end", "gap"), [
    (5.0, 190.0, None),  # converged long ago: the end must be lengthened to find t_c
    (150.0, 160.0, None),  # not converged yet
    (400.0, 200.0, None),  # never settles
    (60.0, 120.0, (100.0, 101.0)),  # converged, then a gap: the stretch after it
    (60.0, 120.0, (80.0, 120.0)),  # nothing measured at the end: lengthened to the stretch
])
def test_verdict_on_the_end_is_the_whole_historys(t_c: float, t_end: float,
                                                  gap: tuple[float, float] | None) -> None:
    obs = OnlineAnalysis(ModelParams(n_flagella=4, bc="open"), SETTINGS)
    times, tau = _history(t_c, t_end, gap)
    obs._append(times, tau)  # the history as the analyses would have left it
    got = obs.verdict(OMEGA)
    period = 2 * math.pi / OMEGA
    want = steady_state(times, tau, OMEGA, "open", step=0.02, window=10 * period,
                        tol=2e-3 * period)
    assert got is not None
    assert (got.converged, got.info.state) == (want.converged, want.info.state)
    if want.t_converged is None:
        assert got.t_converged is None
    else:
        assert got.t_converged == pytest.approx(want.t_converged, abs=1e-12)
    assert got.spread == pytest.approx(want.spread, rel=1e-9, nan_ok=True)
    np.testing.assert_allclose(got.steady_delays, want.steady_delays, rtol=1e-12)
    assert want.converged == (t_c < t_end - 12)


def test_no_verdict_without_a_measured_row() -> None:
    obs = OnlineAnalysis(ModelParams(n_flagella=4, bc="open"), SETTINGS)
    assert obs.verdict(OMEGA) is None
    times, tau = _history(5.0, 60.0, (0.0, 60.0))
    tau[100, 1] = 0.1  # one delay, but no row with every pair's
    obs._append(times, tau)
    assert obs.verdict(OMEGA) is None


def test_no_verdict_before_the_delays_span_the_window(monkeypatch: pytest.MonkeyPatch) -> None:
    """The rule is not applied while the measured delays span less than its window.

    10 periods of 1.16 = 11.6 time units: of the analyses at t = 2, 4, ..., 24 of a steady
    record, those whose delays (from about t = 0.6) span less than that skip the verdict;
    the others give the rule's verdict, which converges.
    """
    calls: list[float] = []
    original = OnlineAnalysis.verdict

    def counted(self: OnlineAnalysis, omega: float):  # type: ignore[no-untyped-def]
        calls.append(float(self.delays()[0][-1]))
        return original(self, omega)

    monkeypatch.setattr(OnlineAnalysis, "verdict", counted)
    delays = np.array([0.05, -0.12, 0.31, -0.4, 0.2])
    obs = _observe(6, "open", offsets_from_delays(delays), 24.0)
    times, _ = obs.delays()
    span = times[-1] - times[0]
    assert 21.0 < span < 24.0
    assert len(obs.omegas) == 12
    first_output = times[0]
    # every call is at an analysis whose delays span the window; none before
    assert calls
    assert min(calls) - first_output >= 10 * PERIOD
    assert min(calls) - first_output < 10 * PERIOD + 2.0 + 1e-9
    assert obs.converged
    whole = original(obs, obs.omegas[-1])
    assert whole is not None
    assert (obs.converged, obs.t_converged, obs.spread) == (
        whole.converged, whole.t_converged, whole.spread)


def test_norms_missing_from_an_older_checkpoint_are_restored() -> None:
    """A checkpoint of the code that made the norms once per analysis lacks the latest ones.

    Resumed, the next analysis computes them first and gives the delays of an
    uninterrupted run (to round-off: the norms are summed in another order).
    """
    n, t_end = 5, 8.0
    delays = np.array([0.05, -0.12, 0.31, -0.4])
    ds = make_run(offsets_from_delays(delays), t_end=t_end, record_every=0.02, bc="open")
    frames = ds["h"].values
    run = types.SimpleNamespace(stepper=_Frames(), request_stop=lambda reason: None)

    def feed(obs: OnlineAnalysis, chunk: np.ndarray) -> None:
        for frame in chunk:
            run.stepper.h = np.ascontiguousarray(frame)
            obs.observe(run)  # type: ignore[arg-type]

    whole = OnlineAnalysis(ModelParams(n_flagella=n, bc="open"), SETTINGS)
    feed(whole, frames)
    resumed = OnlineAnalysis(ModelParams(n_flagella=n, bc="open"), SETTINGS)
    feed(resumed, frames[:250])  # analyses at frames 100 and 200, then 50 more frames
    resumed.frames_synced = 200  # as the older code left it: no norms after the analysis
    resumed.norms[200 % resumed.capacity : 250 % resumed.capacity] = 0.0
    feed(resumed, frames[250:])
    np.testing.assert_allclose(resumed.delays()[1], whole.delays()[1], rtol=0, atol=1e-12)
    assert np.isfinite(whole.delays()[1]).sum() > 100
