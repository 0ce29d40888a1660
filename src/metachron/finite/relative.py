"""Relative periodic orbits of a ring: periodic up to a rotation of the ring.

A ring of ``N_c`` flagella (Eq. 1, periodic boundary) is equivariant under the rotation
``(R h)_j = h_{j+1}``. A *relative periodic orbit* (RPO) with shift ``s`` and period ``T``
returns to itself rotated by ``s`` flagella,

    h_j(t + T) = h_{j+s}(t)    for every j,

so it is a fixed point of the map ``G(h) = R^{-s} Phi(h, T)``, with ``Phi`` the flow map of
:class:`metachron.finite.chevron.FlowMap` (``M`` steps of a scheme; the orbit is that of the
discrete map, within ``O(dt^p)`` of the exact one). A twisted state of winding ``n``,
``h_j(t) = H(t + j tau)``, is an RPO with ``s = 1`` and ``T = tau = psi_0 / omega``; after
``N_c / gcd(s, N_c)`` returns an RPO is an ordinary periodic orbit.

:class:`ShiftedFlowMap` is the map ``G``; Newton-Krylov shooting on it and its Floquet
multipliers are those of :mod:`metachron.finite.chevron` (:func:`shoot_relative`,
:func:`relative_multipliers`). The multipliers of ``G`` are those of the RPO in the frame that
rotates with it; for a twisted state, block ``k`` of the Bloch spectrum
(:mod:`metachron.finite.bloch`) gives ``mu = exp(lambda tau - i q)``, ``q = 2 pi k / N_c``, so
``|mu| = exp(Re lambda tau)``. :func:`near_returns` scans a simulated trajectory for the
shifts and times at which it comes back close to a rotated copy of itself (the starting
guesses of the shooting).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from metachron.errors import ParameterError
from metachron.finite.chevron import ChevronOrbit, FlowMap, floquet_multipliers, shoot
from metachron.params import ModelParams
from metachron.types import FloatArray


class ShiftedFlowMap(FlowMap):
    """``G(h, T) = R^{-s} Phi(h, T)``: the flow map followed by a rotation of the ring so that
    a fixed point satisfies ``h_j(T) = h_{j+s}(0)`` (module docstring).

    Parameters
    ----------
    params
        Model parameters of a ring (``bc = "periodic"``).
    shift
        The shift ``s`` (any integer; taken modulo ``N_c``).
    steps, scheme
        As for :class:`~metachron.finite.chevron.FlowMap`.
    """

    def __init__(self, params: ModelParams, shift: int, steps: int = 400,
                 scheme: str = "sbdf2") -> None:
        if params.bc != "periodic":
            raise ParameterError("bc", params.bc, "a ring (periodic) for a rotation shift")
        if isinstance(shift, bool) or not isinstance(shift, int | np.integer):
            raise ParameterError("shift", shift, "an integer")
        super().__init__(params, steps, scheme)
        self.shift = int(shift) % params.n_flagella

    def __call__(self, h: FloatArray, period: float, record: bool = False) -> FloatArray:
        """``G(h, period)``; with ``record`` the unrotated states ``h(t_m)`` of the flow."""
        out = super().__call__(h, period, record)
        if record:
            return out
        result: FloatArray = np.roll(out, self.shift, axis=0)
        return result


@dataclasses.dataclass(frozen=True)
class RelativeOrbit:
    """A relative periodic orbit found by :func:`shoot_relative`.

    Attributes
    ----------
    shift, period
        ``s`` and ``T`` of ``h_j(t + T) = h_{j+s}(t)``.
    h0
        State ``(N_c, n)`` on the orbit.
    residuals
        Relative closure ``max |G(h) - h| / max |h|`` before each Newton step and after the
        last one.
    n_flagella
        Ring size ``N_c``.
    """

    shift: int
    period: float
    h0: FloatArray
    residuals: tuple[float, ...]
    n_flagella: int

    @property
    def residual(self) -> float:
        """Final relative closure."""
        return self.residuals[-1]

    @property
    def full_period(self) -> float:
        """Period of the orbit in the fixed frame, ``N_c / gcd(s, N_c) * T``."""
        return self.n_flagella // math.gcd(self.shift, self.n_flagella) * self.period


def shoot_relative(flow: ShiftedFlowMap, h0: FloatArray, period0: float, *,
                   tol: float = 1e-9, max_newton: int = 12, gmres_restart: int = 60,
                   gmres_maxiter: int = 6) -> tuple[RelativeOrbit, ChevronOrbit]:
    """Newton-Krylov shooting for a fixed point of ``G`` near ``(h0, period0)``
    (:func:`metachron.finite.chevron.shoot` on the rotated map).

    Returns the orbit and the shooting's own record (its ``residuals`` and GMRES counts; its
    delays and class are those of the flow over one ``T``, not of a periodic orbit). A run
    that did not reach ``tol`` is returned as it stands (check ``residual``).
    """
    found = shoot(flow, h0, period0, tol=tol, max_newton=max_newton,
                  gmres_restart=gmres_restart, gmres_maxiter=gmres_maxiter)
    orbit = RelativeOrbit(flow.shift, found.period, found.h0, found.residuals,
                          flow.params.n_flagella)
    return orbit, found


def relative_multipliers(flow: ShiftedFlowMap, found: ChevronOrbit, count: int = 8,
                         ) -> np.ndarray:
    """The ``count`` Floquet multipliers of ``G`` of largest modulus (Arnoldi,
    :func:`metachron.finite.chevron.floquet_multipliers`); one of them is the trivial ``1``."""
    return floquet_multipliers(flow, found, count)


@dataclasses.dataclass(frozen=True)
class NearReturn:
    """The best return of a trajectory to a rotated copy of itself for one shift.

    Attributes
    ----------
    shift
        ``s``.
    lag
        The return time ``T`` (a multiple of the sampling step).
    distance
        ``max_j |h_j(t0 + T) - h_{j+s}(t0)| / max |h|`` at the best ``(t0, T)``.
    start
        Index of ``t0`` in the samples.
    """

    shift: int
    lag: float
    distance: float
    start: int


def near_returns(frames: FloatArray, dt: float, min_lag: float, max_lag: float,
                 ) -> list[NearReturn]:
    """For every shift ``s = 0..N_c - 1``, the lag ``T`` in ``[min_lag, max_lag]`` and the start
    at which the sampled trajectory ``frames`` (shape ``(n_times, N_c, n)``, spacing ``dt``)
    comes closest to ``h_j(t0 + T) = h_{j+s}(t0)``. A small distance marks a candidate RPO."""
    x = np.asarray(frames, dtype=float)
    if x.ndim != 3:
        raise ParameterError("frames", x.shape, "shape (n_times, N_c, n)")
    lo, hi = max(1, math.ceil(min_lag / dt)), math.floor(max_lag / dt)
    if not (dt > 0 and lo <= hi < x.shape[0]):
        raise ParameterError("max_lag", max_lag,
                             f"min_lag <= max_lag < the record's length {x.shape[0] * dt:g}")
    scale = float(np.max(np.abs(x)))
    out = []
    for s in range(x.shape[1]):
        rolled = np.roll(x, -s, axis=1)  # rolled[:, j] = h_{j+s}
        best = (math.inf, 0, 0)
        for lag in range(lo, hi + 1):
            d = np.max(np.abs(x[lag:] - rolled[:-lag]), axis=(1, 2))
            i = int(np.argmin(d))
            if d[i] < best[0]:
                best = (float(d[i]), lag, i)
        out.append(NearReturn(s, best[1] * dt, best[0] / scale, best[2]))
    return out
