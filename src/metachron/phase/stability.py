"""Linear stability of twisted (metachronal-wave) states of the phase model (Sec. IV B).

Linearising Eq. 25 about ``psi_j = psi_0`` with ``psi_j = psi_0 + B e^{i q j +
Lambda t}`` gives, for any coupling function (``g_+ = Gamma'(psi_0)``, ``g_- =
Gamma'(-psi_0)``),

``Lambda(q) = eps omega [ (g_+ + g_-) (1 - cos q) + i (g_+ - g_-) sin q ]``,

so ``Re Lambda = eps omega (1 - cos q) [Gamma'(psi_0) + Gamma'(-psi_0)]`` (negative,
i.e. stable, where ``Gamma'(psi_0) + Gamma'(-psi_0) < 0``). For ``Gamma = -A sin(psi +
alpha)`` this is the paper's Eq. 32 with ``q = 2 pi k / N_c``. The same numbers are the
eigenvalues of the Jacobian of Eq. 24 at the twisted state (``q = 0`` is the neutral phase shift).

A ring's twisted state ``psi_0 = 2 pi n / N_c``, ``n in (-N_c/2, N_c/2]``, is *stable* if
``max_{q != 0} Re Lambda < -tol``, *marginal* if ``|max Re Lambda| <= tol`` and *unstable*
otherwise, with ``tol = rtol * eps * omega * sum_m m R_m`` (the scale of ``Gamma'``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.phase_model import check_model, links_from_theta
from metachron.types import FloatArray

ComplexArray = NDArray[np.complex128]

STABLE, MARGINAL, UNSTABLE = "stable", "marginal", "unstable"


def growth_rate(
    gamma: CouplingFunction, psi0: ArrayLike, q: ArrayLike, eps: float, omega: float
) -> ComplexArray:
    """``Lambda(q)`` of the twisted state ``psi_0`` for any ``Gamma`` (module docstring).

    ``psi0`` and ``q`` (wave number in rad per flagellum) broadcast against each other.
    """
    p = np.asarray(psi0, dtype=float)
    qq = np.asarray(q, dtype=float)
    g_plus = gamma.derivative(p)
    g_minus = gamma.derivative(-p)
    real = (g_plus + g_minus) * (1.0 - np.cos(qq))
    imag = (g_plus - g_minus) * np.sin(qq)
    return np.asarray((eps * omega) * (real + 1j * imag), dtype=complex)


def growth_rate_sinusoidal(
    A: float, alpha: float, psi0: ArrayLike, k: ArrayLike, n_flagella: int, eps: float,
    omega: float,
) -> ComplexArray:
    """The paper's closed form, Eq. 32, for ``Gamma = -A sin(psi+alpha)``.

    ``Lambda_k = -2 A eps omega [cos psi_0 cos alpha (1 - cos(2 pi k/N_c))
    - i sin psi_0 sin alpha sin(2 pi k/N_c)]``.
    """
    p = np.asarray(psi0, dtype=float)
    q = 2.0 * math.pi * np.asarray(k, dtype=float) / n_flagella
    bracket = (np.cos(p) * math.cos(alpha) * (1.0 - np.cos(q))
               - 1j * np.sin(p) * math.sin(alpha) * np.sin(q))
    return np.asarray(-2.0 * A * eps * omega * bracket, dtype=complex)


def winding_numbers(n_flagella: int) -> NDArray[np.int64]:
    """All distinct winding numbers of a ring, ``n in (-N_c/2, N_c/2]``."""
    return np.arange(-((n_flagella - 1) // 2), n_flagella // 2 + 1, dtype=np.int64)


def phase_model_jacobian(
    theta: ArrayLike, gamma: CouplingFunction, eps: float, omega: float, bc: str = "periodic"
) -> FloatArray:
    """Analytic Jacobian ``d(theta_dot_j)/d theta_l`` of Eq. 24 at phases ``theta``.

    Row ``j`` has ``eps omega Gamma'(theta_j - theta_l)`` at each neighbour ``l`` (with a minus
    sign) and their sum on the diagonal.
    """
    th = np.asarray(theta, dtype=float)
    n = th.size
    check_model(n, bc, eps, omega)
    psi = links_from_theta(th, bc)  # psi_j = theta_{j+1} - theta_j
    jac = np.zeros((n, n))
    for j, psi_j in enumerate(psi):
        right = (j + 1) % n
        # theta_j feels Gamma(theta_j - theta_{j+1}) = Gamma(-psi_j)
        gb = float(gamma.derivative(-psi_j))
        # theta_{j+1} feels Gamma(theta_{j+1} - theta_j) = Gamma(psi_j)
        gf = float(gamma.derivative(psi_j))
        jac[j, j] += gb
        jac[j, right] -= gb
        jac[right, right] += gf
        jac[right, j] -= gf
    return (eps * omega) * jac


@dataclasses.dataclass(frozen=True)
class WindingStability:
    """Stability of one twisted state ``psi_0 = 2 pi n / N_c`` of a ring.

    Attributes
    ----------
    n, psi0
        Winding number and phase difference.
    growth_rates
        ``Lambda(2 pi k / N_c)`` for ``k = 1 .. N_c - 1``.
    max_real
        ``max_k Re Lambda`` over ``k != 0``.
    status
        ``"stable"``, ``"marginal"`` or ``"unstable"``.
    """

    n: int
    psi0: float
    growth_rates: ComplexArray
    max_real: float
    status: str


@dataclasses.dataclass(frozen=True)
class StabilityAnalysis:
    """Twisted-state stability of a ring of ``N_c`` oscillators for one ``Gamma``."""

    n_flagella: int
    eps: float
    omega: float
    tolerance: float
    states: tuple[WindingStability, ...]

    def _with(self, status: str) -> list[int]:
        return [s.n for s in self.states if s.status == status]

    @property
    def stable(self) -> list[int]:
        """Linearly stable winding numbers."""
        return self._with(STABLE)

    @property
    def marginal(self) -> list[int]:
        """Winding numbers with ``max Re Lambda = 0`` within the tolerance."""
        return self._with(MARGINAL)

    @property
    def unstable(self) -> list[int]:
        """Linearly unstable winding numbers."""
        return self._with(UNSTABLE)

    @property
    def n_stable(self) -> int:
        """Number of stable twisted states."""
        return len(self.stable)

    @property
    def has_stable_state(self) -> bool:
        """False when no twisted state is linearly stable (a flag for callers)."""
        return self.n_stable > 0

    def to_dict(self, k_max: int | None = None) -> dict[str, Any]:
        """JSON-ready summary with ``Re/Im Lambda`` for ``k = 1 .. k_max`` (default N_c - 1).

        ``k_max = N_c // 2`` is enough: ``Lambda(-q)`` is the conjugate of ``Lambda(q)``.
        """
        last = self.n_flagella - 1 if k_max is None else k_max
        rates: list[dict[str, Any]] = []
        for s in self.states:
            entry: dict[str, Any] = {"n": s.n, "psi0": s.psi0, "max_real": s.max_real,
                                     "status": s.status}
            entry["real"] = [float(v) for v in s.growth_rates.real[:last]]
            entry["imag"] = [float(v) for v in s.growth_rates.imag[:last]]
            rates.append(entry)
        return {
            "n_flagella": self.n_flagella, "eps": self.eps, "omega": self.omega,
            "tolerance": self.tolerance, "stable_winding_numbers": self.stable,
            "marginal_winding_numbers": self.marginal, "n_stable": self.n_stable,
            "growth_rates": rates,
        }


def stability_tolerance(gamma: CouplingFunction, eps: float, omega: float,
                        rtol: float = 1e-9) -> float:
    """Absolute tolerance of the marginal class, ``rtol eps omega sum_m m R_m``."""
    return rtol * eps * omega * max(gamma.lipschitz_bound(), np.finfo(float).tiny)


def classify_growth(max_real: float, tol: float) -> str:
    """``"stable"`` / ``"marginal"`` / ``"unstable"`` from ``max Re Lambda``."""
    if max_real < -tol:
        return STABLE
    return MARGINAL if max_real <= tol else UNSTABLE


def twisted_state_stability(
    gamma: CouplingFunction, n_flagella: int, eps: float = 0.4, omega: float = 1.1,
    rtol: float = 1e-9,
) -> StabilityAnalysis:
    """Stability of every twisted state of a periodic ring (Eq. 35)."""
    check_model(n_flagella, "periodic", eps, omega)
    tol = stability_tolerance(gamma, eps, omega, rtol)
    k = np.arange(1, n_flagella)
    states = []
    for n in winding_numbers(n_flagella):
        psi0 = 2.0 * math.pi * int(n) / n_flagella
        rates = growth_rate(gamma, psi0, 2.0 * math.pi * k / n_flagella, eps, omega)
        max_real = float(np.max(rates.real))
        states.append(WindingStability(int(n), psi0, rates, max_real,
                                       classify_growth(max_real, tol)))
    return StabilityAnalysis(n_flagella, eps, omega, tol, tuple(states))


def stable_counts(
    gamma: CouplingFunction, n_values: ArrayLike, eps: float = 0.4, omega: float = 1.1,
    rtol: float = 1e-9,
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Numbers of stable and of marginal twisted states for each ``N_c`` in ``n_values``."""
    stable, marginal = [], []
    for n in np.asarray(n_values, dtype=np.int64).ravel():
        res = twisted_state_stability(gamma, int(n), eps, omega, rtol)
        stable.append(res.n_stable)
        marginal.append(len(res.marginal))
    return np.asarray(stable, dtype=np.int64), np.asarray(marginal, dtype=np.int64)


