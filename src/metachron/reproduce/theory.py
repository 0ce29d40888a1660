"""Weak-coupling phase theory (Sec. IV) side by side with the simulations (Sec. III).

Frequencies of twisted (metachronal) states ``h_j(xi, t) = H(xi, t + j tau)`` of a ring,
``psi_0 = Omega tau_s = 2 pi n / N_c`` (Eq. 7):

* weak coupling, Eq. (collective-frequency):
  ``Omega_1(psi_0) = omega + eps omega [Gamma(psi_0) + Gamma(-psi_0)]``; at ``psi_0 = 0``
  it is ``omega (1 + 2 eps)`` because ``Gamma(0) = 1`` (Eq. (normalization));
* the *gain* formula: the coupling ``(I - eps A)`` of Eq. (1) multiplies harmonic ``m`` of the
  beat of a twisted state by ``g_m(psi_0) = 1 - 2 eps cos(m psi_0)``. If the beat were one
  harmonic, ``Omega g_1 dh_0/dtheta = N(h_0)`` would be the isolated cycle, so
  ``Omega = omega / (1 - 2 eps cos psi_0)``; exact at ``psi_0 = 0`` (Eq. 8);
* harmonic-weighted gains ``Omega = omega / sum_m w_m g_m(psi_0)`` with ``sum_m w_m = 1``.
  Projecting the remainder ``Omega (g_1 - G) dh_0/dtheta`` onto the adjoint zero mode
  ``U_0^*`` (first order in the *differences* of the gains) gives ``w_m = a_m``, the cosine
  coefficients of ``Gamma`` (``sum_m a_m = Gamma(0) = 1``), i.e. the resummed
  ``Omega = omega / (1 - eps [Gamma(psi_0) + Gamma(-psi_0)])``, whose first order in ``eps``
  is ``Omega_1``. :func:`beat_harmonic_weights` gives the alternatives ``w_m ~ |c_m|^2``
  (harmonics of ``h_0``) and ``w_m ~ m^2 |c_m|^2`` (of ``U_0 = dh_0/dtheta``).

The selection of twisted states from random initial phases (Fig. 3d) is compared with the
phase model's (:func:`metachron.phase.phase_model.run_ensemble`, same seeds) and with a
phase model started from the phases the *linear growth* stage leaves behind
(:func:`linear_stage_phases`): before the beat saturates, the array mode of wave number
``q`` grows at ``lambda / (1 - 2 eps cos q)`` (``lambda`` the unstable eigenvalue of the
isolated flagellum's linear operator), so the ``A = 1e-8`` start of Eq. (4) filters the
random phases toward ``q = 0``.

:func:`theory_report` writes the tables (markdown and CSV) and the figures.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import xarray as xr
from matplotlib.figure import Figure
from numpy.typing import ArrayLike, NDArray

from metachron.ensemble.statistics import wilson_interval
from metachron.errors import ParameterError
from metachron.io import atomic_path
from metachron.model import ArrayModel
from metachron.observables import analyze
from metachron.operators import FlagellumGrid
from metachron.params import ModelParams
from metachron.phase.continuum import collective_frequency
from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.phase_model import (
    integrate_phase_model,
    psi_from_theta,
    twisted_deviation,
    winding_number,
)
from metachron.phase.reduction import PhaseReduction, isolated_flagellum
from metachron.phase.stability import twisted_state_stability
from metachron.phase.twisted import fit_discrete_gaussian
from metachron.seeding import derive_seed, initial_phases
from metachron.simulate import simulate
from metachron.types import FloatArray

ComplexArray = NDArray[np.complex128]

#: The paper's reported frequencies (Sec. III A): synchronized, and N_c = 50 at tau ~ 0.05.
PAPER_OMEGA_SYNC = 5.4
PAPER_OMEGA_META = 4.8
PAPER_TAU_META = 0.05
#: N_c values of the paper's ensembles.
PAPER_N = (10, 30, 50, 70, 100)
#: Prediction columns of :func:`frequency_predictions` and their labels.
FORMULAS: dict[str, str] = {
    "omega_weak": "weak coupling, Eq. (collective-frequency)",
    "omega_gain": "gain omega/(1 - 2 eps cos psi0)",
    "omega_gain_gamma": "gain, harmonics weighted by Gamma's a_m",
    "omega_gain_h0": "gain, weights |c_m|^2 of h0",
    "omega_gain_u0": "gain, weights m^2 |c_m|^2 (U0)",
}


# --------------------------------------------------------------------------- inputs
@dataclasses.dataclass(frozen=True)
class TheoryInputs:
    """What the comparison needs from the phase reduction of the isolated flagellum.

    Attributes
    ----------
    omega
        Intrinsic angular frequency ``omega`` of the isolated flagellum.
    gamma
        The coupling function ``Gamma`` (Eq. (phase-main-2)).
    eps
        Coupling strength of the simulations (0.4).
    weights_h0, weights_u0
        Normalised harmonic weights ``w_m``, ``m = 1, 2, ...`` of the beat (``|c_m|^2`` of
        ``h_0`` and ``m^2 |c_m|^2`` of ``U_0``), see :func:`beat_harmonic_weights`.
    limit_cycle
        ``h_0(xi, theta_k)`` on ``theta_k = 2 pi k / M``, shape ``(M, n_xi)`` (optional; the
        limit-cycle starts of the targeted runs need it).
    """

    omega: float
    gamma: CouplingFunction
    eps: float = 0.4
    weights_h0: tuple[float, ...] = (1.0,)
    weights_u0: tuple[float, ...] = (1.0,)
    limit_cycle: FloatArray | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.omega) and self.omega > 0):
            raise ParameterError("omega", self.omega, "must be a finite number > 0")
        if not 0 < self.eps < 0.5:
            raise ParameterError("eps", self.eps, "0 < eps < 1/2 (periodic array, Eq. 1)")

    @property
    def gamma_weights(self) -> tuple[float, ...]:
        """``a_m``, ``m >= 1``: the cosine coefficients of ``Gamma`` (they sum to ``Gamma(0)``)."""
        return tuple(self.gamma.cos_coeffs[1:])

    @classmethod
    def from_reduction(cls, red: PhaseReduction, eps: float = 0.4,
                       n_harmonics: int = 8) -> TheoryInputs:
        """Inputs from :func:`metachron.phase.reduction.phase_reduce`'s result."""
        w = FlagellumGrid(float(red.meta.get("length", 12.0)),
                          float(red.meta.get("dx", 0.15))).quadrature_weights()
        return cls(
            omega=float(red.omega), gamma=red.coupling, eps=eps,
            weights_h0=tuple(beat_harmonic_weights(red.states, w, n_harmonics)),
            weights_u0=tuple(beat_harmonic_weights(red.states, w, n_harmonics,
                                                   derivative=True)),
            limit_cycle=np.asarray(red.states, dtype=float),
        )


