"""Noisy and frequency-disordered phase-model runs: stochastic Heun integration and time averages.

Integrates the extended phase model of :mod:`metachron.phase.disorder`,

``d theta_j = [omega_j + eps omega ((1 - a) Gamma(theta_j - theta_{j-1})
+ (1 + a) Gamma(theta_j - theta_{j+1}))] dt + sqrt(2 D) dW_j``,

in the frame rotating at ``omega`` (``phi_j = theta_j - omega t``), over a fixed horizon, and
time-averages its observables after a burn-in: under noise the phase differences never settle,
so "converged" is the wrong question.

Scheme. The stochastic Heun method (Kloeden & Platen 1992, Sec. 15.1, the explicit order-2.0
weak scheme for additive noise)::

    f0 = f(phi_n),  phi~ = phi_n + f0 dt + sigma dW_n,
    phi_{n+1} = phi_n + (f0 + f(phi~)) dt / 2 + sigma dW_n,     sigma = sqrt(2 D),

with the same increment ``dW_n = sqrt(dt) xi_n`` in both stages. The noise is additive, so the
Ito and Stratonovich readings coincide and the scheme has strong order 1 and weak order 2
(for ``D = 0`` it is Heun's deterministic second-order method). ``xi_n`` come from the
counter-based stream of :func:`metachron.phase.disorder.standard_increments`, keyed on the
sample's seed and the step, so a run split at any step resumes bit-identically
(:func:`advance` on a :class:`NoisyState`) and a sample's result does not depend on the batch.

Observables (per sample, over the averaging window ``t_burn < t <= t_max``; the state after
every step is one term of each time average):

``mean_cos_psi``
    time average of ``(1 / L) sum_j cos(theta_{j+1} - theta_j)`` over the ``L`` links
    (``L = N_c`` on a ring, ``N_c - 1`` on a chain).
``order_parameter``
    time average of the Kuramoto ``|(1 / N_c) sum_j exp(i theta_j)|``.
``phase_slips``
    slips per link per unit time: a slip of link ``j`` is counted each time its unwrapped
    ``psi_j`` has moved by ``2 pi`` (either way) from its value at the last counted slip (at
    the burn-in to start with); a full ``2 pi`` excursion is needed, so jitter around
    ``psi = pi`` is not counted.
``locked``
    all neighbours at one frequency at the end. ``D = 0``: ``max_j |d psi_j/dt| < tol eps
    omega`` at ``t_max``; ``D > 0``: no slip of any link in the last quarter of the averaging
    window.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from metachron.angles import winding_number, wrap_phase
from metachron.errors import ParameterError
from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.disorder import (
    NOISE_BLOCK,
    check_robustness,
    intrinsic_frequencies,
    noise_key,
    standard_increments,
)
from metachron.phase.phase_model import (
    check_model,
    default_time_step,
    links_from_theta,
    phase_rates,
    sample_seeds,
)
from metachron.seeding import initial_phases
from metachron.types import FloatArray

TWO_PI = 2.0 * math.pi


def noisy_time_step(gamma: CouplingFunction, eps: float, omega: float, noise: float) -> float:
    """Default Heun step: ``min(0.05 / (eps omega sum_m m R_m), 0.005 / D)``.

    The first bound is a fifth of the deterministic RK4 step (:func:`default_time_step`), so
    the fastest linear relaxation rate ``lambda`` has ``lambda dt <= 0.2`` and the scheme's
    relative bias of a stationary variance, ``(lambda dt)^2 / 4`` for a linear mode, stays
    below 1 %; the second keeps the phase diffusion per step, ``2 D dt``, at most 0.01 rad^2.
    """
    step = 0.2 * default_time_step(gamma, eps, omega)
    return min(step, 0.005 / noise) if noise > 0.0 else step


@dataclasses.dataclass(frozen=True)
class NoisyModel:
    """Everything that defines a batch of extended-model runs except the state.

    Attributes
    ----------
    gamma, eps, omega, bc
        As in :func:`metachron.phase.phase_model.integrate_phase_model`.
    noise, asymmetry
        ``D`` and ``a``.
    detuning
        ``omega_j - omega`` per sample, shape ``(samples, N_c)``.
    keys
        Philox keys of the samples' noise (:func:`metachron.phase.disorder.noise_key`),
        shape ``(samples, 2)``.
    dt
        Heun step.
    burn_steps, total_steps
        The averaging window is steps ``burn_steps + 1 .. total_steps``.
    tol
        Locking tolerance for ``D = 0`` (see the module docstring).
    """

    gamma: CouplingFunction
    eps: float
    omega: float
    bc: str
    noise: float
    asymmetry: float
    detuning: FloatArray
    keys: NDArray[np.uint64]
    dt: float
    burn_steps: int
    total_steps: int
    tol: float = 1e-6

    @property
    def window_step(self) -> int:
        """First step of the final window in which a noisy run must not slip to be locked."""
        return self.total_steps - max(1, (self.total_steps - self.burn_steps) // 4)

    def rates(self, phi: FloatArray) -> FloatArray:
        """Rotating-frame drift ``d phi_j/dt`` (:func:`phase_rates` with ``a`` and detuning)."""
        return phase_rates(phi, self.gamma, self.eps, self.omega, self.bc,
                           asymmetry=self.asymmetry, detuning=self.detuning)


@dataclasses.dataclass(frozen=True)
class NoisyState:
    """The state of a batch after ``step`` Heun steps, with its running sums.

    ``cos_sum`` and ``order_sum`` are running sums (one term per averaged step, added in step
    order) of the per-sample ``mean_j cos psi_j`` and Kuramoto ``|<exp(i theta)>|``;
    ``slip_ref`` and ``slips`` are the reference unwrapped ``psi_j`` and slip counts per link;
    ``window_slips`` the slip counts when the final window began.
    """

    phi: FloatArray
    step: int
    cos_sum: FloatArray
    order_sum: FloatArray
    slip_ref: FloatArray
    slips: NDArray[np.int64]
    window_slips: NDArray[np.int64]


def start_state(theta0: ArrayLike, bc: str) -> NoisyState:
    """The state at step 0 from initial phases of shape ``(samples, N_c)``."""
    phi = np.atleast_2d(np.asarray(theta0, dtype=float)).copy()
    links = links_from_theta(phi, bc)
    zeros = np.zeros(phi.shape[0])
    counts = np.zeros(links.shape, dtype=np.int64)
    return NoisyState(phi=phi, step=0, cos_sum=zeros, order_sum=zeros.copy(), slip_ref=links,
                      slips=counts, window_slips=counts.copy())


def advance(model: NoisyModel, state: NoisyState, n_steps: int) -> NoisyState:
    """``n_steps`` Heun steps from ``state`` (at most up to ``model.total_steps``).

    Bit-identical to any other split of the same steps: ``advance(m, advance(m, s, k), n -
    k)`` equals ``advance(m, s, n)``.
    """
    phi = state.phi.copy()
    cos_sum, order_sum = state.cos_sum.copy(), state.order_sum.copy()
    ref, slips, window = state.slip_ref.copy(), state.slips.copy(), state.window_slips.copy()
    step, stop = state.step, min(state.step + max(int(n_steps), 0), model.total_steps)
    sigma = math.sqrt(2.0 * model.noise * model.dt)
    dt = model.dt
    while step < stop:
        chunk = min(stop, (step // NOISE_BLOCK + 1) * NOISE_BLOCK) - step
        xi = (standard_increments(model.keys, step, chunk, phi.shape[-1]) if sigma > 0.0
              else None)
        for c in range(chunk):
            f0 = model.rates(phi)
            if xi is None:
                predictor = phi + dt * f0
                phi = phi + (0.5 * dt) * (f0 + model.rates(predictor))
            else:
                kick = sigma * xi[c]
                predictor = phi + dt * f0 + kick
                phi = phi + (0.5 * dt) * (f0 + model.rates(predictor)) + kick
            step += 1
            if step == model.burn_steps:
                ref = links_from_theta(phi, model.bc)
            elif step > model.burn_steps:
                links = links_from_theta(phi, model.bc)
                cos_sum = cos_sum + np.mean(np.cos(links), axis=-1)
                order_sum = order_sum + np.abs(np.mean(np.exp(1j * phi), axis=-1))
                up, down = links - ref >= TWO_PI, links - ref <= -TWO_PI
                ref = ref + TWO_PI * (up.astype(float) - down.astype(float))
                slips = slips + up + down
            if step == model.window_step:
                window = slips.copy()
    return NoisyState(phi=phi, step=step, cos_sum=cos_sum, order_sum=order_sum, slip_ref=ref,
                      slips=slips, window_slips=window)


@dataclasses.dataclass(frozen=True)
class NoisyEnsemble:
    """Per-sample results of :func:`run_noisy_ensemble` (arrays over ``samples``).

    Attributes
    ----------
    samples, seeds
        Sample indices ``k`` and their seeds ``derive_seed(seed, N_c, bc, k)``.
    intrinsic_frequencies
        ``omega_j``, shape ``(samples, N_c)``.
    mean_cos_psi, order_parameter, phase_slips, locked
        The observables of the module docstring.
    psi
        Final wrapped ``psi_j``.
    winding
        Final winding number (ring), 0 for a chain.
    params
        The parameters, for provenance.
    """

    samples: NDArray[np.int64]
    seeds: NDArray[np.int64]
    intrinsic_frequencies: FloatArray
    mean_cos_psi: FloatArray
    order_parameter: FloatArray
    phase_slips: FloatArray
    locked: NDArray[np.bool_]
    psi: FloatArray
    winding: NDArray[np.int64]
    params: dict[str, Any]

    def summary(self) -> dict[str, Any]:
        """JSON-ready: ensemble means and the list ``samples`` (one dict per sample)."""
        per_sample = [
            {"sample": int(k), "seed": int(s),
             "intrinsic_frequencies": [float(w) for w in freqs],
             "locked": bool(lk), "mean_cos_psi": float(c), "order_parameter": float(r),
             "phase_slips": float(p), "winding": int(q)}
            for k, s, freqs, lk, c, r, p, q in zip(
                self.samples, self.seeds, self.intrinsic_frequencies, self.locked,
                self.mean_cos_psi, self.order_parameter, self.phase_slips, self.winding,
                strict=True)
        ]
        return {"mean_cos_psi": float(np.mean(self.mean_cos_psi)),
                "order_parameter": float(np.mean(self.order_parameter)),
                "phase_slip_rate": float(np.mean(self.phase_slips)),
                "locked_share": float(np.mean(self.locked)),
                "samples": per_sample}


def _check_times(t_max: float, burn_in: float, dt: float) -> tuple[int, int]:
    if not (math.isfinite(dt) and dt > 0):
        raise ParameterError("dt", dt, "must be a finite number > 0")
    if not (math.isfinite(t_max) and t_max > 0):
        raise ParameterError("t_max", t_max, "must be a finite number > 0")
    if not (math.isfinite(burn_in) and 0 <= burn_in < t_max):
        raise ParameterError("burn_in", burn_in, f"must satisfy 0 <= burn_in < t_max = {t_max}")
    total = math.ceil(t_max / dt - 1e-12)
    burn = min(math.floor(burn_in / dt + 1e-12), total - 1)
    return burn, total


def run_noisy_ensemble(
    n_flagella: int,
    n_samples: int,
    gamma: CouplingFunction,
    *,
    bc: str = "periodic",
    eps: float = 0.4,
    omega: float = 1.1,
    seed: int = 0,
    samples: ArrayLike | None = None,
    noise: float = 0.0,
    freq_spread: float = 0.0,
    asymmetry: float = 0.0,
    t_max: float = 2000.0,
    burn_in: float | None = None,
    dt: float | None = None,
    tol: float = 1e-6,
) -> NoisyEnsemble:
    """Fixed-horizon runs of the extended phase model from random initial phases.

    Sample ``k`` starts from the same ``theta_j^0`` as in
    :func:`metachron.phase.phase_model.run_phase_model_ensemble` (seed ``derive_seed(seed,
    N_c, bc, k)``), draws ``omega_j`` and its noise from that seed
    (:mod:`metachron.phase.disorder`) and is integrated by stochastic Heun to ``t_max``.

    Parameters
    ----------
    n_flagella, n_samples, samples, bc, eps, omega, seed
        As in :func:`metachron.phase.phase_model.run_phase_model_ensemble`.
    noise, freq_spread, asymmetry
        ``D >= 0``, ``s >= 0`` and ``-1 < a < 1``.
    t_max, burn_in
        Horizon and start of the averaging window (default ``t_max / 4``).
    dt
        Heun step (default :func:`noisy_time_step`).
    tol
        Locking tolerance for ``D = 0``.
    """
    check_model(n_flagella, bc, eps, omega)
    check_robustness(noise, freq_spread, asymmetry)
    ks, seeds = sample_seeds(seed, n_flagella, bc, n_samples, samples)
    step = noisy_time_step(gamma, eps, omega, noise) if dt is None else float(dt)
    burn, total = _check_times(float(t_max), 0.25 * t_max if burn_in is None else burn_in, step)
    omegas = np.stack([intrinsic_frequencies(int(s), n_flagella, omega, freq_spread)
                       for s in seeds])
    model = NoisyModel(gamma=gamma, eps=eps, omega=omega, bc=bc, noise=float(noise),
                       asymmetry=float(asymmetry), detuning=omegas - omega,
                       keys=np.stack([noise_key(int(s)) for s in seeds]), dt=step,
                       burn_steps=burn, total_steps=total, tol=tol)
    theta0 = np.stack([initial_phases(int(s), n_flagella) for s in seeds])
    final = advance(model, start_state(theta0, bc), total)
    return _results(model, final, ks, seeds, omegas, {
        "n_flagella": n_flagella, "bc": bc, "eps": eps, "omega": omega, "master_seed": seed,
        "noise": float(noise), "freq_spread": float(freq_spread), "asymmetry": float(asymmetry),
        "t_max": float(t_max), "burn_in": burn * step, "dt": step, "tol": tol,
        "gamma_name": gamma.name, "scheme": "stochastic Heun (strong order 1, weak order 2)"})


def _results(model: NoisyModel, state: NoisyState, ks: NDArray[np.int64],
             seeds: NDArray[np.int64], omegas: FloatArray,
             params: dict[str, Any]) -> NoisyEnsemble:
    n_avg = model.total_steps - model.burn_steps
    links = state.slips.shape[-1]
    if model.noise > 0.0:
        locked = np.all(state.slips == state.window_slips, axis=-1)
    else:
        rates = links_from_theta(model.rates(state.phi), model.bc)
        locked = np.max(np.abs(rates), axis=-1) < model.tol * model.eps * model.omega
    psi = wrap_phase(links_from_theta(state.phi, model.bc))
    winding = (winding_number(psi) if model.bc == "periodic"
               else np.zeros(psi.shape[0], dtype=np.int64))
    return NoisyEnsemble(
        samples=ks, seeds=seeds, intrinsic_frequencies=omegas,
        mean_cos_psi=state.cos_sum / n_avg, order_parameter=state.order_sum / n_avg,
        phase_slips=np.sum(state.slips, axis=-1) / (links * n_avg * model.dt),
        locked=locked, psi=psi, winding=np.asarray(winding, dtype=np.int64), params=params)
