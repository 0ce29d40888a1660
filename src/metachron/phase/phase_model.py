"""The nearest-neighbour phase model of the array, Eq. 24, and its ensembles.

``d theta_j/dt = omega + eps omega [Gamma(theta_j - theta_{j-1}) + Gamma(theta_j - theta_{j+1})]``
on a periodic ring (``theta_N = theta_0``) or an open chain (an end oscillator has one
neighbour). The phase differences ``psi_j = theta_{j+1} - theta_j`` obey Eq. 25.

Sign convention. The paper's delay ``tau_j`` between flagella ``j`` and ``j+1`` (Eq. 5) is
``tau_j = psi_j / omega`` for ``h_j = h_0(theta_j)``, so a periodic array's twisted state
``psi_j = psi_0 = 2 pi q / N_c`` has ``tau_s = 2 pi q / (omega N_c)`` (Eq. 7): the winding
number ``q = (1/2 pi) sum_j wrap(psi_j)`` is the paper's ``n``, with ``q in (-N_c/2, N_c/2]``,
and ``q > 0`` means ``tau_s > 0``.

Integration is a fixed-step classical RK4 in the frame rotating at ``omega`` (``phi_j =
theta_j - omega t``), vectorised over a batch ``theta`` of shape ``(samples, N_c)``. Each
sample is checked every ``check_every`` steps and frozen as soon as it converges,
``max_j |d psi_j/dt| < tol * eps * omega``, so a sample's result does not depend on the batch
it was run in.

Extended model. ``asymmetry`` (coupling weights ``1 - a`` to ``j - 1`` and ``1 + a`` to
``j + 1``) and ``freq_spread`` (``omega_j = omega (1 + s eta_j)``) of
:mod:`metachron.phase.disorder` enter the same integrator; their defaults ``0`` leave Eq. 24's
arithmetic untouched. Noisy runs are :mod:`metachron.phase.stochastic`'s.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from metachron.angles import winding_number, wrap_phase
from metachron.errors import ParameterError
from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.disorder import check_robustness, intrinsic_frequencies
from metachron.seeding import derive_seed, initial_phases
from metachron.types import FloatArray

if TYPE_CHECKING:  # xarray (with pandas) is imported where a Dataset is made
    import xarray as xr

BOUNDARIES = ("periodic", "open")

#: Final-state labels of :func:`run_phase_model_ensemble` (variable ``state``). They are the
#: phase model's own output vocabulary, kept as it was: ``"in-phase"`` and ``"chevron"`` mean
#: what they mean in the simulation's :data:`metachron.observables.states.STATES`; the others
#: map onto that vocabulary by :func:`simulation_state`.
PHASE_MODEL_STATES = ("twisted", "nonuniform", "in-phase", "chevron", "uniform-sign", "other",
                      "not-converged")


def simulation_state(state: str, winding: int = 0) -> str:
    """The simulation's name (one of :data:`metachron.observables.states.STATES`) of a
    phase-model final state.

    ``"twisted"`` is ``"metachronal"`` for a winding number ``q != 0`` and ``"in-phase"`` for
    ``q = 0``; an open chain's ``"uniform-sign"`` (one domain) is ``"metachronal"``;
    ``"in-phase"`` and ``"chevron"`` keep their names; ``"nonuniform"``, ``"other"`` and
    ``"not-converged"`` are ``"unsynchronized"``.
    """
    # imported here: the observables package loads scipy, which the phase model does not need
    from metachron.observables.states import STATES

    if state not in PHASE_MODEL_STATES:
        raise ParameterError("state", state, f"one of {', '.join(PHASE_MODEL_STATES)}")
    if state == "twisted":
        name = "metachronal" if winding != 0 else "in-phase"
    else:
        name = _SIMULATION_NAMES.get(state, "unsynchronized")
    assert name in STATES
    return name


_SIMULATION_NAMES = {"in-phase": "in-phase", "chevron": "chevron", "uniform-sign": "metachronal"}


def check_model(n_flagella: int, bc: str, eps: float, omega: float) -> None:
    """Validate the phase model's parameters; raises :class:`ParameterError`."""
    if isinstance(n_flagella, bool) or not isinstance(n_flagella, int | np.integer):
        raise ParameterError("n_flagella", n_flagella, "must be an integer >= 2")
    if n_flagella < 2:
        raise ParameterError("n_flagella", n_flagella, "must be >= 2 (an array needs pairs)")
    if bc not in BOUNDARIES:
        raise ParameterError("bc", bc, "must be 'periodic' or 'open'")
    if not (isinstance(eps, int | float) and math.isfinite(eps) and eps > 0):
        raise ParameterError("eps", eps, "must be a finite number > 0")
    if not (isinstance(omega, int | float) and math.isfinite(omega) and omega > 0):
        raise ParameterError("omega", omega, "must be a finite number > 0")


