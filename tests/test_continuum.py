"""Tests of the continuum limit (Sec. IV C) and the wave velocity (Sec. IV D)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from metachron.phase.continuum import (
    collective_frequency,
    continuum_coefficients,
    continuum_rate,
    sinusoidal_continuum_coefficients,
    wave_velocity,
)
from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.phase_model import psi_rates
from metachron.phase.stability import growth_rate

EPS, OMEGA = 0.4, 1.1
ALPHA = -0.3 * math.pi
SIN = CouplingFunction.sinusoidal(1.0, ALPHA)
GENERAL = CouplingFunction((0.3, -0.5, 0.12, 0.03), (0.0, -0.7, 0.2, -0.05))
PSI = np.linspace(-math.pi, math.pi, 241)


@pytest.mark.parametrize(("A", "alpha", "d"), [(1.0, ALPHA, 1.0), (0.6, 0.9, 2.8),
                                               (2.0, -2.0, 0.5)])
def test_general_coefficients_equal_paper_formulas(A: float, alpha: float, d: float) -> None:
    g = CouplingFunction.sinusoidal(A, alpha)
    ours = continuum_coefficients(g, PSI, EPS, OMEGA, d)
    paper = sinusoidal_continuum_coefficients(A, alpha, PSI, EPS, OMEGA, d)
    for name in ("V", "D", "S"):
        np.testing.assert_allclose(getattr(ours, name), getattr(paper, name), atol=1e-13)


@pytest.mark.parametrize("gamma", [SIN, GENERAL])
def test_diffusion_positive_iff_stable(gamma: CouplingFunction) -> None:
    D = continuum_coefficients(gamma, PSI, EPS, OMEGA).D
    re = growth_rate(gamma, PSI, 2 * math.pi / 50, EPS, OMEGA).real
    mask = np.abs(D) > 1e-9
    np.testing.assert_array_equal(D[mask] > 0, re[mask] < 0)
    # long-wave limit: Lambda(q) -> -i V q / d - D q^2 / d^2
    q = 1e-4
    lam = growth_rate(gamma, PSI, q, EPS, OMEGA)
    coeffs = continuum_coefficients(gamma, PSI, EPS, OMEGA)
    np.testing.assert_allclose(lam.real, -coeffs.D * q**2, atol=1e-15, rtol=1e-6)
    np.testing.assert_allclose(lam.imag, -coeffs.V * q, atol=1e-15, rtol=1e-6)


@pytest.mark.parametrize("gamma", [SIN, GENERAL])
@pytest.mark.parametrize("psi0", [0.0, 0.4, -1.1])
def test_continuum_matches_discrete_for_slow_perturbation(gamma: CouplingFunction,
                                                          psi0: float) -> None:
    # psi_j = psi0 + a sin(kappa j d): Eq. 25 minus Eq. 39 is O(kappa^3)
    d, a, n = 1.0, 0.3, 512
    errors = []
    for mode in (2, 4, 8):
        kappa = 2 * math.pi * mode / (n * d)
        nu = np.arange(n) * d
        psi = psi0 + a * np.sin(kappa * nu)
        discrete = psi_rates(psi, gamma, EPS, OMEGA, "periodic")
        coeffs = continuum_coefficients(gamma, psi, EPS, OMEGA, d)
        cont = continuum_rate(coeffs, a * kappa * np.cos(kappa * nu),
                              -a * kappa**2 * np.sin(kappa * nu))
        errors.append(float(np.max(np.abs(discrete - cont))))
        scale = float(np.max(np.abs(discrete)))
        assert errors[-1] < 0.05 * scale
    # halving the wavelength multiplies the error by 2^3 = 8
    ratios = np.array(errors[1:]) / np.array(errors[:-1])
    np.testing.assert_allclose(ratios, 8.0, rtol=0.05)


def test_collective_frequency_and_wave_velocity() -> None:
    psi0 = np.array([-1.0, -0.2, 0.3, 1.2])
    omega_c = collective_frequency(SIN, psi0, EPS, OMEGA)
    np.testing.assert_allclose(
        omega_c, OMEGA - 2 * EPS * OMEGA * math.sin(ALPHA) * np.cos(psi0), atol=1e-14)
    v = wave_velocity(SIN, psi0, EPS, OMEGA, d=2.8)
    np.testing.assert_allclose(v, -2.8 * omega_c / psi0, atol=1e-14)
    # psi0 > 0 travels toward -nu (Sec. IV D)
    np.testing.assert_array_equal(np.sign(v), -np.sign(psi0))
    assert math.isnan(float(wave_velocity(SIN, 0.0, EPS, OMEGA)))
