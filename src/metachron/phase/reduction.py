"""Numerical phase reduction of one beating flagellum (Sec. IV A, Appendix A).

Pipeline (:func:`phase_reduce`):

1. integrate the isolated flagellum ``dh/dt = N(h)`` (Eq. 9) from the
   Eq.-4 initial condition with the simulation's ``sbdf2`` scheme until the beat has saturated,
   and read a first period estimate off the free end's zero crossings;
2. refine by Newton shooting on the semi-discrete system ``h' = L h + (D_2 h)^3`` (the same
   finite-difference operators as the simulation; Radau IIA in time,
   :mod:`metachron.phase.shooting`): ``h_0(xi, theta)`` of Eq. 13,
   ``omega = 2 pi / T`` and the Floquet multipliers;
3. ``U_0 = dh_0/dtheta`` and the adjoint zero mode ``U_0^*`` normalised by Eq. 17
   (:mod:`metachron.phase.adjoint`);
4. the coupling function ``Gamma(psi) = <H(lambda + psi, lambda)>_lambda`` with
   ``H(theta_j, theta_k) = int U_0^*(xi, theta_j) U_0(xi, theta_k) dxi`` (Eq. 22),
   a circular cross-correlation in ``theta``, computed from the cross-spectrum
   ``G_m = <hat U_0^*_m, conj(hat U_0_m)>`` by FFT, and its sinusoidal part
   ``-A sin(psi + alpha)`` (Eq. 26).

Steps 2-4 are generic (:func:`reduce_system`) over an
:class:`~metachron.phase.system.OscillatorSystem`; the flagellum is one instance
(:func:`flagellum_system`), the Stuart-Landau oscillator another (tests).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np
import scipy.integrate
import xarray as xr
from numpy.typing import NDArray

from metachron import __version__
from metachron.errors import NotConvergedError, ParameterError
from metachron.model import ArrayModel
from metachron.observers import Observer, RunContext
from metachron.params import ModelParams
from metachron.phase.adjoint import AdjointZeroMode, adjoint_zero_mode
from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.fourier import spectral_derivative
from metachron.phase.shooting import LimitCycle, crossing_times, find_limit_cycle
from metachron.phase.system import OscillatorSystem
from metachron.schemes import get_scheme
from metachron.simulate import run_loop
from metachron.types import FloatArray

ComplexArray = NDArray[np.complex128]

#: Fewest Radau IIA steps per period used for the flagellum's cycle (period converged to ~1e-11).
MIN_STEPS = 256


class NoLimitCycleError(NotConvergedError):
    """The parameters give no beating flagellum (no stable limit cycle to reduce)."""


# --------------------------------------------------------------------------- Gamma by FFT
def coupling_spectrum(u0_star: FloatArray, u0: FloatArray, weights: FloatArray) -> ComplexArray:
    """Cross-spectrum ``G_m`` with ``Gamma(psi) = sum_m G_m exp(i m psi)``, ``m = 0..M/2``.

    ``Gamma(psi) = (1/2pi) int H(lambda + psi, lambda) dlambda`` is the circular
    cross-correlation of ``U_0^*`` and ``U_0`` in ``theta``; with Fourier coefficients
    ``hat Z_m`` and ``hat U_m`` (``(1/M) sum_k . exp(-i m theta_k)``) it is
    ``G_m = sum_i w_i hat Z_m,i conj(hat U_m,i)``.

    Parameters
    ----------
    u0_star, u0
        Samples on a uniform ``theta`` grid of ``M`` points, shape ``(M, dim)``.
    weights
        Inner-product weights ``w`` (trapezoid weights in ``xi``).
    """
    m = u0.shape[0]
    zh = np.fft.rfft(u0_star, axis=0) / m
    uh = np.fft.rfft(u0, axis=0) / m
    result: ComplexArray = np.sum(zh * np.conj(uh) * weights[None, :], axis=1)
    return result


def real_coefficients(spectrum: ComplexArray, n_samples: int) -> tuple[FloatArray, FloatArray]:
    """``(a_m, b_m)`` of ``Gamma = sum a_m cos(m psi) + b_m sin(m psi)`` from ``G_m``.

    ``a_0 = G_0``; ``a_m = 2 Re G_m``, ``b_m = -2 Im G_m`` for ``0 < m < M/2``; the Nyquist
    term (even ``M``) counts once.
    """
    a = 2.0 * spectrum.real
    b = -2.0 * spectrum.imag
    a[0], b[0] = spectrum[0].real, 0.0
    if n_samples % 2 == 0:
        a[-1], b[-1] = spectrum[-1].real, 0.0
    return a, b


def evaluate_series(a: FloatArray, b: FloatArray, psi: FloatArray) -> FloatArray:
    """``sum_m a_m cos(m psi) + b_m sin(m psi)`` at ``psi`` (any shape)."""
    m = np.arange(a.size)
    x = np.asarray(psi, dtype=float)[..., None] * m
    result: FloatArray = np.cos(x) @ a + np.sin(x) @ b
    return result


def interaction_matrix(u0_star: FloatArray, u0: FloatArray, weights: FloatArray) -> FloatArray:
    """``H(theta_j, theta_k) = <U_0^*(theta_j), U_0(theta_k)>``, shape ``(M, M)``.

    The interaction function of Eq. 22; its diagonal is 1 (Eq. 17).
    """
    result: FloatArray = (u0_star * weights[None, :]) @ u0.T
    return result


# --------------------------------------------------------------------------- result
@dataclasses.dataclass(frozen=True)
class PhaseReduction:
    """Result of a phase reduction (limit cycle, adjoint, coupling function, diagnostics).

    Attributes
    ----------
    theta
        Phases of the samples, ``2 pi k / n_theta``.
    states, u0, u0_star
        ``h_0``, ``U_0 = dh_0/dtheta`` and ``U_0^*`` at ``theta``, shape ``(n_theta, dim)``.
    omega, period
        Intrinsic angular frequency and period of the cycle.
    coefficients_cos, coefficients_sin
        All Fourier coefficients ``a_m, b_m`` of ``Gamma``, ``m = 0..M/2`` (``M`` = steps).
    coupling
        ``Gamma`` truncated at ``order`` harmonics.
    floquet_multipliers
        Leading multipliers (decreasing modulus; the first is the phase mode, 1).
    closure_error
        ``|h(T) - h(0)| / |h(0)|`` of an independent ``solve_ivp`` (Radau, rtol 1e-11)
        integration from ``h_0(0)`` over the computed period (NaN if not checked).
    shooting_residual
        The same closure for the discrete Radau map that was solved.
    steady_state_residual
        ``max |omega dh_0/dtheta - f(h_0)|_W / max |f(h_0)|_W`` (Eq. 13,
        spectral derivative).
    adjoint
        The :class:`~metachron.phase.adjoint.AdjointZeroMode` diagnostics.
    timings
        Wall seconds per stage.
    meta
        Parameters and provenance (written as netCDF attributes).
    """

    theta: FloatArray
    xi: FloatArray
    states: FloatArray
    u0: FloatArray
    u0_star: FloatArray
    omega: float
    period: float
    coefficients_cos: FloatArray
    coefficients_sin: FloatArray
    coupling: CouplingFunction
    floquet_multipliers: ComplexArray
    closure_error: float
    shooting_residual: float
    steady_state_residual: float
    normalization_deviation: float
    adjoint_residual: float
    timings: dict[str, float]
    meta: dict[str, Any]

    # ------------------------------------------------------------------ derived numbers
    @property
    def A(self) -> float:
        """Amplitude of the first harmonic, ``Gamma_1 = -A sin(psi + alpha)``."""
        return self.coupling.first_harmonic()[0]

    @property
    def alpha(self) -> float:
        """Phase shift ``alpha`` (rad, ``(-pi, pi]``) of the first harmonic, Eq. 26."""
        return self.coupling.first_harmonic()[1]

    @property
    def first_harmonic_share(self) -> float:
        """Share of ``Gamma``'s non-constant variance in the first harmonic (all harmonics)."""
        power = self.coefficients_cos[1:] ** 2 + self.coefficients_sin[1:] ** 2
        return float(power[0] / np.sum(power))

    def gamma(self, psi: FloatArray) -> FloatArray:
        """``Gamma(psi)`` from the full Fourier series (every resolved harmonic)."""
        return evaluate_series(self.coefficients_cos, self.coefficients_sin, psi)

    @property
    def gamma0(self) -> float:
        """``Gamma(0)``; equals 1 by Eq. 17 (the exact invariant)."""
        return float(np.sum(self.coefficients_cos))

    def pair_rate(self, psi: FloatArray, eps: float) -> FloatArray:
        """``d psi/dt = eps omega [Gamma(psi) - Gamma(-psi)]``: Eq. 24 for an open pair,
        ``psi = theta_2 - theta_1``."""
        psi = np.asarray(psi, dtype=float)
        result: FloatArray = eps * self.omega * (self.gamma(psi) - self.gamma(-psi))
        return result

    # ------------------------------------------------------------------ output
    def to_dict(self, n_multipliers: int = 6) -> dict[str, Any]:
        """The scalar results as JSON-ready Python types."""
        order = self.coupling.order
        return {
            "omega": self.omega,
            "period": self.period,
            "A": self.A,
            "alpha": self.alpha,
            "alpha_over_pi": self.alpha / math.pi,
            "gamma_mean": float(self.coefficients_cos[0]),
            "gamma0": self.gamma0,
            "gamma0_truncated": float(self.coupling(0.0)),
            "gamma_fourier": {
                "cos": [float(v) for v in self.coupling.cos_coeffs],
                "sin": [float(v) for v in self.coupling.sin_coeffs],
                "order": order,
            },
            "first_harmonic_share": self.first_harmonic_share,
            "closure_error": self.closure_error,
            "shooting_residual": self.shooting_residual,
            "steady_state_residual": self.steady_state_residual,
            "adjoint_residual": self.adjoint_residual,
            "normalization_deviation": self.normalization_deviation,
            "floquet_multipliers": [
                float(abs(m)) for m in self.floquet_multipliers[:n_multipliers]
            ],
            "n_theta": int(self.theta.size),
            "n_steps": int(self.meta.get("n_steps", self.theta.size)),
            "timings": dict(self.timings),
            "wall_seconds": float(sum(self.timings.values())),
            "parameters": {k: v for k, v in self.meta.items() if k in ("length", "c", "dx")},
        }

    def to_dataset(self, n_psi: int | None = None) -> xr.Dataset:
        """netCDF layout: ``h0``, ``U0``, ``U0_star`` on ``(theta, xi)``, ``Gamma`` on ``psi``,
        and ``gamma_cos``/``gamma_sin`` on ``harmonic`` (readable by ``metachron stability
        --gamma``, :meth:`CouplingFunction.from_dataset`)."""
        n_psi = self.theta.size if n_psi is None else n_psi
        psi = 2.0 * np.pi * np.arange(n_psi) / n_psi - np.pi
        fit = CouplingFunction.sinusoidal(self.A, self.alpha) if self.A > 0 else None
        ds = self.coupling.to_dataset()
        ds = ds.assign_coords(theta=self.theta, xi=self.xi, psi=psi)
        ds["h0"] = (("theta", "xi"), self.states, {"long_name": "limit cycle h0(xi, theta)"})
        ds["U0"] = (("theta", "xi"), self.u0, {"long_name": "Floquet zero mode dh0/dtheta"})
        ds["U0_star"] = (("theta", "xi"), self.u0_star, {"long_name": "adjoint zero mode"})
        ds["Gamma"] = (
            ("psi",),
            self.gamma(psi),
            {"long_name": "coupling function (all harmonics)"},
        )
        if fit is not None:
            ds["Gamma_sin_fit"] = (("psi",), fit(psi), {"long_name": "-A sin(psi + alpha)"})
        mult = self.floquet_multipliers
        ds = ds.assign_coords(floquet=np.arange(mult.size))
        ds["floquet_multiplier_abs"] = (("floquet",), np.abs(mult))
        scalars = self.to_dict()
        attrs: dict[str, Any] = {
            k: v for k, v in self.meta.items() if isinstance(v, int | float | str)
        }
        for key in (
            "omega",
            "period",
            "A",
            "alpha",
            "alpha_over_pi",
            "gamma0",
            "first_harmonic_share",
            "closure_error",
            "shooting_residual",
            "steady_state_residual",
            "adjoint_residual",
            "normalization_deviation",
        ):
            attrs[key] = float(scalars[key])
        attrs["metachron_version"] = __version__
        attrs["name"] = "Gamma (numerical phase reduction)"
        attrs["reference"] = "Wakahara & Uchida, Sec. IV A, Appendix A; Eq. 24"
        ds.attrs.update(attrs)
        return ds


