"""The one Wilson score interval (metachron.statistics) and its re-exports."""

from __future__ import annotations

import math

import pytest

from metachron.errors import ParameterError
from metachron.phase import twisted
from metachron.statistics import Z95, wilson_interval


def test_wilson_interval_known_values() -> None:
    lo, hi = wilson_interval(5, 10, z=1.96)
    assert lo == pytest.approx(0.2366, abs=5e-5)
    assert hi == pytest.approx(0.7634, abs=5e-5)
    # textbook value for 50/100 at 95 %: (0.4038, 0.5962)
    lo, hi = wilson_interval(50, 100)
    assert lo == pytest.approx(0.40383, abs=1e-5)
    assert hi == pytest.approx(0.59617, abs=1e-5)
    from scipy.stats import norm

    assert norm.ppf(0.975) == pytest.approx(Z95, rel=1e-14)  # two-sided 95 % quantile


@pytest.mark.parametrize("n", [3, 6, 7, 12, 14, 24, 25, 28, 35, 48])
def test_wilson_lower_bound_is_exactly_zero_at_no_successes(n: int) -> None:
    # the formula centre - half leaves 5.6e-17 for n = 3 (the former phase/twisted.py copy)
    lo, hi = wilson_interval(0, n)
    assert lo == 0.0
    z2 = Z95 * Z95
    assert hi == pytest.approx(z2 / (n + z2), rel=1e-12)  # closed form of the k = 0 bound


@pytest.mark.parametrize("n", [10, 13, 25, 27, 28, 30, 34, 35, 38, 41])
def test_wilson_upper_bound_is_exactly_one_at_all_successes(n: int) -> None:
    lo, hi = wilson_interval(n, n)
    assert hi == 1.0
    z2 = Z95 * Z95
    assert lo == pytest.approx(n / (n + z2), rel=1e-12)


def test_wilson_refuses_impossible_counts() -> None:
    with pytest.raises(ParameterError, match="successes, trials"):
        wilson_interval(3, 2)
    with pytest.raises(ParameterError, match="successes, trials"):
        wilson_interval(0, 0)


def test_one_copy_everywhere() -> None:
    from metachron.ensemble import statistics as ensemble_statistics

    assert ensemble_statistics.wilson_interval is wilson_interval
    assert twisted.wilson_interval is wilson_interval


def test_winding_statistics_uses_exact_edges() -> None:
    import numpy as np
    import xarray as xr

    ds = xr.Dataset({"winding": ("sample", np.zeros(3, dtype=np.int64)),
                     "state": ("sample", np.array(["twisted"] * 3))},
                    attrs={"n_flagella": 8})
    stats = twisted.winding_statistics([ds])
    assert float(stats["share_low"].values[0]) == 0.0
    assert float(stats["share_nonzero"].values[0]) == 0.0
    empty = ds.assign(state=("sample", np.array(["other"] * 3)))
    assert math.isnan(float(twisted.winding_statistics([empty])["share_low"].values[0]))
