"""Tests of twisted-state statistics (Gaussian law, Wilson intervals)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from metachron.errors import ParameterError
from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.phase_model import run_phase_model_ensemble
from metachron.phase.twisted import (
    discrete_gaussian_pmf,
    fit_discrete_gaussian,
    fit_power_law,
    sample_discrete_gaussian,
    winding_statistics,
)


@pytest.mark.parametrize("k", [0.02, 0.3, 1.5])
def test_fit_recovers_k_within_stated_error(k: float) -> None:
    rng = np.random.default_rng(42)
    fit = fit_discrete_gaussian(sample_discrete_gaussian(k, 4000, rng))
    assert abs(fit.k - k) < 3.0 * fit.k_stderr
    assert fit.k_stderr < 0.1 * k


def test_fit_error_has_nominal_coverage() -> None:
    rng = np.random.default_rng(7)
    k, inside, trials = 0.2, 0, 300
    for _ in range(trials):
        fit = fit_discrete_gaussian(sample_discrete_gaussian(k, 200, rng))
        inside += abs(fit.k - k) < 1.959964 * fit.k_stderr
    # 95 % nominal; binomial sd at 300 trials is 1.3 %
    assert 0.90 <= inside / trials <= 0.99


def test_pmf_normalised_and_mle_equation() -> None:
    q = np.arange(-60, 61)
    assert float(discrete_gaussian_pmf(q, 0.05).sum()) == pytest.approx(1.0, abs=1e-12)
    # samples {-1, 0, 0, 1}: the MLE makes E_k[q^2] equal the sample mean 1/2
    fit = fit_discrete_gaussian([-1, 0, 0, 1])
    assert float(np.sum(q**2 * discrete_gaussian_pmf(q, fit.k))) == pytest.approx(0.5, abs=1e-10)
    assert fit.mean_q2 == 0.5


def test_fit_degenerate_and_bad_input() -> None:
    fit = fit_discrete_gaussian([0, 0, 0])
    assert math.isinf(fit.k)
    with pytest.raises(ParameterError, match="q"):
        fit_discrete_gaussian([0.5, 1.0])
    with pytest.raises(ParameterError, match="q"):
        fit_discrete_gaussian([])


def test_power_law_exponent() -> None:
    n = np.array([10.0, 20.0, 40.0, 80.0])
    k = 3.0 / n
    beta, err = fit_power_law(n, k, 0.05 * k)
    assert beta == pytest.approx(1.0, abs=1e-12)
    assert err == pytest.approx(0.05 / math.sqrt(np.sum((np.log(n) - np.log(n).mean())**2)),
                                rel=1e-9)


def test_winding_statistics_from_ensembles() -> None:
    g = CouplingFunction.sinusoidal(1.0, -0.3 * math.pi)
    ens = {n: run_phase_model_ensemble(n, 12, g, seed=3, t_max=4000.0) for n in (8, 16)}
    stats = winding_statistics(ens)
    assert list(stats["n_flagella"].values) == [8, 16]
    for n in (8, 16):
        q = ens[n]["winding"].values
        row = stats.sel(n_flagella=n)
        assert int(row["n_used"]) == 12
        assert float(row["share_nonzero"]) == pytest.approx(np.count_nonzero(q) / 12)
        assert float(row["share_low"]) <= float(row["share_nonzero"]) <= float(row["share_high"])
