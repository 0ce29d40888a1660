"""Checks of a twisted state's stability in the simulator itself (no Floquet theory).

:func:`perturbed_growth` starts the ring on the exact state plus a small random kick, steps it
with a scheme of :mod:`metachron.schemes`, and measures how the distance from the twisted orbit
(after removing the neutral global time shift) grows or decays; for an unstable state its
log-slope approaches the largest Bloch growth rate (:mod:`metachron.finite.bloch`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from metachron.errors import ParameterError
from metachron.finite.twisted import TwistedState
from metachron.types import FloatArray


@dataclasses.dataclass(frozen=True)
class PerturbedRun:
    """Distance of a kicked run from the twisted orbit, and its fitted growth rate.

    Attributes
    ----------
    times, distance
        Sample times and ``min_s max |h(t) - h_twisted(t + s)| / max |h|``.
    growth_rate
        Least-squares slope of ``log distance`` over ``t >= t_fit`` with distance below
        ``saturation`` (NaN if fewer than 5 such samples).
    """

    times: FloatArray
    distance: FloatArray
    growth_rate: float


def perturbed_growth(
    state: TwistedState,
    kick: float = 1e-4,
    steps_per_period: int = 2000,
    t_end: float = 50.0,
    t_fit: float = 10.0,
    saturation: float = 3e-2,
    seed: int = 2026,
    scheme: str = "sbdf2",
) -> PerturbedRun:
    """Kick the ring off ``state`` (relative size ``kick``, normal draws from ``seed``) and
    follow its distance from the orbit over ``t_end`` (samples every about 0.5).

    The global time shift ``s`` (the neutral mode) is removed by Gauss-Newton at every sample.
    For a stable state the distance decays to the scheme's own offset from the exact orbit
    (``O(dt^2)`` for sbdf2), so only an unstable state's fitted rate measures an exponent.
    """
    from metachron.model import ArrayModel
    from metachron.schemes import get_scheme

    if not (0 < kick < 1 and 16 <= steps_per_period <= 10**6 and 0 <= t_fit < t_end <= 1e4):
        raise ParameterError("kick/steps_per_period/t_end", (kick, steps_per_period, t_end),
                             "need 0 < kick < 1, 16 <= steps_per_period <= 1e6, "
                             "0 <= t_fit < t_end <= 1e4")
    model = ArrayModel(state.params)
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    h0 = state.array_state(0.0)
    scale = float(np.max(np.abs(h0)))
    dt = state.period / steps_per_period
    stepper = get_scheme(scheme)(model, dt, h0 + kick * scale * rng.standard_normal(h0.shape))
    per = max(1, round(0.5 / dt))
    times, dist = [], []
    shift = 0.0
    for i in range(int(t_end / (per * dt))):
        stepper.advance(per)
        t = (i + 1) * per * dt
        h = model.basis.from_modes(stepper.u)
        for _ in range(4):  # Gauss-Newton for the global time shift
            a = state.array_state(t + shift)
            da = (state.array_state(t + shift + 1e-6) - state.array_state(t + shift - 1e-6)) / 2e-6
            shift += float(np.sum((h - a) * da) / np.sum(da * da))
        times.append(t)
        dist.append(float(np.max(np.abs(h - state.array_state(t + shift)))) / scale)
    tt, dd = np.asarray(times), np.asarray(dist)
    sel = (tt >= t_fit) & (dd < saturation)
    slope = float(np.polyfit(tt[sel], np.log(dd[sel]), 1)[0]) if sel.sum() >= 5 else math.nan
    return PerturbedRun(tt, dd, slope)
