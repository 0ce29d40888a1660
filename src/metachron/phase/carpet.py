"""The phase model on a lattice (a ciliary carpet) and the stability of its twisted states.

Model. Each flagellum (site ``i`` of a :class:`~metachron.lattice.Lattice`) is a phase
oscillator coupled to every site ``j`` of the lattice's kernel with weight ``w_ij = A_ij``,

``d theta_i/dt = omega + eps omega sum_j A_ij Gamma(theta_i - theta_j)``,

which on a chain or ring is exactly the 1D phase model of
:mod:`metachron.phase.phase_model` (``A_ij = 1`` for ``j = i +- 1``), bit for bit: the rates,
the RK4 step, the default time step and the convergence test are the same arithmetic.

Twisted states. On a periodic ``R x C`` lattice the plane waves
``theta_i = Omega t + 2 pi (m row_i / R + n col_i / C)`` (hexagonal lattice: ``row`` and ``col``
are the axial coordinates) are exact solutions, with phase advance ``phi_d = 2 pi (m dr / R +
n dc / C)`` across a displacement ``d = (dr, dc)`` and frequency

``Omega = omega + eps omega sum_d w_d [Gamma(phi_d) + Gamma(-phi_d)]``

(``d`` over the half-set of displacements, :meth:`~metachron.lattice.Lattice.displacements`);
for the in-phase state ``Omega = omega (1 + eps z Gamma(0))`` with ``z = 2, 4, 6`` for the
chain, square and hexagonal lattices. A perturbation ``exp(i beta . x + lambda t)`` (``beta_d =
2 pi (k1 dr / R + k2 dc / C)``, Bloch wave vector ``(k1, k2)``) grows at

``lambda(k1, k2) = eps omega sum_d w_d [(Gamma'(phi_d) + Gamma'(-phi_d)) (1 - cos beta_d)
+ i (Gamma'(phi_d) - Gamma'(-phi_d)) sin beta_d]``,

the 1D ``Lambda(q)`` of :mod:`metachron.phase.stability` summed over the directions. The state
is stable if ``max Re lambda < -tol`` over ``(k1, k2) != (0, 0)`` (the neutral phase shift),
with the 1D tolerance. For the sinusoidal ``Gamma = -A sin(psi + alpha)`` (``cos alpha > 0``) on
a square lattice, ``Re lambda = -2 A eps omega cos alpha [cos phi_row (1 - cos beta_row) +
cos phi_col (1 - cos beta_col)]``: stable iff ``cos(2 pi m / R) > 0`` and ``cos(2 pi n / C) > 0``,
the 1D condition along each axis separately. The hexagonal condition is derived in
docs/guide/carpets.md (:func:`hex_stability_condition`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from metachron.errors import ParameterError
from metachron.lattice import Lattice
from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.phase_model import PhaseModelRun, step_count
from metachron.phase.stability import (
    ComplexArray,
    classify_growth,
    stability_tolerance,
    winding_numbers,
)
from metachron.seeding import initial_phases
from metachron.types import FloatArray, IntArray


def _check(eps: float, omega: float) -> None:
    for name, value in (("eps", eps), ("omega", omega)):
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ParameterError(name, value, "must be a finite number > 0")


def carpet_rates(theta: ArrayLike, lattice: Lattice, gamma: CouplingFunction, eps: float,
                 omega: float) -> FloatArray:
    """``d theta_i/dt - omega`` of the model (module docstring), along the last axis.

    ``theta`` has shape ``(..., n_sites)`` (flat site index).
    """
    th = np.asarray(theta, dtype=float)
    sums = np.zeros(th.shape)
    for term in lattice.couplings:
        diff = th[..., term.lower] - th[..., term.upper]  # theta_i - theta_{i+d}
        if term.weight == 1.0:
            sums[..., term.lower] += gamma(diff)
            sums[..., term.upper] += gamma(-diff)
        else:
            sums[..., term.lower] += term.weight * gamma(diff)
            sums[..., term.upper] += term.weight * gamma(-diff)
    result: FloatArray = (eps * omega) * sums
    return result


def _nearest_differences(values: FloatArray, lattice: Lattice) -> FloatArray:
    """``values[i + d] - values[i]`` over every nearest-neighbour pair, concatenated."""
    parts = [values[..., up] - values[..., low]
             for low, up in (lattice.neighbour_pairs(d) for d in lattice.directions)]
    if not parts:
        return np.zeros((*values.shape[:-1], 0))
    return np.concatenate(parts, axis=-1)


def max_link_rate(theta: FloatArray, lattice: Lattice, gamma: CouplingFunction, eps: float,
                  omega: float) -> FloatArray:
    """``max |d(theta_j - theta_i)/dt|`` over nearest-neighbour pairs (0 when locked)."""
    links = _nearest_differences(carpet_rates(theta, lattice, gamma, eps, omega), lattice)
    if links.shape[-1] == 0:
        return np.zeros(links.shape[:-1])
    result: FloatArray = np.max(np.abs(links), axis=-1)
    return result


def carpet_time_step(lattice: Lattice, gamma: CouplingFunction, eps: float,
                     omega: float) -> float:
    """RK4 step ``0.25 / (eps omega sum_m m R_m z / 2)`` (``z``: coordination); the 1D step
    of :func:`metachron.phase.phase_model.default_time_step` on a chain."""
    half_z = 0.5 * max(lattice.coordination, 1e-12)
    return 0.25 / (eps * omega * max(gamma.lipschitz_bound(), 1e-12) * half_z)


def integrate_carpet(
    theta0: ArrayLike,
    lattice: Lattice,
    gamma: CouplingFunction,
    *,
    eps: float = 0.2,
    omega: float = 1.1,
    t_max: float = 20000.0,
    tol: float = 1e-6,
    dt: float | None = None,
    check_every: int = 10,
    record_every: int = 0,
) -> tuple[PhaseModelRun, FloatArray]:
    """Integrate the carpet phase model for a batch of initial phases (classical RK4).

    Parameters
    ----------
    theta0
        Initial phases, shape ``(n_sites,)`` or ``(samples, n_sites)``.
    lattice, gamma
        The geometry and the coupling function.
    eps, omega
        Coupling strength and intrinsic angular frequency.
    t_max
        Largest integration time.
    tol
        Convergence when ``max |d(theta_j - theta_i)/dt| < tol eps omega``; ``tol = 0`` runs to
        ``t_max``. A converged sample is frozen, so its result does not depend on its batch.
    dt
        RK4 step (default :func:`carpet_time_step`).
    check_every
        Steps between convergence checks.
    record_every
        If > 0, the rotating-frame phases of every sample every ``record_every`` steps are
        returned as well (shape ``(frames, samples, n_sites)``; frame ``f`` at ``t = f
        record_every dt``); a sample stops changing once it has converged.

    Returns
    -------
    run, frames
        The run (a :class:`~metachron.phase.phase_model.PhaseModelRun`, whose
        ``max_psi_rate`` is the largest nearest-neighbour rate ``|d(theta_j - theta_i)/dt|``)
        and the recorded phases (empty if ``record_every = 0``).
    """
    _check(eps, omega)
    phi = np.atleast_2d(np.asarray(theta0, dtype=float)).copy()
    if phi.shape[-1] != lattice.n_sites:
        raise ParameterError("theta0", f"{phi.shape[-1]} phases",
                             f"must have one per site ({lattice.n_sites})")
    step = carpet_time_step(lattice, gamma, eps, omega) if dt is None else float(dt)
    n_steps = step_count(step, dt, t_max)
    threshold = tol * eps * omega
    t = np.full(phi.shape[0], n_steps * step)
    done = np.zeros(phi.shape[0], dtype=bool)
    frames = []

    def rates(x: FloatArray) -> FloatArray:
        return carpet_rates(x, lattice, gamma, eps, omega)

    for i in range(n_steps + 1):
        if record_every > 0 and i % record_every == 0:
            frames.append(phi.copy())
        if i % check_every == 0 or i == n_steps:
            newly = ~done & (max_link_rate(phi, lattice, gamma, eps, omega) < threshold)
            t[newly] = i * step
            done |= newly
        if i == n_steps or (done.all() and record_every == 0):
            break
        active = np.flatnonzero(~done)
        if active.size:
            x = phi[active]
            k1 = rates(x)
            k2 = rates(x + 0.5 * step * k1)
            k3 = rates(x + 0.5 * step * k2)
            k4 = rates(x + step * k3)
            phi[active] = x + (step / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    rate = max_link_rate(phi, lattice, gamma, eps, omega)
    run = PhaseModelRun(phi=phi, t=t, converged=done, max_psi_rate=rate, dt=step)
    recorded = np.stack(frames) if frames else np.zeros((0, *phi.shape))
    return run, recorded


# --------------------------------------------------------------------- twisted states
def _require_torus(lattice: Lattice) -> None:
    if not lattice.periodic:
        raise ParameterError("bc", ",".join(lattice.bc),
                             "twisted states need a periodic lattice (periodic on both axes)")


def twisted_carpet(lattice: Lattice, m: int, n: int) -> FloatArray:
    """``theta_i = 2 pi (m row_i / R + n col_i / C)``, the twisted state ``(m, n)`` at t = 0.

    On a chain ``m`` must be 0 and ``n`` is the 1D winding number.
    """
    _require_torus(lattice)
    row, col = lattice.row_col(np.arange(lattice.n_sites))
    result: FloatArray = 2.0 * math.pi * (m * row / lattice.rows + n * col / lattice.cols)
    return result


def wave_vectors(lattice: Lattice) -> list[tuple[int, int]]:
    """Every distinct twisted state ``(m, n)``, ``m in (-R/2, R/2]``, ``n in (-C/2, C/2]``
    (``m = 0`` only on a chain or a single row)."""
    ms = winding_numbers(lattice.rows) if lattice.kind != "chain" else np.zeros(1, np.int64)
    return [(int(m), int(n)) for m in ms for n in winding_numbers(lattice.cols)]


def _phase_advances(lattice: Lattice, m: float, n: float) -> tuple[FloatArray, FloatArray]:
    """Phase advances ``phi_d`` across the kernel's displacements, and their weights."""
    disp, weights = lattice.displacements()
    d = np.asarray(disp, dtype=float).reshape(-1, 2)
    phi = 2.0 * math.pi * (m * d[:, 0] / lattice.rows + n * d[:, 1] / lattice.cols)
    return phi, weights


