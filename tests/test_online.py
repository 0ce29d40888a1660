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
    _feed(obs, ds["h"].values)
    return obs


def _feed(obs: OnlineAnalysis, frames: np.ndarray) -> None:
    """Frames ``(time, flagellum, xi)`` into ``obs``, one ``observe`` each."""
    stepper = _Frames()
    run = types.SimpleNamespace(stepper=stepper, request_stop=lambda reason: None)
    for frame in frames:
        stepper.h = np.ascontiguousarray(frame)
        obs.observe(run)  # type: ignore[arg-type]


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
    whole = OnlineAnalysis(ModelParams(n_flagella=n, bc="open"), SETTINGS)
    _feed(whole, frames)
    resumed = OnlineAnalysis(ModelParams(n_flagella=n, bc="open"), SETTINGS)
    _feed(resumed, frames[:250])  # analyses at frames 100 and 200, then 50 more frames
    resumed.frames_synced = 200  # as the older code left it: no norms after the analysis
    resumed.norms[200 % resumed.capacity : 250 % resumed.capacity] = 0.0
    _feed(resumed, frames[250:])
    np.testing.assert_allclose(resumed.delays()[1], whole.delays()[1], rtol=0, atol=1e-12)
    assert np.isfinite(whole.delays()[1]).sum() > 100