def beat_harmonic_weights(states: ArrayLike, weights: ArrayLike, n_harmonics: int = 8, *,
                          derivative: bool = False) -> FloatArray:
    """Normalised power ``w_m`` of harmonic ``m = 1 .. n_harmonics`` of a periodic beat.

    ``h_0(xi, theta) = sum_m c_m(xi) e^{i m theta}`` sampled at ``M`` uniform ``theta``
    (``states``, shape ``(M, n_xi)``); ``w_m ~ int |c_m|^2 dxi`` (quadrature ``weights``), or
    ``m^2 int |c_m|^2`` for ``U_0 = dh_0/dtheta`` if ``derivative``; ``sum_m w_m = 1``.
    """
    h = np.asarray(states, dtype=float)
    if h.ndim != 2 or h.shape[0] < 2 * n_harmonics + 1:
        raise ParameterError("states", f"shape {h.shape}",
                             f"(M, n_xi) with M >= {2 * n_harmonics + 1}")
    c = np.fft.rfft(h, axis=0)[1:n_harmonics + 1] / h.shape[0]
    power = np.abs(c) ** 2 @ np.asarray(weights, dtype=float)
    if derivative:
        power = power * np.arange(1, power.size + 1) ** 2
    out: FloatArray = power / np.sum(power)
    return out


# --------------------------------------------------------------------------- frequencies
def gain_frequency(omega: float, psi0: ArrayLike, eps: float) -> FloatArray:
    """``Omega = omega / (1 - 2 eps cos psi_0)``: the first-harmonic gain of ``(I - eps A)``.

    Eq. 8 (``Omega = omega / (1 - 2 eps)``) at ``psi_0 = 0``; module docstring.
    """
    p = np.asarray(psi0, dtype=float)
    return np.asarray(omega / (1.0 - 2.0 * eps * np.cos(p)))


def weighted_gain_frequency(omega: float, psi0: ArrayLike, eps: float,
                            weights: Sequence[float]) -> FloatArray:
    """``Omega = omega / sum_m w_m (1 - 2 eps cos(m psi_0))``, ``w`` normalised to sum 1.

    ``weights[m - 1]`` is ``w_m``. With ``w_m = a_m`` (Gamma's cosine coefficients) this is
    ``omega / (1 - eps [Gamma(psi_0) + Gamma(-psi_0)])`` (module docstring).
    """
    w = np.asarray(weights, dtype=float)
    if w.ndim != 1 or w.size == 0 or not np.all(np.isfinite(w)) or np.sum(w) == 0:
        raise ParameterError("weights", list(w), "a non-empty finite sequence, sum != 0")
    w = w / np.sum(w)
    p = np.asarray(psi0, dtype=float)
    m = np.arange(1, w.size + 1)
    gain = 1.0 - 2.0 * eps * (np.cos(p[..., None] * m) @ w)
    return np.asarray(omega / gain)


