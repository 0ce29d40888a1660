"""Finite-difference operators of Eq. (1) along one flagellum (metachron.operators).

The grid is ``xi_i = i dx`` (``i = 1..n`` stored, ``h_0 = 0`` eliminated). The ghost rules are

    h_-1 = -h_1                      (hinged, h = h_xixi = 0 at xi = 0)
    h_n+1 = 2 h_n - h_n-1            (free, h_xixi = 0 at xi = L)
    h_n+2 = 4 h_n - 4 h_n-1 + h_n-2  (free, h_xixixi = 0 at xi = L)

A polynomial ``p`` is reproduced exactly by a ghost rule when the rule's residual vanishes on
``p``:  ``p(0) = 0`` and ``p(-dx) + p(dx) = 0`` at the hinge (true for every odd polynomial, for
every dx); ``delta^2 p(L) = p(L+dx) - 2p(L) + p(L-dx) = 0`` and
``p(L+2dx) - 4p(L) + 4p(L-dx) - p(L-2dx) = 0`` at the free end. Expanding the free-end residuals
in dx, ``delta^2 p(L) = dx^2 p''(L) + dx^4 p''''(L)/12 + ...``: for a cubic the first rule is
exact for every dx iff ``p''(L) = 0``; but for both free-end rules to be exact for every dx, all
of ``p'', p''', p'''', p^(5)`` must vanish at L, and with oddness at 0 that leaves only linear
polynomials. The exactness tests therefore build, for the grid's dx, polynomials that satisfy
the (linear) residual conditions, with coefficients from the null space of the condition matrix
(numpy.linalg.svd), and then check the central stencils' exactness degrees: D2 on cubics, D3 on
quartics, D4 on quintics, upwind D1 on linears.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from numpy.polynomial import Polynomial

from metachron.operators import FlagellumGrid

L = 12.0
DX = 0.15
#: Grid spacings of the convergence studies (L/dx = 40 ... 240 intervals).
DXS = L / np.array([40, 60, 80, 120, 160, 240])
ORDER_TOL = 0.15
EPS = np.finfo(float).eps


def fitted_order(dxs: np.ndarray, errors: list[float]) -> float:
    """Slope of log(error) against log(dx), a least-squares fit."""
    return float(np.polyfit(np.log(dxs), np.log(errors), 1)[0])


def poly(coef: np.ndarray) -> Polynomial:
    """Polynomial in ``s = xi/L`` (coefficients of s^k), evaluated at xi."""
    return Polynomial(coef, domain=[0.0, L], window=[0.0, 1.0])


def residual_functionals(dx: float) -> dict[str, Callable[[Polynomial], float]]:
    """The residuals of the hinged and free ghost rules, as functionals of ``p``."""
    return {
        "h0": lambda p: float(p(0.0)),
        "hinge": lambda p: float(p(-dx) + p(dx)),
        "free1": lambda p: float(p(L + dx) - 2 * p(L) + p(L - dx)),
        "free2": lambda p: float(p(L + 2 * dx) - 4 * p(L) + 4 * p(L - dx) - p(L - 2 * dx)),
    }


def closure_polynomial(degree: int, conditions: list[str], seed: int, dx: float = DX) -> Polynomial:
    """A random polynomial of ``degree`` whose ghost-rule residuals ``conditions`` vanish."""
    funcs = residual_functionals(dx)
    basis = [poly(np.eye(degree + 1)[k]) for k in range(degree + 1)]
    C = np.array([[funcs[c](b) for b in basis] for c in conditions])
    _, sv, vt = np.linalg.svd(C)
    rank = int(np.sum(sv > 1e-12 * sv[0]))
    null = vt[rank:]
    assert null.shape[0] == degree + 1 - len(conditions)  # conditions are independent
    coef = np.random.default_rng(seed).standard_normal(null.shape[0]) @ null
    p = poly(coef)
    assert p.degree() == degree  # a genuine polynomial of that degree
    for c in conditions:
        assert abs(funcs[c](p)) < 1e-13 * np.abs(p(np.linspace(0, L, 50))).max()
    return p


def extended_points(grid: FlagellumGrid) -> np.ndarray:
    """Positions of the extended vector ``h_-1, h_0, h_1..h_n, h_n+1, h_n+2``."""
    d = grid.dx
    return np.concatenate([[-d, 0.0], grid.xi, [L + d, L + 2 * d]])


# -- structure ------------------------------------------------------------------------------


def test_grid_positions() -> None:
    g = FlagellumGrid(L, DX)
    assert g.n == 80
    np.testing.assert_allclose(g.xi, DX * np.arange(1, 81), rtol=0, atol=1e-14)
    assert g.xi[-1] == pytest.approx(L, abs=1e-13)
    np.testing.assert_allclose(g.xi_full[1:], g.xi, rtol=0, atol=0)
    assert g.xi_full[0] == 0.0


@pytest.mark.parametrize("name", ["d1_upwind", "d1_central", "d2", "d3", "d4"])
def test_matrices_are_pentadiagonal(name: str) -> None:
    M = getattr(FlagellumGrid(L, DX), name)
    i, j = np.indices(M.shape)
    assert M.shape == (80, 80)
    assert np.all(M[np.abs(i - j) > 2] == 0.0)


def test_linear_operator_is_the_combination() -> None:
    g = FlagellumGrid(L, DX)
    np.testing.assert_array_equal(g.linear_operator(1.5), -1.5 * g.d1_upwind - 2 * g.d2 - g.d4)


# -- ghost rules ----------------------------------------------------------------------------


def test_hinge_ghost_exact_for_odd_polynomials_any_dx() -> None:
    p = poly(np.array([0.0, 0.7, 0.0, -1.3, 0.0, 0.4, 0.0, 2.1]))  # odd in s = xi/L
    for dx in DXS:
        g = FlagellumGrid(L, float(dx))
        ext = g.ghost_map @ p(g.xi)
        assert ext[0] == pytest.approx(p(-dx), rel=1e-13)
        assert ext[1] == 0.0


def test_free_first_ghost_exact_for_cubics_with_zero_curvature_at_L_any_dx() -> None:
    # p = s (a + b s + c s^2) with p''(L) = 0: 2b + 6c = 0 (in s units)
    p = poly(np.array([0.0, 1.1, -3.0, 1.0]))
    assert abs(p.deriv(2)(L)) < 1e-14
    for dx in DXS:
        g = FlagellumGrid(L, float(dx))
        ext = g.ghost_map @ p(g.xi)
        assert ext[-2] == pytest.approx(p(L + dx), rel=1e-12, abs=1e-13)


def test_ghost_map_exact_on_closure_polynomials() -> None:
    g = FlagellumGrid(L, DX)
    p = closure_polynomial(5, ["h0", "hinge", "free1", "free2"], seed=1)
    ext = g.ghost_map @ p(g.xi)
    scale = np.abs(p(extended_points(g))).max()
    np.testing.assert_allclose(ext, p(extended_points(g)), rtol=0, atol=1e-13 * scale)


# -- exactness on polynomials satisfying the closures -------------------------------------


def assert_stencil_exact(M: np.ndarray, p: Polynomial, k: int, dx: float, rows: slice) -> None:
    """``M p(xi) == p^(k)(xi)`` on ``rows``, up to the round-off of a ``k``-th difference."""
    g = FlagellumGrid(L, dx)
    got = (M @ p(g.xi))[rows]
    want = p.deriv(k)(g.xi)[rows]
    tol = 64 * EPS * np.abs(p(g.xi)).max() / dx**k
    np.testing.assert_allclose(got, want, rtol=0, atol=tol)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_d2_exact_on_closure_cubics(seed: int) -> None:
    g = FlagellumGrid(L, DX)
    p = closure_polynomial(3, ["h0", "free1"], seed)  # D2 touches only h_0 and h_n+1
    # for a cubic the free1 residual is exactly dx^2 p''(L): the condition is p''(L) = 0
    assert abs(p.deriv(2)(L)) < 1e-12 * np.abs(p(g.xi)).max() / DX**2
    assert_stencil_exact(g.d2, p, 2, DX, slice(None))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_d3_exact_on_closure_quartics(seed: int) -> None:
    g = FlagellumGrid(L, DX)
    p = closure_polynomial(4, ["h0", "hinge", "free1", "free2"], seed)
    assert_stencil_exact(g.d3, p, 3, DX, slice(None))


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("dx", [0.4, 0.15, 0.075])
def test_d4_exact_on_closure_quintics(seed: int, dx: float) -> None:
    g = FlagellumGrid(L, dx)
    p = closure_polynomial(5, ["h0", "hinge", "free1", "free2"], seed, dx)
    assert_stencil_exact(g.d4, p, 4, dx, slice(None))


def test_d4_exactness_test_is_sensitive_to_the_free_end_rules() -> None:
    # a quintic satisfying only the hinge conditions is NOT reproduced at the last rows
    g = FlagellumGrid(L, DX)
    p = closure_polynomial(5, ["h0", "hinge"], seed=3)
    err = np.abs(g.d4 @ p(g.xi) - p.deriv(4)(g.xi))
    scale = np.abs(p.deriv(4)(g.xi)).max()
    assert err[:-2].max() < 1e-6 * scale
    assert err[-2:].max() > 1e-3 * scale


@pytest.mark.parametrize("slope", [1.0, -2.5])
def test_every_operator_exact_on_the_linear_closure_polynomial(slope: float) -> None:
    # p = slope * xi satisfies every ghost rule for every dx (rigid rotation about the hinge)
    for dx in (0.3, 0.15):
        g = FlagellumGrid(L, dx)
        h = slope * g.xi
        np.testing.assert_allclose(g.d1_upwind @ h, slope, rtol=1e-12)
        np.testing.assert_allclose(g.d1_central @ h, slope, rtol=1e-12)
        for M, k in ((g.d2, 2), (g.d3, 3), (g.d4, 4)):
            np.testing.assert_allclose(M @ h, 0.0, atol=1e3 * EPS * L / dx**k)


# -- interior exactness (no ghost point involved) -----------------------------------------

INTERIOR = [
    ("d1_upwind", 1, 1, slice(1, None)),  # row i uses h_i-1: needs i >= 2
    ("d1_central", 1, 2, slice(1, -1)),
    ("d2", 2, 3, slice(1, -1)),
    ("d3", 3, 4, slice(2, -2)),
    ("d4", 4, 5, slice(2, -2)),
]


@pytest.mark.parametrize(("name", "k", "degree", "rows"), INTERIOR)
def test_interior_exactness_degree(name: str, k: int, degree: int, rows: slice) -> None:
    g = FlagellumGrid(L, DX)
    M = getattr(g, name)
    rng = np.random.default_rng(7)
    p = poly(rng.standard_normal(degree + 1))  # p(0) != 0: rows touching h_0 are excluded
    assert_stencil_exact(M, p, k, DX, rows)
    # one degree more is not reproduced (the stated degree is sharp)
    q = poly(np.concatenate([np.zeros(degree + 1), [1.0]]))
    err = np.abs((M @ q(g.xi))[rows] - q.deriv(k)(g.xi)[rows]).max()
    assert err > 1e-8 * np.abs(q.deriv(k)(g.xi)).max()


# -- convergence on smooth functions ------------------------------------------------------


Fn = Callable[[Any], Any]


class Smooth:
    """A smooth function given by callables for its derivatives 0..6."""

    def __init__(self, derivs: list[Fn]) -> None:
        self.derivs = derivs

    def __call__(self, x: Any, k: int = 0) -> Any:
        return self.derivs[k](np.asarray(x, dtype=float))


def physical_bc_function() -> Smooth:
    """u = s^4 + 0.5 sin(1.3 pi s) + b1 s^5 + b2 s^6 with u''(L) = u'''(L) = 0 (s = xi/L).

    It satisfies exactly the four physical boundary conditions u(0) = u''(0) = 0,
    u''(L) = u'''(L) = 0 and nothing more (u''''(0) != 0, u''''(L) != 0).
    """
    w = 1.3 * np.pi / L

    def sine(k: int) -> Fn:
        return lambda x: 0.5 * w**k * np.sin(w * x + k * np.pi / 2)

    base = poly(np.array([0, 0, 0, 0, 1.0]))
    p5, p6 = poly(np.eye(7)[5]), poly(np.eye(7)[6])
    A = np.array([[p5.deriv(2)(L), p6.deriv(2)(L)], [p5.deriv(3)(L), p6.deriv(3)(L)]])
    rhs = -np.array([base.deriv(2)(L) + sine(2)(L), base.deriv(3)(L) + sine(3)(L)])
    b1, b2 = np.linalg.solve(A, rhs)
    P = base + b1 * p5 + b2 * p6
    def deriv(k: int) -> Fn:
        return lambda x: P.deriv(k)(x) + sine(k)(x)

    return Smooth([deriv(k) for k in range(7)])


def flat_end_function() -> Smooth:
    """Phi(xi) = xi + int_0^xi cos^5(pi s / (2L)) ds: odd at 0, linear to O((L-xi)^6) at L.

    All even derivatives vanish at 0 and Phi'' .. Phi^(5) vanish at L, so every ghost rule is
    exact to O(dx^6): each stencil, boundary rows included, is second-order accurate.
    Uses cos^5 u = (10 cos u + 5 cos 3u + cos 5u) / 16.
    """
    a = np.pi / (2 * L)
    terms = ((10.0, 1), (5.0, 3), (1.0, 5))

    def deriv(k: int) -> Fn:
        if k == 0:
            return lambda x: x + sum(c / (16 * m * a) * np.sin(m * a * x) for c, m in terms)
        j = k - 1  # Phi^(k) = (1 + cos^5)^(k-1)
        const = 1.0 if j == 0 else 0.0
        return lambda x: const + sum(
            c / 16 * (m * a) ** j * np.cos(m * a * x + j * np.pi / 2) for c, m in terms
        )

    return Smooth([deriv(k) for k in range(7)])


def test_test_functions_satisfy_their_boundary_conditions() -> None:
    u, phi = physical_bc_function(), flat_end_function()
    assert u(0.0) == 0.0
    assert abs(u(0.0, 2)) < 1e-15
    assert abs(u(L, 2)) < 1e-13
    assert abs(u(L, 3)) < 1e-13
    assert abs(u(0.0, 4)) > 1e-5
    assert abs(u(L, 4)) > 1e-5
    assert abs(phi(0.0)) < 1e-15
    for k in (2, 3, 4, 5):
        assert abs(phi(L, k)) < 1e-14
    assert abs(phi(L, 6)) > 1e-6
    x = np.linspace(0.1, 3.0, 7)
    np.testing.assert_allclose(phi(-x), -phi(x), rtol=1e-14)


def max_errors(op: str, f: Smooth, k: int) -> list[float]:
    errs = []
    for dx in DXS:
        g = FlagellumGrid(L, float(dx))
        errs.append(float(np.abs(getattr(g, op) @ f(g.xi) - f(g.xi, k)).max()))
    return errs


def test_d2_second_order_with_physical_bcs() -> None:
    errs = max_errors("d2", physical_bc_function(), 2)
    assert fitted_order(DXS, errs) == pytest.approx(2.0, abs=ORDER_TOL)


def test_upwind_first_order() -> None:
    errs = max_errors("d1_upwind", physical_bc_function(), 1)
    assert fitted_order(DXS, errs) == pytest.approx(1.0, abs=ORDER_TOL)


@pytest.mark.parametrize(("op", "k"), [("d1_central", 1), ("d2", 2), ("d3", 3), ("d4", 4)])
def test_central_stencils_second_order_boundary_rows_included(op: str, k: int) -> None:
    errs = max_errors(op, flat_end_function(), k)
    assert fitted_order(DXS, errs) == pytest.approx(2.0, abs=ORDER_TOL)


def test_d4_hinge_row_has_the_predicted_consistency_error() -> None:
    # For u with only the physical BCs, h_-1 = -h_1 has residual u(-dx) + u(dx) =
    # dx^4 u''''(0) / 12 + O(dx^6), so row 1 of D4 misses u''''(dx) by -u''''(0)/12 + O(dx^2):
    # an O(1) local error that the global solution still tolerates (next test).
    u = physical_bc_function()
    predicted = -u(0.0, 4) / 12
    for dx in (0.1, 0.05, 0.025):
        g = FlagellumGrid(L, dx)
        miss = (g.d4 @ u(g.xi))[0] - u(g.xi[0], 4)
        assert miss == pytest.approx(predicted, rel=30 * dx**2)


def test_bvp_with_d4_converges_at_second_order() -> None:
    # (1 + d^4/dxi^4) u = f with the hinged/free BCs: the discrete solution converges at 2nd
    # order in max norm although D4's boundary rows are only O(1)-consistent.
    u = physical_bc_function()
    errs = []
    for dx in DXS:
        g = FlagellumGrid(L, float(dx))
        sol = np.linalg.solve(np.eye(g.n) + g.d4, u(g.xi) + u(g.xi, 4))
        errs.append(float(np.abs(sol - u(g.xi)).max()))
    assert fitted_order(DXS, errs) == pytest.approx(2.0, abs=ORDER_TOL)


def test_bvp_with_full_linear_operator_converges_at_first_order() -> None:
    # (sigma - L) u = f with L = -c D1 - 2 D2 - D4: first order, limited by the upwind D1
    c, sigma = 1.5, 3.0
    u = physical_bc_function()
    errs = []
    for dx in DXS:
        g = FlagellumGrid(L, float(dx))
        f = sigma * u(g.xi) + c * u(g.xi, 1) + 2 * u(g.xi, 2) + u(g.xi, 4)
        sol = np.linalg.solve(sigma * np.eye(g.n) - g.linear_operator(c), f)
        errs.append(float(np.abs(sol - u(g.xi)).max()))
    assert fitted_order(DXS, errs) == pytest.approx(1.0, abs=ORDER_TOL)


# -- second_derivative and integrate ------------------------------------------------------


@pytest.mark.parametrize("shape", [(80,), (3, 80), (2, 4, 80)])
def test_second_derivative_equals_matrix_product(shape: tuple[int, ...]) -> None:
    g = FlagellumGrid(L, DX)
    h = np.random.default_rng(3).standard_normal(shape)
    got = g.second_derivative(h)
    assert got.shape == shape
    np.testing.assert_allclose(got, h @ g.d2.T, rtol=0, atol=1e-12 / DX**2)
    assert np.all(got[..., -1] == 0.0)  # h_xixi(L) = 0 by the free-end ghost rule


def test_integrate_exact_for_linear_functions() -> None:
    for dx in (0.4, 0.15, 0.05):
        g = FlagellumGrid(L, dx)
        f = np.stack([2.5 * g.xi, -0.75 * g.xi])  # f(0) = 0, as the method assumes
        np.testing.assert_allclose(g.integrate(f), [2.5 * L**2 / 2, -0.75 * L**2 / 2], rtol=1e-13)


def test_integrate_second_order_and_weights() -> None:
    b = 0.37
    exact = (1 - np.cos(b * L)) / b  # int_0^L sin(b xi) dxi
    errs = []
    for dx in DXS:
        g = FlagellumGrid(L, float(dx))
        f = np.sin(b * g.xi)
        errs.append(abs(float(g.integrate(f)) - exact))
        assert float(g.integrate(f)) == pytest.approx(float(f @ g.quadrature_weights()), rel=1e-14)
    assert fitted_order(DXS, errs) == pytest.approx(2.0, abs=ORDER_TOL)
