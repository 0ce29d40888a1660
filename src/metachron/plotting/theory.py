"""Figures of the phase-reduced theory (Sec. IV): growth rates, stable counts, continuum
coefficients, collective frequency and wave velocity, winding-number histograms, and the
theory against the simulations (frequencies, their errors, the selection of twisted states;
the figures of docs/theory.md).

Every function returns a :class:`matplotlib.figure.Figure` built without pyplot, so no
backend or global state is touched; save it with ``fig.savefig(path)``.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from metachron.phase.continuum import collective_frequency, continuum_coefficients, wave_velocity
from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.frequency import (
    FORMULAS,
    PAPER_OMEGA_META,
    PAPER_OMEGA_SYNC,
    PAPER_TAU_META,
    TheoryInputs,
    frequency_predictions,
    gain_frequency,
)
from metachron.phase.stability import StabilityAnalysis, stable_counts
from metachron.phase.twisted import GaussianFit, discrete_gaussian_pmf

_STYLE = {"stable": ("-", "tab:blue"), "marginal": (":", "tab:gray"),
          "unstable": ("--", "tab:red")}
_COLORS = {10: "tab:blue", 20: "tab:olive", 30: "tab:orange", 50: "tab:green",
           70: "tab:red", 100: "tab:purple"}


def _color(n: int) -> str:
    return _COLORS.get(n, "tab:gray")


def plot_growth_rates(res: StabilityAnalysis) -> Figure:
    """``Re Lambda`` versus ``q = 2 pi k / N_c`` for each winding number (Eq. 32);
    stable states solid, marginal dotted, unstable dashed."""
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
    """``V(psi)``, ``D(psi)``, ``S(psi)`` of Eqs. 39-42 on ``(-pi, pi]``."""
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
    """``Omega(psi_0)`` (Eqs. 46-47) and ``v_m = -d Omega / psi_0`` (Eq. 51)."""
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


def plot_frequency_comparison(theory: TheoryInputs, states: pd.DataFrame,
                              twisted: pd.DataFrame | None = None) -> Figure:
    """``omega`` against ``tau_s``: simulation points and the formulas as curves.

    Every formula depends on ``psi_0`` only, so the curve ``(psi_0 / Omega(psi_0),
    Omega(psi_0))`` is common to all ``N_c``; the allowed states of each ``N_c``
    (``psi_0 = 2 pi n / N_c``) sit on it. Left: the full stable band ``|psi_0| < pi/2``;
    right: the ensemble's range.

    Parameters
    ----------
    theory
        The reduction's numbers.
    states
        Simulated samples with ``n_flagella``, ``tau_s`` and ``omega`` (one point each).
    twisted
        Optional targeted runs (same columns), drawn as open diamonds.
    """
    psi = np.linspace(-0.5 * math.pi, 0.5 * math.pi, 721)
    pred = frequency_predictions(theory, psi)
    fig = Figure(figsize=(10.0, 4.2), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, reach in zip(axes, (None, 0.075), strict=True):
        for col, style in (("omega_weak", "k:"), ("omega_gain", "C0-"),
                           ("omega_gain_gamma", "C3--")):
            ax.plot(psi / pred[col], pred[col], style, lw=1.2, label=FORMULAS[col])
        e = theory.eps
        scaled = gain_frequency(PAPER_OMEGA_SYNC * (1 - 2 * e), psi, e)
        ax.plot(psi / scaled, scaled, color="0.6", lw=0.8, label="gain scaled to 5.4 (paper)")
        ax.plot([0.0, PAPER_TAU_META], [PAPER_OMEGA_SYNC, PAPER_OMEGA_META], "k*", ms=9,
                label="paper: 5.4, 4.8 (N_c = 50)")
        for nf in sorted(states["n_flagella"].unique()):
            g = states[states["n_flagella"] == nf]
            ax.plot(g["tau_s"], g["omega"], "o", ms=4, color=_color(int(nf)), alpha=0.6,
                    label=f"ensemble N_c = {nf} ({len(g)})")
        if twisted is not None and len(twisted):
            ax.plot(twisted["tau_s"], twisted["omega"], "D", mfc="none", mec="k", ms=7,
                    label="twisted starts (limit cycle)")
        if reach is not None:
            ax.set_xlim(-reach, reach)
            ax.set_ylim(4.5, 5.8)
        ax.set_xlabel(r"steady delay $\tau_s$")
        ax.set_ylabel(r"beat frequency $\omega$")
    axes[0].set_title(r"all $|\psi_0| < \pi/2$")
    axes[1].set_title("ensemble range")
    axes[1].legend(fontsize=6.5, loc="lower center")
    return fig


def plot_frequency_errors(table: pd.DataFrame) -> Figure:
    """Relative error ``Omega_formula / omega_sim - 1`` of each gain formula against ``psi_0``.

    ``table`` has the columns ``n``, ``psi0`` and ``err_gain*`` of
    :func:`metachron.reproduce.theory.frequency_table`; in-phase rows (``n = 0``) are left out.
    """
    fig = Figure(figsize=(6.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    t = table[table["n"] != 0]
    markers = {"gain": "o", "gain_gamma": "s", "gain_h0": "^", "gain_u0": "v"}
    for key, mk in markers.items():
        ax.plot(np.abs(t["psi0"]), 100 * t["err_" + key], mk, mfc="none",
                label=FORMULAS["omega_" + key])
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel(r"$|\psi_0|$ (rad)")
    ax.set_ylabel(r"$\Omega_{\rm formula}/\omega_{\rm sim} - 1$ (%)")
    ax.set_title("gain formulas against the simulations (weak coupling: -60 % ... -10 %)")
    ax.legend(fontsize=7)
    return fig


def plot_selection(table: pd.DataFrame, labels: dict[str, str]) -> Figure:
    """Share of metachronal samples (left) and the Gaussian ``k`` (right) against ``N_c``.

    Parameters
    ----------
    table
        One row per ``N_c`` with ``{label}_share``, ``{label}_low``, ``{label}_high`` (Wilson
        interval), ``{label}_k`` and ``{label}_k_err`` for each label
        (:func:`metachron.reproduce.theory.selection_table`).
    labels
        ``{label: legend text}``; labels without columns in ``table`` are skipped.
    """
    fig = Figure(figsize=(10.0, 4.0), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    n = table["n_flagella"].to_numpy(dtype=float)
    for i, (label, text) in enumerate(labels.items()):
        if f"{label}_share" not in table:
            continue
        x = n * (1 + 0.02 * (i - 1))
        p = table[f"{label}_share"].to_numpy(dtype=float)
        lo, hi = table[f"{label}_low"].to_numpy(float), table[f"{label}_high"].to_numpy(float)
        has = np.isfinite(p)
        bars = np.clip(np.vstack([p - lo, hi - p]), 0.0, None)
        ax1.errorbar(x[has], 100 * p[has], yerr=100 * bars[:, has], fmt="o-", capsize=3,
                     label=text)
        k = table[f"{label}_k"].to_numpy(dtype=float)
        err = table[f"{label}_k_err"].to_numpy(dtype=float)
        ok = np.isfinite(k)
        ax2.errorbar(x[ok], k[ok], yerr=err[ok], fmt="o-", capsize=3, label=text)
    ax1.set_xlabel(r"$N_c$")
    ax1.set_ylabel("metachronal samples (%)")
    ax1.legend(fontsize=7)
    ax2.set_xscale("log")
    ax2.set_yscale("log")
    ref = np.array([10.0, 100.0])
    ax2.plot(ref, 10.0 / ref, "k:", lw=0.8, label=r"$\propto 1/N_c$")
    ax2.set_xlabel(r"$N_c$")
    ax2.set_ylabel(r"$k$ in $P(n) \propto e^{-k n^2}$")
    ax2.legend(fontsize=7)
    return fig
