"""Chevrons of open chains as exact periodic orbits: Newton-Krylov shooting and Floquet multipliers.

A converged chevron (Sec. III B, Fig. 4) is a periodic orbit of the whole open chain: every
flagellum beats at one frequency ``omega = 2 pi / T`` and ``h(t + T) = h(t)``. Unlike a ring's
twisted state it has no symmetry that reduces it to one flagellum, so it is computed on all
``N_c n`` unknowns at once: shooting on the flow map ``Phi(h, T)`` of the discretised Eq. (1),

    F(h, T) = [ Phi(h, T) - h ,  f_k . (h - h_k) ] = 0 ,

where ``Phi`` is ``M`` steps of a scheme of :mod:`metachron.schemes` with ``dt = T / M``
(:class:`FlowMap`; the orbit is that of the discrete map, within ``O(dt^p)`` of the exact one),
and the second row is the phase condition (a Poincare section through the current iterate
``h_k`` normal to its velocity ``f_k = dh/dt``). Newton's method solves ``J dz = -F`` with
GMRES on matrix-free products: ``d_h Phi v`` by a forward difference of ``Phi`` and
``d_T Phi`` by one more (:func:`shoot`). The Floquet multipliers are the eigenvalues of the
monodromy ``d_h Phi``; the leading ones come from Arnoldi (ARPACK ``eigs``) on the same
matrix-free products (:func:`floquet_multipliers`), and one of them is the trivial ``1``
(time shift along the orbit). Their eigenvectors (:func:`floquet_modes`) are read as a
re-timing of each flagellum and the change of the delays ``tau_j`` of Eq. (5) that it makes
(:func:`mode_profile`): the unstable mode of a central chevron is how its interface moves.

Start from a simulated chevron (:func:`simulated_start`), or from a constructed guess with the
interface at a chosen pair (:func:`interface_guess`), which re-times each flagellum of a known
orbit so that the delays change sign at that pair.
"""

from __future__ import annotations

import dataclasses
import math
import time as _time
from typing import Any

import numpy as np

from metachron.errors import ParameterError
from metachron.model import ArrayModel
from metachron.params import ModelParams
from metachron.types import FloatArray


class FlowMap:
    """The flow map ``Phi(h, T)``: ``steps`` steps of ``scheme`` with ``dt = T / steps``.

    Parameters
    ----------
    params
        Model parameters (an open chain for a chevron; any array works).
    steps
        Time steps per period ``M``.
    scheme
        Name of the scheme (:func:`metachron.schemes.get_scheme`).
    """

    def __init__(self, params: ModelParams, steps: int = 400, scheme: str = "sbdf2") -> None:
        from metachron.schemes import get_scheme

        if not 16 <= steps <= 10**6:
            raise ParameterError("steps", steps, "16 <= steps <= 1e6")
        self.params = params
        self.model = ArrayModel(params)
        self.steps = int(steps)
        self.scheme = scheme
        self._cls = get_scheme(scheme)
        #: Number of one-period evaluations of the map so far (its cost).
        self.evaluations = 0

    @property
    def shape(self) -> tuple[int, int]:
        """Shape ``(N_c, n)`` of a state."""
        return self.model.shape

    def __call__(self, h: FloatArray, period: float, record: bool = False) -> FloatArray:
        """``Phi(h, period)``; with ``record`` the ``steps + 1`` states ``h(t_m)`` instead."""
        stepper = self._cls(self.model, period / self.steps, np.asarray(h, dtype=float))
        self.evaluations += 1
        if not record:
            stepper.advance(self.steps)
            result: FloatArray = stepper.h
            return result
        frames = [stepper.h]
        for _ in range(self.steps):
            stepper.advance(1)
            frames.append(stepper.h)
        return np.asarray(frames)

    def velocity(self, h: FloatArray) -> FloatArray:
        """``dh/dt`` of Eq. (1) at ``h``."""
        return self.model.time_derivative(h)

    def jvp(self, h: FloatArray, period: float, base: FloatArray, v: FloatArray) -> FloatArray:
        """``d_h Phi(h, period) v`` by a forward difference (``base = Phi(h, period)``)."""
        nv = float(np.linalg.norm(v))
        if nv == 0.0:
            return np.zeros_like(v)
        delta = 1e-7 * (1.0 + float(np.linalg.norm(h))) / nv
        result: FloatArray = (self(h + delta * v, period) - base) / delta
        return result