def twisted_frequency(lattice: Lattice, gamma: CouplingFunction, m: int, n: int, eps: float,
                      omega: float) -> float:
    """Frequency ``Omega = omega + eps omega sum_d w_d [Gamma(phi_d) + Gamma(-phi_d)]`` of the
    twisted state ``(m, n)``."""
    _require_torus(lattice)
    phi, w = _phase_advances(lattice, m, n)
    return float(omega + eps * omega * np.sum(w * (gamma(phi) + gamma(-phi))))


def carpet_growth_rates(lattice: Lattice, gamma: CouplingFunction, m: int, n: int, eps: float,
                        omega: float) -> ComplexArray:
    """``lambda(k1, k2)`` of the twisted state ``(m, n)`` (module docstring), shape ``(R, C)``;
    entry ``[0, 0]`` is the neutral phase shift (0)."""
    _require_torus(lattice)
    phi, w = _phase_advances(lattice, m, n)
    disp = np.asarray(lattice.displacements()[0], dtype=float).reshape(-1, 2)
    k1 = np.arange(lattice.rows)[:, None, None] / lattice.rows
    k2 = np.arange(lattice.cols)[None, :, None] / lattice.cols
    beta = 2.0 * math.pi * (k1 * disp[:, 0] + k2 * disp[:, 1])
    g_plus, g_minus = gamma.derivative(phi), gamma.derivative(-phi)
    real = (w * (g_plus + g_minus) * (1.0 - np.cos(beta))).sum(axis=-1)
    imag = (w * (g_plus - g_minus) * np.sin(beta)).sum(axis=-1)
    return np.asarray((eps * omega) * (real + 1j * imag), dtype=complex)