# --------------------------------------------------------------------------- generic reduction
def closure_check(system: OscillatorSystem, x0: FloatArray, period: float) -> float:
    """``|x(T) - x0| / |x0|`` by ``scipy.integrate.solve_ivp`` (Radau, analytic Jacobian)."""
    sol = scipy.integrate.solve_ivp(
        lambda _t, y: system.rhs(y),
        (0.0, period),
        x0,
        method="Radau",
        rtol=1e-11,
        atol=1e-12 * max(1.0, float(np.max(np.abs(x0)))),
        jac=lambda _t, y: system.jacobian(y),
    )
    if not sol.success:
        return math.nan
    return float(np.linalg.norm(sol.y[:, -1] - x0) / np.linalg.norm(x0))


def _steady_state_residual(system: OscillatorSystem, cycle: LimitCycle, u0: FloatArray) -> float:
    dh = spectral_derivative(cycle.states)
    res = cycle.omega * dh - cycle.omega * u0
    ref = np.max(np.sqrt(system.inner(cycle.omega * u0, cycle.omega * u0)))
    return float(np.max(np.sqrt(system.inner(res, res))) / ref)


def reduce_system(
    system: OscillatorSystem,
    x_guess: FloatArray,
    period_guess: float,
    n_theta: int = 256,
    order: int = 8,
    n_steps: int | None = None,
    check_closure: bool = True,
    n_multipliers: int = 8,
    coordinates: FloatArray | None = None,
    meta: dict[str, Any] | None = None,
) -> PhaseReduction:
    """Phase-reduce any oscillator: limit cycle, ``U_0``, ``U_0^*``, ``Gamma`` (steps 2-4).

    Parameters
    ----------
    system
        The ODE with its inner-product weights.
    x_guess, period_guess
        A state near the cycle and its approximate period.
    n_theta
        Samples per cycle in the output (uniform in ``theta``).
    order
        Harmonics kept in :attr:`PhaseReduction.coupling`.
    n_steps
        Radau steps per period, a multiple of ``n_theta``; by default the smallest multiple
        ``>= MIN_STEPS``.
    check_closure
        Run the independent ``solve_ivp`` closure check.
    coordinates
        Coordinates of the state components (``xi`` for the flagellum).
    """
    if n_theta < 2 * order + 2:
        raise ParameterError("n_theta", n_theta, f"must be >= 2 order + 2 = {2 * order + 2}")
    if n_steps is None:
        n_steps = n_theta * max(1, math.ceil(MIN_STEPS / n_theta))
    if n_steps % n_theta:
        raise ParameterError("n_steps", n_steps, f"must be a multiple of n_theta = {n_theta}")
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    cycle = find_limit_cycle(system, x_guess, period_guess, n_steps=n_steps)
    timings["shooting"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    closure = closure_check(system, cycle.states[0], cycle.period) if check_closure else math.nan
    timings["closure_check"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    adj: AdjointZeroMode = adjoint_zero_mode(system, cycle)
    multipliers = cycle.floquet_multipliers()[:n_multipliers]
    timings["adjoint"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    spectrum = coupling_spectrum(adj.u0_star, adj.u0, system.weights)
    a, b = real_coefficients(spectrum, n_steps)
    coupling = CouplingFunction(tuple(a[: order + 1]), tuple(b[: order + 1]), name="Gamma")
    timings["gamma"] = time.perf_counter() - t0
    stride = n_steps // n_theta
    info = dict(meta or {})
    info.update({"n_steps": n_steps, "n_theta": n_theta, "order": order, "system": system.name})
    return PhaseReduction(
        theta=cycle.theta[::stride],
        xi=np.arange(system.dim, dtype=float) if coordinates is None else coordinates,
        states=cycle.states[::stride],
        u0=adj.u0[::stride],
        u0_star=adj.u0_star[::stride],
        omega=cycle.omega,
        period=cycle.period,
        coefficients_cos=a,
        coefficients_sin=b,
        coupling=coupling,
        floquet_multipliers=multipliers,
        closure_error=closure,
        shooting_residual=cycle.shooting_residual,
        steady_state_residual=_steady_state_residual(system, cycle, adj.u0),
        normalization_deviation=adj.normalization_deviation,
        adjoint_residual=adj.residual,
        timings=timings,
        meta=info,
    )


# --------------------------------------------------------------------------- the flagellum
def flagellum_system(model: ArrayModel) -> OscillatorSystem:
    """One flagellum's ``N(h) = L h + (h_xixi)^3`` and its Jacobian, the model's own
    (:meth:`~metachron.model.ArrayModel.single_rhs`, :meth:`~metachron.model.ArrayModel.jacobian`;
    Eq. 9, Appendix A), with the trapezoid weights in ``xi`` of Eq. 17."""
    lin = model.linear
    d2 = model.grid.d2
    rows, cols = np.nonzero((lin != 0.0) | (d2 != 0.0))
    return OscillatorSystem(
        rhs=model.single_rhs,
        jacobian=model.jacobian,
        weights=model.grid.quadrature_weights(),
        name="flagellum",
        bandwidth=int(np.max(np.abs(rows - cols))),
    )


def isolated_flagellum(length: float = 12.0, c: float = 1.5, dx: float = 0.15) -> ModelParams:
    """:class:`ModelParams` of one uncoupled flagellum (``N_c = 1``, open array)."""
    return ModelParams(n_flagella=1, bc="open", c=c, length=length, dx=dx)


def linear_growth_rate(model: ArrayModel) -> complex:
    """Eigenvalue of ``L`` with the largest real part (growth of small beats about ``h = 0``)."""
    ev = np.linalg.eigvals(model.linear)
    return complex(ev[int(np.argmax(ev.real))])


def _no_beating(params: ModelParams, why: str) -> NoLimitCycleError:
    return NoLimitCycleError(
        f"no limit cycle (the flagellum does not beat) for length = {params.length:g}, "
        f"c = {params.c:g}, dx = {params.dx:g}: {why}"
    )


def approach_cycle(
    model: ArrayModel,
    dt: float = 4e-3,
    chunk: float = 10.0,
    t_min: float = 30.0,
    t_max: float = 600.0,
    rtol: float = 1e-3,
) -> tuple[FloatArray, float, float]:
    """Integrate the isolated flagellum from Eq. (4) with ``sbdf2`` until the beat saturates.

    The run proceeds in chunks of ``chunk`` time units; it stops (after ``t_min``) when the
    amplitude ``max |h|`` and the period from the free end's upward zero crossings agree with
    the previous chunk's to ``rtol``.

    Returns
    -------
    (h, period, t)
        The state at the last upward crossing, the period estimate and the time reached.

    Raises
    ------
    NoLimitCycleError
        If ``h = 0`` is linearly stable, the amplitude decays, or no periodic beat appears.
    """
    p = model.params
    sigma = linear_growth_rate(model)
    if sigma.real <= 0.0:
        raise _no_beating(
            p, f"the trivial state h = 0 is linearly stable (largest growth rate {sigma.real:.4g})"
        )
    h0 = model.initial_condition(np.zeros(1))
    stepper = get_scheme("sbdf2")(model, dt, h0)
    monitor = _SaturationMonitor(dt, max(1, round(chunk / dt)), t_min, rtol)
    run = RunContext(stepper=stepper, dt=dt, total_steps=math.ceil(t_max / dt - 1e-9))
    run_loop(run, [monitor])
    if monitor.result is None:
        raise _no_beating(p, monitor.failure or f"no saturated periodic beat by t = {t_max:g}")
    return monitor.result


class _SaturationMonitor(Observer):
    """Observer of :func:`approach_cycle`: keeps each chunk of the free end's history and stops
    the run once amplitude and period agree with the previous chunk's."""

    def __init__(self, dt: float, steps: int, t_min: float, rtol: float) -> None:
        self.interval = dt
        self.steps, self.t_min, self.rtol = steps, t_min, rtol
        self.times: list[float] = []
        self.frames: list[FloatArray] = []
        self.previous: tuple[float, float] | None = None
        self.result: tuple[FloatArray, float, float] | None = None
        self.failure: str | None = None

    def observe(self, run: RunContext) -> None:
        if run.step == 0:
            return
        self.times.append(run.t)
        self.frames.append(run.stepper.h[0].copy())
        if len(self.frames) == self.steps:
            self._check(run)
            self.times, self.frames = [], []

    def _check(self, run: RunContext) -> None:
        times, hist = np.asarray(self.times), np.stack(self.frames)
        t = float(times[-1])
        if not np.all(np.isfinite(hist)):
            self.failure = f"the solution became non-finite by t = {t:g}"
        amplitude = float(np.max(np.abs(hist)))
        if self.failure is None and amplitude < 1e-12:
            self.failure = f"the amplitude decayed to {amplitude:.3g} by t = {t:g}"
        if self.failure is not None:
            run.request_stop(self.failure)
            return
        crossings = crossing_times(times, hist[:, -1])
        if crossings.size < 2:
            self.previous = None
            return
        period = float(np.mean(np.diff(crossings)))
        previous, self.previous = self.previous, (amplitude, period)
        if previous is None or t < self.t_min:
            return
        if (abs(amplitude - previous[0]) <= self.rtol * amplitude
                and abs(period - previous[1]) <= self.rtol * period):
            i = int(np.searchsorted(times, crossings[-1]))
            self.result = (hist[min(i, self.steps - 1)].copy(), period, t)
            run.request_stop("saturated")


def phase_reduce(
    params: ModelParams | tuple[float, float, float] | None = None,
    n_theta: int = 256,
    order: int = 8,
    n_steps: int | None = None,
    check_closure: bool = True,
) -> PhaseReduction:
    """Phase reduction of the isolated flagellum on the simulation's discretisation.

    Parameters
    ----------
    params
        :class:`ModelParams` (only ``length``, ``c``, ``dx`` matter; the coupling is not used)
        or a tuple ``(length, c, dx)``; default ``(12, 1.5, 0.15)``.
    n_theta, order, n_steps, check_closure
        See :func:`reduce_system`.

    Returns
    -------
    PhaseReduction

    Raises
    ------
    NoLimitCycleError
        If the flagellum does not beat for these parameters (e.g. ``length = 6``).
    ParameterError
        For invalid parameters.
    """
    if params is None:
        params = isolated_flagellum()
    elif isinstance(params, tuple):
        params = isolated_flagellum(*params)
    else:
        params = isolated_flagellum(params.length, params.c, params.dx)
    model = ArrayModel(params)
    t0 = time.perf_counter()
    x_guess, period_guess, t_reached = approach_cycle(model)
    t_transient = time.perf_counter() - t0
    meta = {"length": params.length, "c": params.c, "dx": params.dx, "t_transient": t_reached}
    try:
        red = reduce_system(
            flagellum_system(model),
            x_guess,
            period_guess,
            n_theta=n_theta,
            order=order,
            n_steps=n_steps,
            check_closure=check_closure,
            coordinates=model.grid.xi,
            meta=meta,
        )
    except NotConvergedError as exc:
        raise NotConvergedError(
            f"phase reduction failed for length = {params.length:g}, c = {params.c:g}, "
            f"dx = {params.dx:g}: {exc}"
        ) from exc
    red.timings["transient"] = t_transient
    return red