def pair_fixed_points(
    gamma: CouplingFunction, eps: float = 0.4, omega: float = 1.1, n_grid: int = 4096,
) -> list[tuple[float, float, str]]:
    """Phase-locked states of two coupled oscillators (an open chain of ``N_c = 2``).

    ``d psi/dt = eps omega [Gamma(psi) - Gamma(-psi)]`` (Eq. 24 for two oscillators); returns
    ``(psi*, rate, status)`` for each root ``psi*`` in ``(-pi, pi]`` with linear rate
    ``eps omega [Gamma'(psi*) + Gamma'(-psi*)]``. ``0`` and ``pi`` are always roots.
    """
    def f(x: float) -> float:
        return float(gamma(x) - gamma(-x))

    grid = np.linspace(-math.pi, math.pi, n_grid + 1)[1:-1]
    values = gamma(grid) - gamma(-grid)
    roots = {0.0, math.pi}
    for i in np.flatnonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0):
        r = float(brentq(f, grid[i], grid[i + 1], xtol=1e-14))
        if min(abs(r), math.pi - abs(r)) > 1e-9:
            roots.add(r)
    tol = stability_tolerance(gamma, eps, omega)
    out = []
    for r in sorted(roots):
        rate = eps * omega * float(gamma.derivative(r) + gamma.derivative(-r))
        out.append((r, rate, classify_growth(rate, tol)))
    return out
