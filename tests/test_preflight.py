"""The start-up probe: its length, its verdicts and the bound it reports."""

from __future__ import annotations

import math

import numpy as np
import pytest

from metachron import preflight
from metachron.errors import ParameterError
from metachron.model import ArrayModel
from metachron.params import ModelParams
from metachron.schemes import get_scheme

CHAIN = ModelParams(n_flagella=3, bc="open")


def test_probe_length_spans_a_fifth_of_the_fastest_growth_time() -> None:
    model = ArrayModel(CHAIN)
    g_max = 1.0 / (1.0 - 0.4 * math.sqrt(2.0))  # chain of 3: lambda_max = sqrt 2
    assert float(np.max(model.gains)) == pytest.approx(g_max, rel=1e-12)
    assert preflight.probe_steps(model, 2e-3) == math.ceil(0.2 / (g_max * 2e-3))  # 44
    assert preflight.probe_steps(model, 1e-5) == preflight.MAX_PROBE_STEPS  # paper: 400
    assert preflight.probe_steps(model, 1e-2) == preflight.MIN_PROBE_STEPS  # 20


@pytest.mark.parametrize(("scheme", "expected"), [("sbdf2", 0.0122), ("paper", 0.0392)])
def test_verdicts_bracket_the_reported_bound(scheme: str, expected: float) -> None:
    model = ArrayModel(CHAIN)
    cls = get_scheme(scheme)
    h0 = model.initial_condition() * 1e5  # A = 1e-3: curvature 381
    assert not preflight.survives(cls, model, cls.default_dt, h0)
    scale = preflight.largest_surviving_scale(cls, model, cls.default_dt, h0)
    # measured: the largest accepted curvature is 4.6 (sbdf2, dt = 2e-3) and 15 (paper, 1e-5);
    # the bisection brackets it within a factor 2^(1/4)
    assert scale == pytest.approx(expected, rel=0.25)
    assert preflight.survives(cls, model, cls.default_dt, scale * h0)
    assert not preflight.survives(cls, model, cls.default_dt, 2.0**0.25 * scale * h0)
    # deterministic: the same verdict every time
    assert [preflight.survives(cls, model, cls.default_dt, 1.1 * scale * h0)
            for _ in range(3)].count(True) in (0, 3)


def test_saturated_and_small_states_pass(saturated_chain_state: np.ndarray) -> None:
    model = ArrayModel(CHAIN)
    cls = get_scheme("sbdf2")
    small = model.initial_condition()  # Eq. (4), A = 1e-8
    assert preflight.curvature(model, small) == pytest.approx(3.81e-3, rel=1e-3)
    assert preflight.survives(cls, model, 2e-3, small)
    assert preflight.check_initial_state(cls, model, 2e-3, small, from_amplitude=True) is None
    # the saturated beat (t = 60, curvature 1.27) passes with a margin: the largest accepted
    # multiple of it is 3.4 (0.34 of ten times it, to the bisection's factor 2^(1/4))
    sat = saturated_chain_state
    assert preflight.curvature(model, sat) == pytest.approx(1.27, rel=1e-2)
    assert preflight.survives(cls, model, 2e-3, sat)
    margin = 10.0 * preflight.largest_surviving_scale(cls, model, 2e-3, 10.0 * sat)
    assert margin == pytest.approx(3.4, rel=0.2)
    assert preflight.check_initial_state(cls, model, 2e-3, sat, from_amplitude=False) is None
    # the zero state stays exactly zero through the probe
    zero = cls(model, 2e-3, np.zeros(model.shape))
    zero.advance(preflight.probe_steps(model, 2e-3))
    assert np.abs(zero.h).max() == 0.0


def test_a_given_state_is_refused_by_name_with_its_curvature() -> None:
    model = ArrayModel(CHAIN)
    h0 = model.initial_condition() * 1e6
    with pytest.raises(ParameterError) as info:
        preflight.check_initial_state(get_scheme("sbdf2"), model, 2e-3, h0, from_amplitude=False)
    assert info.value.name == "initial_state"
    assert str(info.value).startswith("initial_state = 'max|h_xixi| = 3.81e+03' is not allowed")
    assert "or use a smaller dt" in str(info.value)


def test_non_finite_state_never_survives() -> None:
    model = ArrayModel(CHAIN)
    h0 = model.initial_condition()
    h0[0, 5] = np.inf
    assert not preflight.survives(get_scheme("sbdf2"), model, 2e-3, h0)