def links_from_theta(theta: ArrayLike, bc: str) -> FloatArray:
    """Unwrapped ``psi_j = theta_{j+1} - theta_j`` along the last axis.

    ``N_c`` links for a ring (the last is ``theta_0 - theta_{N-1}``), ``N_c - 1`` for a chain.
    """
    th = np.asarray(theta, dtype=float)
    if bc == "periodic":
        return _roll(th, -1) - th
    return np.diff(th, axis=-1)


def _roll(x: FloatArray, shift: int) -> FloatArray:
    """``np.roll(x, shift, axis=-1)`` for ``shift = +-1``, without its per-call overhead."""
    if shift == 1:
        return np.concatenate((x[..., -1:], x[..., :-1]), axis=-1)
    return np.concatenate((x[..., 1:], x[..., :1]), axis=-1)


def psi_from_theta(theta: ArrayLike, bc: str) -> FloatArray:
    """Phase differences ``psi_j = theta_{j+1} - theta_j`` wrapped into ``(-pi, pi]``."""
    return wrap_phase(links_from_theta(theta, bc))


def _coupling_sums(psi: FloatArray, gamma: CouplingFunction, bc: str) -> FloatArray:
    """``Gamma(psi_{j-1}) + Gamma(-psi_j)`` per oscillator (missing neighbours omitted)."""
    # one evaluation of Gamma for both directions (elementwise: the same numbers as two)
    both = gamma(np.concatenate((psi, -psi)))
    forward, backward = both[: psi.shape[0]], both[psi.shape[0]:]
    # forward: Gamma(theta_{j+1} - theta_j), felt by oscillator j+1;
    # backward: Gamma(theta_j - theta_{j+1}), felt by oscillator j
    if bc == "periodic":
        return _roll(forward, 1) + backward
    shape = (*psi.shape[:-1], psi.shape[-1] + 1)
    out = np.zeros(shape)
    out[..., :-1] += backward
    out[..., 1:] += forward
    return out


def _asymmetric_sums(psi: FloatArray, gamma: CouplingFunction, bc: str,
                     asymmetry: float) -> FloatArray:
    """``(1 - a) Gamma(psi_{j-1}) + (1 + a) Gamma(-psi_j)`` per oscillator."""
    forward = (1.0 - asymmetry) * gamma(psi)  # from neighbour j - 1, felt by j + 1
    backward = (1.0 + asymmetry) * gamma(-psi)  # from neighbour j + 1, felt by j
    if bc == "periodic":
        return np.roll(forward, 1, axis=-1) + backward
    out = np.zeros((*psi.shape[:-1], psi.shape[-1] + 1))
    out[..., :-1] += backward
    out[..., 1:] += forward
    return out


