"""Periodic orbits of an autonomous ODE by Newton shooting (Eq. 13), and the period estimate
that seeds it.

The phase reduction of Sec. IV A needs the limit cycle ``h_0(xi, theta)`` of the isolated
flagellum, ``omega d h_0/d theta = N(h_0)`` (Eq. 13), on the *same* spatial discretisation as
the simulation. :func:`find_limit_cycle` solves for the initial state and the period of the
discrete Radau IIA step map (:mod:`metachron.phase.radau`) over a fixed number of steps per
period; :func:`crossing_times` reads a first period estimate off a simulated signal.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from metachron.errors import NotConvergedError
from metachron.phase.radau import integrate_orbit
from metachron.phase.system import OscillatorSystem
from metachron.types import FloatArray


def crossing_times(times: FloatArray, signal: FloatArray) -> FloatArray:
    """Times of the upward zero crossings of ``signal - mean(signal)``, by cubic interpolation.

    Used to estimate the period of a (nearly) periodic signal to sub-step precision.
    """
    s = signal - np.mean(signal)
    idx = np.flatnonzero((s[:-1] < 0.0) & (s[1:] >= 0.0))
    out = []
    for i in idx:
        lo = int(max(0, min(int(i) - 1, s.size - 4)))
        poly = np.polynomial.Polynomial.fit(times[lo : lo + 4], s[lo : lo + 4], 3)
        roots = poly.roots()
        real = roots[np.abs(roots.imag) < 1e-9].real
        real = real[(real >= times[i]) & (real <= times[i + 1])]
        out.append(real[0] if real.size else times[i])
    return np.asarray(out, dtype=float)


@dataclasses.dataclass(frozen=True)
class LimitCycle:
    """A converged periodic orbit ``x_0(theta)`` with ``omega dx_0/dtheta = f(x_0)``.

    Attributes
    ----------
    states
        ``x_0(theta_k)``, ``theta_k = 2 pi k / n_steps``, ``k = 0..n_steps - 1``.
    period, omega
        ``T`` and ``omega = 2 pi / T``.
    step_jacobians, monodromy
        The discrete variational data along the orbit (see :class:`Orbit`).
    shooting_residual
        ``|x(T) - x(0)| / |x(0)|`` of the discrete step map after the last Newton iteration.
    iterations
        Newton iterations used.
    """

    states: FloatArray
    period: float
    step_jacobians: FloatArray
    monodromy: FloatArray
    shooting_residual: float
    iterations: int

    @property
    def omega(self) -> float:
        """Angular frequency ``2 pi / T``."""
        return 2.0 * math.pi / self.period

    @property
    def n_steps(self) -> int:
        """Number of samples (= steps) over one period."""
        return int(self.states.shape[0])

    @property
    def theta(self) -> FloatArray:
        """Phases of the samples, ``2 pi k / n_steps``."""
        result: FloatArray = 2.0 * np.pi * np.arange(self.n_steps) / self.n_steps
        return result

    def floquet_multipliers(self) -> NDArray[np.complex128]:
        """Eigenvalues of the monodromy matrix, sorted by decreasing modulus."""
        mu = np.linalg.eigvals(self.monodromy)
        result: NDArray[np.complex128] = np.asarray(mu[np.argsort(-np.abs(mu))], dtype=complex)
        return result


def find_limit_cycle(
    system: OscillatorSystem,
    x_guess: FloatArray,
    period_guess: float,
    n_steps: int = 512,
    tol: float = 1e-11,
    max_iter: int = 20,
) -> LimitCycle:
    """Newton shooting for a periodic orbit of ``x' = f(x)``.

    Unknowns ``(x_0, T)``; equations ``x(T; x_0) - x_0 = 0`` and the phase condition
    ``<f(x_ref), x_0 - x_ref> = 0`` (``x_ref`` = the guess), which fixes the origin of
    ``theta`` on the orbit. The Jacobian is ``[[M - I, dx(T)/dT], [f(x_ref)^T W, 0]]``, ``M``
    the monodromy matrix of the discrete step map.

    Parameters
    ----------
    system
        The ODE.
    x_guess, period_guess
        A point near the cycle and the approximate period (e.g. from a simulation).
    n_steps
        Radau IIA steps per period (fixed, so ``dt = T / n_steps``).
    tol
        Convergence when ``|x(T) - x_0| <= tol |x_0|`` and ``|dT| <= tol T``.
    max_iter
        Newton iterations allowed.

    Raises
    ------
    NotConvergedError
        If Newton does not converge, or converges to a fixed point (zero orbit).
    """
    x0 = np.array(x_guess, dtype=float)
    T = float(period_guess)
    w = system.weights
    x_ref = x0.copy()
    f_ref = system.rhs(x_ref)
    n = system.dim
    for it in range(1, max_iter + 1):
        orbit = integrate_orbit(system, x0, T, n_steps)
        assert orbit.monodromy is not None
        assert orbit.d_end_d_period is not None
        assert orbit.step_jacobians is not None
        r = orbit.states[-1] - x0
        scale = float(np.linalg.norm(x0))
        if not np.all(np.isfinite(r)) or scale == 0.0:
            raise NotConvergedError("shooting diverged (non-finite or zero state)")
        residual = float(np.linalg.norm(r)) / scale
        K = np.zeros((n + 1, n + 1))
        K[:n, :n] = orbit.monodromy - np.eye(n)
        K[:n, n] = orbit.d_end_d_period
        K[n, :n] = f_ref * w
        rhs = -np.concatenate([r, [float(np.sum(f_ref * w * (x0 - x_ref)))]])
        delta = np.linalg.solve(K, rhs)
        if residual <= tol and abs(delta[n]) <= tol * T:
            if float(np.max(np.abs(orbit.states))) < 1e-8:
                raise NotConvergedError("shooting converged to the trivial fixed point x = 0")
            return LimitCycle(
                states=orbit.states[:-1].copy(),
                period=T,
                step_jacobians=orbit.step_jacobians,
                monodromy=orbit.monodromy,
                shooting_residual=residual,
                iterations=it,
            )
        x0 = x0 + delta[:n]
        T = T + float(delta[n])
        if not (math.isfinite(T) and T > 0.0):
            raise NotConvergedError(f"shooting diverged: period estimate T = {T!r}")
    raise NotConvergedError(
        f"Newton shooting for the limit cycle did not converge in {max_iter} iterations "
        f"(last relative closure {residual:.3g})"
    )
