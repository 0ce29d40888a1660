"""The physical frame that the fused SBDF2 kernel hands out (issue 21).

In the mode basis :func:`metachron.schemes.kernels.sbdf2_advance` computes ``h = P^{-1} u``
at every step for the cubic term, and leaves that of the final state to
:attr:`metachron.schemes.imex.SBDF2.h`. Exact answer: ``h`` is bit for bit the basis's own
``from_modes(u)`` whatever path set ``u`` (the kernel, the step-by-step start-up,
``set_state``, a write through ``u``), and the trajectory is bit for bit the step-by-step one.
"""

from __future__ import annotations

import numpy as np
import pytest

from metachron.ensemble import sample
from metachron.ensemble.spec import EnsembleSpec
from metachron.model import ArrayModel
from metachron.params import ModelParams
from metachron.schemes import embedding, get_scheme
from metachron.schemes.imex import SBDF2
from metachron.simulate import initial_phases, simulate

DT = 4e-3
#: Advance-call lengths, mixed with single steps and frame reads below.
CHUNKS = (1, 5, 3, 1, 7, 2, 5)

ARRAYS = [
    ModelParams(n_flagella=n, bc=bc) for n in (3, 10, 30, 100) for bc in ("open", "periodic")
] + [
    ModelParams(n_flagella=30, bc="open", coupling_range=3, eps=0.2),  # a dense basis
    ModelParams(n_flagella=30, bc="periodic", coupling_range=3, eps=0.2),
]


def _stepper(params: ModelParams, batch: int = 0) -> SBDF2:
    model = ArrayModel(params)
    h0 = model.initial_condition(initial_phases(params.seed, params.n_flagella))
    if batch:
        h0 = np.stack([h0 * (1.0 + 0.1 * b) for b in range(batch)])
    stepper = get_scheme("sbdf2")(model, DT, h0)
    assert isinstance(stepper, SBDF2)
    return stepper


def _label(params: ModelParams) -> str:
    return f"{params.n_flagella}-{params.bc}-R{params.coupling_range}"


def _modal(params: ModelParams) -> bool:
    return not embedding.applies(ArrayModel(params))


@pytest.mark.parametrize("params", ARRAYS, ids=_label)
def test_frame_is_from_modes_bit_for_bit_across_advance_calls(params: ModelParams) -> None:
    stepper = _stepper(params)
    reference = _stepper(params)  # step by step: every frame transformed in Python
    basis = stepper.model.basis
    modal = _modal(params)
    for i, n in enumerate(CHUNKS):
        if i == 3:  # a single Python-path step between kernel calls
            stepper.step()
            reference.step()
        stepper.advance(n)
        for _ in range(n):
            reference.step()
        h = stepper.h
        assert h.shape == (params.n_flagella, stepper.model.grid.n)
        np.testing.assert_array_equal(h, reference.h)
        if modal:  # (on the physical path u is derived from h)
            np.testing.assert_array_equal(h, basis.from_modes(stepper.u))
            np.testing.assert_array_equal(stepper.u, reference.u)


def test_frame_of_a_batch_is_each_members() -> None:
    stepper = _stepper(ModelParams(n_flagella=10, bc="open"), batch=3)
    for n in CHUNKS:
        stepper.advance(n)
        h = stepper.h
        assert h.shape == (3, 10, stepper.model.grid.n)
        np.testing.assert_array_equal(h, stepper.model.basis.from_modes(stepper.u))


@pytest.mark.parametrize("n_flagella", [10, 30, 100])
def test_frame_after_advance_takes_no_transform(monkeypatch: pytest.MonkeyPatch,
                                                n_flagella: int) -> None:
    params = ModelParams(n_flagella=n_flagella, bc="open")
    assert _modal(params)
    stepper = _stepper(params)
    stepper.advance(6)
    expected = stepper.model.basis.from_modes(stepper._u)

    def refuse(self: object, x: np.ndarray) -> np.ndarray:
        raise AssertionError("h transformed the state again")

    monkeypatch.setattr(type(stepper.model.basis), "from_modes", refuse)
    np.testing.assert_array_equal(stepper.h, expected)
    stepper.advance(5)  # the kernel starts from the frame and leaves the next one
    assert np.isfinite(stepper.h).all()


