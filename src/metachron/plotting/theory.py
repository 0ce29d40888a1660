"""Figures of the phase-reduced theory (Sec. IV): growth rates, stable counts, continuum
coefficients, collective frequency and wave velocity, winding-number histograms.

Every function returns a :class:`matplotlib.figure.Figure` built without pyplot, so no
backend or global state is touched; save it with ``fig.savefig(path)``.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from metachron.phase.continuum import collective_frequency, continuum_coefficients, wave_velocity
from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.stability import StabilityAnalysis, stable_counts
from metachron.phase.twisted import GaussianFit, discrete_gaussian_pmf

_STYLE = {"stable": ("-", "tab:blue"), "marginal": (":", "tab:gray"),
          "unstable": ("--", "tab:red")}


def plot_growth_rates(res: StabilityAnalysis) -> Figure:
    """``Re Lambda`` versus ``q = 2 pi k / N_c`` for each winding number (Eq.
    (linear-growth-rate-a)); stable states solid, marginal dotted, unstable dashed."""
    fig = Figure(figsize=(6.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    n = res.n_flagella
    q = 2.0 * math.pi * np.arange(1, n) / n
    for s in res.states:
        ls, color = _STYLE[s.status]
        ax.plot(q / math.pi, s.growth_rates.real, ls=ls, color=color, marker=".", lw=1.0)
    for status, (ls, color) in _STYLE.items():
        ax.plot([], [], ls=ls, color=color, label=status)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel(r"$q/\pi$")
    ax.set_ylabel(r"Re $\Lambda$")
    ax.set_title(f"twisted states, $N_c = {n}$ ({res.n_stable} stable)")
    ax.legend()
    return fig


def plot_stable_counts(gamma: CouplingFunction, n_values: ArrayLike, eps: float = 0.4,
                       omega: float = 1.1) -> Figure:
    """Number of linearly stable (and marginal) twisted states versus ``N_c``."""
    ns = np.asarray(n_values, dtype=np.int64)
    stable, marginal = stable_counts(gamma, ns, eps, omega)
    fig = Figure(figsize=(6.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    ax.step(ns, stable, where="mid", label="stable")
    ax.plot(ns, marginal, "o", ms=3, label="marginal")
    ax.set_xlabel(r"$N_c$")
    ax.set_ylabel("number of twisted states")
    ax.legend()
    return fig


def plot_continuum_coefficients(gamma: CouplingFunction, eps: float = 0.4,
                                omega: float = 1.1, d: float = 1.0) -> Figure:
    """``V(psi)``, ``D(psi)``, ``S(psi)`` of Eq. (psi-continuum) on ``(-pi, pi]``."""
    psi = np.linspace(-math.pi, math.pi, 361)
    c = continuum_coefficients(gamma, psi, eps, omega, d)
    fig = Figure(figsize=(6.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    for name in ("V", "D", "S"):
        ax.plot(psi / math.pi, getattr(c, name), label=f"${name}(\\psi)$")
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel(r"$\psi/\pi$")
    ax.legend()
    return fig


def plot_collective_frequency(gamma: CouplingFunction, eps: float = 0.4, omega: float = 1.1,
                              d: float = 1.0) -> Figure:
    """``Omega(psi_0)`` (Eq. (collective-frequency)) and ``v_m`` (Eq. (phase-velocity-2))."""
    psi = np.linspace(-math.pi, math.pi, 360)
    fig = Figure(figsize=(6.0, 6.0), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(psi / math.pi, collective_frequency(gamma, psi, eps, omega))
    ax1.set_ylabel(r"$\Omega$")
    ax2.plot(psi / math.pi, wave_velocity(gamma, psi, eps, omega, d))
    ax2.axhline(0.0, color="k", lw=0.5)
    ax2.set_ylabel(r"$v_m$")
    ax2.set_yscale("symlog")
    ax2.set_xlabel(r"$\psi_0/\pi$")
    return fig


def plot_winding_histogram(q: ArrayLike, fit: GaussianFit | None = None,
                           title: str = "") -> Figure:
    """Histogram of winding numbers with the fitted ``P(q) ~ exp(-k q^2)`` overlaid."""
    values = np.asarray(q, dtype=np.int64).ravel()
    fig = Figure(figsize=(6.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    lo, hi = (int(values.min()), int(values.max())) if values.size else (0, 0)
    support = np.arange(lo - 1, hi + 2)
    counts = np.array([np.count_nonzero(values == s) for s in support])
    ax.bar(support, counts / max(values.size, 1), width=0.8, label="samples")
    if fit is not None and math.isfinite(fit.k):
        ax.plot(support, discrete_gaussian_pmf(support, fit.k), "k.-",
                label=f"$k = {fit.k:.3g} \\pm {fit.k_stderr:.2g}$")
    ax.set_xlabel("winding number $q$")
    ax.set_ylabel("probability")
    ax.set_title(title)
    ax.legend()
    return fig
