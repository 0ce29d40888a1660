"""Independent check of the phase reduction against direct simulation of two flagella.

Two flagella in an open array (``N_c = 2``) obey Eq. (1), ``(I - eps A) dh/dt = N(h)``, i.e.
``dh_1/dt = N(h_1) + eps dh_2/dt``. To first order in ``eps`` the neighbour's velocity is
``omega U_0(theta_2)`` (Eq. 19), and projecting on ``U_0^*(theta_1)`` gives
``dtheta_1/dt = omega + eps omega Gamma(theta_1 - theta_2)`` after averaging (Eq.
24 with a single neighbour). Hence ``psi = theta_2 - theta_1`` obeys

    d psi/dt = eps omega [Gamma(psi) - Gamma(-psi)] .

This module starts both flagella *on* the computed cycle, ``h_1 = h_0(theta_a)``,
``h_2 = h_0(theta_a + psi_0)``, integrates Eq. (1) with the simulation's ``sbdf2`` scheme, reads
each flagellum's phase once per period by the linear isochron projection
``<U_0^*(theta), h - h_0(theta)> = 0`` (exact to ``O(|h - h_0|^2) = O(eps^2)``), and compares the
change of ``psi`` over each period with the phase model integrated over the same period.
The neglected terms are ``O(eps^2)`` in the rate, so the relative error is ``O(eps)``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.integrate

from metachron.angles import wrap_phase
from metachron.model import ArrayModel
from metachron.params import ModelParams
from metachron.phase.limit_cycle import FourierInterpolant
from metachron.phase.reduction import PhaseReduction
from metachron.schemes import get_scheme
from metachron.types import FloatArray


class PhaseProjector:
    """Phase of a state near the cycle: ``theta`` with ``<U_0^*(theta), h - h_0(theta)>_W = 0``."""

    def __init__(self, reduction: PhaseReduction, weights: FloatArray) -> None:
        self.theta = reduction.theta
        self.samples = reduction.states
        self.h0 = FourierInterpolant(reduction.states)
        self.z = FourierInterpolant(reduction.u0_star)
        self.w = weights

    def __call__(self, h: FloatArray, iterations: int = 4) -> FloatArray:
        """Phases (in ``[0, 2 pi)``) of states ``h`` of shape ``(..., dim)``."""
        flat = h.reshape(-1, h.shape[-1])
        dist = (
            np.sum(flat**2 * self.w, axis=1)[:, None]
            - 2.0 * (flat * self.w) @ self.samples.T
            + np.sum(self.samples**2 * self.w, axis=1)[None, :]
        )
        theta = self.theta[np.argmin(dist, axis=1)]
        for _ in range(iterations):
            diff = flat - self.h0(theta)
            g = np.sum(self.z(theta) * diff * self.w, axis=1)
            dg = np.sum(self.z(theta, 1) * diff * self.w, axis=1) - 1.0
            theta = theta - g / dg
        result: FloatArray = np.mod(theta, 2.0 * np.pi).reshape(h.shape[:-1])
        return result


@dataclasses.dataclass(frozen=True)
class PairDrift:
    """Phase-difference drift of a simulated pair against the phase model.

    Attributes
    ----------
    eps
        Coupling strength.
    psi
        ``psi = theta_2 - theta_1`` at the stroboscopic times ``t_k = k T``, shape
        ``(n_psi0, n_periods + 1)`` (unwrapped).
    measured
        ``(psi_{k+1} - psi_k) / T`` from the simulation, for ``k >= skip``.
    predicted
        The same from the phase model ``d psi/dt = eps omega [Gamma(psi) - Gamma(-psi)]``
        integrated over each period from the measured ``psi_k``.
    psi_mid
        Midpoint ``(psi_k + psi_{k+1})/2`` (wrapped to ``(-pi, pi]``) of each measurement.
    """

    eps: float
    psi: FloatArray
    measured: FloatArray
    predicted: FloatArray
    psi_mid: FloatArray

    @property
    def relative_error(self) -> float:
        """``max |measured - predicted| / max |predicted|``."""
        return float(
            np.max(np.abs(self.measured - self.predicted)) / np.max(np.abs(self.predicted))
        )


def predicted_increment(
    reduction: PhaseReduction, eps: float, psi0: FloatArray, t: float
) -> FloatArray:
    """``psi(t) - psi(0)`` of ``d psi/dt = eps omega [Gamma(psi) - Gamma(-psi)]`` (vectorised)."""
    sol = scipy.integrate.solve_ivp(
        lambda _t, y: reduction.pair_rate(y, eps),
        (0.0, t),
        np.asarray(psi0, dtype=float),
        method="DOP853",
        rtol=1e-10,
        atol=1e-12,
    )
    result: FloatArray = sol.y[:, -1] - psi0
    return result


def pair_drift(
    reduction: PhaseReduction,
    eps: float,
    psi0: FloatArray,
    n_periods: int = 3,
    skip: int = 1,
    steps_per_period: int = 2000,
    theta_a: float = 0.0,
) -> PairDrift:
    """Simulate two weakly coupled flagella started on the cycle and measure ``d psi/dt``.

    Parameters
    ----------
    reduction
        The isolated flagellum's phase reduction (its ``length``, ``c``, ``dx`` are used).
    eps
        Coupling strength of Eq. (1) (small: 0.01 .. 0.05).
    psi0
        Initial phase differences ``theta_2 - theta_1``, one simulation each (batched).
    n_periods, skip
        Periods simulated, and the first ``skip`` ones discarded (relaxation onto the
        ``O(eps)``-deformed cycle, which decays with the second Floquet multiplier per period).
    steps_per_period
        ``sbdf2`` steps per period (``dt = T / steps_per_period``).
    theta_a
        Phase of flagellum 1 at ``t = 0``.
    """
    meta = reduction.meta
    params = ModelParams(
        n_flagella=2, bc="open", eps=eps, length=meta["length"], c=meta["c"], dx=meta["dx"]
    )
    model = ArrayModel(params)
    psi0 = np.atleast_1d(np.asarray(psi0, dtype=float))
    h0 = FourierInterpolant(reduction.states)
    start = np.stack([h0(np.full(psi0.shape, theta_a)), h0(theta_a + psi0)], axis=1)
    project = PhaseProjector(reduction, model.grid.quadrature_weights())
    stepper = get_scheme("sbdf2")(model, reduction.period / steps_per_period, start)
    phases = [project(start)]
    for _ in range(n_periods):
        for _ in range(steps_per_period):
            stepper.step()
        phases.append(project(stepper.h))
    theta = np.stack(phases, axis=-1)  # (n_psi0, 2, n_periods + 1)
    psi = psi0[:, None] + np.cumsum(
        np.concatenate(
            [np.zeros((psi0.size, 1)), wrap_phase(np.diff(theta[:, 1] - theta[:, 0], axis=1))],
            axis=1,
        ),
        axis=1,
    )
    psi = psi + (wrap_phase(theta[:, 1, :1] - theta[:, 0, :1]) - psi0[:, None])
    T = reduction.period
    measured = np.diff(psi, axis=1)[:, skip:] / T
    starts = psi[:, skip:-1]
    predicted = predicted_increment(reduction, eps, starts.ravel(), T).reshape(starts.shape) / T
    mid = wrap_phase(0.5 * (psi[:, skip:-1] + psi[:, skip + 1 :]))
    return PairDrift(eps=eps, psi=psi, measured=measured, predicted=predicted, psi_mid=mid)


def default_psi0(n: int = 12) -> FloatArray:
    """``n`` initial phase differences spread over ``(-pi, pi)``, avoiding 0 and pi exactly."""
    result: FloatArray = -math.pi + 2.0 * math.pi * (np.arange(n) + 0.5) / n
    return result
