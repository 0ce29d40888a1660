"""The discretised right-hand side of Eq. (1) (metachron.model.ArrayModel)."""

from __future__ import annotations

import numpy as np
import pytest

from metachron.coupling import SineBasis, adjacency
from metachron.model import ArrayModel
from metachron.params import ModelParams
from metachron.seeding import initial_phases


def along_flagella(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.einsum("jk,...kn->...jn", M, x)


def random_state(model: ArrayModel, seed: int, batch: tuple[int, ...] = ()) -> np.ndarray:
    """A random smooth-ish state of amplitude ~1 (a sum of a few sines per flagellum)."""
    rng = np.random.default_rng(seed)
    xi = model.grid.xi / model.params.length
    shape = (*batch, model.params.n_flagella)
    coef = rng.standard_normal((*shape, 3))
    return sum(coef[..., k, None] * np.sin((k + 1) * np.pi * xi) for k in range(3))


@pytest.fixture
def model() -> ArrayModel:
    return ArrayModel(ModelParams(n_flagella=5, bc="open"))


def test_shape_and_linear_operator(model: ArrayModel) -> None:
    assert model.shape == (5, 80)
    g = model.grid
    np.testing.assert_array_equal(model.linear, -1.5 * g.d1_upwind - 2 * g.d2 - g.d4)
    np.testing.assert_allclose(model.gains, 1 / (1 - 0.4 * model.basis.eigenvalues), rtol=1e-15)


def test_nonlinear_and_single_rhs_equal_the_matrix_form(model: ArrayModel) -> None:
    h = random_state(model, 1, batch=(2,))
    g = model.grid
    curv = h @ g.d2.T
    np.testing.assert_allclose(model.nonlinear(h), curv**3, rtol=1e-12, atol=1e-12)
    expected = h @ model.linear.T + curv**3  # Eq. 9
    np.testing.assert_allclose(model.single_rhs(h), expected, rtol=1e-12, atol=1e-9)


def test_explicit_term_is_the_cube_of_the_grid_stencil_bit_for_bit(model: ArrayModel) -> None:
    # one definition (metachron.explicit_term), compiled, equal to numpy's stencil exactly
    h = random_state(model, 2, batch=(3,))
    d = model.grid.second_derivative(h)
    np.testing.assert_array_equal(model.nonlinear(h), d * d * d)
    np.testing.assert_array_equal(model.nonlinear(h[0, 0]), (d * d * d)[0, 0])  # any shape
    assert np.all(model.nonlinear(h)[..., -1] == 0.0)  # h_xixi(L) = 0 at the free end


def test_modal_rhs_is_the_transformed_rhs(model: ArrayModel) -> None:
    h = random_state(model, 3)
    u = model.basis.to_modes(h)
    expected = model.basis.to_modes(model.single_rhs(h))
    # L h cancels terms of size |L|_inf |h| ~ 3e4: the two orders of summation differ by
    # round-off of that size
    scale = np.abs(model.linear).sum(axis=1).max() * np.abs(h).max()
    np.testing.assert_allclose(model.modal_rhs(u), expected, rtol=0, atol=1e-14 * scale)


def test_jacobian_matches_finite_differences_of_the_rhs(model: ArrayModel) -> None:
    h = random_state(model, 4)[0]
    jac = model.jacobian(h)
    step = 1e-6
    cols = [(model.single_rhs(h + step * e) - model.single_rhs(h - step * e)) / (2 * step)
            for e in np.eye(h.size)]
    fd = np.stack(cols, axis=1)
    # central differences of a cubic: error step^2 * |D2|^3 ~ 1e-12 * 2e5; scale |J| ~ 3e4
    np.testing.assert_allclose(jac, fd, rtol=0, atol=1e-6 * np.abs(jac).max())
    np.testing.assert_array_equal(model.jacobian(np.zeros_like(h)), model.linear)


@pytest.mark.parametrize(("n", "bc"), [(1, "open"), (2, "open"), (5, "open"), (1, "periodic"),
                                       (6, "periodic")])
def test_time_derivative_solves_the_coupling(n: int, bc: str) -> None:
    # (I - eps A) dh/dt = N(h), Eq. (1), checked by multiplying back
    m = ArrayModel(ModelParams(n_flagella=n, bc=bc, eps=0.4))
    h = random_state(m, 2, batch=(3,))
    dhdt = m.time_derivative(h)
    back = dhdt - 0.4 * along_flagella(adjacency(n, bc), dhdt)
    rhs = m.single_rhs(h)
    np.testing.assert_allclose(back, rhs, rtol=0, atol=1e-12 * np.abs(rhs).max())


def test_isolated_flagellum_has_no_coupling() -> None:
    m = ArrayModel(ModelParams(n_flagella=1, bc="open"))
    h = random_state(m, 3)
    np.testing.assert_allclose(m.time_derivative(h), m.single_rhs(h), rtol=1e-15, atol=0)


def test_in_phase_ring_obeys_eq8() -> None:
    # every flagellum identical on a ring: (1 - 2 eps) dh/dt = N(h)
    m = ArrayModel(ModelParams(n_flagella=7, bc="periodic", eps=0.4))
    h = np.tile(random_state(ArrayModel(ModelParams(n_flagella=1)), 4), (7, 1))
    np.testing.assert_allclose(m.time_derivative(h), m.single_rhs(h) / (1 - 0.8), rtol=1e-12,
                               atol=1e-12)


def test_symmetries_of_the_array() -> None:
    # a ring is invariant under rotation of the flagellum index, a chain under reversal
    ring = ArrayModel(ModelParams(n_flagella=6, bc="periodic"))
    h = random_state(ring, 5)
    np.testing.assert_allclose(ring.time_derivative(np.roll(h, 2, axis=0)),
                               np.roll(ring.time_derivative(h), 2, axis=0), rtol=0, atol=1e-11)
    chain = ArrayModel(ModelParams(n_flagella=6, bc="open"))
    np.testing.assert_allclose(chain.time_derivative(h[::-1]), chain.time_derivative(h)[::-1],
                               rtol=0, atol=1e-11)


def test_batched_time_derivative_equals_one_by_one(model: ArrayModel) -> None:
    h = random_state(model, 6, batch=(4,))
    batched = model.time_derivative(h)
    for b in range(4):
        np.testing.assert_allclose(batched[b], model.time_derivative(h[b]), rtol=0, atol=1e-12)


def test_initial_condition_is_eq4() -> None:
    p = ModelParams(n_flagella=4, bc="periodic", amplitude=1e-8, seed=17)
    m = ArrayModel(p)
    theta = initial_phases(17, 4)
    assert np.all((theta >= 0) & (theta < 2 * np.pi))
    assert len(set(theta.tolist())) == 4
    xi = 0.15 * np.arange(1, 81)
    expected = 1e-8 * xi**3 * (xi - 12.0) ** 4 * np.sin(4 * np.pi * xi / 12.0 + theta[:, None])
    np.testing.assert_allclose(m.initial_condition(), expected, rtol=1e-12, atol=1e-22)
    np.testing.assert_array_equal(m.initial_condition(), m.initial_condition(theta))
    # the seed fixes the phases; another seed gives others
    other = ArrayModel(p.replace(seed=18)).initial_condition()
    assert np.abs(other - m.initial_condition()).max() > 1e-4
    # explicit phases, e.g. in phase
    np.testing.assert_allclose(m.initial_condition(np.zeros(4))[1:], m.initial_condition(
        np.zeros(4))[:1].repeat(3, axis=0), rtol=0, atol=0)


def test_initial_condition_satisfies_the_boundary_conditions() -> None:
    # xi^3 (xi - L)^4 vanishes at L with its first three derivatives, so the curvature of
    # the initial state vanishes like (L - xi)^2 towards the free end (Eqs. 2-3)
    m = ArrayModel(ModelParams(n_flagella=3, amplitude=1e-8))
    h = m.initial_condition()
    assert np.abs(h[:, -1]).max() < 1e-25
    curv = np.abs(m.grid.second_derivative(h))
    assert curv[:, -4:-1].max() < 1e-2 * curv.max()


def test_basis_size_mismatch_refused() -> None:
    with pytest.raises(ValueError, match="basis size"):
        ArrayModel(ModelParams(n_flagella=3, bc="open"), basis=SineBasis(4))
