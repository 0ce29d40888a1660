"""Per-frame and per-call overhead of stepping (issue 21): no copies, the same numbers.

The online analysis reads the physical state through
:meth:`metachron.schemes.base.Stepper.physical_view` (on the physical ring path a read-only
view of the flagella-last state, stored by
:func:`metachron.ensemble.delay_search.store_frame_flagella_last`); the recorder keeps
:attr:`~metachron.schemes.base.Stepper.h` itself, a new array for every scheme; and the fused
SBDF2 kernel's call reuses its reshaped arguments. Exact answers: every buffer, norm, signal,
delay, frame and trajectory is bit for bit the one of the former code path.
"""

from __future__ import annotations

import types

import numpy as np
import pytest

from metachron.ensemble.delay_search import store_frame, store_frame_flagella_last
from metachron.ensemble.online import OnlineAnalysis
from metachron.ensemble.spec import AnalysisSettings
from metachron.model import ArrayModel
from metachron.observers import Recorder
from metachron.params import ModelParams
from metachron.schemes import embedding, get_scheme, scheme_names, torus
from metachron.schemes.base import Stepper
from metachron.schemes.imex import SBDF2
from metachron.simulate import initial_phases

DT = 4e-3
SETTINGS = AnalysisSettings(stop_on_convergence=False)

#: Arrays on every path of SBDF2: modal (dense, folded, FFT transforms), the physical ring
#: and chain, the torus (a periodic carpet) and a modal carpet.
PATHS = [
    ModelParams(n_flagella=10, bc="open"),
    ModelParams(n_flagella=10, bc="periodic"),
    ModelParams(n_flagella=100, bc="open"),
    ModelParams(n_flagella=100, bc="periodic"),  # physical ring (7-smooth)
    ModelParams(n_flagella=130, bc="open"),  # physical chain inside a ring
    ModelParams(n_flagella=30, bc="open", coupling_range=3, eps=0.2),  # a dense basis
    ModelParams.carpet("square", (8, 8), eps=0.2),  # the torus
    ModelParams.carpet("square", (3, 4), bc="open", eps=0.2),
]


def _label(params: ModelParams) -> str:
    shape = f"{params.shape[0]}x{params.shape[1]}" if params.shape else str(params.n_flagella)
    return f"{shape}-{params.bc}-R{params.coupling_range}"


def _stepper(params: ModelParams, scheme: str = "sbdf2", dt: float = DT) -> Stepper:
    model = ArrayModel(params)
    h0 = model.initial_condition(initial_phases(params.seed, params.n_flagella))
    return get_scheme(scheme)(model, dt, h0)


def _physical(params: ModelParams) -> bool:
    model = ArrayModel(params)
    return embedding.applies(model) or torus.applies(model)


@pytest.mark.parametrize("ring", [False, True])
@pytest.mark.parametrize("n_flagella", [3, 100])
def test_store_frame_flagella_last_is_store_frame_bit_for_bit(ring: bool,
                                                              n_flagella: int) -> None:
    rng = np.random.default_rng(7)
    n_xi = 81
    h = rng.standard_normal((n_flagella, n_xi)) * rng.uniform(1e-3, 1e3, (n_flagella, 1))
    sqrt_w = np.sqrt(rng.uniform(0.1, 0.2, n_xi))
    index = np.array([0, 80, 2 * n_xi + 40, n_flagella * n_xi - 1], dtype=np.intp)
    rows = n_flagella + ring
    out = []
    for store, frame in ((store_frame, h), (store_frame_flagella_last, np.ascontiguousarray(h.T))):
        buffers = np.full((rows, n_xi), np.nan), np.full(rows, np.nan), np.full(4, np.nan)
        store(frame, sqrt_w, *buffers, index)
        out.append(buffers)
    for expected, got in zip(*out, strict=True):
        assert np.isfinite(got).all()
        np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(out[1][0][:n_flagella], h * sqrt_w)
    np.testing.assert_array_equal(out[1][2], h.reshape(-1)[index])