def phase_rates(
    theta: ArrayLike, gamma: CouplingFunction, eps: float, omega: float, bc: str, *,
    asymmetry: float = 0.0, detuning: FloatArray | None = None,
) -> FloatArray:
    """``d theta_j/dt - omega`` of Eq. 24 (the rotating-frame velocity).

    With ``asymmetry = a`` the coupling to ``j - 1`` is weighted ``1 - a`` and to ``j + 1``
    ``1 + a``; ``detuning`` (``omega_j - omega``, broadcast against ``theta``) is added. The
    defaults are Eq. 24 itself, computed exactly as without these options.
    """
    psi = links_from_theta(theta, bc)
    if asymmetry == 0.0:
        rates = (eps * omega) * _coupling_sums(psi, gamma, bc)
    else:
        rates = (eps * omega) * _asymmetric_sums(psi, gamma, bc, asymmetry)
    return rates if detuning is None else rates + detuning


def psi_rates(
    psi: ArrayLike, gamma: CouplingFunction, eps: float, omega: float, bc: str
) -> FloatArray:
    """``d psi_j/dt`` of Eq. 25 for a field of phase differences ``psi``.

    For a ring ``psi`` has ``N_c`` entries and is treated periodically; for a chain it has
    ``N_c - 1`` entries and the end oscillators have a single neighbour.
    """
    p = np.asarray(psi, dtype=float)
    sums = _coupling_sums(p, gamma, bc)
    if bc == "periodic":
        return (eps * omega) * (_roll(sums, -1) - sums)
    return (eps * omega) * np.diff(sums, axis=-1)


def twisted_state(n_flagella: int, winding: int) -> FloatArray:
    """``theta_j = j psi_0`` with ``psi_0 = 2 pi q / N_c`` (Eq. 45, t = 0)."""
    return np.arange(n_flagella, dtype=float) * (2.0 * math.pi * winding / n_flagella)


@dataclasses.dataclass(frozen=True)
class PhaseModelRun:
    """Result of :func:`integrate_phase_model` for a batch of samples.

    Attributes
    ----------
    phi
        Final rotating-frame phases ``theta_j - omega t``, shape ``(samples, N_c)``.
    t
        Time at which each sample stopped (converged or ``t_max``).
    converged
        Whether ``max_j |d psi_j/dt| < tol * eps * omega`` was reached.
    max_psi_rate
        ``max_j |d psi_j/dt|`` at the final state.
    dt
        The RK4 step used.
    """

    phi: FloatArray
    t: FloatArray
    converged: NDArray[np.bool_]
    max_psi_rate: FloatArray
    dt: float


def step_count(step: float, dt: float | None, t_max: float) -> int:
    """Steps of size ``step`` (``dt`` as given, for the message) to reach ``t_max``; both
    validated. Shared by the 1D phase model and the carpets (:mod:`metachron.phase.carpet`)."""
    if not (math.isfinite(step) and step > 0):
        raise ParameterError("dt", dt, "must be a finite number > 0")
    if not (math.isfinite(t_max) and t_max >= 0):
        raise ParameterError("t_max", t_max, "must be a finite number >= 0")
    return math.ceil(t_max / step - 1e-12)


def default_time_step(gamma: CouplingFunction, eps: float, omega: float) -> float:
    """RK4 step ``0.25 / (eps omega sum_m m R_m)``, well inside RK4's stability region."""
    return 0.25 / (eps * omega * max(gamma.lipschitz_bound(), 1e-12))


def _max_psi_rate(phi: FloatArray, gamma: CouplingFunction, eps: float, omega: float,
                  bc: str, **extra: Any) -> FloatArray:
    rates = phase_rates(phi, gamma, eps, omega, bc, **extra)
    return np.max(np.abs(links_from_theta(rates, bc)), axis=-1)


