"""Twisted states of a ring as exact periodic orbits at finite coupling (Eq. 1, any eps).

A twisted state ``h_{j+1}(xi, t) = h_j(xi, t + tau)``, ``psi_0 = omega tau = 2 pi n / N_c``, is
one flagellum's periodic orbit in which every neighbour is a time shift of it. It is computed
by harmonic balance in time (:mod:`metachron.finite.equations`) with Newton's method on the
real Fourier coefficients and the frequency, a phase condition fixing the origin of time, and
the analytic sparse Jacobian. The start is the isolated flagellum's limit cycle
(:func:`metachron.phase.reduction.phase_reduce`, ``eps = 0``, ``omega_iso``), whose beat,
having nearly one harmonic, gives the guess ``omega = omega_iso / g_1`` (docs/theory.md
Sec. 2); if Newton does not converge from there the state is continued in ``eps`` from
``eps = 0``.

The number of harmonics ``K`` is chosen by a convergence test: ``K`` grows (from
:data:`START_HARMONICS`, by 4) until the
coefficients' tail ``max_{m > K - 2} |c_m| / max_m |c_m|`` is below ``tail_tol``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from metachron.errors import NotConvergedError, ParameterError
from metachron.finite.equations import TwistedEquations
from metachron.finite.harmonic import ComplexArray, coefficients_from_samples
from metachron.operators import FlagellumGrid
from metachron.params import ModelParams
from metachron.types import FloatArray

#: Largest number of harmonics accepted.
MAX_HARMONICS = 128
#: First ``K`` of the convergence test (the paper's parameters need 23 to 31).
START_HARMONICS = 19
#: Default relative size of the dropped harmonics at which ``K`` is accepted.
TAIL_TOL = 1e-12


@dataclasses.dataclass(frozen=True)
class NewtonResult:
    """A converged harmonic-balance solution: packed coefficients, frequency, diagnostics."""

    x: FloatArray
    omega: float
    residual: float
    iterations: int


def newton_solve(
    eqs: TwistedEquations,
    x0: FloatArray,
    omega0: float,
    eps: float,
    reference: ComplexArray,
    tol: float = 1e-11,
    max_iter: int = 25,
) -> NewtonResult:
    """Newton's method on ``R(x, omega) = 0`` with the phase condition of
    :meth:`~metachron.finite.equations.TwistedEquations.phase_row`.

    Converged when the update is below ``tol`` relative to ``max |x|`` and ``omega`` and the
    residual below ``tol`` relative to ``max |L x|`` (the size of the terms that balance).

    Raises
    ------
    NotConvergedError
        If Newton does not converge in ``max_iter`` iterations or reaches ``H = 0``.
    """
    x = np.array(x0, dtype=float)
    omega = float(omega0)
    prow = eqs.phase_row(reference)
    n = eqs.size
    scale_f = float(np.max(np.abs(eqs.linear))) * max(float(np.max(np.abs(x))), 1e-300)
    last = math.inf
    for it in range(1, max_iter + 1):
        r = eqs.residual(x, omega, eps)
        jac = eqs.jacobian(x, omega, eps)
        border = sp.bmat(
            [[jac, sp.csc_matrix(eqs.d_omega(x, eps)[:, None])],
             [sp.csr_matrix(prow[None, :]), None]],
            format="csc",
        )
        rhs = -np.concatenate([r, [float(prow @ x)]])
        try:
            delta = spla.splu(border).solve(rhs)
        except RuntimeError as exc:  # singular factor
            raise NotConvergedError(f"harmonic balance: singular Jacobian ({exc})") from None
        x += delta[:n]
        omega += float(delta[n])
        size = float(np.max(np.abs(delta[:n]))) / max(float(np.max(np.abs(x))), 1e-300)
        res = float(np.max(np.abs(r))) / scale_f
        if not (np.all(np.isfinite(x)) and math.isfinite(omega) and omega > 0):
            raise NotConvergedError(f"harmonic balance diverged (omega = {omega!r})")
        if size <= tol and abs(delta[n]) <= tol * omega:
            final = float(np.max(np.abs(eqs.residual(x, omega, eps)))) / scale_f
            if float(np.max(np.abs(x))) < 1e-10:
                raise NotConvergedError("harmonic balance converged to the trivial state h = 0")
            return NewtonResult(x, omega, final, it)
        if it > 6 and size > 0.9 * last:
            break
        last = size
    raise NotConvergedError(
        f"harmonic balance Newton did not converge in {it} iterations "
        f"(last relative update {size:.3g}, residual {res:.3g}, eps = {eps:g})"
    )


@functools.lru_cache(maxsize=8)
def isolated_cycle(length: float, c: float, dx: float) -> tuple[FloatArray, float]:
    """Samples ``h_0(theta_k)`` (256 phases) and ``omega_iso`` of the isolated flagellum."""
    from metachron.phase.reduction import phase_reduce

    red = phase_reduce((length, c, dx), n_theta=256, check_closure=False)
    return red.states, float(red.omega)


@dataclasses.dataclass(frozen=True)
class TwistedState:
    """A converged twisted state (one flagellum's orbit; flagellum ``j`` is ``H(t + j tau)``).

    Attributes
    ----------
    params
        Model parameters (ring, ``N_c``, ``eps``, ``c``, ``L``, ``dx``, coupling kernel).
    winding
        Winding number ``n``; ``psi_0 = 2 pi n / N_c``.
    coefficients
        ``c_m(xi)``, ``m = 0..K``, shape ``(K + 1, n)`` (:mod:`metachron.finite.harmonic`).
    omega
        Angular frequency.
    residual
        Final harmonic-balance residual (relative, see :func:`newton_solve`).
    iterations
        Newton iterations of the last solve.
    tail
        ``max_{m > K - 2} |c_m| / max |c_m|``: the size of the highest harmonics kept.
    omega_isolated
        Frequency of the isolated flagellum on the same grid.
    """

    params: ModelParams
    winding: int
    coefficients: ComplexArray
    omega: float
    residual: float
    iterations: int
    tail: float
    omega_isolated: float

    @property
    def psi0(self) -> float:
        """``psi_0 = 2 pi n / N_c``."""
        return 2.0 * math.pi * self.winding / self.params.n_flagella

    @property
    def period(self) -> float:
        """``T = 2 pi / omega``."""
        return 2.0 * math.pi / self.omega

    @property
    def tau(self) -> float:
        """Time delay of neighbours, ``psi_0 / omega`` (Eq. 7)."""
        return self.psi0 / self.omega

    @property
    def n_harmonics(self) -> int:
        """Highest harmonic ``K``."""
        return int(self.coefficients.shape[0] - 1)

    def equations(self) -> TwistedEquations:
        """The harmonic-balance equations this state solves."""
        p = self.params
        return TwistedEquations(FlagellumGrid(p.length, p.dx), p.c, self.psi0, self.n_harmonics,
                                p.coupling_range, p.coupling_decay)

    def evaluate(self, t: FloatArray | float) -> FloatArray:
        """``H(xi, t)`` at times ``t`` (any shape), shape ``t.shape + (n,)``."""
        tt = np.asarray(t, dtype=float)
        m = np.arange(1, self.n_harmonics + 1)
        phase = np.exp(1j * self.omega * np.multiply.outer(tt, m))
        result: FloatArray = self.coefficients[0].real + 2.0 * np.real(
            phase @ self.coefficients[1:]
        )
        return result

    def array_state(self, t: float = 0.0) -> FloatArray:
        """State of the whole ring, ``h_j(xi, t) = H(xi, t + j tau)``, shape ``(N_c, n)``."""
        j = np.arange(self.params.n_flagella, dtype=float)
        times: FloatArray = t + j * self.tau
        return self.evaluate(times)

    def waveform(self, n_times: int = 128) -> FloatArray:
        """``H(xi, t_k)``, ``t_k = k T / n_times``, over one period, shape ``(n_times, n)``."""
        return self.evaluate(self.period * np.arange(n_times) / n_times)

    @property
    def half_wave_symmetric(self) -> bool:
        """``H(s + T/2) = -H(s)`` to round-off: the even harmonics vanish (below ``1e-12``
        of the largest), as for the beat of Eq. (1), which is odd in ``h``."""
        amp = self.harmonic_amplitudes()
        return bool(np.max(amp[0::2]) <= 1e-12 * np.max(amp))

    def harmonic_amplitudes(self) -> FloatArray:
        """``max_xi |c_m(xi)|`` for ``m = 0..K`` (the convergence test's decay)."""
        result: FloatArray = np.max(np.abs(self.coefficients), axis=1)
        return result

    def to_dict(self) -> dict[str, Any]:
        """The state's numbers, JSON-ready."""
        return {
            "n_flagella": self.params.n_flagella, "winding": self.winding,
            "eps": self.params.eps, "c": self.params.c, "length": self.params.length,
            "dx": self.params.dx, "omega": self.omega, "period": self.period,
            "tau": self.tau, "psi0": self.psi0, "n_harmonics": self.n_harmonics,
            "harmonic_tail": self.tail, "hb_residual": self.residual,
            "omega_isolated": self.omega_isolated,
        }


def harmonic_tail(coeffs: ComplexArray) -> float:
    """``max_{m > K - 2} max_xi |c_m| / max_m max_xi |c_m|`` (the convergence test)."""
    amp = np.max(np.abs(coeffs), axis=1)
    return float(np.max(amp[-2:]) / np.max(amp))


def _resize(coeffs: ComplexArray, k: int) -> ComplexArray:
    out = np.zeros((k + 1, coeffs.shape[1]), dtype=complex)
    keep = min(k + 1, coeffs.shape[0])
    out[:keep] = coeffs[:keep]
    return out


def check_winding(n_flagella: int, winding: int) -> int:
    """Validate a winding number, ``-N_c/2 < n <= N_c/2``."""
    if isinstance(winding, bool) or not isinstance(winding, int | np.integer):
        raise ParameterError("winding", winding, "must be an integer")
    lo, hi = -((n_flagella - 1) // 2), n_flagella // 2
    if not lo <= int(winding) <= hi:
        raise ParameterError("winding", winding, f"must be in [{lo}, {hi}] for N_c = {n_flagella}")
    return int(winding)


def check_harmonics(n_harmonics: int | None) -> int | None:
    """Validate ``n_harmonics`` (``None``: chosen by the convergence test)."""
    if n_harmonics is None:
        return None
    if isinstance(n_harmonics, bool) or not isinstance(n_harmonics, int | np.integer):
        raise ParameterError("n_harmonics", n_harmonics, "must be an integer")
    if not 3 <= int(n_harmonics) <= MAX_HARMONICS:
        raise ParameterError("n_harmonics", n_harmonics, f"must be in [3, {MAX_HARMONICS}]")
    return int(n_harmonics)


def solve_at(
    params: ModelParams,
    winding: int,
    coeffs: ComplexArray,
    omega: float,
    n_harmonics: int | None = None,
    tail_tol: float = TAIL_TOL,
    omega_isolated: float = math.nan,
) -> TwistedState:
    """Newton from ``(coeffs, omega)`` at ``params.eps``, growing ``K`` until converged.

    With ``n_harmonics`` given, ``K`` is fixed; otherwise it starts at the guess's ``K`` (at
    least :data:`START_HARMONICS`) and grows by 4 until :attr:`TwistedState.tail` is below
    ``tail_tol`` (at most :data:`MAX_HARMONICS`).
    """
    k = n_harmonics if n_harmonics is not None else max(START_HARMONICS, coeffs.shape[0] - 1)
    grid = FlagellumGrid(params.length, params.dx)
    psi0 = 2.0 * math.pi * winding / params.n_flagella
    guess = _resize(coeffs, k)
    while True:
        eqs = TwistedEquations(grid, params.c, psi0, k, params.coupling_range,
                               params.coupling_decay)
        sol = newton_solve(eqs, eqs.basis.pack(guess), omega, params.eps, guess[1].copy())
        found = eqs.basis.unpack(sol.x)
        tail = harmonic_tail(found)
        if n_harmonics is not None or tail <= tail_tol or k >= MAX_HARMONICS:
            return TwistedState(params, winding, found, sol.omega, sol.residual,
                                sol.iterations, tail, omega_isolated)
        k = min(MAX_HARMONICS, k + 4)
        guess, omega = _resize(found, k), sol.omega


def twisted_state(
    n_flagella: int,
    winding: int,
    eps: float = 0.4,
    c: float = 1.5,
    length: float = 12.0,
    dx: float = 0.15,
    n_harmonics: int | None = None,
    coupling_range: int = 1,
    coupling_decay: float = 1.0,
    tail_tol: float = TAIL_TOL,
) -> TwistedState:
    """The twisted state of winding ``n`` of a ring of ``N_c`` flagella, exactly (up to the
    grid), at coupling ``eps``.

    Parameters
    ----------
    n_flagella, winding
        Ring size ``N_c`` and winding number ``n`` (``-N_c/2 < n <= N_c/2``).
    eps, c, length, dx
        Coupling, advection speed, length and grid of Eq. (1) (validated as
        :class:`~metachron.params.ModelParams`).
    n_harmonics
        Highest harmonic ``K``; by default chosen by the convergence test (module docstring).
    coupling_range, coupling_decay
        Coupling kernel (``R = 1``: the paper).
    tail_tol
        Tolerance of the harmonic convergence test.

    Raises
    ------
    ParameterError
        For invalid parameters.
    NotConvergedError
        If Newton fails from the isolated cycle and along the continuation in ``eps``.
    """
    params = ModelParams(n_flagella=n_flagella, bc="periodic", c=c, eps=eps, length=length,
                         dx=dx, coupling_range=coupling_range, coupling_decay=coupling_decay)
    winding = check_winding(params.n_flagella, winding)
    n_harmonics = check_harmonics(n_harmonics)
    samples, omega_iso = isolated_cycle(params.length, params.c, params.dx)
    start = coefficients_from_samples(
        samples, START_HARMONICS if n_harmonics is None else n_harmonics)
    eqs = TwistedEquations(FlagellumGrid(params.length, params.dx), params.c,
                           2.0 * math.pi * winding / params.n_flagella, 1,
                           params.coupling_range, params.coupling_decay)
    omega_guess = omega_iso / float(eqs.gains(params.eps)[1])
    try:
        return solve_at(params, winding, start, omega_guess, n_harmonics, tail_tol, omega_iso)
    except NotConvergedError:
        pass
    coeffs, omega = start, omega_iso
    steps = max(2, math.ceil(params.eps / 0.05))
    state: TwistedState | None = None
    for e in np.linspace(0.0, params.eps, steps + 1)[1:]:
        p = dataclasses.replace(params, eps=float(e))
        state = solve_at(p, winding, coeffs, omega, n_harmonics, tail_tol, omega_iso)
        coeffs, omega = state.coefficients, state.omega
    assert state is not None
    return state


def closure_error(state: TwistedState, steps_per_period: int = 4096,
                  scheme: str = "sbdf2") -> float:
    """Closure of the state in the simulation's sense: integrate the whole ring from
    ``h_j(0) = H(j tau)`` over one period ``T`` with a time-stepping scheme of the simulator
    (``dt = T / steps_per_period``) and return ``max |h(T) - h(0)| / max |h(0)|``.

    It measures the scheme's time error over one period (``O(dt^2)`` for ``sbdf2``) plus the
    harmonic-balance error; the latter alone is :attr:`TwistedState.residual`.
    """
    from metachron.model import ArrayModel
    from metachron.schemes import get_scheme

    if not 16 <= steps_per_period <= 10**7:
        raise ParameterError("steps_per_period", steps_per_period, "must be in [16, 1e7]")
    model = ArrayModel(state.params)
    h0 = state.array_state(0.0)
    stepper = get_scheme(scheme)(model, state.period / steps_per_period, h0)
    stepper.advance(steps_per_period)
    h_end = model.basis.from_modes(stepper.u)
    return float(np.max(np.abs(h_end - h0)) / np.max(np.abs(h0)))
