"""Time for a phase-model array to synchronize from random phases, and its scaling with N_c.

Hickey, Golestanian & Vilfan (PNAS 2023) found that non-reciprocal (asymmetric) coupling makes
a chain synchronize in a time growing about linearly with its length, against about
quadratically (diffusively) for reciprocal coupling. The synchronization time here is the
first time, checked every ``check_every`` RK4 steps, at which the Kuramoto order parameter
``|(1/N_c) sum_j exp(i theta_j)|`` reaches ``level``; the runs are those of
:func:`metachron.phase.phase_model.integrate_phase_model` from the ensembles' initial phases.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from metachron.errors import ParameterError
from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.phase_model import (
    check_model,
    default_time_step,
    integrate_phase_model,
    sample_seeds,
)
from metachron.seeding import initial_phases
from metachron.types import FloatArray


def synchronization_times(
    n_flagella: int,
    n_samples: int,
    gamma: CouplingFunction,
    *,
    bc: str = "open",
    eps: float = 0.4,
    omega: float = 1.1,
    seed: int = 0,
    samples: ArrayLike | None = None,
    asymmetry: float = 0.0,
    level: float = 0.9,
    t_max: float = 1e5,
    check_every: int = 10,
) -> tuple[NDArray[np.int64], FloatArray]:
    """Sample indices and their synchronization times (NaN if ``level`` is not reached).

    Parameters
    ----------
    n_flagella, n_samples, samples, bc, eps, omega, seed, asymmetry
        As in :func:`metachron.phase.phase_model.run_phase_model_ensemble`.
    level
        Order-parameter threshold, ``0 < level < 1``.
    t_max
        Largest time tried.
    check_every
        RK4 steps (of :func:`metachron.phase.phase_model.default_time_step`) between checks:
        the times are multiples of ``check_every * dt``.
    """
    check_model(n_flagella, bc, eps, omega)
    if not 0.0 < level < 1.0:
        raise ParameterError("level", level, "must satisfy 0 < level < 1")
    if not (math.isfinite(t_max) and t_max > 0):
        raise ParameterError("t_max", t_max, "must be a finite number > 0")
    ks, seeds = sample_seeds(seed, n_flagella, bc, n_samples, samples)
    phi = np.stack([initial_phases(int(s), n_flagella) for s in seeds])
    dt = default_time_step(gamma, eps, omega)
    chunk = check_every * dt
    times = np.full(ks.size, math.nan)
    active = np.arange(ks.size)
    t = 0.0
    while active.size and t < t_max:
        run = integrate_phase_model(phi[active], gamma, eps=eps, omega=omega, bc=bc,
                                    asymmetry=asymmetry, t_max=chunk, tol=0.0, dt=dt)
        phi[active] = run.phi
        t += chunk
        reached = np.abs(np.mean(np.exp(1j * run.phi), axis=-1)) >= level
        times[active[reached]] = t
        active = active[~reached]
    return ks, times


def scaling_exponent(sizes: ArrayLike, times: ArrayLike) -> float:
    """Least-squares slope of ``log(time)`` against ``log(N_c)``."""
    x, y = np.log(np.asarray(sizes, dtype=float)), np.log(np.asarray(times, dtype=float))
    return float(np.polyfit(x, y, 1)[0])