def frequency_predictions(theory: TheoryInputs, psi0: ArrayLike) -> pd.DataFrame:
    """All predicted ``Omega(psi_0)`` (columns of :data:`FORMULAS`) and ``tau = psi_0/Omega``."""
    p = np.atleast_1d(np.asarray(psi0, dtype=float))
    w, e = theory.omega, theory.eps
    cols: dict[str, Any] = {
        "psi0": p,
        "omega_weak": collective_frequency(theory.gamma, p, e, w),
        "omega_gain": gain_frequency(w, p, e),
        "omega_gain_gamma": weighted_gain_frequency(w, p, e, theory.gamma_weights),
        "omega_gain_h0": weighted_gain_frequency(w, p, e, theory.weights_h0),
        "omega_gain_u0": weighted_gain_frequency(w, p, e, theory.weights_u0),
    }
    return pd.DataFrame(cols)


def periodic_states(summary: pd.DataFrame | xr.Dataset) -> pd.DataFrame:
    """Converged in-phase and metachronal samples of periodic arrays, with ``n`` and ``psi0``.

    ``n = round(omega tau_s N_c / 2 pi)`` is recomputed from ``tau_s`` and ``omega`` (Eq. 7)
    rather than read from ``winding_number``.
    """
    s = _frame(summary)
    sel = s[(s["bc"] == "periodic") & (s["status"] == "done")
            & s["state"].isin(["in-phase", "metachronal"])].copy()
    n_f = sel["n_flagella"].astype(float)
    sel["n"] = np.rint(sel["omega"].astype(float) * sel["tau_s"].astype(float) * n_f
                       / (2 * math.pi)).astype(int)
    sel.loc[sel["state"] == "in-phase", "n"] = 0
    sel["psi0"] = 2 * math.pi * sel["n"] / n_f
    return sel.reset_index(drop=True)


def _frame(summary: pd.DataFrame | xr.Dataset) -> pd.DataFrame:
    if isinstance(summary, xr.Dataset):
        frame = summary.to_dataframe().reset_index()
        return frame[frame["status"].astype(str) != "nan"]
    return summary


def frequency_table(states: pd.DataFrame, theory: TheoryInputs,
                    source: str = "ensemble") -> pd.DataFrame:
    """Measured ``omega`` per ``(N_c, n)`` against every formula (relative errors).

    Parameters
    ----------
    states
        Rows with ``n_flagella``, ``n``, ``omega``, ``tau_s`` (:func:`periodic_states`, or
        the targeted runs of :func:`twisted_runs`).
    theory
        The reduction's numbers.
    source
        A label for the ``source`` column.
    """
    rows = []
    for (nf, n), grp in states.groupby(["n_flagella", "n"]):
        psi0 = 2 * math.pi * int(n) / int(nf)
        pred = frequency_predictions(theory, psi0).iloc[0]
        om = grp["omega"].astype(float)
        row: dict[str, Any] = {
            "source": source, "n_flagella": int(nf), "n": int(n), "psi0": psi0,
            "count": len(grp), "omega": float(om.mean()),
            "omega_std": float(om.std(ddof=1)) if len(grp) > 1 else math.nan,
            "tau_s": float(grp["tau_s"].astype(float).mean()),
        }
        for col in FORMULAS:
            row[col] = float(pred[col])
            row["err_" + col.removeprefix("omega_")] = float(pred[col]) / row["omega"] - 1.0
        rows.append(row)
    return pd.DataFrame(rows)


