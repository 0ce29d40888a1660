"""The array coupling of Eq. (1): adjacency, mode bases and the solve of (I - eps A) y = rhs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from metachron import transforms
from metachron.coupling import (
    DenseBasis,
    HartleyBasis,
    ModeBasis,
    SineBasis,
    adjacency,
    mode_basis,
)
from metachron.params import max_coupling

SIZES = [1, 2, 3, 4, 7, 10, 31]
BCS = ["periodic", "open"]
N_XI = 6  # length of the xi axis in the test arrays (any length works: A acts on axis -2)


def apply_along_flagella(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``M`` acting on axis -2 of ``x``."""
    return np.einsum("jk,...kn->...jn", M, x)


def reference_adjacency(n: int, bc: str) -> np.ndarray:
    """Nearest-neighbour adjacency built entry by entry (independent of the library)."""
    A = np.zeros((n, n))
    for j in range(n):
        for step in (-1, 1):
            k = j + step
            if bc == "periodic":
                A[j, k % n] += 1.0
            elif 0 <= k < n:
                A[j, k] += 1.0
    return A


@pytest.mark.parametrize("bc", BCS)
@pytest.mark.parametrize("n", SIZES)
def test_adjacency(n: int, bc: str) -> None:
    np.testing.assert_array_equal(adjacency(n, bc), reference_adjacency(n, bc))


def test_adjacency_small_cases_spelled_out() -> None:
    np.testing.assert_array_equal(adjacency(1, "periodic"), [[2.0]])
    np.testing.assert_array_equal(adjacency(2, "periodic"), [[0, 2], [2, 0]])
    np.testing.assert_array_equal(adjacency(1, "open"), [[0.0]])
    np.testing.assert_array_equal(adjacency(2, "open"), [[0, 1], [1, 0]])
    with pytest.raises(ValueError, match="ring"):
        adjacency(3, "ring")
    with pytest.raises(ValueError, match="ring"):
        mode_basis(3, "ring")


@pytest.mark.parametrize("bc", BCS)
@pytest.mark.parametrize("n", SIZES)
def test_basis_is_an_orthonormal_eigenbasis(n: int, bc: str) -> None:
    basis = mode_basis(n, bc)
    assert isinstance(basis, HartleyBasis if bc == "periodic" else SineBasis)
    Q = basis.vectors
    A = adjacency(n, bc)
    np.testing.assert_allclose(Q.T @ Q, np.eye(n), rtol=0, atol=1e-13)
    # column k is the eigenvector of eigenvalue k (same order)
    np.testing.assert_allclose(A @ Q, Q * basis.eigenvalues, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        np.sort(basis.eigenvalues), np.linalg.eigvalsh(A), rtol=0, atol=1e-12
    )


def test_eigenvalues_closed_forms() -> None:
    np.testing.assert_allclose(
        HartleyBasis(6).eigenvalues, [2, 1, -1, -2, -1, 1], rtol=0, atol=1e-15
    )
    np.testing.assert_allclose(
        SineBasis(3).eigenvalues, [math.sqrt(2), 0, -math.sqrt(2)], rtol=0, atol=1e-15
    )
    # the in-phase vector is the eigenvector of lambda = 2 on a ring (Eq. 8)
    ones = np.ones(5)
    np.testing.assert_allclose(adjacency(5, "periodic") @ ones, 2 * ones, rtol=0, atol=0)


