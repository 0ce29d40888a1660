"""Weak-coupling phase theory (Sec. IV) side by side with the simulations (Sec. III): the runs,
tables and report of docs/theory.md.

The theory lives in :mod:`metachron.phase` (the frequency formulas in
:mod:`metachron.phase.frequency`, the linear growth stage in
:mod:`metachron.phase.linear_stage`), the figures in :mod:`metachron.plotting.theory`; this
module drives the simulations and phase-model ensembles the comparison needs
(:func:`twisted_runs`, :func:`limit_cycle_start_runs`, :func:`phase_model_windings`), builds
the tables (:func:`frequency_table`, :func:`paper_numbers`, :func:`selection_table`,
:func:`sample_agreement`) and writes them with the figures (:func:`theory_report`).

The selection of twisted states from random initial phases (Fig. 3d) is compared with the
phase model's (same seeds) and with a phase model started from the phases the *linear
growth* stage leaves behind (:func:`metachron.phase.linear_stage.linear_stage_phases`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import xarray as xr
from numpy.typing import ArrayLike, NDArray

from metachron.errors import ParameterError
from metachron.io import atomic_path
from metachron.observables import analyze
from metachron.params import ModelParams
from metachron.phase.frequency import (
    FORMULAS,
    PAPER_OMEGA_SYNC,
    TheoryInputs,
    frequency_predictions,
    gain_frequency,
)
from metachron.phase.limit_cycle import FourierInterpolant
from metachron.phase.linear_stage import LinearStage, linear_stage, linear_stage_phases
from metachron.phase.phase_model import (
    integrate_phase_model,
    psi_from_theta,
    twisted_deviation,
    winding_number,
)
from metachron.phase.reduction import PhaseReduction
from metachron.phase.stability import twisted_state_stability
from metachron.phase.twisted import fit_discrete_gaussian
from metachron.plotting.theory import (
    plot_frequency_comparison,
    plot_frequency_errors,
    plot_selection,
)
from metachron.seeding import derive_seed, initial_phases
from metachron.simulate import simulate
from metachron.statistics import wilson_interval
from metachron.types import FloatArray

#: N_c values of the paper's ensembles.
PAPER_N = (10, 30, 50, 70, 100)


# --------------------------------------------------------------------------- tables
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
        scaled = float(gain_frequency(PAPER_OMEGA_SYNC * (1 - 2 * e), psi0, e))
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
    array state ``(N_c, n_xi)`` on the saturated limit cycle (instead of Eq. 4's tiny start),
    by :class:`metachron.phase.limit_cycle.FourierInterpolant`.
    """
    interp = FourierInterpolant(np.asarray(cycle, dtype=float))
    return interp(np.asarray(phases, dtype=float).ravel())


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

    Each run is Eq. 1 (``sbdf2``) from ``h_j = h_0(2 pi n j / N_c)``, analysed by
    :func:`metachron.observables.analyze`. Columns: ``n_flagella, n, omega, tau_s,
    tau_std, state, converged, winding_number, v_wave`` (crest velocity along ``j``,
    :func:`_wave_velocity`, over the last quarter), ``v_formula = -Omega/psi_0`` with the
    measured ``Omega`` (Eq. 50, ``d = 1``).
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


# --------------------------------------------------------------------------- phase model
def phase_model_windings(theory: TheoryInputs, n_flagella: int, samples: int, *, seed: int = 0,
                         start: str = "uniform", stage: LinearStage | None = None,
                         t_max: float = 20000.0, uniform_tol: float = 1e-3) -> pd.DataFrame:
    """Final winding numbers of the ring phase model (Eq. 24), one row per sample.

    Sample ``k`` starts from ``initial_phases(derive_seed(seed, N_c, "periodic", k), N_c)``
    (the simulation's Eq. 4 phases) if ``start == "uniform"``, or from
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
        For the stable winding numbers of the linear analysis (Eq. 35, ``|n| < N_c / 4``).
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
    figs = {"theory_frequency": plot_frequency_comparison(theory, states, twisted),
            "theory_frequency_error": plot_frequency_errors(freq_all),
            "theory_selection": plot_selection(sel, PHASE_MODEL_LABELS)}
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