@dataclasses.dataclass(frozen=True)
class ChevronOrbit:
    """A periodic orbit of the open chain (module docstring).

    Attributes
    ----------
    h0
        State ``(N_c, n)`` on the orbit (at the phase section).
    period, omega
        Period ``T`` and ``2 pi / T``.
    residuals
        ``max |Phi(h, T) - h| / max |h|`` before each Newton step and after the last one.
    gmres_iterations
        GMRES iterations of each Newton step.
    tau
        Period-averaged delays ``tau_j`` of Eq. (5), one per pair.
    chevron_index
        First pair (1-based) of the second domain
        (:func:`~metachron.observables.states.classify_state`), ``None`` if not a chevron.
    state
        The state's class (``"chevron"``, ``"metachronal"``, ...).
    evaluations, seconds
        One-period map evaluations and wall time spent in Newton.
    """

    h0: FloatArray
    period: float
    omega: float
    residuals: tuple[float, ...]
    gmres_iterations: tuple[int, ...]
    tau: FloatArray
    chevron_index: int | None
    state: str
    evaluations: int
    seconds: float

    @property
    def residual(self) -> float:
        """Final relative closure ``max |Phi(h, T) - h| / max |h|``."""
        return self.residuals[-1]

    @property
    def interface(self) -> float | None:
        """:func:`interface_position` of :attr:`tau` (``None`` if not a chevron)."""
        return None if self.chevron_index is None else interface_position(self.tau)


def interface_position(tau: FloatArray) -> float | None:
    """Position of the first sign change of the delays ``tau_j`` in pairs from the nearer end
    (linear interpolation between the two pairs around it; a pair with ``tau = 0`` at the
    centre of a 30-chain gives 15), so that a chain and its mirror image agree; ``None`` if
    the delays keep one sign."""
    tau = np.asarray(tau, dtype=float)
    flips = np.flatnonzero(np.diff(np.sign(tau)) != 0)
    if flips.size == 0:
        return None
    j = int(flips[0])
    x = j + 1 + float(tau[j] / (tau[j] - tau[j + 1]))
    return min(x, tau.size + 1 - x)


def orbit_delays(flow: FlowMap, frames: FloatArray, period: float) -> FloatArray:
    """Delays ``tau_j`` (Eq. 5) of the recorded orbit ``frames`` (``steps + 1`` states over
    one period), averaged over exactly one period (the orbit repeated three times so that
    every frame of the middle period has its whole window)."""
    from metachron.observables.delays import time_delays

    m = frames.shape[0] - 1
    three = np.concatenate([frames[:-1]] * 3 + [frames[:1]])
    weights = flow.model.grid.quadrature_weights()
    index, tau = time_delays(three, weights, period / m, period, flow.params.bc)
    middle = (index >= m) & (index < 2 * m)
    result: FloatArray = np.mean(np.asarray(tau, dtype=float)[middle], axis=0)
    return result


def _classify(tau: FloatArray, omega: float, bc: str) -> tuple[str, int | None]:
    from metachron.observables.states import classify_state

    info = classify_state(tau, omega, bc)
    return info.state, info.chevron_index