@pytest.mark.parametrize("bc", BCS)
@pytest.mark.parametrize("n", [1, 3, 10, 64, 101, 400])
def test_to_modes_and_from_modes_are_inverse(n: int, bc: str) -> None:
    basis = mode_basis(n, bc)
    x = np.random.default_rng(n).standard_normal((2, n, N_XI))
    np.testing.assert_allclose(basis.from_modes(basis.to_modes(x)), x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(basis.to_modes(basis.from_modes(x)), x, rtol=0, atol=1e-12)
    # orthonormal: the transform preserves the Euclidean norm along the flagellum axis
    np.testing.assert_allclose(
        np.linalg.norm(basis.to_modes(x), axis=-2), np.linalg.norm(x, axis=-2), rtol=1e-12
    )


def solve_residual(basis: ModeBasis, A: np.ndarray, eps: float, rhs: np.ndarray) -> float:
    y = basis.solve(eps, rhs)
    back = y - eps * apply_along_flagella(A, y)
    return float(np.abs(back - rhs).max() / np.abs(rhs).max())


@pytest.mark.parametrize("bc", BCS)
@pytest.mark.parametrize("n", SIZES)
@pytest.mark.parametrize("fraction", [0.0, 0.5, 0.8, 0.999])
def test_solve_checked_by_multiplying_back(n: int, bc: str, fraction: float) -> None:
    eps_max = max_coupling(n, bc)
    eps = 5.0 * fraction if math.isinf(eps_max) else fraction * eps_max
    A = adjacency(n, bc)
    rhs = np.random.default_rng(1).standard_normal((3, n, N_XI))
    residual = solve_residual(mode_basis(n, bc), A, eps, rhs)
    # round-off grows with the condition number 1/(1 - eps lambda_max) of I - eps A
    cond = float(np.linalg.cond(np.eye(n) - eps * A))
    assert residual < 1e-14 * max(10.0, cond)


@pytest.mark.parametrize("bc", BCS)
@pytest.mark.parametrize("n", [2, 5, 12])
def test_fast_bases_equal_dense_eigenbasis_and_numpy_solve(n: int, bc: str) -> None:
    eps = 0.4 if bc == "periodic" else 0.45
    A = adjacency(n, bc)
    rhs = np.random.default_rng(2).standard_normal((n, N_XI))
    expected = np.linalg.solve(np.eye(n) - eps * A, rhs)
    fast = mode_basis(n, bc).solve(eps, rhs)
    dense = DenseBasis(A).solve(eps, rhs)
    np.testing.assert_allclose(fast, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(dense, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        np.sort(DenseBasis(A).gains(eps)), np.sort(mode_basis(n, bc).gains(eps)), rtol=1e-13
    )


@pytest.mark.parametrize("bc", BCS)
@pytest.mark.parametrize("n", [64, 159, 300, 701])
def test_fft_and_folded_paths_equal_the_dense_product(bc: str, n: int) -> None:
    basis = mode_basis(n, bc)
    # ring: 64, 300 (smooth), 701 (prime; Bluestein) FFTs, 159 = 3 * 53 folded;
    # chain: 159 (length 320), 701 FFTs, 64 (length 130 = 2 * 5 * 13), 300 folded
    uses_fft = n == 701 or (n in (64, 300)) == (bc == "periodic")
    fft = transforms.HARTLEY if bc == "periodic" else transforms.DST1
    folded = transforms.HARTLEY_FOLDED if bc == "periodic" else transforms.DST1_FOLDED
    assert basis.transform_code == (fft if uses_fft else folded)
    x = np.random.default_rng(4).standard_normal((2, n, N_XI))
    dense = np.einsum("jk,...jn->...kn", basis.vectors, x)  # Q^T x, Q from the closed form
    np.testing.assert_allclose(basis.to_modes(x), dense, rtol=0, atol=1e-12)
    A = adjacency(n, bc)
    eps = 0.45
    expected = np.linalg.solve(np.eye(n) - eps * A, x[0])
    np.testing.assert_allclose(basis.solve(eps, x[0]), expected, rtol=0, atol=1e-11)
    assert solve_residual(basis, A, eps, x) < 1e-12


def test_single_open_flagellum_is_uncoupled() -> None:
    basis = mode_basis(1, "open")
    assert abs(basis.eigenvalues[0]) < 1e-15  # 2 cos(pi/2): no neighbours
    rhs = np.random.default_rng(5).standard_normal((4, 1, N_XI))
    for eps in (0.4, 3.0):
        np.testing.assert_allclose(basis.solve(eps, rhs), rhs, rtol=1e-14, atol=0)
    np.testing.assert_array_equal(basis.solve(0.4, rhs), rhs)


def test_pair_closed_form() -> None:
    # open pair: A = [[0,1],[1,0]] -> y = (rhs + eps * swap(rhs)) / (1 - eps^2)
    eps = 0.4
    rhs = np.random.default_rng(6).standard_normal((2, N_XI))
    expected = (rhs + eps * rhs[::-1]) / (1 - eps**2)
    np.testing.assert_allclose(mode_basis(2, "open").solve(eps, rhs), expected, rtol=1e-14)
    np.testing.assert_allclose(
        np.sort(mode_basis(2, "open").gains(eps)), [1 / (1 + eps), 1 / (1 - eps)], rtol=1e-14
    )
    # periodic pair: each flagellum sees the other twice, A = [[0,2],[2,0]]
    expected = (rhs + 2 * eps * rhs[::-1]) / (1 - 4 * eps**2)
    np.testing.assert_allclose(mode_basis(2, "periodic").solve(eps, rhs), expected, rtol=1e-13)


def test_single_periodic_flagellum_gain_eq8() -> None:
    # N_c = 1 on a ring: coupled to its own two images, (1 - 2 eps) dh/dt = N(h) (Eq. 8)
    rhs = np.random.default_rng(7).standard_normal((1, N_XI))
    for eps in (0.1, 0.4, 0.49):
        np.testing.assert_allclose(
            mode_basis(1, "periodic").solve(eps, rhs), rhs / (1 - 2 * eps), rtol=1e-14
        )


def test_in_phase_mode_gain_on_a_ring() -> None:
    eps, n = 0.4, 10
    h = np.tile(np.random.default_rng(8).standard_normal(N_XI), (n, 1))
    np.testing.assert_allclose(mode_basis(n, "periodic").solve(eps, h), h / (1 - 2 * eps),
                               rtol=1e-13)


@pytest.mark.parametrize("bc", BCS)
@pytest.mark.parametrize("n", [2, 3, 10, 50])
def test_max_coupling_is_the_positive_definiteness_bound(n: int, bc: str) -> None:
    A = adjacency(n, bc)
    bound = max_coupling(n, bc)
    assert bound == pytest.approx(1.0 / np.linalg.eigvalsh(A).max(), rel=1e-12)
    below = np.linalg.eigvalsh(np.eye(n) - bound * (1 - 1e-6) * A).min()
    at = np.linalg.eigvalsh(np.eye(n) - bound * A).min()
    assert below > 0
    assert abs(at) < 1e-12


def test_dense_basis_rejects_bad_matrices() -> None:
    with pytest.raises(ValueError, match="square"):
        DenseBasis(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="symmetric"):
        DenseBasis(np.array([[0.0, 1.0], [0.0, 0.0]]))


# -- beyond the paper: longer-range kernels through the same solver -----------------------


@pytest.mark.parametrize(("n", "bc", "R", "p"), [(8, "periodic", 3, 1.0), (9, "periodic", 4, 2.0),
                                                 (8, "open", 3, 1.5), (12, "open", 2, 0.0)])
def test_longer_range_kernel_basis_and_solve(n: int, bc: str, R: int, p: float) -> None:
    A = np.zeros((n, n))
    for j in range(n):
        for r in range(1, R + 1):
            for k in (j - r, j + r):
                if bc == "periodic":
                    A[j, k % n] += r ** (-p)
                elif 0 <= k < n:
                    A[j, k] += r ** (-p)
    np.testing.assert_allclose(adjacency(n, bc, R, p), A, rtol=0, atol=1e-15)
    basis = mode_basis(n, bc, R, p)
    Q = basis.vectors
    np.testing.assert_allclose(Q.T @ Q, np.eye(n), rtol=0, atol=1e-13)
    np.testing.assert_allclose(A @ Q, Q * basis.eigenvalues, rtol=0, atol=1e-12)
    eps = 0.9 * max_coupling(n, bc, R, p)
    assert eps == pytest.approx(0.9 / np.linalg.eigvalsh(A).max(), rel=1e-12)
    rhs = np.random.default_rng(9).standard_normal((n, N_XI))
    np.testing.assert_allclose(basis.solve(eps, rhs), np.linalg.solve(np.eye(n) - eps * A, rhs),
                               rtol=0, atol=1e-11)
