"""Statistics of twisted states selected from random initial phases.

For nearest-neighbour Kuramoto rings Wiley, Strogatz & Girvan (Chaos 16, 015103, 2006) found
the winding number ``q`` of the final state approximately Gaussian with width ``~ sqrt(N)``,
i.e. ``P(q) ~ exp(-k q^2)`` with ``k ~ 1/N``. This module fits ``k`` by maximum likelihood on
the discrete Gaussian over the integers, ``P(q) = exp(-k q^2) / Z(k)``,
``Z(k) = sum_{q in Z} exp(-k q^2)``, with the Fisher-information standard error
``1 / sqrt(n Var_k(q^2))``, and gives Wilson score intervals for the share of samples with
``q != 0`` (the paper's "percentage of metachronal-wave states", Fig. 3d).
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from metachron.errors import ParameterError
from metachron.statistics import wilson_interval
from metachron.types import FloatArray

if TYPE_CHECKING:  # xarray and scipy are imported where they are used
    import xarray as xr


def _support(k: float) -> NDArray[np.float64]:
    qmax = math.ceil(math.sqrt(40.0 / k)) + 2
    return np.arange(-qmax, qmax + 1, dtype=float)


def _moments(k: float) -> tuple[float, float]:
    """``E_k[q^2]`` and ``Var_k(q^2)`` of the discrete Gaussian."""
    q2 = _support(k) ** 2
    w = np.exp(-k * q2)
    w /= w.sum()
    m2 = float(np.dot(w, q2))
    return m2, float(np.dot(w, q2**2)) - m2**2


@dataclasses.dataclass(frozen=True)
class GaussianFit:
    """Maximum-likelihood fit of ``P(q) ~ exp(-k q^2)``.

    ``k = inf`` (and ``k_stderr = nan``) when every sample has ``q = 0``.
    """

    k: float
    k_stderr: float
    n_samples: int
    mean_q2: float

    @property
    def width(self) -> float:
        """Equivalent standard deviation ``1 / sqrt(2 k)``."""
        return 1.0 / math.sqrt(2.0 * self.k) if self.k > 0 else math.inf


def discrete_gaussian_pmf(q: ArrayLike, k: float) -> FloatArray:
    """``exp(-k q^2) / Z(k)`` on integers ``q``."""
    z = float(np.sum(np.exp(-k * _support(k) ** 2)))
    return np.asarray(np.exp(-k * np.asarray(q, dtype=float) ** 2) / z)


def sample_discrete_gaussian(k: float, size: int, rng: np.random.Generator) -> NDArray[np.int64]:
    """Draw ``size`` integers from the discrete Gaussian of parameter ``k``."""
    support = _support(k)
    return rng.choice(support.astype(np.int64), size=size, p=discrete_gaussian_pmf(support, k))


def fit_discrete_gaussian(q: ArrayLike) -> GaussianFit:
    """MLE of ``k``: solves ``E_k[q^2] = mean(q^2)``; error from the Fisher information."""
    values = np.asarray(q, dtype=float).ravel()
    if values.size == 0:
        raise ParameterError("q", "[]", "need at least one winding number")
    if not np.all(values == np.rint(values)):
        raise ParameterError("q", "non-integer values", "winding numbers must be integers")
    m2 = float(np.mean(values**2))
    n = int(values.size)
    if m2 == 0.0:
        return GaussianFit(math.inf, math.nan, n, 0.0)
    # E_k[q^2] decreases from ~1/(2k) (k -> 0) to 2 exp(-k) (k -> inf).
    def f(logk: float) -> float:
        return _moments(math.exp(logk))[0] - m2

    from scipy.optimize import brentq

    lo, hi = math.log(1e-6), math.log(60.0)
    if f(hi) > 0:
        hi = math.log(700.0)
    k = math.exp(brentq(f, lo, hi, xtol=1e-12))
    var = _moments(k)[1]
    return GaussianFit(k, 1.0 / math.sqrt(n * var) if var > 0 else math.nan, n, m2)


def winding_row(winding: ArrayLike, state: ArrayLike) -> tuple[int, float, float, float,
                                                               float, float]:
    """One ring ensemble's ``(n_used, share_nonzero, share_low, share_high, k, k_stderr)``.

    From the per-sample winding numbers and states of :func:`metachron.phase.phase_model.
    ensemble_arrays`; only ``"twisted"`` samples count (see :func:`winding_statistics`).
    """
    q = np.asarray(winding)[np.asarray(state) == "twisted"]
    fit = fit_discrete_gaussian(q) if q.size else GaussianFit(math.nan, math.nan, 0, math.nan)
    nonzero = int(np.count_nonzero(q))
    lo, hi = wilson_interval(nonzero, int(q.size)) if q.size else (math.nan, math.nan)
    share = nonzero / q.size if q.size else math.nan
    return int(q.size), share, lo, hi, fit.k, fit.k_stderr


def winding_statistics(ensembles: dict[int, xr.Dataset] | list[xr.Dataset]) -> xr.Dataset:
    """Per-``N_c`` statistics of ring ensembles (from ``phase_model.run_phase_model_ensemble``).

    Only samples whose ``state`` is ``"twisted"`` enter the fit and the shares. Returns a
    Dataset on dim ``n_flagella`` with ``n_samples``, ``n_used``, ``share_nonzero`` and its
    95 % Wilson bounds, ``k``, ``k_stderr`` and ``k_times_n`` (constant if ``k ~ 1/N``).
    """
    import xarray as xr

    items = list(ensembles.values()) if isinstance(ensembles, dict) else list(ensembles)
    rows = []
    for ds in sorted(items, key=lambda d: int(d.attrs["n_flagella"])):
        row = winding_row(ds["winding"].values, ds["state"].values)
        rows.append((int(ds.attrs["n_flagella"]), ds.sizes["sample"], *row))
    cols = list(zip(*rows, strict=True)) if rows else [()] * 8
    n_values = np.asarray(cols[0], dtype=np.int64)
    k = np.asarray(cols[6], dtype=float)
    names = ("n_samples", "n_used", "share_nonzero", "share_low", "share_high", "k", "k_stderr")
    data = {name: ("n_flagella", np.asarray(col)) for name, col in zip(names, cols[1:],
                                                                        strict=True)}
    data["k_times_n"] = ("n_flagella", k * n_values)
    return xr.Dataset(data, coords={"n_flagella": n_values},
                      attrs={"interval": "95 % Wilson score", "model": "P(q) ~ exp(-k q^2)"})


def fit_power_law(n: ArrayLike, k: ArrayLike, k_stderr: ArrayLike) -> tuple[float, float]:
    """Weighted fit ``log k = c - beta log N``; returns ``(beta, beta_stderr)``.

    Wiley, Strogatz & Girvan's Gaussian law corresponds to ``beta = 1``.
    """
    x = np.log(np.asarray(n, dtype=float))
    kk = np.asarray(k, dtype=float)
    ok = np.isfinite(kk) & (kk > 0) & np.isfinite(np.asarray(k_stderr, dtype=float))
    if np.count_nonzero(ok) < 2:
        raise ParameterError("k", "fewer than 2 finite values", "need >= 2 sizes to fit")
    y = np.log(kk[ok])
    sigma = np.asarray(k_stderr, dtype=float)[ok] / kk[ok]
    w = 1.0 / np.maximum(sigma, 1e-12) ** 2
    design = np.stack([np.ones(y.size), -x[ok]], axis=1)
    cov = np.linalg.inv(design.T @ (design * w[:, None]))
    coef = cov @ (design.T @ (w * y))
    return float(coef[1]), float(math.sqrt(cov[1, 1]))