def _rk4(phi: FloatArray, dt: float, gamma: CouplingFunction, eps: float, omega: float,
         bc: str, **extra: Any) -> FloatArray:
    k1 = phase_rates(phi, gamma, eps, omega, bc, **extra)
    k2 = phase_rates(phi + 0.5 * dt * k1, gamma, eps, omega, bc, **extra)
    k3 = phase_rates(phi + 0.5 * dt * k2, gamma, eps, omega, bc, **extra)
    k4 = phase_rates(phi + dt * k3, gamma, eps, omega, bc, **extra)
    return phi + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def integrate_phase_model(
    theta0: ArrayLike,
    gamma: CouplingFunction,
    *,
    eps: float = 0.4,
    omega: float = 1.1,
    bc: str = "periodic",
    t_max: float = 20000.0,
    tol: float = 1e-6,
    dt: float | None = None,
    check_every: int = 10,
    asymmetry: float = 0.0,
    detuning: ArrayLike | None = None,
) -> PhaseModelRun:
    """Integrate Eq. 24 for a batch of initial phases until convergence.

    Parameters
    ----------
    theta0
        Initial phases, shape ``(N_c,)`` or ``(samples, N_c)``.
    gamma
        The coupling function.
    eps, omega
        Coupling strength and intrinsic angular frequency.
    bc
        ``"periodic"`` or ``"open"``.
    t_max
        Largest integration time; samples not converged by then are flagged.
    tol
        Convergence when ``max_j |d psi_j/dt| < tol * eps * omega``; ``tol = 0`` runs to
        ``t_max``.
    dt
        RK4 step (default :func:`default_time_step`).
    check_every
        Steps between convergence checks (checks happen at the same times in every batch).
    asymmetry, detuning
        The noise-free extended model (:func:`phase_rates`): coupling weights ``1 -+ a`` and
        ``omega_j - omega`` per oscillator, shape ``(N_c,)`` or ``(samples, N_c)``. A
        frequency-disordered sample converges only if it phase-locks.
    """
    phi = np.atleast_2d(np.asarray(theta0, dtype=float)).copy()
    check_model(phi.shape[-1], bc, eps, omega)
    detune = None if detuning is None else np.broadcast_to(
        np.asarray(detuning, dtype=float), phi.shape)
    step = default_time_step(gamma, eps, omega) if dt is None else float(dt)
    n_steps = step_count(step, dt, t_max)
    threshold = tol * eps * omega
    t = np.full(phi.shape[0], n_steps * step)
    done = np.zeros(phi.shape[0], dtype=bool)
    extra: dict[str, Any] = {"asymmetry": asymmetry, "detuning": detune}
    for i in range(n_steps + 1):
        if i % check_every == 0 or i == n_steps:
            newly = ~done & (_max_psi_rate(phi, gamma, eps, omega, bc, **extra) < threshold)
            t[newly] = i * step
            done |= newly
        if i == n_steps or done.all():
            break
        active = np.flatnonzero(~done)
        if detune is not None:
            extra["detuning"] = detune[active]
        phi[active] = _rk4(phi[active], step, gamma, eps, omega, bc, **extra)
        extra["detuning"] = detune
    rate = _max_psi_rate(phi, gamma, eps, omega, bc, **extra)
    return PhaseModelRun(phi=phi, t=t, converged=done, max_psi_rate=rate, dt=step)


def twisted_deviation(psi: ArrayLike, winding: ArrayLike) -> FloatArray:
    """``max_j |wrap(psi_j - 2 pi q / N_c)|``: 0 for an exact twisted state."""
    p = np.asarray(psi, dtype=float)
    psi0 = 2.0 * math.pi * np.asarray(winding, dtype=float)[..., None] / p.shape[-1]
    return np.max(np.abs(wrap_phase(p - psi0)), axis=-1)