@pytest.mark.parametrize("params", PATHS[:5], ids=_label)
def test_online_buffers_from_the_view_equal_those_from_h(params: ModelParams) -> None:
    """The analysis fed the stepper's view fills the buffers, norms, signals and delays
    that one fed copies of ``h`` fills, to the bit (ring of 100: the flagella-last view)."""
    stepper = _stepper(params)
    view, flagella_last = stepper.physical_view()  # before the start-up step: h itself
    assert not flagella_last
    stepper.advance(1)
    viewed = OnlineAnalysis(params, SETTINGS)
    copied = OnlineAnalysis(params, SETTINGS)
    copies = types.SimpleNamespace(h=None)
    copies.physical_view = lambda: (copies.h, False)
    for _ in range(1000):  # 20 time units: the first analyses and delays
        stepper.advance(5)
        viewed.observe(types.SimpleNamespace(stepper=stepper))  # type: ignore[arg-type]
        copies.h = stepper.h
        copied.observe(types.SimpleNamespace(stepper=copies))  # type: ignore[arg-type]
    view, flagella_last = stepper.physical_view()
    assert flagella_last == _physical(params)
    assert not view.flags.writeable
    for name in ("buffer", "norms", "signals"):
        np.testing.assert_array_equal(getattr(viewed, name), getattr(copied, name))
    times, tau = viewed.delays()
    assert times.size > 100
    assert np.isfinite(tau[-1]).all()
    np.testing.assert_array_equal(tau, copied.delays()[1])
    assert viewed.omegas == copied.omegas
    assert len(viewed.omegas) > 5


@pytest.mark.parametrize("params", PATHS, ids=_label)
def test_physical_view_is_h_and_read_only(params: ModelParams) -> None:
    stepper = _stepper(params)
    stepper.advance(1)  # the start-up step
    for n in (1, 5, 3):
        stepper.advance(n)
        view, flagella_last = stepper.physical_view()
        h = stepper.h
        np.testing.assert_array_equal(view.T if flagella_last else view, h)
        assert flagella_last == _physical(params)
        # a view of the state (physical paths, the fused kernel's frame), else h itself
        assert view.flags.writeable == (params.shape == (3, 4))
        if not view.flags.writeable:
            with pytest.raises(ValueError, match="read-only"):
                view[0, 0] = 1.0
    before = stepper.h
    stepper.advance(2)  # the view follows the state; a kept h does not
    view, flagella_last = stepper.physical_view()
    np.testing.assert_array_equal(view.T if flagella_last else view, stepper.h)
    assert not np.array_equal(before, stepper.h)


def _schemes_and_paths() -> list[tuple[str, ModelParams]]:
    cases = [("sbdf2", p) for p in PATHS]
    for name in scheme_names():
        if name != "sbdf2":
            cases += [(name, ModelParams(n_flagella=6, bc=bc)) for bc in ("open", "periodic")]
            cases.append((name, ModelParams.carpet("square", (2, 3), bc="open", eps=0.2)))
    return cases


@pytest.mark.parametrize(("scheme", "params"), _schemes_and_paths(),
                         ids=lambda x: x if isinstance(x, str) else _label(x))
def test_h_is_a_new_array_the_caller_may_keep(scheme: str, params: ModelParams) -> None:
    """Every scheme's ``h`` is a new array: written to, it leaves the state as it is (so the
    recorder keeps it without a copy)."""
    dt = 1e-5 if scheme == "paper" else DT
    stepper, twin = _stepper(params, scheme, dt), _stepper(params, scheme, dt)
    for n in (1, 4, 2):
        stepper.advance(n)
        twin.advance(n)
        first, second = stepper.h, stepper.h
        assert not np.shares_memory(first, second)
        for value in stepper.get_state().values():
            assert not np.shares_memory(first, value)
        first[...] = np.nan
        np.testing.assert_array_equal(second, twin.h)
    stepper.advance(3)
    twin.advance(3)
    np.testing.assert_array_equal(stepper.h, twin.h)
    assert np.isfinite(stepper.h).all()