def shoot(
    flow: FlowMap,
    h0: FloatArray,
    period0: float,
    *,
    tol: float = 1e-9,
    max_newton: int = 12,
    gmres_restart: int = 60,
    gmres_maxiter: int = 6,
    mirror: bool = False,
) -> ChevronOrbit:
    """Newton-Krylov shooting for a periodic orbit near ``(h0, period0)`` (module docstring).

    Parameters
    ----------
    flow
        The flow map.
    h0, period0
        Initial guess: a state ``(N_c, n)`` and a period.
    tol
        Stop when the relative closure ``max |Phi - h| / max |h|`` is below ``tol``.
    max_newton
        Most Newton steps.
    gmres_restart, gmres_maxiter
        GMRES restart length and most restart cycles per Newton step; its relative tolerance
        is ``min(1e-2, closure)`` (inexact Newton, forcing term of the quadratic regime).
    mirror
        Stay in the mirror-symmetric subspace ``h_j = h_{N_c + 1 - j}`` (which Eq. 1 on an
        open chain leaves invariant): the guess and every Newton iterate are symmetrised. This
        finds the chevron with its interface at the centre even where it is unstable.

    Returns
    -------
    ChevronOrbit
        ``residuals`` shows the convergence; a run that did not reach ``tol`` is returned as
        it stands (check :attr:`ChevronOrbit.residual`). A Newton step that is not finite,
        gives a period <= 0, or makes the map blow up ends the iteration: the last finite
        iterate is returned with the residual ``inf``.
    """
    from scipy.sparse.linalg import LinearOperator, gmres

    shape = flow.shape
    size = shape[0] * shape[1]
    if np.shape(h0) != shape:
        raise ParameterError("h0", np.shape(h0), f"shape {shape}")
    if not (math.isfinite(period0) and period0 > 0):
        raise ParameterError("period0", period0, "a finite period > 0")
    start_evals, start = flow.evaluations, _time.perf_counter()
    h = np.array(h0, dtype=float)
    if mirror:
        h = 0.5 * (h + h[::-1])
    period = float(period0)
    residuals: list[float] = []
    iterations: list[int] = []
    last = (h, period)
    for _ in range(max_newton + 1):
        base = flow(h, period)
        res = (base - h).ravel()
        scale = float(np.max(np.abs(h)))
        residuals.append(float(np.max(np.abs(res))) / scale)
        if not math.isfinite(residuals[-1]):
            break
        if residuals[-1] < tol or len(iterations) == max_newton:
            break
        f = flow.velocity(h).ravel()
        f_unit = f / np.linalg.norm(f)
        dt_fd = 1e-7 * period
        d_period = ((flow(h, period + dt_fd) - base) / dt_fd).ravel()
        h_now = h.copy()

        def matvec(z: FloatArray, h_now: FloatArray = h_now, base: FloatArray = base,
                   d_period: FloatArray = d_period, f_unit: FloatArray = f_unit,
                   t_now: float = period) -> FloatArray:
            v = z[:size].reshape(shape)
            top = flow.jvp(h_now, t_now, base, v).ravel() - z[:size] + d_period * z[size]
            return np.concatenate([top, [float(f_unit @ z[:size])]])

        op = LinearOperator((size + 1, size + 1), matvec=matvec, dtype=float)
        rhs = -np.concatenate([res, [0.0]])
        count = [0]

        def callback(_: Any, count: list[int] = count) -> None:
            count[0] += 1

        step, _info = gmres(op, rhs, rtol=min(1e-2, residuals[-1]), atol=0.0,
                            restart=gmres_restart, maxiter=gmres_maxiter,
                            callback=callback, callback_type="pr_norm")
        iterations.append(count[0])
        if not (np.all(np.isfinite(step)) and period + float(step[size]) > 0):
            last = (h, period)  # a diverged step: keep this iterate, not converged
            residuals.append(math.inf)
            break
        last = (h, period)
        h = h + step[:size].reshape(shape)
        if mirror:
            h = 0.5 * (h + h[::-1])
        period = period + float(step[size])
    if not math.isfinite(residuals[-1]):  # the map blew up from the last step: undo it
        h, period = last
        residuals[-1] = math.inf
    frames = flow(h, period, record=True)
    tau = orbit_delays(flow, frames, period)
    omega = 2.0 * math.pi / period
    state, index = _classify(tau, omega, flow.params.bc)
    return ChevronOrbit(h, period, omega, tuple(residuals), tuple(iterations), tau, index,
                        state, flow.evaluations - start_evals, _time.perf_counter() - start)


def floquet_multipliers(flow: FlowMap, orbit: ChevronOrbit, count: int = 8,
                        ncv: int | None = None, parity: int = 0,
                        tol: float = 1e-10) -> np.ndarray:
    """The ``count`` Floquet multipliers of largest modulus, by Arnoldi (ARPACK ``eigs``)
    on forward-difference products with the monodromy ``d_h Phi(h0, T)``; sorted by modulus,
    largest first (complex array). One of them is the trivial multiplier ``1``.

    ``parity = +1`` or ``-1`` restricts the perturbations to the mirror-symmetric
    (``v_j = v_(N_c + 1 - j)``) or antisymmetric subspace; on a mirror-symmetric orbit the
    monodromy commutes with the mirror, so the spectrum is the union of the two (the trivial
    multiplier is in the symmetric part). ``tol`` is ARPACK's relative accuracy of the
    multipliers (the forward difference itself is good to about 1e-5, so 1e-6 loses nothing
    that the products resolve, with fewer products where multipliers crowd near 1)."""
    return floquet_modes(flow, orbit, count, ncv, parity, vectors=False, tol=tol)[0]


