"""Small statistics of ensemble results: Wilson intervals, binomial tests, standard errors.

Used by the simulation's ensembles, the phase model's twisted-state statistics and the
reproduction report alike (one copy of each rule).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from metachron.errors import ParameterError

#: Normal quantile of the two-sided 95 % intervals.
Z95 = 1.959963984540054


def wilson_interval(successes: int, trials: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % by default).

    Parameters
    ----------
    successes, trials
        ``k`` successes in ``n >= 1`` trials.
    z
        Normal quantile.

    Returns
    -------
    low, high
        The interval, inside ``[0, 1]``; it contains ``k / n``. At the edges the bounds are
        exact: ``low = 0`` for ``k = 0`` and ``high = 1`` for ``k = n`` (no round-off).

    Raises
    ------
    ParameterError
        Unless ``n >= 1`` and ``0 <= k <= n``.
    """
    if trials < 1 or not 0 <= successes <= trials:
        raise ParameterError("successes, trials", (successes, trials), "0 <= k <= n, n >= 1")
    p = successes / trials
    denom = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    low = 0.0 if successes == 0 else max(0.0, centre - half)  # exact ends: no round-off
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return min(low, p), max(high, p)


def sign_balance_p(positive: int, negative: int) -> float:
    """Two-sided exact binomial p-value of ``positive`` vs ``negative`` under ``p = 1/2``."""
    n = positive + negative
    if n == 0:
        return math.nan
    from scipy.stats import binomtest  # imported here: scipy.stats costs seconds to load

    return float(binomtest(positive, n, 0.5).pvalue)


def mean_and_error(values: ArrayLike) -> tuple[float, float, int]:
    """Mean, its standard error ``std / sqrt(n)`` (ddof 1) and ``n`` of the finite values."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan, math.nan, 0
    err = float(np.std(x, ddof=1) / math.sqrt(x.size)) if x.size > 1 else math.nan
    return float(np.mean(x)), err, int(x.size)
