"""Figures of the numerical phase reduction (Sec. IV A): the limit cycle ``h_0(xi, theta)``,
the adjoint zero mode ``U_0^*(xi, theta)`` and ``Gamma(psi)`` with its sinusoidal fit
(Eq. 26). Built on :class:`matplotlib.figure.Figure` (no pyplot, no backend state).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from metachron.io import atomic_path
from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.reduction import PhaseReduction


def _field(red: PhaseReduction, values: np.ndarray, title: str, label: str) -> Figure:
    fig = Figure(figsize=(6.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    lim = float(np.max(np.abs(values)))
    mesh = ax.pcolormesh(
        red.xi, red.theta / math.pi, values, cmap="RdBu_r", vmin=-lim, vmax=lim, shading="auto"
    )
    fig.colorbar(mesh, ax=ax, label=label)
    ax.set_xlabel(r"$\xi$")
    ax.set_ylabel(r"$\theta/\pi$")
    ax.set_title(title)
    return fig


def plot_cycle(red: PhaseReduction, n_snapshots: int = 8) -> Figure:
    """``h_0(xi, theta)`` over one cycle: snapshots (left) and the full field (right)."""
    fig = Figure(figsize=(10.0, 4.0), layout="constrained")
    ax, ax2 = fig.subplots(1, 2)
    xi = np.concatenate([[0.0], red.xi])
    stride = max(1, red.theta.size // n_snapshots)
    for k in range(0, red.theta.size, stride):
        ax.plot(
            xi, np.concatenate([[0.0], red.states[k]]), label=rf"{red.theta[k] / math.pi:.2f}$\pi$"
        )
    ax.set_xlabel(r"$\xi$")
    ax.set_ylabel(r"$h_0(\xi, \theta)$")
    ax.set_title(rf"limit cycle, $\omega = {red.omega:.4f}$, $T = {red.period:.4f}$")
    ax.legend(title=r"$\theta$", fontsize="small")
    lim = float(np.max(np.abs(red.states)))
    mesh = ax2.pcolormesh(
        red.xi, red.theta / math.pi, red.states, cmap="RdBu_r", vmin=-lim, vmax=lim, shading="auto"
    )
    fig.colorbar(mesh, ax=ax2, label=r"$h_0$")
    ax2.set_xlabel(r"$\xi$")
    ax2.set_ylabel(r"$\theta/\pi$")
    return fig


def plot_adjoint(red: PhaseReduction) -> Figure:
    """The adjoint zero mode ``U_0^*(xi, theta)`` (Appendix A); Eq. 17."""
    return _field(red, red.u0_star, r"adjoint zero mode $U_0^*(\xi, \theta)$", r"$U_0^*$")


def plot_gamma(red: PhaseReduction, n_psi: int = 400) -> Figure:
    """``Gamma(psi)`` (all harmonics) and ``-A sin(psi + alpha)`` (Eq. 26)."""
    psi = np.linspace(-math.pi, math.pi, n_psi)
    fig = Figure(figsize=(6.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(psi / math.pi, red.gamma(psi), lw=2.0, label=r"$\Gamma(\psi)$ (phase reduction)")
    fit = CouplingFunction.sinusoidal(red.A, red.alpha)
    ax.plot(
        psi / math.pi,
        fit(psi) + red.coefficients_cos[0],
        "--",
        label=rf"$-A\sin(\psi+\alpha)$, $A = {red.A:.3f}$, $\alpha = {red.alpha / math.pi:.3f}\pi$",
    )
    ax.axhline(0.0, color="k", lw=0.5)
    ax.axvline(0.0, color="k", lw=0.5)
    ax.set_xlabel(r"$\psi/\pi$")
    ax.set_ylabel(r"$\Gamma$")
    ax.set_title(f"coupling function, first-harmonic share {red.first_harmonic_share:.6f}")
    ax.legend(fontsize="small")
    return fig


def save_reduction_plots(red: PhaseReduction, directory: str | Path) -> list[Path]:
    """Write ``limit_cycle.png``, ``adjoint.png`` and ``gamma.png`` into ``directory``."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in (
        ("limit_cycle.png", plot_cycle(red)),
        ("adjoint.png", plot_adjoint(red)),
        ("gamma.png", plot_gamma(red)),
    ):
        path = out / name
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=110)
        paths.append(path)
    return paths
