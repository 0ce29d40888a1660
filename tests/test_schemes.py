"""Time-steppers of Eq. (1): registry, stability limit, convergence orders and agreement.

Linear regime: with a tiny amplitude (Eq. 4 with A = 1e-12, so |h| ~ 3e-7 and the cubic term is
~1e-13 of the linear one) every coupling mode k obeys du_k/dt = g_k L u_k exactly, solved by
u_k(t) = expm(t g_k L) u_k(0) (scipy.linalg.expm). Saturated regime: from a beating state of an
open chain of three flagella at t = 60 (one sbdf2 run per module), against a reference from
Richardson-extrapolated sbdf2 at dt = 2.5e-4 / 1.25e-4.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
import scipy.linalg

from metachron.coupling import adjacency
from metachron.errors import ParameterError
from metachron.model import ArrayModel
from metachron.params import ModelParams
from metachron.schemes import get_scheme, register, scheme_names
from metachron.schemes.base import Stepper
from metachron.schemes.explicit import ExplicitEuler
from metachron.schemes.imex import MAX_IMEX_DT
from metachron.schemes.kernels import banded_factors, banded_lu, banded_solve, interleave_bands
from metachron.simulate import simulate

SCHEMES = scheme_names()
#: sbdf3's start-up once used a fixed 8 sbdf2 sub-steps, whose IMEX-Euler start left an
#: O((dt/8)^2) error (measured orders 3.3, 3.0, 2.0, 1.8): now m = max(8, ceil(dt^-1/2)).
ORDER_SCHEMES = list(SCHEMES)
ORDER_TOL = 0.2
CHAIN = ModelParams(n_flagella=3, bc="open")  # gains 1/(1 -+ 0.4 sqrt 2) and 1
LINEAR = CHAIN.replace(amplitude=1e-12)


def is_explicit(name: str) -> bool:
    return get_scheme(name).stability_limit(ArrayModel(CHAIN)) < 1e-3


def advance(model: ArrayModel, scheme: str, dt: float, t: float, h0: np.ndarray) -> np.ndarray:
    stepper = get_scheme(scheme)(model, dt, h0)
    stepper.advance(round(t / dt))
    return stepper.h


def rel_err(a: np.ndarray, ref: np.ndarray) -> float:
    return float(np.abs(a - ref).max() / np.abs(ref).max())


def fitted_order(dts: np.ndarray, errors: list[float]) -> float:
    return float(np.polyfit(np.log(dts), np.log(errors), 1)[0])


def exact_linear(model: ArrayModel, h0: np.ndarray, t: float) -> np.ndarray:
    """u_k(t) = expm(t g_k L) u_k(0) for every coupling mode k."""
    u0 = model.basis.to_modes(h0)
    u = np.stack([scipy.linalg.expm(t * g * model.linear) @ u0[k]
                  for k, g in enumerate(model.gains)])
    return model.basis.from_modes(u)


def refinement(name: str) -> tuple[np.ndarray, float]:
    """Time steps and final time of a convergence study for scheme ``name``."""
    if is_explicit(name):  # below the stability limit 2.8e-5 of this chain
        return 2e-5 / 2.0 ** np.arange(4), 0.05
    return 8e-3 / 2.0 ** np.arange(5), 1.0


@pytest.fixture(scope="module")
def saturated(saturated_chain_state: np.ndarray) -> np.ndarray:
    """The beating state of CHAIN at t = 60 (conftest), grown from Eq. (4)."""
    assert saturated_chain_state.shape == (3, 80)
    return saturated_chain_state


@pytest.fixture(scope="module")
def saturated_reference(saturated: np.ndarray) -> Callable[[float], np.ndarray]:
    """Reference solutions from the saturated state (Richardson-extrapolated sbdf2)."""
    model = ArrayModel(CHAIN)
    cache: dict[float, np.ndarray] = {}

    def reference(t: float) -> np.ndarray:
        if t not in cache:
            coarse = advance(model, "sbdf2", 2.5e-4, t, saturated)
            fine = advance(model, "sbdf2", 1.25e-4, t, saturated)
            cache[t] = (4 * fine - coarse) / 3
        return cache[t]

    return reference


# -- registry and dt checks ---------------------------------------------------------------


def test_registry() -> None:
    assert {"paper", "sbdf2", "imex-euler"} <= set(SCHEMES)
    assert list(SCHEMES) == sorted(SCHEMES)
    assert get_scheme("paper") is ExplicitEuler
    assert get_scheme("paper").default_dt == 1e-5  # Sec. III
    assert get_scheme("paper").order == 1
    assert get_scheme("sbdf2").order == 2
    for name in SCHEMES:
        cls = get_scheme(name)
        assert cls.name == name
        assert isinstance(cls.order, int)
        assert cls.order >= 1
        assert cls.reference
        # the default dt is accepted on the paper's grid, for both array boundaries
        for params in (ModelParams(), ModelParams(n_flagella=30, bc="open")):
            cls.check_dt(ArrayModel(params), cls.default_dt)


def test_unknown_scheme_and_duplicate_registration() -> None:
    with pytest.raises(ParameterError) as info:
        get_scheme("rk4")
    assert info.value.name == "scheme"
    assert "rk4" in str(info.value)
    for name in SCHEMES:
        assert name in str(info.value)
    with pytest.raises(RuntimeError, match="twice"):
        register("sbdf2")(type("Dup", (ExplicitEuler,), {}))


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("dt", [0.0, -1e-3, math.nan, math.inf])
def test_nonpositive_or_nonfinite_dt_refused(scheme: str, dt: float) -> None:
    model = ArrayModel(CHAIN)
    with pytest.raises(ParameterError) as info:
        get_scheme(scheme)(model, dt, model.initial_condition())
    assert info.value.name == "dt"


@pytest.mark.parametrize("scheme", [s for s in SCHEMES if s not in ("paper", "sbdf2-adaptive")])
def test_imex_dt_cap(scheme: str) -> None:
    model = ArrayModel(CHAIN)
    cls = get_scheme(scheme)
    assert cls.stability_limit(model) == MAX_IMEX_DT
    cls.check_dt(model, MAX_IMEX_DT)
    with pytest.raises(ParameterError, match=r"allowed range \(0, 0\.01\]"):
        cls.check_dt(model, 1.5 * MAX_IMEX_DT)


# -- the explicit scheme's stability limit --------------------------------------------------


def independent_limit(params: ModelParams) -> float:
    """min over decaying eigenvalues mu of L of 2 |Re mu| / (g_max |mu|^2)."""
    from metachron.operators import FlagellumGrid

    g = FlagellumGrid(params.length, params.dx)
    mu = np.linalg.eigvals(-params.c * g.d1_upwind - 2 * g.d2 - g.d4)
    mu = mu[mu.real < 0]
    lam_max = np.linalg.eigvalsh(adjacency(params.n_flagella, params.bc)).max()
    g_max = 1.0 / (1.0 - params.eps * lam_max)
    return float(np.min(2 * np.abs(mu.real) / np.abs(mu) ** 2) / g_max)


@pytest.mark.parametrize("params", [CHAIN, ModelParams(n_flagella=1, bc="open"),
                                    ModelParams(n_flagella=30), ModelParams(n_flagella=10),
                                    ModelParams(n_flagella=5, bc="open", dx=0.2, eps=0.2)],
                         ids=["chain3", "isolated", "ring30", "ring10", "chain5-coarse"])
def test_stability_limit_matches_the_spectrum(params: ModelParams) -> None:
    assert ExplicitEuler.stability_limit(ArrayModel(params)) == pytest.approx(
        independent_limit(params), rel=1e-9)


def test_paper_dt_is_just_below_the_limit_on_the_papers_grid() -> None:
    # the ring's in-phase gain 1/(1 - 2 eps) = 5 puts the limit at 1.28e-5 (docs/guide/model.md)
    limit = ExplicitEuler.stability_limit(ArrayModel(ModelParams(n_flagella=30)))
    assert 1e-5 < limit < 1.4e-5
    isolated = ExplicitEuler.stability_limit(ArrayModel(ModelParams(n_flagella=1, bc="open")))
    assert isolated == pytest.approx(5 * limit, rel=1e-9)  # gain 1 instead of 5
    # the stiffest decaying eigenvalue is the interior one of -D4 - 2 D2, -16/dx^4 + 8/dx^2:
    # the ghost closures do not make the operator stiffer than the interior stencil
    dx = 0.15
    assert isolated == pytest.approx(2 / (16 / dx**4 - 8 / dx**2), rel=1e-3)


def test_paper_refuses_dt_above_the_limit_and_states_it() -> None:
    model = ArrayModel(CHAIN)
    limit = ExplicitEuler.stability_limit(model)
    h0 = model.initial_condition()
    ExplicitEuler(model, limit, h0)  # the limit itself is accepted
    with pytest.raises(ParameterError) as info:
        ExplicitEuler(model, 1.01 * limit, h0)
    assert info.value.name == "dt"
    assert f"{limit:.4g}" in str(info.value)
    with pytest.raises(ParameterError, match=f"dt = .*{limit:.4g}"):
        simulate(CHAIN, 0.01, scheme="paper", dt=1.01 * limit)


def growth(dt: float, monkeypatch: pytest.MonkeyPatch) -> tuple[float, int]:
    """Largest growth of max|h| over at most 3000 explicit steps (stops at 1e4)."""
    monkeypatch.setattr(ExplicitEuler, "stability_limit", classmethod(lambda cls, m: math.inf))
    model = ArrayModel(LINEAR)
    h0 = model.initial_condition()
    stepper = ExplicitEuler(model, dt, h0)
    scale = np.abs(h0).max()
    worst = 1.0
    for chunk in range(300):
        stepper.advance(10)
        worst = max(worst, float(np.abs(stepper.h).max() / scale))
        if worst > 1e4:
            return worst, 10 * (chunk + 1)
    return worst, 3000


def test_the_stability_limit_is_real(monkeypatch: pytest.MonkeyPatch) -> None:
    limit = ExplicitEuler.stability_limit(ArrayModel(CHAIN))
    below, _ = growth(0.98 * limit, monkeypatch)
    above, steps = growth(1.5 * limit, monkeypatch)
    # below: only the physical instability (rate <= 1.2 over t = 0.08) and transients
    assert below < 1.5
    # above: the stiffest decaying mode is amplified every step
    assert above > 1e4
    assert steps < 1000


# -- consistency of the steppers -------------------------------------------------------------


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("params", [CHAIN, ModelParams(n_flagella=8, bc="periodic"),
                                    ModelParams(n_flagella=64, bc="periodic"),
                                    ModelParams(n_flagella=159, bc="open"),
                                    ModelParams(n_flagella=100, bc="open")],
                         ids=["chain3", "ring8", "ring64-fft", "chain159-fft", "chain100-folded"])
def test_advance_is_bit_identical_to_stepping(scheme: str, params: ModelParams,
                                              saturated: np.ndarray) -> None:
    model = ArrayModel(params)
    # a state of the saturated amplitude (max|h| ~ 1): Eq. (4) scaled up, or the beating state
    h0 = model.initial_condition() * 300 if params.n_flagella != 3 else saturated
    cls = get_scheme(scheme)
    dt = min(cls.default_dt, cls.stability_limit(model))
    a, b = cls(model, dt, h0), cls(model, dt, h0)
    a.advance(3)
    a.advance(40)
    for _ in range(43):
        b.step()
    np.testing.assert_array_equal(a.u, b.u)


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("split", [0, 1, 2, 5])
def test_state_round_trip_continues_bit_identically(scheme: str, split: int,
                                                    saturated: np.ndarray) -> None:
    model = ArrayModel(CHAIN)
    cls = get_scheme(scheme)
    dt = cls.default_dt
    ref = cls(model, dt, saturated)
    ref.advance(split)
    state = {k: v.copy() for k, v in ref.get_state().items()}
    ref.advance(12)
    other = cls(model, dt, np.zeros_like(saturated))
    other.set_state(state)
    other.advance(12)
    np.testing.assert_array_equal(other.u, ref.u)
    assert other.is_finite()


def test_modal_nonlinear_and_h(saturated: np.ndarray) -> None:
    model = ArrayModel(CHAIN)
    stepper = get_scheme("sbdf2")(model, 2e-3, saturated)
    np.testing.assert_allclose(stepper.h, saturated, rtol=0, atol=1e-14)
    expected = model.basis.to_modes(model.nonlinear(saturated))
    np.testing.assert_allclose(model.modal_nonlinear(stepper.u), expected, rtol=0,
                               atol=1e-13 * np.abs(expected).max())
    stepper.u[0, 5] = np.nan
    assert not stepper.is_finite()


def test_banded_kernels_equal_dense_solve() -> None:
    rng = np.random.default_rng(0)
    n = 30
    M = np.zeros((n, n))
    for k in range(-2, 3):
        M += np.diag(rng.standard_normal(n - abs(k)), k)
    M += 8 * np.eye(n)
    bands = banded_lu(M)
    r = rng.standard_normal((2, 1, n))
    out = np.empty_like(r)
    banded_solve(interleave_bands(bands[None]), r, out)
    np.testing.assert_allclose(out[:, 0], np.linalg.solve(M, r[:, 0].T).T, rtol=0, atol=1e-13)
    M[0, 3] = 1.0
    with pytest.raises(ValueError, match="pentadiagonal"):
        banded_lu(M)


@pytest.mark.parametrize("bc", ["open", "periodic"])
def test_banded_factors_are_banded_lu_of_each_matrix_to_the_bit(bc: str) -> None:
    # the one compiled loop forms each band entry as numpy's d * eye - s * L does, then the
    # same elimination: the schemes' factors are unchanged bit for bit
    model = ArrayModel(ModelParams(n_flagella=12, bc=bc))
    gains = np.unique(np.round(model.gains, 14))
    eye = np.eye(model.grid.n)
    for a, b_dt in ((11.0, 6.0 * 0.01), (3.0, 2.0 * 4e-3)):
        expected = np.stack([banded_lu(a * eye - b_dt * g * model.linear) for g in gains])
        got = banded_factors(a, b_dt * gains, model.linear)
        assert got.shape == (gains.size, model.grid.n, 5)
        np.testing.assert_array_equal(got.view(np.uint64), expected.view(np.uint64))
    # a diagonal per matrix and one scale (the ring embedding's and the torus's form)
    diag = np.array([2.5, 11.0, -3.0])
    expected = np.stack([banded_lu(d * eye - 0.07 * model.linear) for d in diag])
    np.testing.assert_array_equal(banded_factors(diag, 0.07, model.linear).view(np.uint64),
                                  expected.view(np.uint64))


def test_banded_factors_refuse_what_banded_lu_refuses() -> None:
    L = np.diag(np.ones(6), 0) + np.diag(np.ones(5), 1) + np.diag(np.ones(5), -1)
    wide = L.copy()
    wide[0, 3] = 1.0
    with pytest.raises(ValueError, match="pentadiagonal"):
        banded_factors([1.0], [0.5], wide)
    with pytest.raises(ValueError, match="zero pivot"):
        banded_factors([1.0, 0.0], [0.0, 0.0], L)  # the second matrix is all zero


def test_fft_sized_ring_in_phase_equals_single_flagellum_ring() -> None:
    # N_c = 300: the FFT path, in phase, evolves as N_c = 1 on a ring (Eq. 8)
    big = ArrayModel(ModelParams(n_flagella=300, bc="periodic"))
    one = ArrayModel(ModelParams(n_flagella=1, bc="periodic"))
    h1 = one.initial_condition(np.array([0.7])) * 1e6
    a = advance(big, "sbdf2", 2e-3, 0.1, np.repeat(h1, 300, axis=0))
    b = advance(one, "sbdf2", 2e-3, 0.1, h1)
    np.testing.assert_allclose(a, np.repeat(b, 300, axis=0), rtol=0, atol=1e-12 * np.abs(b).max())


# -- convergence orders ----------------------------------------------------------------------


@pytest.mark.parametrize("scheme", ORDER_SCHEMES)
def test_linear_regime_convergence_order(scheme: str) -> None:
    model = ArrayModel(LINEAR)
    h0 = model.initial_condition()
    dts, t = refinement(scheme)
    exact = exact_linear(model, h0, t)
    errs = [rel_err(advance(model, scheme, float(dt), t, h0), exact) for dt in dts]
    order = fitted_order(dts, errs)
    assert order == pytest.approx(get_scheme(scheme).order, abs=ORDER_TOL), (errs, order)


@pytest.mark.parametrize("scheme", ORDER_SCHEMES)
def test_saturated_regime_convergence_order(
    scheme: str, saturated: np.ndarray, saturated_reference: Callable[[float], np.ndarray]
) -> None:
    model = ArrayModel(CHAIN)
    dts, t = refinement(scheme)
    dts = dts[1:] if not is_explicit(scheme) else dts[:3]  # 4e-3 .. 5e-4 / 2e-5 .. 5e-6
    ref = saturated_reference(t)
    runs = [advance(model, scheme, float(dt), t, saturated) for dt in dts]
    errs = [rel_err(h, ref) for h in runs]
    order = fitted_order(dts, errs)
    assert order == pytest.approx(get_scheme(scheme).order, abs=ORDER_TOL), (errs, order)
    # reference-free Richardson estimate from successive halvings agrees
    diffs = [np.abs(runs[i] - runs[i + 1]).max() for i in range(len(runs) - 1)]
    richardson = math.log2(diffs[-2] / diffs[-1])
    assert richardson == pytest.approx(get_scheme(scheme).order, abs=ORDER_TOL)


def test_saturated_reference_is_accurate(saturated: np.ndarray,
                                         saturated_reference: Callable[[float], np.ndarray]
                                         ) -> None:
    # the extrapolated reference against an independent scheme at a fine step
    model = ArrayModel(CHAIN)
    ref = saturated_reference(1.0)
    other = "sbdf3" if "sbdf3" in SCHEMES else "imex-euler"
    dt = 1.25e-4 if other == "sbdf3" else 1e-5
    assert rel_err(advance(model, other, dt, 1.0, saturated), ref) < (
        1e-8 if other == "sbdf3" else 1e-4)


# -- agreement of sbdf2 at dt = 2e-3 with the paper's scheme at dt = 1e-5 -----------------------


def test_sbdf2_agrees_with_paper_in_the_linear_regime() -> None:
    # From Eq. (4) to t = 2 (the modes grow e^{g Re mu t}; the stiff ones decay at once).
    # Measured: paper(1e-5) vs exact 9.8e-5, sbdf2(2e-3) vs exact 1.1e-4, between 1.9e-4
    # (relative to max|h|). Both are first/second-order discretisation errors of the same size.
    model = ArrayModel(LINEAR)
    h0 = model.initial_condition()
    exact = exact_linear(model, h0, 2.0)
    paper = advance(model, "paper", 1e-5, 2.0, h0)
    fast = advance(model, "sbdf2", 2e-3, 2.0, h0)
    assert rel_err(paper, exact) < 1.5e-4
    assert rel_err(fast, exact) < 1.5e-4
    assert rel_err(fast, paper) < 3e-4


def test_sbdf2_agrees_with_paper_in_the_saturated_regime(
    saturated: np.ndarray, saturated_reference: Callable[[float], np.ndarray]
) -> None:
    # From the beating state, t = 1 (1e5 paper steps). Measured: paper(1e-5) vs reference
    # 2.1e-5, sbdf2(2e-3) vs reference 1.9e-5, sbdf2 vs paper 4.0e-5: sbdf2 at a 200 times
    # larger step is as accurate as the paper's scheme.
    model = ArrayModel(CHAIN)
    ref = saturated_reference(1.0)
    paper = advance(model, "paper", 1e-5, 1.0, saturated)
    fast = advance(model, "sbdf2", 2e-3, 1.0, saturated)
    assert rel_err(paper, ref) < 5e-5
    assert rel_err(fast, ref) < 5e-5
    assert rel_err(fast, paper) < 1e-4


def test_stepper_base_defaults() -> None:
    class Still(Stepper):
        def step(self) -> None:
            pass

    model = ArrayModel(CHAIN)
    assert math.isinf(Still.stability_limit(model))
    s = Still(model, 0.1, model.initial_condition())
    np.testing.assert_allclose(s.h, model.initial_condition(), rtol=1e-14, atol=1e-18)
    assert set(s.get_state()) == {"u"}


def test_batched_cubic_kernel_is_the_models_explicit_term() -> None:
    from metachron.schemes.kernels import cubic_of_second_derivative

    model = ArrayModel(CHAIN)
    h = np.random.default_rng(7).standard_normal((2, *model.shape))
    out = np.empty_like(h)
    cubic_of_second_derivative(h, 1.0 / model.grid.dx**2, out)
    np.testing.assert_array_equal(out, model.nonlinear(h))