def classify_chain(psi: ArrayLike, zero_tol: float = 1e-3) -> tuple[str, float, int]:
    """Classify one open chain's ``psi_j`` (``N_c - 1`` links).

    Returns ``(state, chevron_position, left_sign)``. Links with ``|psi_j| <= zero_tol``
    count as zero. ``"in-phase"``: every link is zero; ``"uniform-sign"``: one sign
    throughout; ``"chevron"``: exactly one sign change, between links ``a`` and ``b > a``,
    with apex at flagellum ``(a + b + 1) / 2``; ``"other"``: several sign changes.
    ``left_sign`` is the sign of the first non-zero link (0 if none).
    """
    p = wrap_phase(psi)
    nonzero = np.flatnonzero(np.abs(p) > zero_tol)
    if nonzero.size == 0:
        return "in-phase", math.nan, 0
    signs = np.sign(p[nonzero])
    changes = np.flatnonzero(signs[1:] != signs[:-1])
    left = int(signs[0])
    if changes.size == 0:
        return "uniform-sign", math.nan, left
    if changes.size > 1:
        return "other", math.nan, left
    a, b = nonzero[changes[0]], nonzero[changes[0] + 1]
    return "chevron", 0.5 * (a + b + 1), left


def _classify_batch(
    psi: FloatArray, converged: NDArray[np.bool_], bc: str, uniform_tol: float
) -> dict[str, NDArray[np.generic]]:
    n = psi.shape[0]
    state = np.empty(n, dtype=object)
    position = np.full(n, math.nan)
    left = np.zeros(n, dtype=np.int64)
    if bc == "periodic":
        q = winding_number(psi)
        dev = twisted_deviation(psi, q)
        state[:] = np.where(dev < uniform_tol, "twisted", "nonuniform")
    else:
        q = np.zeros(n, dtype=np.int64)
        dev = np.full(n, math.nan)
        for s in range(n):
            state[s], position[s], left[s] = classify_chain(psi[s], uniform_tol)
    state[~converged] = "not-converged"
    return {"winding": q, "deviation": dev, "state": state.astype(str),
            "chevron_position": position, "left_sign": left}


