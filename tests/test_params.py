"""Validation of the model parameters of Eq. (1) (metachron.params.ModelParams)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from metachron.coupling import adjacency
from metachron.errors import ParameterError
from metachron.model import ArrayModel
from metachron.params import EXTENSIONS, MAX_FLAGELLA, MAX_INTERVALS, ModelParams, max_coupling
from metachron.schemes import get_scheme

NAN, INF = float("nan"), float("inf")


def test_defaults_are_the_papers() -> None:
    p = ModelParams()
    assert (p.c, p.eps, p.dx, p.amplitude) == (1.5, 0.4, 0.15, 1e-8)
    assert p.length == 12.0
    assert p.n_intervals == 80
    assert p.bc == "periodic"


# (field, value, extra fields): each must be refused with a message naming field and value
INVALID: list[tuple[str, Any, dict[str, Any]]] = [
    ("n_flagella", 0, {}),
    ("n_flagella", -3, {}),
    ("n_flagella", 2.5, {}),
    ("n_flagella", "10", {}),
    ("n_flagella", True, {}),
    ("n_flagella", None, {}),
    ("n_flagella", NAN, {}),
    ("n_flagella", INF, {}),
    ("n_flagella", MAX_FLAGELLA + 1, {}),
    ("bc", "ring", {}),
    ("bc", "", {}),
    ("bc", None, {}),
    ("bc", 1, {}),
    ("c", 0.0, {}),
    ("c", -1.5, {}),
    ("c", NAN, {}),
    ("c", INF, {}),
    ("c", True, {}),
    ("c", "1.5", {}),
    ("c", None, {}),
    ("eps", -0.1, {}),
    ("eps", 0.5, {"bc": "periodic"}),
    ("eps", 0.7, {"bc": "periodic"}),
    ("eps", 0.5, {"bc": "periodic", "n_flagella": 1}),
    ("eps", 1.0, {"bc": "open", "n_flagella": 2}),  # 1/(2 cos(pi/3)) = 1
    ("eps", 1 / (2 * math.cos(math.pi / 11)), {"bc": "open", "n_flagella": 10}),
    ("eps", NAN, {}),
    ("eps", INF, {}),
    ("eps", INF, {"bc": "open", "n_flagella": 1}),
    ("eps", False, {}),
    ("length", 0.0, {}),
    ("length", -12.0, {}),
    ("length", NAN, {}),
    ("length", INF, {}),
    ("length", True, {}),
    ("length", 12.1, {}),  # not a multiple of dx = 0.15
    ("length", 12.0, {"dx": 0.7}),  # L/dx = 17.14...: named as length (the pair is refused)
    ("dx", 0.0, {}),
    ("dx", -0.15, {}),
    ("dx", NAN, {}),
    ("dx", INF, {}),
    ("dx", "0.15", {}),
    ("dx", 2.0, {}),  # only 6 intervals
    ("dx", 12.0 / (MAX_INTERVALS + 10), {}),  # too many intervals
    ("amplitude", 0.0, {}),
    ("amplitude", -1e-8, {}),
    ("amplitude", 1e4, {}),
    ("amplitude", NAN, {}),
    ("amplitude", INF, {}),
    ("seed", -1, {}),
    ("seed", 2**63, {}),
    ("seed", 1.5, {}),
    ("seed", True, {}),
    ("seed", "0", {}),
    ("coupling_range", 0, {"n_flagella": 10}),
    ("coupling_range", 6, {"n_flagella": 10}),  # at most N_c // 2
    ("coupling_range", 2, {"n_flagella": 3}),
    ("coupling_range", True, {"n_flagella": 10}),
    ("coupling_decay", -1.0, {"n_flagella": 10, "coupling_range": 2}),
    ("coupling_decay", 11.0, {"n_flagella": 10, "coupling_range": 2}),
    ("coupling_decay", NAN, {"n_flagella": 10, "coupling_range": 2}),
]


@pytest.mark.parametrize(("name", "value", "extra"), INVALID)
def test_invalid_value_refused_with_name_and_value(
    name: str, value: Any, extra: dict[str, Any]
) -> None:
    kwargs = {**extra, name: value}
    with pytest.raises(ParameterError) as info:
        ModelParams(**kwargs)
    err = info.value
    message = str(err)
    assert err.name == name
    assert message.startswith(f"{name} = {value!r} is not allowed: ")
    assert len(message) > len(f"{name} = {value!r} is not allowed: ") + 5  # states the range
    assert "\n" not in message


@pytest.mark.parametrize(("n", "bc"), [(1, "periodic"), (5, "periodic"), (2, "open"),
                                       (10, "open"), (31, "open")])
def test_eps_bound_is_the_positive_definiteness_limit(n: int, bc: str) -> None:
    bound = 1.0 / np.linalg.eigvalsh(adjacency(n, bc)).max()
    expected = 0.5 if bc == "periodic" else 1 / (2 * math.cos(math.pi / (n + 1)))
    assert bound == pytest.approx(expected, rel=1e-12)
    assert max_coupling(n, bc) == pytest.approx(expected, rel=1e-15)
    ModelParams(n_flagella=n, bc=bc, eps=expected * (1 - 1e-9))  # just inside: accepted
    with pytest.raises(ParameterError, match=r"eps = .* is not allowed: must satisfy 0 <= eps <"):
        ModelParams(n_flagella=n, bc=bc, eps=expected)
    with pytest.raises(ParameterError) as info:
        ModelParams(n_flagella=n, bc=bc, eps=expected * 1.01)
    assert f"{expected:.6g}" in str(info.value)  # the message states the bound


def test_eps_edge_cases_accepted() -> None:
    assert ModelParams(eps=0.0).eps == 0.0  # uncoupled array
    assert ModelParams(n_flagella=1, bc="open", eps=7.0).eps == 7.0  # no neighbours at all
    assert math.isinf(max_coupling(1, "open"))


def test_normalisation_of_accepted_values() -> None:
    p = ModelParams(n_flagella=3.0, c=2, eps=0, length=6, dx=0.5, seed=4.0)
    assert type(p.n_flagella) is int
    assert p.n_flagella == 3
    assert type(p.seed) is int
    assert p.seed == 4
    for name in ("c", "eps", "length", "dx", "amplitude"):
        assert type(getattr(p, name)) is float
    assert p.n_intervals == 12
    # L/dx equal to an integer up to round-off is accepted (0.1 * 120 != 12 exactly)
    assert ModelParams(dx=0.1).n_intervals == 120


def test_frozen_and_replace_validates() -> None:
    p = ModelParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.eps = 0.3  # type: ignore[misc,unused-ignore]
    q = p.replace(eps=0.3, n_flagella=4)
    assert (q.eps, q.n_flagella, p.eps) == (0.3, 4, 0.4)
    with pytest.raises(ParameterError, match=r"eps = 0\.6 is not allowed"):
        p.replace(eps=0.6)


def test_dict_round_trip_and_unknown_key() -> None:
    p = ModelParams(n_flagella=7, bc="open", c=1.2, eps=0.3, length=9.0, dx=0.15,
                    amplitude=1e-6, seed=11)
    d = p.to_dict()
    # the extensions (noise, freq_spread, asymmetry) appear only when non-zero, and a chain's
    # dict is the 1D one (checkpoint headers and run files as before the lattices)
    assert set(d) == ({f.name for f in dataclasses.fields(ModelParams)} - set(EXTENSIONS)
                      - {"lattice", "shape"})
    paper_fields = {"n_flagella": 7, "bc": "open", "c": 1.2, "eps": 0.3, "length": 9.0,
                    "dx": 0.15, "amplitude": 1e-6, "seed": 11}
    assert {k: d[k] for k in paper_fields} == paper_fields
    assert ModelParams.from_dict(d) == p
    # values read back from a netCDF file are numpy scalars
    assert ModelParams.from_dict({**d, "n_flagella": np.int64(7), "seed": np.int32(11)}) == p
    with pytest.raises(ParameterError) as info:
        ModelParams.from_dict({**d, "epsilon": 0.3})
    assert info.value.name == "epsilon"
    assert "unknown key" in str(info.value)


# -- property: every accepted parameter set gives a runnable model ------------------------

@st.composite
def accepted_params(draw: st.DrawFn) -> ModelParams:
    n = draw(st.integers(1, 4))
    bc = draw(st.sampled_from(["periodic", "open"]))
    n_int = draw(st.integers(8, 40))
    length = draw(st.floats(2.0, 30.0))
    bound = max_coupling(n, bc)
    fraction = draw(st.floats(0.0, 0.999))
    eps = 3.0 * fraction if math.isinf(bound) else fraction * bound
    c = draw(st.floats(0.05, 5.0))
    seed = draw(st.integers(0, 2**63 - 1))
    params = ModelParams(n_flagella=n, bc=bc, c=c, eps=eps, length=length,
                         dx=length / n_int, amplitude=1e-8, seed=seed)
    # Eq. (4) scaled so that the initial curvature max |h_xixi| is between 1e-10 and 1, the
    # scale of saturated beating (|h_xixi| ~ sqrt(2) where (h_xixi)^3 balances 2 h_xixi)
    target = draw(st.floats(1e-10, 1.0))
    model = ArrayModel(params)
    curvature = np.abs(model.grid.second_derivative(model.initial_condition())).max()
    amplitude = min(1e3, 1e-8 * target / curvature)
    return params.replace(amplitude=amplitude)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(accepted_params())
def test_any_accepted_params_run_a_few_sbdf2_steps(params: ModelParams) -> None:
    assert ModelParams.from_dict(params.to_dict()) == params
    model = ArrayModel(params)
    h0 = model.initial_condition()
    assert h0.shape == (params.n_flagella, params.n_intervals)
    assert np.abs(model.grid.second_derivative(h0)).max() <= 1.0 + 1e-9
    stepper = get_scheme("sbdf2")(model, 2e-3, h0)
    stepper.advance(20)
    assert stepper.is_finite()
    assert np.isfinite(stepper.h).all()


def test_carpets_take_noise_and_disorder_and_refuse_unsupported_tilts() -> None:
    noisy = ModelParams.carpet("square", (4, 4), eps=0.1, noise=0.1, freq_spread=0.1)
    assert (noisy.noise, noisy.freq_spread, noisy.eta.shape) == (0.1, 0.1, (16,))
    assert ModelParams.carpet("square", (4, 4), eps=0.1, asymmetry=0.2).geometry.asymmetry == 0.2
    for kind, bc, match in (("hex", "periodic", "not on a hexagonal one"),
                            ("square", "periodic,open", "needs a periodic column axis")):
        with pytest.raises(ParameterError, match=f"^asymmetry = 0.2 is not allowed: .*{match}"
                           ) as info:
            ModelParams.carpet(kind, (4, 4), bc=bc, eps=0.1, asymmetry=0.2)
        assert "\n" not in str(info.value)
    with pytest.raises(ParameterError, match=r"^noise = -0\.1 is not allowed"):
        ModelParams.carpet("square", (4, 4), eps=0.1, noise=-0.1)