def test_a_rival_sends_only_its_own_pair_to_the_whole_window(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """One pair's delay near T/2 (a rival minimum at the window's far end at every check).

    That pair alone is searched over the whole window between the checks; the six others keep
    their narrow tracked ranges. The delays are ``time_delays``' to 1e-12, and the inner
    products are counted: the whole-window search of every pair (the checks, the rival pair)
    would be 65 per pair and output; it is below 0.3 of that.
    """
    n, t_end = 8, 12.0
    delays = np.array([0.05, -0.12, 0.57, -0.1, 0.15, 0.1, -0.05])  # pair 2 near T/2 = 0.58
    products: list[int] = []
    counted = online.band_minima

    def counting(*args):  # type: ignore[no-untyped-def]
        products.append(counted(*args))
        return products[-1]

    monkeypatch.setattr(online, "band_minima", counting)
    rivals: list[np.ndarray] = []
    original = OnlineAnalysis._delays_at

    def tracked(self: OnlineAnalysis, targets: np.ndarray, period: float) -> np.ndarray:
        tau = original(self, targets, period)
        assert self._track is not None
        rivals.append(self._track[3])  # the last output's check: whole next to it
        return tau

    monkeypatch.setattr(OnlineAnalysis, "_delays_at", tracked)
    obs = _observe(n, "open", offsets_from_delays(delays), t_end)
    times, tau = obs.delays()
    ds = make_run(offsets_from_delays(delays), t_end=t_end, record_every=0.02)
    weights = FlagellumGrid(12.0, 0.15).quadrature_weights()
    frames, ref = time_delays(ds["h"].values, weights, 0.02, 2 * np.pi / obs.omegas[-1], "open")
    rows = np.flatnonzero(np.isfinite(tau).all(axis=1))
    at = np.searchsorted(frames, np.round(times[rows] / 0.02).astype(int))
    assert rows.size > 500
    np.testing.assert_array_equal(frames[at], np.round(times[rows] / 0.02))
    assert np.max(np.abs(tau[rows] - ref[at])) < 1e-12
    assert np.max(np.abs(tau[rows] - delays)) < 1e-4
    # pair 2 alone has a rival at the checks
    assert len(rivals) >= 5
    assert all(list(np.flatnonzero(r)) == [2] for r in rivals)
    whole = 65 * (n - 1) * rows.size  # 2 w + 2 q + 1 = 65 shifts per pair and output
    assert 0.2 * whole < sum(products) < 0.3 * whole  # measured 0.26


def test_a_checkpoint_whose_ring_had_twice_the_slots_resumes() -> None:
    """An earlier version kept a copy of the ring's first slots after it (buffer and norms).

    Its checkpoint, twice the slots, resumes into the ring without the copy and gives the
    delays of an uninterrupted run to the bit.
    """
    from metachron.ensemble.sample import _SavedAnalysis

    n = 5
    delays = np.array([0.05, -0.12, 0.31, -0.4])
    ds = make_run(offsets_from_delays(0.1 * np.sin(np.arange(4)) + delays), t_end=16.0,
                  record_every=0.02, bc="open")
    frames = ds["h"].values
    params = ModelParams(n_flagella=n, bc="open")
    whole = _SavedAnalysis(params, SETTINGS)  # type: ignore[abstract]
    _feed(whole, frames)
    before = _SavedAnalysis(params, SETTINGS)  # type: ignore[abstract]
    _feed(before, frames[:450])  # past the ring's first wrap (301 slots)
    state = before.get_state()
    assert state["buffer"].shape[0] == before.capacity
    # as the earlier version saved it: the ring, then slots 0 .. capacity - 1 again
    state["buffer"] = np.concatenate([state["buffer"], state["buffer"]])
    state["norms"] = np.concatenate([state["norms"], state["norms"]])
    resumed = _SavedAnalysis(params, SETTINGS)  # type: ignore[abstract]
    resumed.set_state(state)
    assert resumed.norms.shape == (resumed.capacity, n)
    _feed(resumed, frames[450:])
    np.testing.assert_array_equal(resumed.delays()[1], whole.delays()[1])
    assert np.isfinite(whole.delays()[1]).sum() > 600


@pytest.mark.parametrize(("n", "bc", "k", "t_jump"), [(30, "periodic", 38, 1.14),
                                                  (50, "open", 0, 1.72)])
def test_a_growing_beat_keeps_the_jump_of_its_minimum(n: int, bc: str, k: int, t_jump: float,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    """Ensemble samples whose ``I_j`` grows a deeper minimum between two checks and loses it.

    Sample 38 of the ring of 30: at t = 1.06-1.30, still growing out of Eq. (4), pair 8's
    ``I_j`` has a second minimum that becomes the deeper one (shift about 21 instead of -7,
    t = 1.14-1.22), with no rival at either check (t = 0.92, 1.42). Sample 0 of the chain of
    50: pair 21's, at shift 22-24 instead of -2 (t = 1.72-1.78), between the checks at 1.44
    and 1.94. Neither pair is locked at its checks (their waveforms differ in shape, or their
    norms still grow, :meth:`online._Search.unlocked`), so they are searched whole, and the
    delays are those of ``time_delays`` on the same frames (to 1e-12) at every output of the
    first two analyses; without those rules the tracked pair misses the jump (by more than
    0.4).
    """
    from metachron.ensemble import sample
    from metachron.ensemble.spec import EnsembleSpec

    spec = EnsembleSpec(n_flagella=(n,), bcs=(bc,), samples=k + 1,
                        master_seed=0).sample_specs()[k]
    weights = FlagellumGrid(12.0, 0.15).quadrature_weights()
    jumps: list[float] = []  # the error at t_jump (of the analysis that has it)

    def errors() -> list[float]:
        frames: list[np.ndarray] = []
        calls: list[tuple[np.ndarray, float, np.ndarray]] = []
        jumps.clear()

        class Recording(OnlineAnalysis):
            def observe(self, run):  # type: ignore[no-untyped-def]
                h, flagella_last = run.stepper.physical_view()
                frames.append(np.array(h.T if flagella_last else h))
                super().observe(run)

            def _delays_at(self, targets, period):  # type: ignore[no-untyped-def]
                tau = super()._delays_at(targets, period)
                calls.append((targets.copy(), period, tau))
                return tau

        monkeypatch.setattr(sample, "OnlineAnalysis", Recording)
        sample.simulate_sample(spec, t_end=4.0)
        record = np.array(frames)
        worst = []
        for targets, period, tau in calls:
            m = online.delay_margin(0.02, period)
            first = int(targets[0]) - m
            at, ref = time_delays(record[first : int(targets[-1]) + m + 1], weights, 0.02,
                                  period, bc)
            np.testing.assert_array_equal(at + first, targets)
            error = np.abs(tau - ref)
            assert np.isfinite(error).all()
            worst.append(float(error.max()))
            if round(t_jump / 0.02) in targets:
                jumps.append(float(error[np.searchsorted(targets, round(t_jump / 0.02))].max()))
        return worst

    worst = errors()
    assert len(worst) == 2  # the analyses at t = 2 and 4
    assert max(worst) < 1e-12
    assert len(jumps) == 1
    monkeypatch.setattr(online, "LOOSE_MATCH", math.inf)
    monkeypatch.setattr(online, "GROWTH", math.inf)
    errors()
    assert jumps[0] > 0.4  # the jump missed, as the tracked search alone would
