"""The compiled FFT transforms against their closed-form matrices, and the dense/FFT choice."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.fft

from metachron import transforms


def hartley_matrix(n: int) -> np.ndarray:
    arg = 2.0 * np.pi * np.outer(np.arange(n), np.arange(n)) / n
    return (np.cos(arg) + np.sin(arg)) / np.sqrt(n)


def dst1_matrix(n: int) -> np.ndarray:
    j = np.arange(1, n + 1)
    return np.sqrt(2.0 / (n + 1)) * np.sin(np.pi * np.outer(j, j) / (n + 1))


@pytest.mark.parametrize("n", [1, 2, 3, 4, 7, 10, 64, 97, 101, 128])
def test_hartley_equals_its_matrix_and_is_its_own_inverse(n: int) -> None:
    x = np.random.default_rng(n).standard_normal((3, n, 5))
    y = transforms.apply(transforms.HARTLEY, x)
    np.testing.assert_allclose(y, np.einsum("kj,sjn->skn", hartley_matrix(n), x),
                               rtol=0, atol=1e-13 * max(1, n))
    np.testing.assert_allclose(transforms.apply(transforms.HARTLEY, y), x, rtol=0, atol=1e-13 * n)


@pytest.mark.parametrize("n", [1, 2, 3, 10, 63, 99, 100])
def test_dst1_equals_its_matrix_and_scipy(n: int) -> None:
    x = np.random.default_rng(n).standard_normal((2, n, 4))
    y = transforms.apply(transforms.DST1, x)
    np.testing.assert_allclose(y, np.einsum("kj,sjn->skn", dst1_matrix(n), x),
                               rtol=0, atol=1e-13 * max(1, n))
    np.testing.assert_allclose(y, scipy.fft.dst(x, type=1, axis=-2, norm="ortho"), rtol=0,
                               atol=1e-14 * max(1, n))
    np.testing.assert_allclose(transforms.apply(transforms.DST1, y), x, rtol=0, atol=1e-13 * n)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 10, 11, 64, 97, 101])
def test_folded_transforms_equal_their_matrices(n: int) -> None:
    x = np.random.default_rng(n).standard_normal((2, n, 6))
    for kind, matrix in ((transforms.HARTLEY_FOLDED, hartley_matrix(n)),
                         (transforms.DST1_FOLDED, dst1_matrix(n))):
        first, second = transforms.folded_matrices_cached(kind, n)
        # half the multiply-adds of the dense product
        assert first.size + second.size <= (n * n) // 2 + n + 1
        y = transforms.apply(kind, x, first, second)
        np.testing.assert_allclose(y, np.einsum("kj,sjn->skn", matrix, x), rtol=0,
                                   atol=1e-13 * max(1, n))
        np.testing.assert_allclose(transforms.apply(kind, y, first, second), x, rtol=0,
                                   atol=1e-13 * max(1, n))


@pytest.mark.parametrize(("kind", "n", "code"), [
    (transforms.HARTLEY, 63, transforms.DENSE),
    (transforms.HARTLEY, 64, transforms.HARTLEY),
    (transforms.HARTLEY, 101, transforms.HARTLEY_FOLDED),
    (transforms.DST1, 30, transforms.DENSE),
    (transforms.DST1, 100, transforms.DST1_FOLDED),
    (transforms.DST1, 159, transforms.DST1),
])
def test_transform_for(kind: int, n: int, code: int) -> None:
    assert transforms.transform_for(kind, n) == code


def test_apply_keeps_shape_and_refuses_unknown_codes() -> None:
    x = np.arange(12.0).reshape(4, 3)  # no batch axis
    assert transforms.apply(transforms.HARTLEY, x).shape == (4, 3)
    with pytest.raises(ValueError, match="unknown transform code"):
        transforms.apply(transforms.DENSE, x)
    with pytest.raises(ValueError, match="no folded form"):
        transforms.folded_matrices(transforms.HARTLEY, 4)


@pytest.mark.parametrize(("n", "expected"), [(1, 1), (2, 2), (12, 3), (97, 97), (202, 101),
                                             (1024, 2), (3 * 7 * 19, 19), (2 * 11 * 11, 11)])
def test_largest_prime_factor(n: int, expected: int) -> None:
    assert transforms.largest_prime_factor(n) == expected


@pytest.mark.parametrize(
    ("kind", "n", "fft"),
    [
        (transforms.HARTLEY, 63, False),  # below FFT_MIN_SMOOTH
        (transforms.HARTLEY, 64, True),
        (transforms.HARTLEY, 100, True),
        (transforms.HARTLEY, 101, False),  # prime: Bluestein, slower than dense here
        (transforms.HARTLEY, 509, False),
        (transforms.HARTLEY, 601, False),  # prime: Bluestein still loses to the folded product
        (transforms.HARTLEY, 701, True),  # prime, but from FFT_MIN_ANY on any length
        (transforms.DST1, 99, False),  # length 200, but below FFT_MIN_SMOOTH
        (transforms.DST1, 159, True),  # length 320
        (transforms.DST1, 200, False),  # length 402 = 2 * 3 * 67
        (transforms.DST1, 600, False),  # length 1202 = 2 * 601
        (transforms.DST1, 700, True),  # length 1402 = 2 * 701, from FFT_MIN_ANY
    ],
)
def test_prefers_fft(kind: int, n: int, fft: bool) -> None:
    assert transforms.prefers_fft(kind, n) is fft