def floquet_modes(flow: FlowMap, orbit: ChevronOrbit, count: int = 8, ncv: int | None = None,
                  parity: int = 0, vectors: bool = True,
                  tol: float = 1e-10) -> tuple[np.ndarray, np.ndarray]:
    """:func:`floquet_multipliers` and their eigenvectors (Floquet modes at the section).

    Returns
    -------
    values, modes
        The multipliers, largest modulus first, and the modes as the columns of a complex
        ``(N_c n, count)`` array in the same order (unit norm; an empty array without
        ``vectors``). ``parity`` as in :func:`floquet_multipliers`: with ``+1`` or ``-1``
        every mode is exactly mirror-symmetric or antisymmetric. ``tol`` as there.
    """
    from scipy.sparse.linalg import LinearOperator, eigs

    shape = flow.shape
    size = shape[0] * shape[1]
    if not 1 <= count <= size - 2:
        raise ParameterError("count", count, f"1 <= count <= {size - 2}")
    if parity not in (-1, 0, 1):
        raise ParameterError("parity", parity, "-1, 0 or +1")
    if not 0.0 <= tol < 1e-2:
        raise ParameterError("tol", tol, "0 <= tol < 1e-2")
    base = flow(orbit.h0, orbit.period)

    def project(v: FloatArray) -> FloatArray:
        return v if parity == 0 else 0.5 * (v + parity * v[::-1])

    def matvec(v: FloatArray) -> FloatArray:
        w = project(np.real(v).reshape(shape))
        return project(flow.jvp(orbit.h0, orbit.period, base, w)).ravel()

    op = LinearOperator((size, size), matvec=matvec, dtype=float)
    ncv = ncv if ncv is not None else min(size - 1, max(2 * count + 1, 20))
    rng = np.random.default_rng(np.random.SeedSequence(16))
    v0 = rng.standard_normal(size)
    if not vectors:
        values = eigs(op, k=count, which="LM", ncv=ncv, tol=tol, v0=v0,
                      return_eigenvectors=False)
        return np.asarray(values[np.argsort(-np.abs(values))]), np.empty((size, 0))
    values, modes = eigs(op, k=count, which="LM", ncv=ncv, tol=tol, v0=v0)
    order = np.argsort(-np.abs(values))
    modes = modes[:, order]
    if parity:
        modes = np.stack([project(m.reshape(shape)).ravel() for m in modes.T], axis=1)
    modes = modes / np.linalg.norm(modes, axis=0)
    return np.asarray(values[order]), np.asarray(modes)


@dataclasses.dataclass(frozen=True)
class ModeProfile:
    """A real Floquet mode seen as a re-timing of each flagellum (:func:`mode_profile`).

    Attributes
    ----------
    multiplier
        The mode's multiplier.
    shift
        ``s_j``: the time by which the mode advances flagellum ``j`` (``delta h_j = s_j
        dh_j/dt``, least squares over one period), scaled to ``max |s_j| = 1``.
    delay
        ``delta tau_j = s_(j+1) - s_j``: the change of the delays ``tau_j`` (Eq. 5) along the
        chain, in the same units; its sign is chosen so that its entry of largest modulus is
        positive.
    timing_fraction
        Share of the mode's squared norm (over one period) that the time shifts explain;
        the rest changes the waveforms' shape.
    """

    multiplier: complex
    shift: FloatArray
    delay: FloatArray
    timing_fraction: float