@dataclasses.dataclass(frozen=True)
class CarpetTwistedState:
    """Stability of one twisted state ``(m, n)`` of a periodic lattice.

    Attributes
    ----------
    m, n
        Wave vector (phase advance ``2 pi m / R`` per row, ``2 pi n / C`` per column).
    frequency
        ``Omega`` of the state.
    growth_rates
        ``lambda(k1, k2)``, shape ``(R, C)`` (``[0, 0]`` is the neutral mode).
    max_real
        ``max Re lambda`` over ``(k1, k2) != (0, 0)`` (``-inf`` for a single site).
    status
        ``"stable"``, ``"marginal"`` or ``"unstable"``.
    """

    m: int
    n: int
    frequency: float
    growth_rates: ComplexArray
    max_real: float
    status: str


@dataclasses.dataclass(frozen=True)
class CarpetStability:
    """Twisted-state stability of a periodic lattice for one ``Gamma``."""

    lattice: Lattice
    eps: float
    omega: float
    tolerance: float
    states: tuple[CarpetTwistedState, ...]

    def _with(self, status: str) -> list[list[int]]:
        return [[s.m, s.n] for s in self.states if s.status == status]

    @property
    def stable_wave_vectors(self) -> list[list[int]]:
        """The linearly stable ``[m, n]``."""
        return self._with("stable")

    @property
    def marginal_wave_vectors(self) -> list[list[int]]:
        """The ``[m, n]`` with ``max Re lambda = 0`` within the tolerance."""
        return self._with("marginal")

    def state(self, m: int, n: int) -> CarpetTwistedState:
        """The entry of wave vector ``(m, n)`` (as listed by :func:`wave_vectors`)."""
        for s in self.states:
            if (s.m, s.n) == (m, n):
                return s
        raise ParameterError("wave vector", [m, n], "not a twisted state of this lattice")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary: the lattice, ``stable_wave_vectors``, and per state its
        frequency, ``max_real`` and status."""
        return {
            **self.lattice.to_attrs(), "eps": self.eps, "omega": self.omega,
            "tolerance": self.tolerance, "stable_wave_vectors": self.stable_wave_vectors,
            "marginal_wave_vectors": self.marginal_wave_vectors,
            "states": [{"m": s.m, "n": s.n, "frequency": s.frequency, "max_real": s.max_real,
                        "status": s.status} for s in self.states],
        }


def carpet_stability(lattice: Lattice, gamma: CouplingFunction, eps: float = 0.2,
                     omega: float = 1.1, rtol: float = 1e-9) -> CarpetStability:
    """Growth rates and status of every twisted state ``(m, n)`` of a periodic lattice."""
    _require_torus(lattice)
    _check(eps, omega)
    tol = stability_tolerance(gamma, eps, omega, rtol)
    states = []
    for m, n in wave_vectors(lattice):
        rates = carpet_growth_rates(lattice, gamma, m, n, eps, omega)
        others = rates.real.ravel()[1:]
        max_real = float(others.max()) if others.size else -math.inf
        states.append(CarpetTwistedState(
            m, n, twisted_frequency(lattice, gamma, m, n, eps, omega), rates, max_real,
            classify_growth(max_real, tol)))
    return CarpetStability(lattice, float(eps), float(omega), tol, tuple(states))


def hex_stability_condition(gamma: CouplingFunction, lattice: Lattice, m: int, n: int,
                            rtol: float = 1e-9) -> tuple[bool, float, float]:
    """The derived stability condition of a twisted state on a hexagonal torus.

    With ``c_d = -[Gamma'(phi_d) + Gamma'(-phi_d)]`` for the three directions (``phi = (a, b,
    a - b)``, ``a = 2 pi m / R``, ``b = 2 pi n / C``), the state is stable against every
    perturbation (any torus) if ``c_1 + c_3 > 0`` and ``D = c_1 c_2 + c_2 c_3 + c_3 c_1 > 0``,
    and unstable against long waves (large tori) if either is negative
    (docs/guide/carpets.md). Nearest-neighbour coupling only. Both must exceed ``rtol`` times
    their scale (``sum_m m R_m`` and its square) for the verdict ``stable``.

    Returns
    -------
    stable, trace, det
        The verdict, ``c_1 + c_3`` and ``D``.
    """
    if lattice.kind != "hex" or lattice.coupling_range != 1:
        raise ParameterError("lattice", lattice.describe(), "a nearest-neighbour hex lattice")
    a = 2.0 * math.pi * m / lattice.rows
    b = 2.0 * math.pi * n / lattice.cols
    phi = np.array([a, b, a - b])
    c = -(gamma.derivative(phi) + gamma.derivative(-phi))
    trace = float(c[0] + c[2])
    det = float(c[0] * c[1] + c[1] * c[2] + c[2] * c[0])
    scale = max(gamma.lipschitz_bound(), np.finfo(float).tiny)
    return (trace > rtol * scale and det > rtol * scale**2), trace, det


def carpet_jacobian(theta: ArrayLike, lattice: Lattice, gamma: CouplingFunction, eps: float,
                    omega: float) -> FloatArray:
    """Analytic Jacobian ``d(theta_dot_i)/d theta_j`` of the carpet model at ``theta``."""
    th = np.asarray(theta, dtype=float)
    jac = np.zeros((lattice.n_sites, lattice.n_sites))
    for term in lattice.couplings:
        diff = th[term.lower] - th[term.upper]
        gl = term.weight * gamma.derivative(diff)  # felt by lower
        gu = term.weight * gamma.derivative(-diff)  # felt by upper
        np.add.at(jac, (term.lower, term.lower), gl)
        np.add.at(jac, (term.lower, term.upper), -gl)
        np.add.at(jac, (term.upper, term.upper), gu)
        np.add.at(jac, (term.upper, term.lower), -gu)
    result: FloatArray = (eps * omega) * jac
    return result


def random_carpet_phases(lattice: Lattice, seeds: ArrayLike) -> FloatArray:
    """Initial phases per sample seed, drawn for the flat site index exactly as in 1D
    (:func:`metachron.seeding.initial_phases`), shape ``(samples, n_sites)``."""
    ss: IntArray = np.asarray(seeds, dtype=np.int64).ravel()
    return np.stack([initial_phases(int(s), lattice.n_sites) for s in ss])


@dataclasses.dataclass(frozen=True)
class CarpetBasin:
    """Final states of phase-model runs on a carpet from random initial phases.

    Attributes
    ----------
    seeds
        The sample seeds, shape ``(samples,)``.
    states
        Each sample's state (:data:`metachron.observables.carpet.CARPET_STATES`).
    wave_vectors
        ``(m, n)`` per sample, shape ``(samples, 2)`` (float: NaN where the state has none).
    n_defects
        Phase singularities of each final field.
    converged, t_final
        Whether each sample locked (:func:`integrate_carpet`'s test) and when (``t_max`` if
        not).
    """

    seeds: IntArray
    states: tuple[str, ...]
    wave_vectors: FloatArray
    n_defects: IntArray
    converged: NDArray[np.bool_]
    t_final: FloatArray


def carpet_basin(lattice: Lattice, gamma: CouplingFunction, seeds: ArrayLike, *,
                 eps: float = 0.2, omega: float = 1.1, t_max: float = 20000.0,
                 tol: float = 1e-6) -> CarpetBasin:
    """Integrate the carpet phase model from the phases of each seed
    (:func:`random_carpet_phases`) and classify every final field
    (:func:`metachron.observables.carpet.classify_carpet`, with its convergence)."""
    from metachron.observables.carpet import classify_carpet

    ss: IntArray = np.asarray(seeds, dtype=np.int64).ravel()
    run, _ = integrate_carpet(random_carpet_phases(lattice, ss), lattice, gamma, eps=eps,
                              omega=omega, t_max=t_max, tol=tol)
    states, waves, defects = [], np.full((ss.size, 2), np.nan), np.zeros(ss.size, np.int64)
    for k in range(ss.size):
        cls = classify_carpet(run.phi[k], lattice, converged=bool(run.converged[k]))
        states.append(cls.state)
        if cls.wave_vector is not None:
            waves[k] = cls.wave_vector
        defects[k] = cls.n_defects
    return CarpetBasin(ss, tuple(states), waves, defects, np.asarray(run.converged, dtype=bool),
                       np.asarray(run.t, dtype=float))
