"""Tests of the coupling function Gamma (Eq. 26, Fourier series, file format)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from metachron.errors import MetachronError, ParameterError, RunFileError
from metachron.phase.coupling_function import CouplingFunction

ALPHA = -0.3 * math.pi
PSI = np.linspace(-7.0, 7.0, 301)


def test_sinusoidal_values_and_derivatives() -> None:
    g = CouplingFunction.sinusoidal(1.3, ALPHA)
    np.testing.assert_allclose(g(PSI), -1.3 * np.sin(PSI + ALPHA), atol=1e-14)
    np.testing.assert_allclose(g.derivative(PSI), -1.3 * np.cos(PSI + ALPHA), atol=1e-14)
    np.testing.assert_allclose(g.derivative(PSI, 2), 1.3 * np.sin(PSI + ALPHA), atol=1e-14)
    np.testing.assert_allclose(g.derivative(PSI, 3), 1.3 * np.cos(PSI + ALPHA), atol=1e-14)
    assert g(np.zeros((2, 3))).shape == (2, 3)


def test_first_harmonic_round_trip_and_share() -> None:
    A, alpha = g_params = (0.7, -0.3 * math.pi)
    g = CouplingFunction.sinusoidal(*g_params)
    A_fit, alpha_fit = g.first_harmonic()
    assert A_fit == pytest.approx(A, abs=1e-14)
    assert alpha_fit == pytest.approx(alpha, abs=1e-14)
    assert g.first_harmonic_share == pytest.approx(1.0, abs=1e-15)
    mixed = CouplingFunction((0.5, 0.3, 0.0), (0.0, -0.4, 0.0 + 0.25))
    # m=1 power 0.09 + 0.16 = 0.25, m=2 power 0.0625 -> share 0.8
    assert mixed.first_harmonic_share == pytest.approx(0.8, abs=1e-14)


def test_general_series_and_fit_from_samples() -> None:
    g = CouplingFunction((0.2, -0.5, 0.1, 0.05), (0.0, 0.3, -0.2, 0.01))
    x = np.linspace(0.0, 2 * np.pi, 64, endpoint=False)
    expected = 0.2 - 0.5 * np.cos(x) + 0.1 * np.cos(2 * x) + 0.05 * np.cos(3 * x) \
        + 0.3 * np.sin(x) - 0.2 * np.sin(2 * x) + 0.01 * np.sin(3 * x)
    np.testing.assert_allclose(g(x), expected, atol=1e-14)
    fitted = CouplingFunction.from_samples(x, expected, order=3)
    np.testing.assert_allclose(fitted.cos_coeffs, g.cos_coeffs, atol=1e-13)
    np.testing.assert_allclose(fitted.sin_coeffs, g.sin_coeffs, atol=1e-13)
    # a truncated fit keeps the lower harmonics exactly on a uniform grid
    low = CouplingFunction.from_samples(x, expected, order=1)
    np.testing.assert_allclose(low.cos_coeffs, (0.2, -0.5), atol=1e-13)
    np.testing.assert_allclose(low.sin_coeffs, (0.0, 0.3), atol=1e-13)


def test_derivative_matches_finite_difference() -> None:
    g = CouplingFunction((0.1, 0.4, -0.3), (0.0, 0.2, 0.7))
    h = 1e-5
    fd = (g(PSI + h) - g(PSI - h)) / (2 * h)
    np.testing.assert_allclose(g.derivative(PSI), fd, atol=1e-9)


def test_dataset_round_trip(tmp_path: Path) -> None:
    g = CouplingFunction((0.2, -0.5, 0.1), (0.0, 0.3, -0.2), name="test")
    ds = g.to_dataset()
    assert set(ds.data_vars) == {"gamma_cos", "gamma_sin"}
    assert list(ds["harmonic"].values) == [0, 1, 2]
    path = tmp_path / "gamma.nc"
    ds.assign(extra=("x", np.arange(4.0))).to_netcdf(path)
    back = CouplingFunction.load(path)
    assert back.cos_coeffs == g.cos_coeffs
    assert back.sin_coeffs == g.sin_coeffs
    assert back.name == "test"


def test_validation_names_parameter() -> None:
    with pytest.raises(ParameterError, match=r"A = -1\.0"):
        CouplingFunction.sinusoidal(-1.0, 0.0)
    with pytest.raises(ParameterError, match="alpha"):
        CouplingFunction.sinusoidal(1.0, math.nan)
    with pytest.raises(ParameterError, match=r"gamma_cos\[1\]"):
        CouplingFunction((0.0, math.inf), (0.0, 0.0))
    with pytest.raises(ParameterError, match="gamma_sin"):
        CouplingFunction((0.0, 1.0), (0.0,))
    with pytest.raises(ParameterError, match="psi"):
        CouplingFunction.from_samples([0.0, 1.0], [1.0, 2.0], order=1)


def test_malformed_files(tmp_path: Path) -> None:
    with pytest.raises(RunFileError, match="does not exist"):
        CouplingFunction.load(tmp_path / "nope.nc")
    junk = tmp_path / "junk.nc"
    junk.write_text("not netcdf")
    with pytest.raises(MetachronError, match="cannot read"):
        CouplingFunction.load(junk)
    partial = tmp_path / "partial.nc"
    CouplingFunction.sinusoidal(1.0, ALPHA).to_dataset().drop_vars("gamma_sin").to_netcdf(partial)
    with pytest.raises(RunFileError, match=r"missing variable.*gamma_sin"):
        CouplingFunction.load(partial)