def mode_profile(flow: FlowMap, orbit: ChevronOrbit, mode: FloatArray,
                 multiplier: complex) -> ModeProfile:
    """The time shifts ``s_j`` and delay changes ``delta tau_j`` that a real Floquet mode makes.

    The mode is followed along the orbit for one period by a central difference of the flow,
    ``v(t_m) = (Phi_t(h0 + d v) - Phi_t(h0 - d v)) / 2d``, divided by ``|mu|^(m / M)`` (its
    growth), and each flagellum's part is fitted by a time shift of its own beat:
    ``s_j = sum_m <v_j, f_j> / sum_m <f_j, f_j>`` with ``f_j = dh_j/dt`` and the quadrature
    weights in ``xi``. If ``h_j(t) -> h_j(t + s_j)`` then the delay of Eq. (5) defined by
    ``h_(j+1)(t) = h_j(t + tau_j)`` becomes ``tau_j + s_(j+1) - s_j``. On a mirror-symmetric
    orbit an antisymmetric mode has antisymmetric ``s_j`` and mirror-symmetric
    ``delta tau_j``: a change of the delays that does not change sign across the interface,
    as a translation of the antisymmetric ``tau_j`` profile does.
    """
    shape = flow.shape
    v = np.real(np.asarray(mode)).reshape(shape)
    nv = float(np.linalg.norm(v))
    if nv == 0.0 or not np.isfinite(nv):
        raise ParameterError("mode", "zero vector", "a non-zero real mode")
    delta = 1e-5 * (1.0 + float(np.linalg.norm(orbit.h0))) / nv
    plus = flow(orbit.h0 + delta * v, orbit.period, record=True)
    minus = flow(orbit.h0 - delta * v, orbit.period, record=True)
    frames = flow(orbit.h0, orbit.period, record=True)
    m = frames.shape[0] - 1
    growth = abs(complex(multiplier)) ** (-np.arange(m + 1) / m)
    pert = (plus - minus) / (2.0 * delta) * growth[:, None, None]
    vel = np.asarray([flow.velocity(f) for f in frames])
    w = flow.model.grid.quadrature_weights()
    shift = np.einsum("mjx,mjx,x->j", pert, vel, w) / np.einsum("mjx,mjx,x->j", vel, vel, w)
    resid = pert - shift[None, :, None] * vel
    explained = 1.0 - float(np.einsum("mjx,mjx,x->", resid, resid, w)
                            / np.einsum("mjx,mjx,x->", pert, pert, w))
    delay = np.diff(shift)
    scale = float(np.max(np.abs(shift)))
    sign = 1.0 if delay[int(np.argmax(np.abs(delay)))] >= 0 else -1.0
    return ModeProfile(complex(multiplier), sign * shift / scale, sign * delay / scale,
                       explained)


def dense_monodromy(flow: FlowMap, orbit: ChevronOrbit) -> FloatArray:
    """The whole monodromy matrix ``d_h Phi`` column by column (brute force, for checks on
    small chains: ``N_c n`` map evaluations)."""
    shape = flow.shape
    size = shape[0] * shape[1]
    base = flow(orbit.h0, orbit.period)
    cols = np.empty((size, size))
    eye = np.eye(size)
    for i in range(size):
        cols[:, i] = flow.jvp(orbit.h0, orbit.period, base, eye[i].reshape(shape)).ravel()
    return cols


def estimate_period(flow: FlowMap, h: FloatArray, dt: float, periods: float = 4.0) -> float:
    """Beat period of the chain near state ``h``: mean spacing of the upward zero crossings of
    the first flagellum's weighted mean displacement over about ``periods`` beats."""
    from metachron.schemes import get_scheme

    stepper = get_scheme(flow.scheme)(flow.model, dt, np.asarray(h, dtype=float))
    w = flow.model.grid.quadrature_weights()
    signal = []
    n_steps = int(periods * 1.3 / dt)
    for _ in range(n_steps):
        stepper.advance(1)
        signal.append(float(stepper.h[0] @ w))
    s = np.asarray(signal) - np.mean(signal)
    up = np.flatnonzero((s[:-1] < 0) & (s[1:] >= 0))
    if up.size < 2:
        raise ParameterError("h", "state", "a beating chain (fewer than two beats found)")
    t_cross = (up + s[up] / (s[up] - s[up + 1])) * dt
    return float(np.mean(np.diff(t_cross)))


