"""Property-based fault injection over the parameter space (hypothesis).

Any ``ModelParams`` + ``RunSettings`` (scheme, dt) a user can give is either refused up front
with a :class:`ParameterError` naming a field, or runs a few steps of its scheme without NaN.
The draws cover the whole accepted amplitude range, so an initial state too large for the
scheme must be refused by the start-up probe (:mod:`metachron.preflight`).
tests/test_params.py checks the model alone (valid draws, sbdf2); here the draws include
invalid values of every field and every scheme. A blow-up is never silent: with any accepted
amplitude, a run ends finite or stops with :class:`SimulationBlowUp` giving the time, dt, the
parameters and the advice to reduce dt. See docs/reliability.md.
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from metachron.config import RunSettings
from metachron.errors import ParameterError, SimulationBlowUp
from metachron.params import ModelParams, max_coupling
from metachron.schemes import get_scheme, scheme_names
from metachron.simulate import simulate

NAN, INF = math.nan, math.inf
WILD = st.sampled_from([NAN, INF, -INF, 0.0, -1.0, 1e308, -1e308, 1e-300])
FIELD_NAMES = {f.name for f in dataclasses.fields(ModelParams)} | {
    f.name for f in dataclasses.fields(RunSettings)} | {"initial_state"}
STEPS = 12


VALID: dict[str, st.SearchStrategy[Any]] = {
    "n_flagella": st.integers(1, 5),
    "bc": st.sampled_from(["periodic", "open"]),
    "n_intervals": st.integers(8, 40),
    "length": st.floats(2.0, 30.0),
    "eps": st.floats(0.0, 0.999),  # a fraction of the bound 1/lambda_max (see _build)
    "c": st.floats(0.05, 5.0),
    "seed": st.integers(0, 2**63 - 1),
    "coupling_range": st.sampled_from([1, 1, 1, 2, 3]),  # R > N_c // 2 is refused
    "coupling_decay": st.floats(0.0, 10.0),
    # log-uniform over the whole range ModelParams accepts, (0, 1e3], and, twice as often,
    # over amplitudes that can run (above ~1e-5 most grids are refused by the probe)
    "amplitude": st.one_of(st.floats(-12.0, 3.0), st.floats(-12.0, -6.0),
                           st.floats(-12.0, -6.0)).map(lambda e: 10.0**e),
    "scheme": st.sampled_from(scheme_names()),
    "dt": st.one_of(st.none(), st.none(), st.floats(1e-7, 0.02)),
}
BAD: dict[str, st.SearchStrategy[Any]] = {
    "n_flagella": st.sampled_from([0, -2, 2.5, 10**6, NAN, "3", True, None]),
    "bc": st.sampled_from(["ring", "", None, 1]),
    "n_intervals": st.sampled_from([0, 3, 10**5]),  # dx = L / n_intervals
    "length": st.one_of(WILD, st.sampled_from(["12", None, True])),
    "eps": st.one_of(st.floats(1.0, 3.0), st.sampled_from([-0.1, NAN, INF, "0.4", None])),
    "c": st.one_of(WILD, st.sampled_from([5e3, "1.5", None])),
    "seed": st.sampled_from([-1, 2**63, 1.5, "0", NAN, None]),
    "coupling_range": st.sampled_from([0, -1, 10**6, 1.5, True]),
    "coupling_decay": st.sampled_from([-1.0, 11.0, NAN, INF, "1"]),
    "amplitude": st.sampled_from([0.0, -1e-8, 1e4, NAN, INF, "1e-8", None]),
    "scheme": st.sampled_from(["rk4", "", None, 3, ["sbdf2"]]),
    "dt": st.one_of(WILD, st.sampled_from([0.5, "0.002", True])),
}


@st.composite
def user_input(draw: st.DrawFn) -> tuple[dict[str, Any], dict[str, Any]]:
    """Raw model fields and run fields, none, one or two of them invalid."""
    corrupt = draw(st.one_of(st.just(frozenset()),
                             st.frozensets(st.sampled_from(sorted(BAD)), min_size=1,
                                           max_size=2)))
    v = {name: draw(BAD[name] if name in corrupt else VALID[name]) for name in VALID}
    n_int, length = v.pop("n_intervals"), v["length"]
    v["dx"] = length / n_int if isinstance(length, float) and math.isfinite(length) and n_int \
        else 0.15
    run = {"scheme": v.pop("scheme"), "dt": v.pop("dt"), "t_end": 1.0}
    if v["coupling_range"] == 1 and "coupling_decay" not in corrupt:
        del v["coupling_decay"]
    return v, run


def _build(model: dict[str, Any]) -> ModelParams:
    """ModelParams with ``eps`` given as a fraction of its bound (the bound depends on N_c)."""
    fields = dict(model)
    fraction = fields.pop("eps")
    try:
        with np.errstate(all="ignore"):
            bound = max_coupling(fields["n_flagella"], fields["bc"],
                                 fields.get("coupling_range", 1),
                                 fields.get("coupling_decay", 1.0))
    except Exception:  # a field the bound cannot use: ModelParams below names it
        bound = 0.5
    eps = fraction * (3.0 if math.isinf(bound) else bound) if isinstance(fraction, float) \
        else fraction
    return ModelParams(**fields, eps=eps)


def _check_case(case: tuple[dict[str, Any], dict[str, Any]]) -> bool:
    """Run one drawn input: refused with a one-line error naming a field, or finite.

    Returns whether the input was accepted.
    """
    model, run = case
    try:
        params = _build(model)
        settings_ = RunSettings(**run)
        dt = settings_.resolved_dt
        result = simulate(params, STEPS * dt, scheme=settings_.scheme, dt=dt,
                          record_every=dt)
    except ParameterError as exc:
        refused: ParameterError | None = exc
    else:
        refused = None
    if refused is not None:
        assert refused.name.strip("[]").split(".")[-1] in FIELD_NAMES | {"t_end"}, refused
        assert "\n" not in str(refused)
        assert str(refused).startswith(f"{refused.name} = ")
        return False
    assert result.steps == STEPS
    assert result.h.shape == (STEPS + 1, params.n_flagella, params.n_intervals)
    assert np.isfinite(result.h).all()
    return True


def test_accepted_input_runs_without_nan_or_is_refused_up_front() -> None:
    """The property over 150 derandomized draws (plus two examples), which must exercise both
    outcomes: between 10 % and 90 % of them accepted. Self-contained: the outcomes are
    collected in this test, so it holds in any order and under ``-k`` selection."""
    outcomes: list[bool] = []

    @settings(max_examples=150, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow])
    @given(user_input())
    @example(({"n_flagella": 2, "bc": "open", "length": 12.0, "dx": 0.15, "eps": 0.5,
               "c": 1.5, "seed": 0, "coupling_range": 1, "amplitude": 1e-3},
              {"scheme": "paper", "dt": 1e-5, "t_end": 1.0}))
    @example(({"n_flagella": 3, "bc": "periodic", "length": 12.0, "dx": 0.15, "eps": 0.9,
               "c": 1.5, "seed": 0, "coupling_range": 1, "amplitude": 1e3},
              {"scheme": "sbdf3", "dt": None, "t_end": 1.0}))
    def check(case: tuple[dict[str, Any], dict[str, Any]]) -> None:
        outcomes.append(_check_case(case))

    check()
    assert len(outcomes) >= 100
    share = sum(outcomes) / len(outcomes)
    assert 0.1 < share < 0.9, share


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(scheme=st.sampled_from(scheme_names()), log_amplitude=st.floats(-12.0, 3.0),
       n=st.integers(1, 4), bc=st.sampled_from(["periodic", "open"]))
def test_no_silent_nan_for_any_accepted_amplitude(scheme: str, log_amplitude: float, n: int,
                                                  bc: str) -> None:
    params = ModelParams(n_flagella=n, bc=bc, amplitude=10.0**log_amplitude)
    dt = get_scheme(scheme).default_dt
    refused: ParameterError | None = None
    try:
        result = simulate(params, 200 * dt, scheme=scheme, dt=dt, record_every=dt)
    except ParameterError as exc:  # refused up front by the start-up probe
        refused = exc
    except SimulationBlowUp as exc:  # or stopped with the time, dt, parameters and advice
        message = str(exc)
        assert message.startswith("the solution became non-finite by t = ")
        assert f"dt = {dt:g}" in message
        assert repr(params) in message
        assert message.endswith("try a smaller dt")
        return
    if refused is not None:
        assert refused.name == "amplitude"
        assert f"for {scheme} at dt = {dt:g}" in str(refused)
        return
    assert np.isfinite(result.h).all()


@pytest.mark.parametrize(("scheme", "expected"), [("sbdf2", 1.22e-5), ("sbdf3", 9.31e-6),
                                                   ("imex-euler", 2.09e-5), ("paper", 3.92e-5)])
def test_large_accepted_amplitude_is_refused_up_front(scheme: str, expected: float) -> None:
    # Eq. (4) with A = 1e-3 on L = 12 has curvature 380, far above the saturated beat's ~1.2
    params = ModelParams(n_flagella=3, bc="open", amplitude=1e-3)
    dt = get_scheme(scheme).default_dt
    with pytest.raises(ParameterError) as info:
        simulate(params, 200 * dt, scheme=scheme, dt=dt)
    assert info.value.name == "amplitude"
    match = re.search(r"must be <= ([0-9.e+-]+) for ", str(info.value))
    assert match is not None, info.value
    bound = float(match.group(1))
    assert bound == pytest.approx(expected, rel=0.25)  # the bounds measured for the benchmarks
    # the stated bound is accepted and runs 200 steps (400 for the paper scheme) finite
    steps = 400 if scheme == "paper" else 200
    result = simulate(params.replace(amplitude=bound), steps * dt, scheme=scheme, dt=dt)
    assert np.isfinite(result.final_state).all()
    # and twice the bound is refused (the bisection brackets it within a factor 2^(1/4))
    with pytest.raises(ParameterError):
        simulate(params.replace(amplitude=2 * bound), steps * dt, scheme=scheme, dt=dt)