def paper_numbers(theory: TheoryInputs, omega_sync_sim: float) -> pd.DataFrame:
    """The paper's 5.4 and 4.8 (N_c = 50, tau ~ 0.05) beside the formulas.

    The twisted state nearest to ``tau = 0.05`` at ``N_c = 50`` under the gain formula is
    ``n = 2``; ``scaled`` rescales the gain formula to the paper's own synchronized 5.4,
    ``5.4 (1 - 2 eps) / (1 - 2 eps cos psi_0)``.
    """
    e = theory.eps
    rows = []
    for n in (0, 1, 2):
        psi0 = 2 * math.pi * n / 50
        pred = frequency_predictions(theory, psi0).iloc[0]
        scaled = PAPER_OMEGA_SYNC * (1 - 2 * e) / (1 - 2 * e * math.cos(psi0))
        rows.append({"n_flagella": 50, "n": n, "psi0": psi0,
                     "omega_weak": float(pred["omega_weak"]),
                     "omega_gain": float(pred["omega_gain"]),
                     "tau_gain": psi0 / float(pred["omega_gain"]),
                     "omega_gain_scaled_to_paper": scaled,
                     "tau_scaled": psi0 / scaled,
                     "ratio_to_sync": (1 - 2 * e) / (1 - 2 * e * math.cos(psi0)),
                     "omega_sync_sim": omega_sync_sim})
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- limit cycle runs
def limit_cycle_state(cycle: ArrayLike, phases: ArrayLike) -> FloatArray:
    """``h_j = h_0(xi, theta_j)`` by trigonometric interpolation of the sampled cycle.

    ``cycle`` holds ``h_0`` at ``theta_k = 2 pi k / M`` (shape ``(M, n_xi)``); returns the
    array state ``(N_c, n_xi)`` on the saturated limit cycle (instead of Eq. 4's tiny start).
    """
    h = np.asarray(cycle, dtype=float)
    m_pts = h.shape[0]
    coef = np.fft.rfft(h, axis=0) / m_pts
    m = np.arange(coef.shape[0])
    mult = np.where((m == 0) | ((m_pts % 2 == 0) & (m == m_pts // 2)), 1.0, 2.0)
    th = np.asarray(phases, dtype=float).ravel()
    out: FloatArray = np.real((np.exp(1j * np.outer(th, m)) * mult) @ coef)
    return out


def _wave_velocity(h_end: FloatArray, times: FloatArray, n: int, t_from: float) -> float:
    """Crest velocity (flagella per unit time) from the phase of array mode ``n`` at ``xi = L``.

    ``X(t) = sum_j h_j(L, t) e^{-i psi_0 j}`` rotates at ``+Omega`` when the crest moves as
    ``j* = (const - Omega t) / psi_0``; the velocity is ``-(d arg X/dt) / psi_0``.
    """
    nf = h_end.shape[1]
    psi0 = 2 * math.pi * n / nf
    x = h_end @ np.exp(-1j * psi0 * np.arange(nf))
    sel = times >= t_from
    rate = float(np.polyfit(times[sel], np.unwrap(np.angle(x[sel])), 1)[0])
    return -rate / psi0


def twisted_runs(theory: TheoryInputs, cases: Sequence[tuple[int, int]], *, t_end: float = 40.0,
                 dt: float = 4e-3, record_every: float = 0.02) -> pd.DataFrame:
    """Simulate twisted states ``theta_j = 2 pi n j / N_c`` started on the limit cycle.

    Each run is Eq. (1) (``sbdf2``) from ``h_j = h_0(2 pi n j / N_c)``, analysed by
    :func:`metachron.observables.analyze`. Columns: ``n_flagella, n, omega, tau_s,
    tau_std, state, converged, winding_number, v_wave`` (crest velocity along ``j``,
    :func:`_wave_velocity`, over the last quarter), ``v_formula = -Omega/psi_0`` with the
    measured ``Omega`` (Eq. (phase-velocity-1), ``d = 1``).
    """
    if theory.limit_cycle is None:
        raise ParameterError("theory.limit_cycle", None, "needs the sampled limit cycle h_0")
    rows = []
    for nf, n in cases:
        params = ModelParams(n_flagella=int(nf), bc="periodic", eps=theory.eps)
        phases = 2 * math.pi * int(n) * np.arange(nf) / nf
        res = simulate(params, t_end, dt=dt, record_every=record_every,
                       initial_state=limit_cycle_state(theory.limit_cycle, phases))
        a = analyze(res.to_dataset())
        times = np.asarray(res.times, dtype=float)
        v = (_wave_velocity(np.asarray(res.h[:, :, -1]), times, int(n), 0.75 * t_end)
             if n else math.nan)
        psi0 = 2 * math.pi * n / nf
        rows.append({"n_flagella": int(nf), "n": int(n), "psi0": psi0, "omega": a.omega,
                     "tau_s": a.tau_s, "tau_std": a.tau_std, "state": a.state,
                     "converged": a.converged, "winding_number": a.winding_number,
                     "v_wave": v, "v_formula": -a.omega / psi0 if n else math.nan,
                     "t_end": t_end})
    return pd.DataFrame(rows)


def limit_cycle_start_runs(theory: TheoryInputs, n_flagella: int, samples: Sequence[int], *,
                           seed: int = 0, t_end: float = 40.0, dt: float = 4e-3
                           ) -> pd.DataFrame:
    """Ensemble samples started from their own random phases *on* the limit cycle.

    Sample ``k`` uses ``initial_phases(derive_seed(seed, N_c, "periodic", k), N_c)``, the
    phases of the ensemble's sample ``k`` (which starts from Eq. 4 with ``A = 1e-8``).
    """
    if theory.limit_cycle is None:
        raise ParameterError("theory.limit_cycle", None, "needs the sampled limit cycle h_0")
    rows = []
    for k in samples:
        s = derive_seed(seed, n_flagella, "periodic", int(k))
        params = ModelParams(n_flagella=n_flagella, bc="periodic", eps=theory.eps, seed=s)
        start = limit_cycle_state(theory.limit_cycle, initial_phases(s, n_flagella))
        res = simulate(params, t_end, dt=dt, record_every=0.02, initial_state=start)
        a = analyze(res.to_dataset())
        rows.append({"n_flagella": n_flagella, "sample": int(k), "state": a.state,
                     "winding_number": a.winding_number, "omega": a.omega, "tau_s": a.tau_s,
                     "tau_std": a.tau_std, "converged": a.converged, "t_end": t_end})
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- linear stage
@dataclasses.dataclass(frozen=True)
class LinearStage:
    """The linear growth of Eq. (1) from Eq. (4)'s tiny amplitude, per array mode.

    Attributes
    ----------
    lam
        Unstable eigenvalue ``lambda`` of the isolated flagellum's linear operator.
    c_plus, c_minus
        Amplitudes of the unstable eigenvector in Eq. (4)'s profile:
        ``a_j(0) = c_+ e^{i theta_j} + c_- e^{-i theta_j}``.
    saturation
        Mean ``|a|`` of the limit cycle ``h_0`` projected on the same eigenvector.
    eps
        Coupling strength.
    """

    lam: complex
    c_plus: complex
    c_minus: complex
    saturation: float
    eps: float

    @property
    def growth_factor(self) -> float:
        """``G = saturation / sqrt(|c_+|^2 + |c_-|^2)``."""
        return self.saturation / math.hypot(abs(self.c_plus), abs(self.c_minus))

    @property
    def t_saturation(self) -> float:
        """``t_s = ln G / Re(lambda / (1 - 2 eps))``: the in-phase mode reaches the cycle."""
        return math.log(self.growth_factor) * (1 - 2 * self.eps) / self.lam.real

    def suppression(self, q: ArrayLike) -> FloatArray:
        """Amplitude of array mode ``q`` relative to ``q = 0`` at ``t_s``."""
        qq = np.asarray(q, dtype=float)
        rate = self.lam.real * (1 / (1 - 2 * self.eps * np.cos(qq)) - 1 / (1 - 2 * self.eps))
        return np.asarray(np.exp(rate * self.t_saturation))


def linear_stage(cycle: ArrayLike, eps: float = 0.4, params: ModelParams | None = None
                 ) -> LinearStage:
    """:class:`LinearStage` of the isolated flagellum (``params``: length, c, dx, amplitude)."""
    p = isolated_flagellum() if params is None else params
    model = ArrayModel(isolated_flagellum(p.length, p.c, p.dx))
    lin = model.linear
    w, vecs = np.linalg.eig(lin)
    i = int(np.argmax(w.real))
    lam, v = complex(w[i]), vecs[:, i]
    wl, left = np.linalg.eig(lin.T)
    u = left[:, int(np.argmin(np.abs(wl - lam)))]
    norm = complex(u @ v)
    xi = model.grid.xi
    profile = p.amplitude * xi**3 * (xi - p.length) ** 4 * np.exp(4j * math.pi * xi / p.length)
    c_plus = complex(u @ profile) / (2j * norm)
    c_minus = -complex(u @ np.conj(profile)) / (2j * norm)
    sat = float(np.mean(np.abs(np.asarray(cycle, dtype=float) @ u / norm)))
    return LinearStage(lam, c_plus, c_minus, sat, eps)


def linear_stage_phases(stage: LinearStage, theta0: ArrayLike) -> FloatArray:
    """Phases ``arg a_j(t_s)`` after the linear stage, from Eq. (4)'s ``theta_j^0``.

    ``a_j(0) = c_+ e^{i theta_j} + c_- e^{-i theta_j}``; array mode ``q`` of a ring evolves as
    ``exp(lambda t / (1 - 2 eps cos q))`` (the coupling solve of Eq. 1 on the linear part).
    Shape ``(..., N_c)``.
    """
    th = np.asarray(theta0, dtype=float)
    nf = th.shape[-1]
    a0 = stage.c_plus * np.exp(1j * th) + stage.c_minus * np.exp(-1j * th)
    q = 2 * math.pi * np.fft.fftfreq(nf)
    factor = np.exp(stage.lam * stage.t_saturation / (1 - 2 * stage.eps * np.cos(q)))
    a = np.fft.ifft(np.fft.fft(a0, axis=-1) * factor, axis=-1)
    out: FloatArray = np.angle(a)
    return out


# --------------------------------------------------------------------------- phase model
def phase_model_windings(theory: TheoryInputs, n_flagella: int, samples: int, *, seed: int = 0,
                         start: str = "uniform", stage: LinearStage | None = None,
                         t_max: float = 20000.0, uniform_tol: float = 1e-3) -> pd.DataFrame:
    """Final winding numbers of the ring phase model (Eq. (phase-main-2)), one row per sample.

    Sample ``k`` starts from ``initial_phases(derive_seed(seed, N_c, "periodic", k), N_c)``
    (the simulation's Eq.-4 phases) if ``start == "uniform"``, or from
    :func:`linear_stage_phases` of them if ``start == "linear"``.
    """
    if start not in ("uniform", "linear"):
        raise ParameterError("start", start, "'uniform' or 'linear'")
    if start == "linear" and stage is None:
        raise ParameterError("stage", None, "a LinearStage is needed for start = 'linear'")
    seeds = [derive_seed(seed, n_flagella, "periodic", k) for k in range(samples)]
    theta0 = np.stack([initial_phases(s, n_flagella) for s in seeds])
    if start == "linear" and stage is not None:
        theta0 = linear_stage_phases(stage, theta0)
    run = integrate_phase_model(theta0, theory.gamma, eps=theory.eps, omega=theory.omega,
                                bc="periodic", t_max=t_max)
    psi = psi_from_theta(run.phi, "periodic")
    q = winding_number(psi)
    dev = twisted_deviation(psi, q)
    state = np.where(~run.converged, "not-converged",
                     np.where(dev < uniform_tol, "twisted", "nonuniform"))
    return pd.DataFrame({"n_flagella": n_flagella, "sample": np.arange(samples), "seed": seeds,
                         "start": start, "winding": q, "state": state, "t_final": run.t})


def _share(q: NDArray[np.int64]) -> tuple[int, int, float, float, float]:
    k, n = int(np.count_nonzero(q)), int(q.size)
    if n == 0:
        return 0, 0, math.nan, math.nan, math.nan
    lo, hi = wilson_interval(k, n)
    return k, n, k / n, lo, hi


def selection_table(states: pd.DataFrame, summary: pd.DataFrame | xr.Dataset,
                    phase_models: dict[str, pd.DataFrame], theory: TheoryInputs
                    ) -> pd.DataFrame:
    """Share of metachronal (``n != 0``) states, ``max |n|``, the Gaussian ``k`` per ``N_c``.

    Parameters
    ----------
    states
        :func:`periodic_states` of the simulation summary.
    summary
        The full summary (for the sample counts and unconverged samples).
    phase_models
        ``{label: frame}`` from :func:`phase_model_windings` (all ``N_c`` concatenated); only
        ``"twisted"`` samples count.
    theory
        For the stable winding numbers of the linear analysis (Eq. (metachronal-stability-b)).
    """
    s = _frame(summary)
    s = s[(s["bc"] == "periodic")]
    ns = sorted({int(n) for n in s["n_flagella"]} | {int(n) for f in phase_models.values()
                                                       for n in f["n_flagella"]})
    rows = []
    for nf in ns:
        stab = twisted_state_stability(theory.gamma, nf, theory.eps, theory.omega)
        stable = [n for n in stab.stable if n != 0]
        row: dict[str, Any] = {"n_flagella": nf, "stable_nonzero": len(stable),
                               "max_stable_n": max((abs(n) for n in stable), default=0)}
        sel = states[states["n_flagella"] == nf]
        all_n = s[s["n_flagella"] == nf]
        row["sim_total"] = len(all_n)
        row["sim_unsync"] = int((all_n["state"] == "unsynchronized").sum())
        q = sel["n"].to_numpy(dtype=np.int64)
        _fill(row, "sim", q)
        for label, frame in phase_models.items():
            f = frame[(frame["n_flagella"] == nf) & (frame["state"] == "twisted")]
            _fill(row, label, f["winding"].to_numpy(dtype=np.int64))
        rows.append(row)
    return pd.DataFrame(rows)


def _fill(row: dict[str, Any], label: str, q: NDArray[np.int64]) -> None:
    k, n, p, lo, hi = _share(q)
    row.update({f"{label}_n": n, f"{label}_meta": k, f"{label}_share": p,
                f"{label}_low": lo, f"{label}_high": hi,
                f"{label}_max_n": int(np.max(np.abs(q))) if n else 0})
    if n:
        fit = fit_discrete_gaussian(q)
        row[f"{label}_k"], row[f"{label}_k_err"] = fit.k, fit.k_stderr
    else:
        row[f"{label}_k"], row[f"{label}_k_err"] = math.nan, math.nan


def sample_agreement(states: pd.DataFrame, phase_model: pd.DataFrame) -> pd.DataFrame:
    """Per ``N_c``: how often the phase model (same seeds) ends at the simulation's ``n``.

    ``same`` counts ``n_pm == n_sim``, ``mirror`` counts ``n_pm == -n_sim != 0``.
    """
    m = states.merge(phase_model, on=["n_flagella", "sample"], how="inner")
    m = m[m["state_y"] == "twisted"]
    rows = []
    for nf, g in m.groupby("n_flagella"):
        same = int((g["n"] == g["winding"]).sum())
        mirror = int(((g["n"] == -g["winding"]) & (g["n"] != 0)).sum())
        rows.append({"n_flagella": int(nf), "pairs": len(g), "same": same, "mirror": mirror})
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- figures
_COLORS = {10: "tab:blue", 20: "tab:olive", 30: "tab:orange", 50: "tab:green",
           70: "tab:red", 100: "tab:purple"}


def _color(n: int) -> str:
    return _COLORS.get(n, "tab:gray")


def frequency_figure(theory: TheoryInputs, states: pd.DataFrame,
                     twisted: pd.DataFrame | None = None) -> Figure:
    """``omega`` against ``tau_s``: simulation points and the formulas as curves.

    Every formula depends on ``psi_0`` only, so the curve ``(psi_0 / Omega(psi_0),
    Omega(psi_0))`` is common to all ``N_c``; the allowed states of each ``N_c``
    (``psi_0 = 2 pi n / N_c``) sit on it (small ticks on the gain curve). Left: the full
    stable band ``|psi_0| < pi/2``; right: the ensemble's range.
    """
    psi = np.linspace(-0.5 * math.pi, 0.5 * math.pi, 721)
    pred = frequency_predictions(theory, psi)
    fig = Figure(figsize=(10.0, 4.2), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, reach in zip(axes, (None, 0.075), strict=True):
        for col, style in (("omega_weak", "k:"), ("omega_gain", "C0-"),
                           ("omega_gain_gamma", "C3--")):
            ax.plot(psi / pred[col], pred[col], style, lw=1.2, label=FORMULAS[col])
        e = theory.eps
        scaled = PAPER_OMEGA_SYNC * (1 - 2 * e) / (1 - 2 * e * np.cos(psi))
        ax.plot(psi / scaled, scaled, color="0.6", lw=0.8, label="gain scaled to 5.4 (paper)")
        ax.plot([0.0, PAPER_TAU_META], [PAPER_OMEGA_SYNC, PAPER_OMEGA_META], "k*", ms=9,
                label="paper: 5.4, 4.8 (N_c = 50)")
        for nf in sorted(states["n_flagella"].unique()):
            g = states[states["n_flagella"] == nf]
            ax.plot(g["tau_s"], g["omega"], "o", ms=4, color=_color(int(nf)), alpha=0.6,
                    label=f"ensemble N_c = {nf} ({len(g)})")
        if twisted is not None and len(twisted):
            ax.plot(twisted["tau_s"], twisted["omega"], "D", mfc="none", mec="k", ms=7,
                    label="twisted starts (limit cycle)")
        if reach is not None:
            ax.set_xlim(-reach, reach)
            ax.set_ylim(4.5, 5.8)
        ax.set_xlabel(r"steady delay $\tau_s$")
        ax.set_ylabel(r"beat frequency $\omega$")
    axes[0].set_title(r"all $|\psi_0| < \pi/2$")
    axes[1].set_title("ensemble range")
    axes[1].legend(fontsize=6.5, loc="lower center")
    return fig


def frequency_error_figure(theory: TheoryInputs, table: pd.DataFrame) -> Figure:
    """Relative error ``Omega_formula / omega_sim - 1`` of each formula against ``psi_0``."""
    fig = Figure(figsize=(6.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    t = table[table["n"] != 0]
    markers = {"gain": "o", "gain_gamma": "s", "gain_h0": "^", "gain_u0": "v"}
    for key, mk in markers.items():
        ax.plot(np.abs(t["psi0"]), 100 * t["err_" + key], mk, mfc="none",
                label=FORMULAS["omega_" + key])
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel(r"$|\psi_0|$ (rad)")
    ax.set_ylabel(r"$\Omega_{\rm formula}/\omega_{\rm sim} - 1$ (%)")
    ax.set_title("gain formulas against the simulations (weak coupling: -60 % ... -10 %)")
    ax.legend(fontsize=7)
    return fig


def selection_figure(table: pd.DataFrame, labels: dict[str, str]) -> Figure:
    """Share of metachronal samples (left) and the Gaussian ``k`` (right) against ``N_c``."""
    fig = Figure(figsize=(10.0, 4.0), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    n = table["n_flagella"].to_numpy(dtype=float)
    for i, (label, text) in enumerate(labels.items()):
        if f"{label}_share" not in table:
            continue
        x = n * (1 + 0.02 * (i - 1))
        p = table[f"{label}_share"].to_numpy(dtype=float)
        lo, hi = table[f"{label}_low"].to_numpy(float), table[f"{label}_high"].to_numpy(float)
        has = np.isfinite(p)
        bars = np.clip(np.vstack([p - lo, hi - p]), 0.0, None)
        ax1.errorbar(x[has], 100 * p[has], yerr=100 * bars[:, has], fmt="o-", capsize=3,
                     label=text)
        k = table[f"{label}_k"].to_numpy(dtype=float)
        err = table[f"{label}_k_err"].to_numpy(dtype=float)
        ok = np.isfinite(k)
        ax2.errorbar(x[ok], k[ok], yerr=err[ok], fmt="o-", capsize=3, label=text)
    ax1.set_xlabel(r"$N_c$")
    ax1.set_ylabel("metachronal samples (%)")
    ax1.legend(fontsize=7)
    ax2.set_xscale("log")
    ax2.set_yscale("log")
    ref = np.array([10.0, 100.0])
    ax2.plot(ref, 10.0 / ref, "k:", lw=0.8, label=r"$\propto 1/N_c$")
    ax2.set_xlabel(r"$N_c$")
    ax2.set_ylabel(r"$k$ in $P(n) \propto e^{-k n^2}$")
    ax2.legend(fontsize=7)
    return fig


# --------------------------------------------------------------------------- report
def _md_table(frame: pd.DataFrame, floatfmt: str = ".4g") -> str:
    cols = list(frame.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + " --- |" * len(cols)]
    for _, r in frame.iterrows():
        cells = []
        for c in cols:
            v = r[c]
            if isinstance(v, float | np.floating):
                cells.append("-" if not math.isfinite(float(v)) else format(float(v), floatfmt))
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


PHASE_MODEL_LABELS = {"sim": "simulation (Eq. 4 start)",
                      "pm": "phase model, uniform phases",
                      "pm_linear": "phase model after the linear stage"}


def theory_report(summary: pd.DataFrame | xr.Dataset, reduction: PhaseReduction | TheoryInputs,
                  out_dir: str | Path, *, phase_model_samples: int = 100, seed: int = 0,
                  phase_models: dict[str, pd.DataFrame] | None = None,
                  twisted: pd.DataFrame | None = None,
                  limit_cycle: pd.DataFrame | None = None,
                  n_values: Sequence[int] = PAPER_N) -> Path:
    """Write ``out_dir/theory_report.md``, ``out_dir/theory_data/*.csv`` and
    ``out_dir/figures/theory_*.png``.

    Parameters
    ----------
    summary
        The simulation ensemble's summary (DataFrame or Dataset).
    reduction
        The phase reduction (or ready :class:`TheoryInputs`).
    out_dir
        Output folder (created).
    phase_model_samples, seed
        Phase-model ensembles per ``N_c`` (same master seed as the simulations), computed
        unless ``phase_models`` is given.
    phase_models
        Precomputed ``{"pm": ..., "pm_linear": ...}`` from :func:`phase_model_windings`.
    twisted, limit_cycle
        Optional results of :func:`twisted_runs` and :func:`limit_cycle_start_runs`.
    n_values
        ``N_c`` of the phase-model ensembles.

    Returns
    -------
    Path
        The markdown file.
    """
    theory = (reduction if isinstance(reduction, TheoryInputs)
              else TheoryInputs.from_reduction(reduction))
    out = Path(out_dir)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    (out / "theory_data").mkdir(parents=True, exist_ok=True)
    states = periodic_states(summary)
    if phase_models is None:
        if theory.limit_cycle is None:
            raise ParameterError("reduction", "no limit cycle", "needed for the linear stage")
        stage = linear_stage(theory.limit_cycle, theory.eps)
        phase_models = {
            "pm": pd.concat([phase_model_windings(theory, n, phase_model_samples, seed=seed)
                             for n in n_values], ignore_index=True),
            "pm_linear": pd.concat([phase_model_windings(theory, n, phase_model_samples,
                                                         seed=seed, start="linear",
                                                         stage=stage)
                                    for n in n_values], ignore_index=True),
        }
    freq = frequency_table(states, theory)
    tables = [freq]
    if twisted is not None and len(twisted):
        tables.append(frequency_table(twisted, theory, source="twisted start"))
    freq_all = pd.concat(tables, ignore_index=True)
    sel = selection_table(states, summary, phase_models, theory)
    agree = sample_agreement(states, phase_models["pm"]) if "pm" in phase_models else None
    sync = states[states["n"] == 0]["omega"]
    paper = paper_numbers(theory, float(sync.mean()) if len(sync) else math.nan)
    for name, frame in (("frequencies", freq_all), ("selection", sel), ("paper", paper)):
        with atomic_path(out / "theory_data" / f"{name}.csv") as tmp:
            frame.to_csv(tmp, index=False, float_format="%.10g")
    figs = {"theory_frequency": frequency_figure(theory, states, twisted),
            "theory_frequency_error": frequency_error_figure(theory, freq_all),
            "theory_selection": selection_figure(sel, PHASE_MODEL_LABELS)}
    for name, fig in figs.items():
        with atomic_path(out / "figures" / f"{name}.png") as tmp:
            fig.savefig(tmp, format="png", dpi=90)
    s = _frame(summary)
    lines = [
        "# Weak-coupling theory against the simulations (generated)", "",
        f"- omega (isolated) = {theory.omega:.6f}, eps = {theory.eps:g}, "
        f"A = {theory.gamma.first_harmonic()[0]:.4f}, "
        f"alpha/pi = {theory.gamma.first_harmonic()[1] / math.pi:.4f}",
        f"- Gamma a_m (m = 1..): {', '.join(f'{a:.3g}' for a in theory.gamma_weights[:5])}",
        f"- |c_m|^2 weights of h0: {', '.join(f'{a:.3g}' for a in theory.weights_h0[:5])}",
        f"- m^2|c_m|^2 weights of U0: {', '.join(f'{a:.3g}' for a in theory.weights_u0[:5])}",
        f"- simulation samples in the summary: {len(s)} "
        f"({', '.join(f'N_c={n}: {c}' for n, c in s.groupby('n_flagella').size().items())})",
        "", "## Frequencies per (N_c, n)", "", _md_table(freq_all), "",
        "## The paper's numbers (N_c = 50)", "", _md_table(paper), "",
        "## Selection statistics", "", _md_table(sel), "",
    ]
    if agree is not None and len(agree):
        lines += ["## Same seeds: phase model vs simulation", "", _md_table(agree), ""]
    if twisted is not None and len(twisted):
        lines += ["## Twisted starts (wave velocity in flagella per unit time)", "",
                  _md_table(twisted), ""]
    if limit_cycle is not None and len(limit_cycle):
        lines += ["## Random phases on the limit cycle", "", _md_table(limit_cycle), ""]
    path = out / "theory_report.md"
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return path