def simulated_start(params: ModelParams, t_end: float = 80.0, dt: float = 4e-3,
                    scheme: str = "sbdf2") -> tuple[FloatArray, float]:
    """Simulate Eq. (1) from the seeded initial condition (Eq. 4) to ``t_end`` and return the
    final state and its estimated period: the starting guess of :func:`shoot`."""
    from metachron.schemes import get_scheme

    if not (0 < dt <= 0.01 and 0 < t_end <= 1e4):
        raise ParameterError("t_end/dt", (t_end, dt), "0 < dt <= 0.01, 0 < t_end <= 1e4")
    model = ArrayModel(params)
    stepper = get_scheme(scheme)(model, dt, model.initial_condition())
    stepper.advance(round(t_end / dt))
    flow = FlowMap(params, scheme=scheme)
    h = stepper.h
    return h, estimate_period(flow, h, dt)


def interface_guess(flow: FlowMap, orbit: ChevronOrbit, index: int,
                    relax_periods: float = 3.0) -> tuple[FloatArray, float]:
    """A guess with the interface at pair ``index`` (1-based first pair of the second domain),
    made from ``orbit``: flagellum ``j`` keeps its own beat, re-timed by a shift ``s_j`` so
    that the delays take the orbit's interior magnitude ``|tau|`` with the sign of the left
    domain for pairs ``< index`` and of the right one from ``index`` on; then relaxed by
    ``relax_periods`` periods of the flow."""
    n_c = flow.shape[0]
    if not 1 <= index <= n_c - 1:
        raise ParameterError("index", index, f"1 <= index <= {n_c - 1}")
    frames = flow(orbit.h0, orbit.period, record=True)[:-1]  # (M, N_c, n), one period
    m = frames.shape[0]
    tau = orbit.tau
    left = float(np.sign(np.median(tau[: max(1, (orbit.chevron_index or 1) - 1)]))) or 1.0
    mag = float(np.median(np.abs(tau)))
    new_tau = np.where(np.arange(1, n_c) < index, left * mag, -left * mag)
    # h_{j+1}(t) = h_j(t + tau_j): cumulative times; flagellum j is read at t + shift_j
    old_t = np.concatenate([[0.0], np.cumsum(tau)])
    new_t = np.concatenate([[0.0], np.cumsum(new_tau)])
    shift = new_t - old_t
    spec = np.fft.rfft(frames, axis=0)
    freq = np.arange(spec.shape[0])
    phase = np.exp(2j * np.pi * freq[:, None] * shift[None, :] / orbit.period)
    h = np.fft.irfft(spec[:, :, :] * phase[:, :, None], n=m, axis=0)[0]
    from metachron.schemes import get_scheme

    steps = round(relax_periods * flow.steps)
    stepper = get_scheme(flow.scheme)(flow.model, orbit.period / flow.steps, h)
    stepper.advance(steps)
    return stepper.h, orbit.period


def leading_nontrivial(multipliers: np.ndarray) -> complex:
    """The multiplier of largest modulus once the trivial one (the one nearest ``1``) is left
    out; the orbit is stable if its modulus is below ``1``."""
    mu = np.asarray(multipliers)
    rest = np.delete(mu, int(np.argmin(np.abs(mu - 1.0))))
    return complex(rest[int(np.argmax(np.abs(rest)))])


@dataclasses.dataclass(frozen=True)
class InterfaceResult:
    """One chevron found from a guess with the interface at pair ``target``.

    Attributes
    ----------
    target
        The guess's interface (1-based first pair of the second domain).
    orbit
        The converged orbit (its own ``chevron_index`` may differ from ``target``).
    multipliers
        Leading Floquet multipliers, largest modulus first.
    leading
        :func:`leading_nontrivial` of ``multipliers``.
    """

    target: int
    orbit: ChevronOrbit
    multipliers: np.ndarray
    leading: complex

    @property
    def stable(self) -> bool:
        """Every non-trivial multiplier inside the unit circle (and the orbit converged)."""
        return abs(self.leading) < 1.0


def scan_interfaces(flow: FlowMap, orbit: ChevronOrbit, targets: list[int], count: int = 8,
                    relax_periods: float = 3.0, tol: float = 1e-9) -> list[InterfaceResult]:
    """For every interface in ``targets``: a guess from ``orbit`` (:func:`interface_guess`),
    Newton-Krylov shooting, and the ``count`` leading multipliers."""
    results = []
    for target in targets:
        h, period = interface_guess(flow, orbit, target, relax_periods)
        found = shoot(flow, h, period, tol=tol)
        mu = floquet_multipliers(flow, found, count)
        results.append(InterfaceResult(target, found, mu, leading_nontrivial(mu)))
    return results