def sample_seeds(seed: int, n_flagella: int, bc: str, n_samples: int,
                 samples: ArrayLike | None = None) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Sample indices ``k`` (``samples``, else ``0 .. n_samples - 1``) and their seeds
    ``derive_seed(seed, n_flagella, bc, k)``."""
    if samples is None:
        if isinstance(n_samples, bool) or not isinstance(n_samples, int) or n_samples < 1:
            raise ParameterError("n_samples", n_samples, "must be an integer >= 1")
        ks = np.arange(n_samples)
    else:
        ks = np.asarray(samples, dtype=np.int64).ravel()
    seeds = np.array([derive_seed(seed, n_flagella, bc, int(k)) for k in ks], dtype=np.int64)
    return ks, seeds


def run_phase_model_ensemble(
    n_flagella: int,
    n_samples: int,
    gamma: CouplingFunction,
    *,
    bc: str = "periodic",
    eps: float = 0.4,
    omega: float = 1.1,
    seed: int = 0,
    samples: ArrayLike | None = None,
    t_max: float = 20000.0,
    tol: float = 1e-6,
    dt: float | None = None,
    uniform_tol: float = 1e-3,
    asymmetry: float = 0.0,
    freq_spread: float = 0.0,
) -> xr.Dataset:
    """Phase-model ensemble from random initial phases (Eq. 4's uniform ``theta_j^0``).

    The Dataset of :func:`ensemble_arrays` (same arguments).
    """
    import xarray as xr

    data, coords, attrs = ensemble_arrays(
        n_flagella, n_samples, gamma, bc=bc, eps=eps, omega=omega, seed=seed, samples=samples,
        t_max=t_max, tol=tol, dt=dt, uniform_tol=uniform_tol, asymmetry=asymmetry,
        freq_spread=freq_spread)
    return xr.Dataset(data, coords=coords, attrs=attrs)


def ensemble_arrays(
    n_flagella: int,
    n_samples: int,
    gamma: CouplingFunction,
    *,
    bc: str = "periodic",
    eps: float = 0.4,
    omega: float = 1.1,
    seed: int = 0,
    samples: ArrayLike | None = None,
    t_max: float = 20000.0,
    tol: float = 1e-6,
    dt: float | None = None,
    uniform_tol: float = 1e-3,
    asymmetry: float = 0.0,
    freq_spread: float = 0.0,
) -> tuple[dict[str, tuple[Any, Any]], dict[str, Any], dict[str, Any]]:
    """Phase-model ensemble from random initial phases, as plain arrays (no xarray).

    Sample ``k`` starts from ``initial_phases(derive_seed(seed, n_flagella, bc, k),
    n_flagella)``, so a sample's result is independent of batching and order.

    Parameters
    ----------
    n_flagella, n_samples
        ``N_c`` and the number of samples (``k = 0 .. n_samples - 1``).
    samples
        Explicit sample indices ``k`` to run instead of ``range(n_samples)``.
    uniform_tol
        Twisted-state test ``max_j |wrap(psi_j - psi_0)| < uniform_tol`` (ring) and the
        zero threshold of :func:`classify_chain` (chain), in rad.
    bc, eps, omega, seed, t_max, tol, dt
        As in :func:`integrate_phase_model` (``seed``: the master seed of the samples).
    asymmetry, freq_spread
        ``a`` and ``s`` of the extended model (:mod:`metachron.phase.disorder`); sample ``k``'s
        ``omega_j = omega (1 + s eta_j)`` come from its seed, and a disordered sample is
        ``converged`` only if it phase-locks. With either non-zero the Dataset also holds
        ``intrinsic_frequencies`` (dims ``sample``, ``flagellum``) and the attrs ``asymmetry``
        and ``freq_spread``; with both zero it is exactly Eq. 24's ensemble.

    Returns
    -------
    data, coords, attrs
        The arguments of :class:`xarray.Dataset` (:func:`run_phase_model_ensemble` makes
        it): dims ``sample`` and ``link``; variables ``psi`` (final wrapped ``psi_j``),
        ``winding`` (ring: ``q``; chain: 0), ``state`` (see :data:`PHASE_MODEL_STATES`),
        ``deviation``, ``chevron_position``, ``left_sign``, ``converged``, ``t_final``,
        ``max_psi_rate``, ``seed``; attrs hold the parameters.
    """
    check_model(n_flagella, bc, eps, omega)
    ks, seeds = sample_seeds(seed, n_flagella, bc, n_samples, samples)
    theta0 = np.stack([initial_phases(int(s), n_flagella) for s in seeds])
    check_robustness(0.0, freq_spread, asymmetry)
    extended = asymmetry != 0.0 or freq_spread != 0.0
    omegas = np.stack([intrinsic_frequencies(int(s), n_flagella, omega, freq_spread)
                       for s in seeds])
    run = integrate_phase_model(theta0, gamma, eps=eps, omega=omega, bc=bc, t_max=t_max,
                                tol=tol, dt=dt, asymmetry=asymmetry,
                                detuning=omegas - omega if freq_spread != 0.0 else None)
    psi = psi_from_theta(run.phi, bc)
    cls = _classify_batch(psi, run.converged, bc, uniform_tol)
    data = {
        "psi": (("sample", "link"), psi),
        "converged": ("sample", run.converged),
        "t_final": ("sample", run.t),
        "max_psi_rate": ("sample", run.max_psi_rate),
        "seed": ("sample", seeds),
        **{name: ("sample", values) for name, values in cls.items()},
    }
    attrs = {"n_flagella": n_flagella, "bc": bc, "eps": eps, "omega": omega,
             "master_seed": seed, "t_max": t_max, "tol": tol, "dt": run.dt,
             "uniform_tol": uniform_tol, "gamma_name": gamma.name,
             "gamma_cos": np.asarray(gamma.cos_coeffs),
             "gamma_sin": np.asarray(gamma.sin_coeffs),
             "reference": "Wakahara & Uchida, Eq. 24"}
    if extended:
        data["intrinsic_frequencies"] = (("sample", "flagellum"), omegas)
        attrs.update(asymmetry=float(asymmetry), freq_spread=float(freq_spread))
    return data, {"sample": ks}, attrs