def test_the_frame_handed_out_is_the_callers() -> None:
    stepper = _stepper(ModelParams(n_flagella=10, bc="open"))
    stepper.advance(6)
    kept = stepper.h
    before = kept.copy()
    kept[:] = np.nan  # the caller's array: the stepper's frame is untouched
    again = stepper.h
    np.testing.assert_array_equal(again, before)
    stepper.advance(5)  # and the stepper does not write into an array it handed out
    np.testing.assert_array_equal(again, before)
    assert not np.array_equal(stepper.h, before)


@pytest.mark.parametrize("params", [p for p in ARRAYS if _modal(p)], ids=_label)
def test_frame_follows_set_state(params: ModelParams) -> None:
    stepper, other = _stepper(params), _stepper(params)
    stepper.advance(12)
    other.advance(3)
    saved = other.get_state()
    stepper.h  # noqa: B018  (the frame of the state being replaced)
    stepper.set_state(saved)  # a checkpoint restore
    np.testing.assert_array_equal(stepper.h, other.h)
    np.testing.assert_array_equal(stepper.h, stepper.model.basis.from_modes(saved["u"]))
    stepper.advance(4)
    other.advance(4)
    np.testing.assert_array_equal(stepper.h, other.h)


def test_frame_follows_a_write_through_u() -> None:
    stepper = _stepper(ModelParams(n_flagella=10, bc="open"))
    stepper.advance(6)
    stepper.u[0, 3] += 1e-3  # the live modal state, written in place
    h = stepper.h
    np.testing.assert_array_equal(h, stepper.model.basis.from_modes(stepper.u))
    stepper.u = stepper.u * 2.0  # and a new one
    np.testing.assert_array_equal(stepper.h, stepper.model.basis.from_modes(stepper.u))


def _recompute_frames(monkeypatch: pytest.MonkeyPatch) -> None:
    """SBDF2.h as before the frame cache: the basis transforms ``u`` at every read."""
    original = SBDF2.h

    def recomputed(self: SBDF2) -> np.ndarray:
        if self._started_ring() is not None:
            return original.fget(self)  # type: ignore[attr-defined, no-any-return]
        return self.model.basis.from_modes(self._u)

    monkeypatch.setattr(SBDF2, "h", property(recomputed))


@pytest.mark.parametrize("bc", ["open", "periodic"])
def test_simulate_frames_equal_recomputed_frames(monkeypatch: pytest.MonkeyPatch,
                                                 bc: str) -> None:
    params = ModelParams(n_flagella=10, bc=bc)
    cached = simulate(params, 3.0, dt=DT, record_every=5 * DT)
    _recompute_frames(monkeypatch)
    recomputed = simulate(params, 3.0, dt=DT, record_every=5 * DT)
    assert cached.h.shape == recomputed.h.shape == (151, 10, cached.xi.size)
    np.testing.assert_array_equal(cached.h, recomputed.h)


def test_ensemble_sample_equals_recomputed_frames(monkeypatch: pytest.MonkeyPatch) -> None:
    spec = EnsembleSpec(n_flagella=(10,), bcs=("open",), samples=1, t_max=6.0,
                        master_seed=0).sample_specs()[0]
    cached = sample.simulate_sample(spec).dataset
    _recompute_frames(monkeypatch)
    recomputed = sample.simulate_sample(spec).dataset
    for key in ("state", "steps", "tau_s", "omega", "winding_number", "chevron_index"):
        assert cached.attrs[key] == recomputed.attrs[key] or (
            np.isnan(cached.attrs[key]) and np.isnan(recomputed.attrs[key])), key
    for name in cached.data_vars:
        np.testing.assert_array_equal(cached[name].values, recomputed[name].values)