def test_recorder_frames_are_distinct_arrays() -> None:
    stepper = _stepper(ModelParams(n_flagella=100, bc="periodic"))
    recorder = Recorder(5 * DT)
    run = types.SimpleNamespace(stepper=stepper, t=0.0)
    expected = []
    for _ in range(4):
        stepper.advance(5)
        recorder.observe(run)  # type: ignore[arg-type]
        expected.append(stepper.h)
    times, frames = recorder.as_arrays()
    assert times.tolist() == [0.0] * 4
    np.testing.assert_array_equal(frames, np.stack(expected))
    assert not any(np.shares_memory(a, b) for i, a in enumerate(recorder.frames)
                   for b in recorder.frames[i + 1:])


# -- the fused kernel's call: its arguments kept between calls (item 2) ---------------------

MODAL = [p for p in PATHS if not _physical(p) and p.shape is None]


def _uncached(monkeypatch: pytest.MonkeyPatch) -> None:
    """SBDF2.advance as before: the kernel's arguments made anew at every call."""
    original = SBDF2.advance

    def advance(self: SBDF2, n_steps: int) -> None:
        self._fused = None
        original(self, n_steps)

    monkeypatch.setattr(SBDF2, "advance", advance)


@pytest.mark.parametrize("params", MODAL, ids=_label)
def test_kept_arguments_give_the_trajectory_of_fresh_ones(monkeypatch: pytest.MonkeyPatch,
                                                          params: ModelParams) -> None:
    """Advance calls mixed with everything that replaces the state arrays: a single Python
    step, ``set_state`` (a checkpoint restore), an assignment to ``u``, a write through
    ``u``; the trajectory is bit for bit that of a stepper that builds the arguments anew
    at every call (and of the step-by-step Python path)."""

    def run(stepper: SBDF2, reference: SBDF2) -> list[np.ndarray]:
        frames = []
        for i, n in enumerate((1, 5, 3, 1, 7, 2, 5, 4, 6)):
            if i == 2:
                stepper.step()
            if i == 4:
                stepper.set_state(reference.get_state())
            if i == 5:
                stepper.u = stepper.u * (1.0 + 1e-3)
            if i == 7:
                stepper.u[0, 1] += 1e-4
            stepper.advance(n)
            frames += [stepper.h, stepper.get_state()["u"], stepper.get_state()["u_prev"]]
        return frames

    def stepper() -> SBDF2:
        made = _stepper(params)
        assert isinstance(made, SBDF2)
        return made

    donor = stepper()
    donor.advance(9)
    kept = run(stepper(), donor)
    _uncached(monkeypatch)
    fresh = run(stepper(), donor)
    assert len(kept) == len(fresh) == 27
    for a, b in zip(kept, fresh, strict=True):
        np.testing.assert_array_equal(a, b)
    monkeypatch.setattr(SBDF2, "advance", Stepper.advance)  # step by step in Python
    stepwise = run(stepper(), donor)
    for a, b in zip(kept, stepwise, strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_call_reuses_the_arguments_until_the_state_is_replaced() -> None:
    stepper = _stepper(ModelParams(n_flagella=10, bc="open"))
    assert isinstance(stepper, SBDF2)
    stepper.advance(3)
    kept = stepper._fused
    assert kept is not None
    stepper.advance(2)
    stepper.h  # noqa: B018  (reads change nothing)
    stepper.advance(4)
    assert stepper._fused is kept
    assert kept[0] is stepper._u
    state = stepper.get_state()
    stepper.set_state(state)
    assert stepper._fused is None
    stepper.advance(1)
    assert stepper._fused is not kept
    assert stepper._fused is not None
    assert stepper._fused[0] is stepper._u
