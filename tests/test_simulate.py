"""The time loop and simulate(): recording, observers, stopping, validation, blow-up."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from metachron.errors import ParameterError, SimulationBlowUp
from metachron.io import read_checkpoint, read_run, write_run
from metachron.model import ArrayModel
from metachron.observers import Observer, RunContext
from metachron.params import ModelParams
from metachron.preflight import probe_steps
from metachron.schemes import get_scheme
from metachron.seeding import initial_phases
from metachron.simulate import simulate

PAIR = ModelParams(n_flagella=2, bc="open")
DT = 2e-3


class Counting(Observer):
    """Records every call: the step, the time and the state it saw."""

    def __init__(self, interval: float | None) -> None:
        self.interval = interval
        self.starts = 0
        self.finishes = 0
        self.steps: list[int] = []
        self.times: list[float] = []
        self.states: list[np.ndarray] = []

    def start(self, run: RunContext) -> None:
        self.starts += 1

    def observe(self, run: RunContext) -> None:
        self.steps.append(run.step)
        self.times.append(run.t)
        self.states.append(run.stepper.h.copy())

    def finish(self, run: RunContext) -> None:
        self.finishes += 1


class StopAt(Observer):
    def __init__(self, interval: float, t_stop: float) -> None:
        self.interval = interval
        self.t_stop = t_stop

    def observe(self, run: RunContext) -> None:
        if run.t >= self.t_stop - 1e-12:
            run.request_stop("enough")


def test_recording_times_are_exact_multiples() -> None:
    r = simulate(PAIR, 1.0, dt=DT, record_every=0.1)
    assert r.steps == 500
    assert r.h.shape == (11, 2, 80)
    np.testing.assert_array_equal(r.times, np.arange(11) * 50 * DT)  # t = step * dt exactly
    np.testing.assert_allclose(r.times, 0.1 * np.arange(11), rtol=0, atol=1e-14)
    np.testing.assert_array_equal(r.final_state, r.h[-1])
    np.testing.assert_allclose(r.xi, 0.15 * np.arange(1, 81), rtol=1e-15)


def test_t_end_rounds_up_to_a_whole_step_and_frames_stop_at_the_last_multiple() -> None:
    r = simulate(PAIR, 0.0101, dt=DT, record_every=DT)
    assert r.steps == 6  # ceil(5.05)
    np.testing.assert_array_equal(r.times, np.arange(7) * DT)
    r = simulate(PAIR, 0.93, dt=DT, record_every=0.1)
    assert r.steps == 465
    assert r.times[-1] == pytest.approx(0.9, abs=1e-14)  # the last whole recording interval


@pytest.mark.parametrize(("dt", "expected"), [(2e-3, 0.05), (3e-3, 0.051), (0.01, 0.05),
                                              (1e-5, 0.05), (0.007, 0.049)])
def test_default_record_every_is_the_multiple_of_dt_nearest_005(dt: float, expected: float
                                                                ) -> None:
    scheme = "paper" if dt < 1e-4 else "sbdf2"
    r = simulate(PAIR, 2 * expected, dt=dt, scheme=scheme)
    assert r.record_every == pytest.approx(expected, rel=1e-12)
    assert r.times[1] == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("record_every", [0.003, 0.0501, 0.0, -0.1, math.nan, math.inf])
def test_record_every_must_be_a_multiple_of_dt(record_every: float) -> None:
    with pytest.raises(ParameterError) as info:
        simulate(PAIR, 0.1, dt=DT, record_every=record_every)
    assert info.value.name == "record_every"
    assert repr(record_every) in str(info.value)


def test_observers_are_called_at_their_steps() -> None:
    every, rare, never = Counting(0.01), Counting(0.1), Counting(None)
    r = simulate(PAIR, 0.25, dt=DT, record_every=0.05, observers=[every, rare, never])
    assert every.steps == list(range(0, 126, 5))
    assert rare.steps == [0, 50, 100]
    np.testing.assert_allclose(every.times, DT * np.array(every.steps), rtol=0, atol=0)
    assert never.steps == []
    for obs in (every, rare, never):
        assert (obs.starts, obs.finishes) == (1, 1)
    # the observer sees the state of its step: the recorder's frames are the same states
    np.testing.assert_array_equal(np.stack(every.states[::5]), r.h)


class Logging(Observer):
    """Appends ``(name, step)`` to a log shared with other observers."""

    def __init__(self, name: str, interval: float, log: list[tuple[str, int]]) -> None:
        self.name, self.interval, self.log = name, interval, log

    def observe(self, run: RunContext) -> None:
        self.log.append((self.name, run.step))


def _expected_calls(strides: dict[str, int], first: int, last: int) -> list[tuple[str, int]]:
    """Each observer at every multiple of its stride in ``first .. last``, in list order."""
    return [(name, step) for step in range(first, last + 1)
            for name, stride in strides.items() if step % stride == 0]


def test_observers_due_together_are_called_in_their_order() -> None:
    # strides of 3, 2 and 5 steps: the loop keeps each one's next step instead of recomputing
    # it, and at a step where several are due they are called in the list's order
    log: list[tuple[str, int]] = []
    observers = [Logging("c", 3 * DT, log), Logging("a", 2 * DT, log),
                 Logging("e", 5 * DT, log)]
    simulate(PAIR, 40 * DT, dt=DT, record_every=40 * DT, observers=observers)
    assert log == _expected_calls({"c": 3, "a": 2, "e": 5}, 0, 40)


def test_run_loop_resumed_off_a_multiple_calls_each_observer_at_its_next_multiple() -> None:
    from metachron.simulate import run_loop

    model = ArrayModel(PAIR)
    stepper = get_scheme("sbdf2")(model, DT, model.initial_condition(np.zeros(2)))
    run = RunContext(stepper=stepper, dt=DT, total_steps=31, step=7)
    log: list[tuple[str, int]] = []
    run_loop(run, [Logging("c", 3 * DT, log), Logging("a", 4 * DT, log)], fresh=False)
    assert run.step == 31
    assert log == _expected_calls({"c": 3, "a": 4}, 8, 31)


def test_single_threaded_blas_limits_blas_and_rescans_after_an_import(
        monkeypatch: pytest.MonkeyPatch) -> None:
    import sys
    import types

    from threadpoolctl import ThreadpoolController, threadpool_info

    import metachron.simulate as simulate_module

    def blas_threads() -> list[int]:
        return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]

    made: list[int] = []

    class Counted(ThreadpoolController):
        def __init__(self) -> None:
            made.append(1)
            super().__init__()

    monkeypatch.setattr(simulate_module, "ThreadpoolController", Counted)
    monkeypatch.setattr(simulate_module, "_blas_controller", None)
    before = blas_threads()
    assert before  # numpy's BLAS is loaded
    for _ in range(3):
        with simulate_module.single_threaded_blas():
            assert blas_threads() == [1] * len(before)
        assert blas_threads() == before
    assert len(made) == 1  # one scan of the loaded libraries for the three limits
    monkeypatch.setitem(sys.modules, "_metachron_test_new_module", types.ModuleType("m"))
    with simulate_module.single_threaded_blas():
        assert blas_threads() == [1] * len(before)
    assert len(made) == 2  # an import since: scanned again


def test_observer_interval_must_be_a_multiple_of_dt() -> None:
    obs = Counting(0.003)
    with pytest.raises(ParameterError, match=r"Counting\.interval"):
        simulate(PAIR, 0.1, dt=DT, observers=[obs])


def test_request_stop_ends_the_run_early() -> None:
    counter = Counting(0.05)
    r = simulate(PAIR, 1.0, dt=DT, record_every=0.05, observers=[StopAt(0.1, 0.3), counter])
    assert r.steps == 150
    assert r.diagnostics["stop_reason"] == "enough"
    assert r.times[-1] == pytest.approx(0.3, abs=1e-14)
    assert counter.finishes == 1
    assert r.to_dataset().attrs["stop_reason"] == "enough"


@pytest.mark.parametrize("scheme", ["sbdf2", "paper", "imex-euler"])
def test_simulate_equals_stepping_the_scheme_by_hand(scheme: str) -> None:
    model = ArrayModel(PAIR)
    cls = get_scheme(scheme)
    t_end = 0.5 if scheme != "paper" else 0.01
    r = simulate(PAIR, t_end, scheme=scheme, record_every=cls.default_dt * 50)
    stepper = cls(model, cls.default_dt, model.initial_condition())
    for _ in range(r.steps):
        stepper.step()
    np.testing.assert_array_equal(r.h[-1], stepper.h)
    assert (r.scheme, r.dt) == (scheme, cls.default_dt)


def test_default_initial_condition_and_given_state() -> None:
    r = simulate(PAIR.replace(seed=5), 0.1, dt=DT)
    np.testing.assert_array_equal(r.theta0, initial_phases(5, 2))
    model = ArrayModel(PAIR.replace(seed=5))
    np.testing.assert_allclose(r.h[0], model.initial_condition(), rtol=1e-14, atol=1e-20)
    h0 = np.random.default_rng(0).standard_normal((2, 80)) * 1e-3
    g = simulate(PAIR, 0.1, dt=DT, initial_state=h0)
    assert g.theta0 is None
    np.testing.assert_allclose(g.h[0], h0, rtol=0, atol=1e-17)
    assert g.to_dataset().attrs["initial_condition"] == "given state"


@pytest.mark.parametrize("bad", [np.zeros((3, 80)), np.zeros((2, 79)), np.full((2, 80), np.nan),
                                 np.full((2, 80), np.inf)])
def test_bad_initial_state_refused(bad: np.ndarray) -> None:
    with pytest.raises(ParameterError) as info:
        simulate(PAIR, 0.1, dt=DT, initial_state=bad)
    assert info.value.name == "initial_state"


@pytest.mark.parametrize(("kwargs", "name"), [
    ({"t_end": 0.0}, "t_end"),
    ({"t_end": -1.0}, "t_end"),
    ({"t_end": math.nan}, "t_end"),
    ({"t_end": math.inf}, "t_end"),
    ({"t_end": 1e9, "scheme": "paper"}, "t_end"),  # 1e14 steps: more than MAX_STEPS
    ({"scheme": "rk4"}, "scheme"),
    ({"scheme": "paper", "dt": 1e-4}, "dt"),
    ({"dt": 0.05}, "dt"),
    ({"dt": -1e-3}, "dt"),
    ({"checkpoint_every": 0.1}, "checkpoint_every"),  # checkpoint file given, see below
    ({"checkpoint_every": 0.0031}, "checkpoint_every"),
])
def test_bad_arguments_refused_before_any_work(kwargs: dict[str, object], name: str,
                                               tmp_path: Path) -> None:
    args: dict[str, object] = {"t_end": 1.0, **kwargs}
    t_end = args.pop("t_end")
    if name == "checkpoint_every":
        args["checkpoint"] = tmp_path / "run.checkpoint.npz"
        if args["checkpoint_every"] == 0.1:
            args["checkpoint_every"] = None  # a checkpoint file without an interval
    obs = Counting(0.1)
    with pytest.raises(ParameterError) as info:
        simulate(PAIR, t_end, observers=[obs], **args)
    assert info.value.name == name
    assert obs.starts == 0  # no work done
    assert list(tmp_path.iterdir()) == []


def test_dataset_and_run_file_round_trip(tmp_path: Path) -> None:
    r = simulate(PAIR.replace(seed=3), 0.4, dt=DT)
    ds = r.to_dataset()
    assert ds["h"].dims == ("time", "flagellum", "xi")
    np.testing.assert_array_equal(ds["flagellum"].values, [1, 2])
    for key, value in {**PAIR.replace(seed=3).to_dict(), "scheme": "sbdf2", "dt": DT,
                       "steps": 200, "record_every": 0.05}.items():
        assert ds.attrs[key] == value
    assert ds.attrs["t_end"] == pytest.approx(0.4, rel=1e-12)
    path = write_run(ds, tmp_path / "run.nc")
    back = read_run(path)
    np.testing.assert_array_equal(back["h"].values, r.h)
    np.testing.assert_array_equal(back["time"].values, r.times)
    np.testing.assert_array_equal(back["theta0"].values, r.theta0)
    assert [p.name for p in tmp_path.iterdir()] == ["run.nc"]  # no temporary file left


def test_diagnostics() -> None:
    r = simulate(PAIR, 0.1, dt=DT)
    d = r.diagnostics
    assert d["wall_seconds"] > 0
    assert d["resumed_from_step"] == 0
    assert d["steps_this_session"] == 50
    assert d["stop_reason"] is None


def test_progress_bar_does_not_change_the_result(capsys: pytest.CaptureFixture[str]) -> None:
    a = simulate(PAIR, 0.1, dt=DT, progress=True)
    b = simulate(PAIR, 0.1, dt=DT, progress=False)
    np.testing.assert_array_equal(a.h, b.h)
    assert "simulate" in capsys.readouterr().err


# -- blow-up -------------------------------------------------------------------------------


def blow_up_time(message: str) -> float:
    match = re.search(r"t = ([0-9.eE+-]+)", message)
    assert match is not None, message
    return float(match.group(1))


#: Passes the start-up probe but blows up in saturated beating: the ring's in-phase gain
#: 1/(1 - 2 eps) = 10 makes dt = 0.01 too large for the explicit cubic term on L = 30.
UNSTABLE = ModelParams(n_flagella=4, bc="periodic", length=30.0, c=0.05, eps=0.45, seed=1)


@pytest.mark.parametrize("scheme", ["sbdf2", "imex-euler", "paper"])
def test_overflowing_initial_state_is_refused_before_the_run(scheme: str) -> None:
    # a huge state: (h_xixi)^3 would overflow within a few steps; the probe refuses it
    model = ArrayModel(PAIR)
    h0 = model.initial_condition() * 1e10
    dt = get_scheme(scheme).default_dt
    with pytest.raises(ParameterError) as info:
        simulate(PAIR, 1.0, scheme=scheme, dt=dt, initial_state=h0, record_every=50 * dt)
    assert info.value.name == "initial_state"
    steps = probe_steps(model, dt)
    assert f"{scheme} at dt = {dt:g} blows up within {steps} steps" in str(info.value)


def test_blow_up_in_mid_run_stops_with_the_time() -> None:
    with pytest.raises(SimulationBlowUp) as info:
        simulate(UNSTABLE, 5.0, dt=0.01, record_every=0.05)
    message = str(info.value)
    # the first finiteness check after the overflow: checks every 0.05 (the record interval)
    assert blow_up_time(message) == pytest.approx(2.2, abs=1e-9), message
    assert "sbdf2" in message
    assert "dt = 0.01" in message
    assert message.endswith("try a smaller dt")


def inject_nan(monkeypatch: pytest.MonkeyPatch, scheme: str, at_step: int) -> None:
    """Make ``scheme`` put a NaN into its state once a stepper has taken ``at_step`` steps
    (counted per stepper: the start-up probe takes its own stepper)."""
    cls = get_scheme(scheme)
    original = cls.step

    def step(self: object) -> None:
        original(self)
        taken = getattr(self, "_steps_taken", 0) + 1
        self._steps_taken = taken  # type: ignore[attr-defined]
        if taken >= at_step:
            self.u[0, 3] = np.nan  # type: ignore[attr-defined]

    def advance(self: object, n_steps: int) -> None:
        for _ in range(n_steps):
            step(self)

    monkeypatch.setattr(cls, "step", step)
    monkeypatch.setattr(cls, "advance", advance)


def test_injected_nan_stops_the_run_and_keeps_the_checkpoint(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    inject_nan(monkeypatch, "sbdf2", at_step=260)  # t = 0.52
    ckpt = tmp_path / "run.checkpoint.npz"
    with pytest.raises(SimulationBlowUp) as info:
        simulate(PAIR, 2.0, dt=DT, record_every=0.1, checkpoint=ckpt, checkpoint_every=0.2)
    assert blow_up_time(str(info.value)) == pytest.approx(0.6, abs=1e-12)  # first check after
    assert str(ckpt) in str(info.value)
    header, arrays = read_checkpoint(ckpt)
    assert header["step"] == 200  # the last one before the NaN (t = 0.4)
    assert all(np.isfinite(v).all() for v in arrays.values())


def test_checkpoint_kept_after_a_blow_up_is_finite(monkeypatch: pytest.MonkeyPatch,
                                                   tmp_path: Path) -> None:
    # the NaN appears at t = 0.42, a checkpoint is due at t = 0.5, the finiteness check at
    # t = 0.6 (every record_every): the checkpoint kept must not hold the non-finite state
    inject_nan(monkeypatch, "sbdf2", at_step=210)
    ckpt = tmp_path / "run.checkpoint.npz"
    with pytest.raises(SimulationBlowUp):
        simulate(PAIR, 2.0, dt=DT, record_every=0.3, checkpoint=ckpt, checkpoint_every=0.25)
    header, arrays = read_checkpoint(ckpt)
    assert all(np.isfinite(v).all() for v in arrays.values()), header["step"]


def test_non_finite_state_after_the_last_check_is_caught(monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    # record_every = 1.5: the finiteness check runs every 1.0, the run ends at t = 4.5; a NaN
    # appearing at t = 4.2 must not end in a result (or a run file) holding NaN
    inject_nan(monkeypatch, "sbdf2", at_step=2100)
    with pytest.raises(SimulationBlowUp) as info:
        simulate(PAIR, 4.5, dt=DT, record_every=1.5)
    assert blow_up_time(str(info.value)) == pytest.approx(4.5, abs=1e-12)
