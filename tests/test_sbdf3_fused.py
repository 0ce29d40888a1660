"""The fused SBDF3: its compiled mode-basis loop against its step, and its physical path."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from metachron import transforms
from metachron.io import read_checkpoint
from metachron.model import ArrayModel
from metachron.params import ModelParams
from metachron.schemes import embedding
from metachron.schemes.imex import SBDF3
from metachron.simulate import initial_phases, simulate

DT = 1e-2


_SATURATED: dict[ModelParams, np.ndarray] = {}


def _stepper(params: ModelParams, *, embed: bool = False, batch: int = 0,
             saturated: bool = True) -> SBDF3:
    """SBDF3 at dt = 1e-2 from the saturated beat of ``params``: the state after 500 modal
    steps (t = 5) from the initial condition, whose amplitude has grown from 4e-3 to ~3.5,
    so that the cubic term weighs in every step (from the small initial state it is ~1e-8
    of the right-hand side, below its rounding)."""
    model = ArrayModel(params)
    h0 = model.initial_condition(initial_phases(params.seed, params.n_flagella))
    if saturated:
        if params not in _SATURATED:
            start = SBDF3(model, DT, h0, embed=False)
            start.advance(500)
            _SATURATED[params] = start.h
        h0 = _SATURATED[params]
    if batch:
        h0 = np.stack([h0 * (1.0 + 0.1 * b) for b in range(batch)])
    return SBDF3(model, DT, h0, embed=embed)


#: Arrays whose bases use each transform code of the fused kernel (with embed=False the
#: rings of 64 and the chain of 131, which the physical path would take, stay modal).
MODAL = [
    (ModelParams(n_flagella=10, bc="open"), transforms.DENSE),
    (ModelParams(n_flagella=30, bc="periodic"), transforms.DENSE),
    (ModelParams(n_flagella=30, bc="open", coupling_range=2, eps=0.3), transforms.DENSE),
    (ModelParams(n_flagella=64, bc="periodic"), transforms.HARTLEY),
    (ModelParams(n_flagella=65, bc="periodic"), transforms.HARTLEY_FOLDED),
    (ModelParams(n_flagella=100, bc="open"), transforms.DST1_FOLDED),
    (ModelParams(n_flagella=131, bc="open"), transforms.DST1),
]


def _label(case: tuple[ModelParams, int]) -> str:
    p = case[0]
    return f"{p.n_flagella}-{p.bc}-R{p.coupling_range}"


@pytest.mark.parametrize("case", MODAL, ids=_label)
def test_advance_equals_steps_to_the_bit(case: tuple[ModelParams, int]) -> None:
    params, code = case
    fused, stepped = _stepper(params), _stepper(params)
    assert fused.model.basis.transform_code == code
    for chunk in (1, 2, 7, 5):  # the two start-up steps inside the first calls
        fused.advance(chunk)
        for _ in range(chunk):
            stepped.step()
        np.testing.assert_array_equal(fused.u, stepped.u)
    assert fused._fused is not None  # (the compiled loop ran)
    for key, value in stepped.get_state().items():
        np.testing.assert_array_equal(fused.get_state()[key], value, err_msg=key)


@pytest.mark.parametrize("case", MODAL[::3], ids=_label)
def test_step_is_the_numpy_rule_to_the_bit(case: tuple[ModelParams, int]) -> None:
    """The compiled right-hand side rounds as the former numpy step did (so the fused loop,
    equal to the step, reproduces the results of before it)."""
    stepper = _stepper(case[0])
    stepper.advance(4)
    u, (u1, u2), (n1, n2) = stepper.u.copy(), stepper.u_hist, stepper.n_hist
    g_dt = stepper.dt * stepper.model.gains[:, None]
    n_hat = stepper.model.modal_nonlinear(u)
    rhs = 18.0 * u - 9.0 * u1 + 2.0 * u2
    rhs += 6.0 * g_dt * (3.0 * n_hat - 3.0 * n1 + n2)
    assert stepper._solver is not None
    expected = stepper._solver.apply(rhs)
    stepper.step()
    np.testing.assert_array_equal(stepper.u, expected)


@pytest.mark.parametrize("case", MODAL[::3], ids=_label)
def test_frame_is_the_transform_of_u(case: tuple[ModelParams, int]) -> None:
    stepper = _stepper(case[0])
    stepper.advance(9)
    view, flagella_last = stepper.physical_view()
    assert not flagella_last
    assert not view.flags.writeable
    expected = stepper.model.basis.from_modes(stepper._u)
    np.testing.assert_array_equal(view, expected)
    np.testing.assert_array_equal(stepper.h, expected)
    stepper.advance(0)  # (no steps: the frame stays)
    np.testing.assert_array_equal(stepper.physical_view()[0], expected)


def test_batched_advance_equals_steps() -> None:
    params = ModelParams(n_flagella=30, bc="open")
    fused, stepped = _stepper(params, batch=2), _stepper(params, batch=2)
    fused.advance(6)
    for _ in range(6):
        stepped.step()
    assert fused.u.shape == (2, 30, fused.model.grid.n)
    np.testing.assert_array_equal(fused.u, stepped.u)
    np.testing.assert_array_equal(fused.h, stepped.model.basis.from_modes(stepped.u))


@pytest.mark.parametrize("at", [1, 2, 8])
def test_modal_resume_is_bit_identical(at: int) -> None:
    """A checkpoint in the start-up (1), right after it (2) or mid-run (8) resumes as the
    uninterrupted run, the rest done by the fused loop."""
    params = ModelParams(n_flagella=50, bc="periodic")
    run = _stepper(params)
    run.advance(at)
    saved = run.get_state()
    run.advance(11)
    resumed = _stepper(params)
    resumed.advance(3)  # (a state of its own, replaced)
    resumed.set_state(saved)
    resumed.advance(11)
    np.testing.assert_array_equal(resumed.u, run.u)
    np.testing.assert_array_equal(resumed.h, run.h)


def test_writing_u_drops_the_frame() -> None:
    stepper = _stepper(ModelParams(n_flagella=10, bc="open"))
    stepper.advance(6)
    stepper.u[0, 3] += 1e-3  # the live modal state, written in place
    np.testing.assert_array_equal(stepper.h, stepper.model.basis.from_modes(stepper.u))
    other = _stepper(ModelParams(n_flagella=10, bc="open"))
    other.set_state(stepper.get_state())
    stepper.advance(4)
    for _ in range(4):
        other.step()
    np.testing.assert_array_equal(stepper.u, other.u)


def test_disorder_keeps_the_step_by_step_path() -> None:
    stepper = _stepper(ModelParams(n_flagella=10, bc="open", freq_spread=0.05, seed=3))
    assert stepper._transform is None
    stepper.advance(5)
    assert stepper._fused is None
    assert stepper.is_finite()


#: Arrays of the physical path: a ring of 7-smooth length, a corrected ring, two chains.
PHYSICAL = [ModelParams(n_flagella=100, bc="periodic"),
            ModelParams(n_flagella=201, bc="periodic"),
            ModelParams(n_flagella=128, bc="open"),
            ModelParams(n_flagella=200, bc="open")]


@pytest.mark.parametrize("params", PHYSICAL, ids=lambda p: f"{p.n_flagella}-{p.bc}")
def test_physical_path_agrees_with_the_modal_path(params: ModelParams) -> None:
    """Saturated beating, the ring solve against the mode transform: each step's solves
    differ by round-off (after 10 steps measured 5-8e-13 of max|h|; a wrong coefficient would
    show at O(dt)), which adds up about linearly in the number of steps, to 1.5-2.6e-11
    after 400 steps (t = 4); SBDF2 at dt = 4e-3 measured 2-3e-13 after 10 steps, 0.8-1.4e-11
    after 400 from the small initial beat."""
    assert embedding.applies(ArrayModel(params))
    physical, modal = _stepper(params, embed=True), _stepper(params)
    for steps, tol in ((10, 2e-12), (390, 1e-10)):
        physical.advance(steps)
        modal.advance(steps)
        assert physical._started_ring() is not None
        assert modal._started_ring() is None
        h_modal = modal.h
        scale = np.abs(h_modal).max()
        assert scale > 2.5  # saturated beating
        assert np.abs(physical.h - h_modal).max() <= tol * scale
    u_modal = modal.u
    assert np.abs(physical.u - u_modal).max() <= 1e-10 * np.abs(u_modal).max()
    view, flagella_last = physical.physical_view()
    assert flagella_last
    assert not view.flags.writeable
    np.testing.assert_array_equal(view, physical.h.T)


def test_physical_resume_is_bit_identical() -> None:
    params = ModelParams(n_flagella=201, bc="periodic")
    run = _stepper(params, embed=True)
    run.advance(7)
    saved = run.get_state()
    assert set(saved) == set(embedding.SBDF3_STATE_KEYS)
    run.advance(9)
    resumed = _stepper(params, embed=True)
    resumed.set_state(saved)
    resumed.advance(4)
    for _ in range(5):
        resumed.step()
    np.testing.assert_array_equal(resumed.h, run.h)
    assert resumed.is_finite()
    with pytest.raises(ValueError, match="embedded path"):
        _stepper(params).set_state(saved)


@pytest.mark.parametrize("at", [1, 2])
def test_physical_resume_from_a_modal_start_up_checkpoint(at: int) -> None:
    """A checkpoint taken in the start-up (modal keys) enters the physical path as the
    uninterrupted run does."""
    params = ModelParams(n_flagella=128, bc="open")
    run = _stepper(params, embed=True)
    run.step()
    saved = run.get_state() if at == 1 else None
    run.step()
    if saved is None:
        saved = run.get_state()  # already physical after the second start-up step
    run.advance(6)
    resumed = _stepper(params, embed=True)
    resumed.set_state(saved)
    resumed.advance(6 + (2 - at))
    np.testing.assert_array_equal(resumed.h, run.h)


def test_physical_state_of_a_batch() -> None:
    params = ModelParams(n_flagella=100, bc="periodic")
    physical, modal = _stepper(params, embed=True, batch=2), _stepper(params, batch=2)
    physical.advance(20)
    modal.advance(20)
    assert physical.physical_view()[1] is False  # a batch: the copy of h, not flagella last
    scale = np.abs(modal.h).max()
    assert np.abs(physical.h - modal.h).max() <= 3e-12 * scale


@pytest.mark.parametrize("params", [ModelParams(n_flagella=100, bc="periodic"),
                                    ModelParams(n_flagella=30, bc="open")],
                         ids=["physical", "modal"])
def test_interrupted_run_resumes_bit_identically(params: ModelParams, tmp_path: Path) -> None:
    """Through the time loop and its checkpoint file: a run to t = 2 resumed to t = 3 equals
    the run to t = 3 (the checkpoint holds the physical path's keys, or the modal ones)."""
    whole = simulate(params, 3.0, scheme="sbdf3", dt=DT, record_every=0.1)
    ckpt = tmp_path / "run.checkpoint.npz"
    simulate(params, 2.0, scheme="sbdf3", dt=DT, record_every=0.1, checkpoint=ckpt,
             checkpoint_every=1.0)
    _, arrays = read_checkpoint(ckpt)
    keys = {k.removeprefix("stepper.") for k in arrays if k.startswith("stepper.")}
    physical = embedding.applies(ArrayModel(params))
    assert keys == (set(embedding.SBDF3_STATE_KEYS) if physical
                    else {"u", "u_hist0", "u_hist1", "n_hist0", "n_hist1"})
    resumed = simulate(params, 3.0, scheme="sbdf3", dt=DT, record_every=0.1, checkpoint=ckpt,
                       checkpoint_every=1.0, resume=True)
    assert resumed.diagnostics["resumed_from_step"] == 200
    assert resumed.steps == whole.steps == 300
    assert np.array_equal(resumed.h, whole.h)


def test_ensemble_samples_select_the_default_schemes_states() -> None:
    """``--scheme sbdf3 --dt 0.01``: the same state, winding number and chevron index as the
    default sbdf2 at 4e-3 (the whole 1000-sample ensemble agrees in all 1000:
    docs/benchmarks.md), with 2.5x fewer steps; omega within sbdf2's own O(dt^2) error
    (1.3-1.6e-4 relative against sbdf2 at 1e-3), 2.5e-4 at most over the 1000."""
    from metachron.ensemble import EnsembleSpec
    from metachron.ensemble.sample import compute_sample

    # chevrons, in phase, metachronal with n = 1 and n = -1
    for n, bc, k in ((10, "open", 0), (30, "open", 0), (30, "periodic", 0), (30, "periodic", 6),
                     (30, "periodic", 12)):
        runs = []
        for scheme, dt in (("sbdf2", 4e-3), ("sbdf3", 1e-2)):
            spec = EnsembleSpec(n_flagella=(n,), bcs=(bc,), samples=k + 1, master_seed=0,
                                scheme=scheme, dt=dt).sample_specs()[k]
            runs.append(compute_sample(spec).attrs)
        default, fast = runs
        for key in ("state", "winding_number", "chevron_index", "converged"):
            assert str(fast[key]) == str(default[key]), (n, bc, k, key)
        assert abs(fast["omega"] / default["omega"] - 1.0) < 2.5e-4
        assert abs(fast["tau_s"] - default["tau_s"]) < 3e-5
        assert fast["steps"] < 0.45 * default["steps"]
