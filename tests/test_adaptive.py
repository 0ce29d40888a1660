"""Step-size control: the variable-step SBDF2 rule, its error estimate and what it delivers."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from metachron.errors import ParameterError
from metachron.model import ArrayModel
from metachron.params import ModelParams
from metachron.schemes import get_scheme
from metachron.schemes.adaptive import (
    AdaptiveSBDF2,
    milne_factor,
    quadratic_extrapolation,
    vsbdf2_coefficients,
)
from metachron.simulate import simulate

DT = 0.05


@pytest.mark.parametrize("w", [0.5, 1.0, 2.0, 0.3])
def test_variable_step_rule_is_exact_for_quadratics(w: float) -> None:
    # a u(t+h) - c0 u(t) + c1 u(t-h1) = h u'(t+h) for u = 1 + 2t + 3t^2 (second order),
    # and 2 N(t) ... extrapolated with weights e0, e1 exactly for linear N
    a, c0, c1, e0, e1 = vsbdf2_coefficients(w)
    h1 = 0.37
    h = w * h1
    t = 0.8
    u = lambda s: 1.0 + 2.0 * s + 3.0 * s * s  # noqa: E731
    du = lambda s: 2.0 + 6.0 * s  # noqa: E731
    assert a * u(t + h) - c0 * u(t) + c1 * u(t - h1) == pytest.approx(h * du(t + h), rel=1e-13)
    assert e0 * du(t) - e1 * du(t - h1) == pytest.approx(du(t + h), rel=1e-13)


def test_variable_step_rule_is_fixed_step_sbdf2_at_equal_steps() -> None:
    assert vsbdf2_coefficients(1.0) == (1.5, 2.0, 0.5, 2.0, 1.0)  # SBDF2 divided by 2


@pytest.mark.parametrize(("h", "h1", "h2"), [(1.0, 1.0, 1.0), (0.5, 1.0, 1.0), (2.0, 1.0, 0.5)])
def test_milne_factor_from_the_error_constants(h: float, h1: float, h2: float) -> None:
    # on u = t^3 / 6 with exact history the formula's error is c, the extrapolation's p
    t = 1.3
    u = lambda s: s**3 / 6.0  # noqa: E731
    w = h / h1
    a, c0, c1, _, _ = vsbdf2_coefficients(w)
    solution = (c0 * u(t) - c1 * u(t - h1) + h * (t + h) ** 2 / 2.0) / a
    c = solution - u(t + h)
    p = quadratic_extrapolation(np.array(u(t)), np.array(u(t - h1)),
                                np.array(u(t - h1 - h2)), h, h1, h2) - u(t + h)
    assert milne_factor(h, h1, h2) == pytest.approx(c / (c - p), rel=1e-12)
    if h == h1 == h2:
        assert milne_factor(h, h1, h2) == pytest.approx(2.0 / 11.0, rel=1e-14)


def test_quadratic_extrapolation_is_exact_for_quadratics() -> None:
    u = lambda s: 2.0 - s + 0.5 * s * s  # noqa: E731
    got = quadratic_extrapolation(np.array(u(1.0)), np.array(u(0.7)), np.array(u(0.2)), 0.4,
                                  0.3, 0.5)
    assert float(got) == pytest.approx(u(1.4), rel=1e-13)


@functools.lru_cache(maxsize=1)
def saturated_ring() -> tuple[ArrayModel, np.ndarray]:
    """A ring of 10 beating at saturation (t = 20 from random phases)."""
    model = ArrayModel(ModelParams(n_flagella=10))
    h0 = model.initial_condition(np.random.default_rng(2).uniform(0, 2 * np.pi, 10))
    warm = get_scheme("sbdf2")(model, 1e-3, h0)
    warm.advance(20000)
    return model, warm.h


def fine_states(model: ArrayModel, h_start: np.ndarray, h: float, count: int) -> list[np.ndarray]:
    """Modal states at ``t = 0, h, .., (count - 1) h`` from sbdf2 with ``h / 64`` steps."""
    fine = get_scheme("sbdf2")(model, h / 64, h_start)
    states = [fine.u.copy()]
    for _ in range(count - 1):
        fine.advance(64)
        states.append(fine.u.copy())
    return states


@pytest.mark.parametrize("level", [4, 5])
def test_error_estimate_tracks_the_true_local_error(level: int) -> None:
    # exact history u(t-2h), u(t-h), u(t); the estimate of the step to t+h against the true
    # error of that step (from a fine run)
    model, h_start = saturated_ring()
    h = DT / 2**level
    states = fine_states(model, h_start, h, 4)
    errors = []
    for lvl, hh in ((level, h), (level + 1, h / 2)):
        sts = states if lvl == level else fine_states(model, h_start, hh, 4)
        stepper = AdaptiveSBDF2(model, DT, model.basis.from_modes(sts[2]))
        control = np.zeros(sts[2].shape)
        control.flat[:5] = [lvl, 0, 0, hh, hh]
        stepper.set_state({
            "u": sts[2], "u_hist0": sts[1], "u_hist1": sts[0], "control": control,
            "n_hat": model.modal_nonlinear(sts[2]), "n_prev": model.modal_nonlinear(sts[1])})
        new, estimate = stepper.error_estimate(lvl)
        true = float(np.linalg.norm(new - sts[3]))
        assert 0.5 < float(estimate) / true < 2.0
        errors.append(float(estimate))
    assert 6.0 < errors[0] / errors[1] < 10.0  # third order: halving h divides it by 8


def test_tolerance_reached_on_a_short_run() -> None:
    # saturated ring of 10 over t = 2 (about two beats) against sbdf2 at dt = 1e-4
    model, h_start = saturated_ring()
    ref = get_scheme("sbdf2")(model, 1e-4, h_start)
    ref.advance(20000)
    errors, substeps = {}, {}
    for rtol in (1e-5, 1e-6):
        stepper = AdaptiveSBDF2(model, DT, h_start, rtol=rtol)
        stepper.advance(40)
        errors[rtol] = float(np.linalg.norm(stepper.h - ref.h) / np.linalg.norm(ref.h))
        substeps[rtol] = stepper.substeps
    # measured: 1.3e-3 and 3.2e-4; global error ~ h^2 ~ rtol^(2/3)
    assert errors[1e-5] < 2e-3
    assert errors[1e-6] < 5e-4
    assert 3.0 < errors[1e-5] / errors[1e-6] < 6.0
    fixed = get_scheme("sbdf2")(model, 2e-3, h_start)
    fixed.advance(1000)
    fixed_error = float(np.linalg.norm(fixed.h - ref.h) / np.linalg.norm(ref.h))
    # rtol = 1e-5: fewer steps than the fixed default, error within 4x of its 4.2e-4
    assert substeps[1e-5] < 700 < 1000
    assert errors[1e-5] < 4.0 * fixed_error


def test_resumes_bit_identically() -> None:
    model, h_start = saturated_ring()
    whole = AdaptiveSBDF2(model, DT, h_start, rtol=1e-5)
    whole.advance(6)
    part = AdaptiveSBDF2(model, DT, h_start, rtol=1e-5)
    part.advance(3)
    resumed = AdaptiveSBDF2(model, DT, h_start, rtol=1e-5)
    resumed.set_state(part.get_state())
    resumed.advance(3)
    assert np.array_equal(resumed.u, whole.u)
    assert (resumed.substeps, resumed.rejected) == (whole.substeps, whole.rejected)


def test_simulate_records_on_the_loop_grid() -> None:
    # from Eq. 4 through the growth to saturation; measured deviation from sbdf2 at
    # dt = 2.5e-4: 7.1e-3 of the amplitude at t = 3 (fixed dt = 2e-3: 1.5e-3, 1500 steps
    # against the controller's 808)
    params = ModelParams(n_flagella=6, seed=4)
    adaptive = simulate(params, 3.0, scheme="sbdf2-adaptive", record_every=0.1)
    fine = simulate(params, 3.0, scheme="sbdf2", dt=2.5e-4, record_every=0.1)
    np.testing.assert_allclose(adaptive.times, fine.times, rtol=0, atol=1e-12)
    assert adaptive.steps == 60  # loop steps of dt = 0.05
    scale = np.abs(fine.h[-1]).max()
    np.testing.assert_allclose(adaptive.h[-1], fine.h[-1], rtol=0, atol=1e-2 * scale)


@pytest.mark.parametrize("rtol", [0.0, -1e-6, 0.2, float("nan")])
def test_bad_rtol_is_refused(rtol: float) -> None:
    model, h_start = saturated_ring()
    with pytest.raises(ParameterError, match="rtol"):
        AdaptiveSBDF2(model, DT, h_start, rtol=rtol)


def test_any_loop_step_is_accepted_and_sub_steps_are_capped() -> None:
    model, h_start = saturated_ring()
    assert AdaptiveSBDF2.stability_limit(model) == float("inf")
    stepper = AdaptiveSBDF2(model, 1.0, h_start)
    assert stepper.dt / 2**stepper.min_level == 0.015625  # the largest dt / 2^j <= 0.02
    stepper.advance(1)
    assert stepper.is_finite()
