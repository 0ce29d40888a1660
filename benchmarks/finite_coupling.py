"""Generate docs/finite-coupling.md: exact twisted states and their stability at finite eps.

Usage: ``python benchmarks/finite_coupling.py docs/ [--reuse]`` (about 25 min on 2 cores for
Secs. 1-3, a few more for the drifting state and the fold; ``--reuse`` (or
``--render-only``) keeps every result already in ``docs/finite_data/`` — the tables of
Secs. 1-3 in its CSV files and ``meta.json``, the later sections in their ``drifting_*`` and
``fold_*`` files — computes only what is missing, and rewrites the page and figures; delete
a file to recompute it).
Writes ``docs/finite-coupling.md``, ``docs/figures/finite_*.png`` and
``docs/finite_data/*.csv``. Every number in the page comes from this script.

States with the same ``psi_0 = 2 pi n / N_c`` are the same orbit, and Bloch blocks with the
same ``(psi_0, q = 2 pi k / N_c)`` the same eigenproblem, so both are cached by the reduced
fractions ``n / N_c`` and ``k / N_c`` (N_c = 50 is then free given N_c = 100).
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import math
import sys
import time
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from metachron.errors import ParameterError
from metachron.finite import validation
from metachron.finite.bloch import leading_exponents
from metachron.finite.twisted import TwistedState, closure_error, twisted_state
from metachron.phase.reduction import phase_reduce
from metachron.phase.stability import twisted_state_stability

EPS = 0.4
RINGS = (10, 30, 50, 70, 100)
#: Largest |n| each ring reached in the simulations (docs/theory.md, Sec. 4).
SIM_MAX_N = {10: 0, 30: 1, 50: 2, 70: 2, 100: 2}
BAND_RINGS = (10, 30)
BAND_EPS = (0.05, 0.1, 0.2, 0.3, 0.4, 0.45)
TOL = 1e-8  # stable: every growth rate < TOL * omega

_states: dict[tuple[Fraction, float], TwistedState] = {}
_blocks: dict[tuple[Fraction, Fraction, float], np.ndarray] = {}


def state(n_c: int, n: int, eps: float) -> TwistedState:
    key = (Fraction(n, n_c), eps)
    if key not in _states:
        f = key[0]
        _states[key] = twisted_state(f.denominator, f.numerator, eps=eps)
    base = _states[key]
    return dataclasses.replace(base, params=dataclasses.replace(base.params, n_flagella=n_c),
                               winding=n)


def block(st: TwistedState, k: int) -> np.ndarray:
    n_c = st.params.n_flagella
    key = (Fraction(st.winding, n_c), Fraction(k, n_c), st.params.eps)
    if key not in _blocks:
        _blocks[key] = leading_exponents(st, k)
    return _blocks[key]


@dataclasses.dataclass
class Row:
    n_c: int
    n: int
    eps: float
    psi0: float
    omega: float
    max_growth: float
    critical_k: int
    critical_freq: float
    stable: bool


def analyse(n_c: int, n: int, eps: float) -> Row:
    st = state(n_c, n, eps)
    best, best_k, best_f = -math.inf, -1, math.nan
    for k in range(n_c // 2 + 1):
        vals = block(st, k)
        if k == 0:  # leave out the neutral phase mode
            vals = vals[np.abs(vals) > 1e-7 * st.omega]
        if vals.size and vals[0].real > best:
            best, best_k, best_f = float(vals[0].real), k, float(abs(vals[0].imag))
    return Row(n_c, n, eps, st.psi0, st.omega, best, best_k, best_f, best < TOL * st.omega)


def kind(row: Row) -> str:
    if row.stable:
        return ""
    ratio = row.critical_freq / row.omega
    if ratio < 1e-6:
        return "real exponent (steady bifurcation)"
    if abs(ratio - 0.5) < 1e-6:
        return "exponent at omega/2 (period doubling)"
    return f"complex pair, Im = {ratio:.3f} omega (torus / Neimark-Sacker)"


def perturbed_growth(n_c: int, n: int) -> tuple[float, float]:
    """Fitted growth rate of a kicked run and its final distance
    (:func:`metachron.finite.validation.perturbed_growth`, kick 1e-4, sbdf2 at T/2000)."""
    run = validation.perturbed_growth(state(n_c, n, EPS))
    return run.growth_rate, float(run.distance[-1])


#: The drifting state of N_c = 10: kicked n = 1 state, transient, record, Lyapunov run.
DRIFT = {"dt": 2e-3, "transient": 400.0, "record": 1600.0, "every": 5, "lyap_t": 600.0,
         "lyap_discard": 100.0, "window": 40.0, "max_lag": 25.0, "rpo_dt": 4e-3,
         "rpo_newton": 3, "rpo_candidates": 2}


def _cached(path: Path, make: Any) -> Any:
    """``make()`` written to ``path`` as JSON, or read from it if it is there (a rerun
    resumes)."""
    if path.exists():
        return json.loads(path.read_text())
    value = make()
    path.write_text(json.dumps(value, indent=1) + "\n")
    return value


def drifting(data: Path) -> dict[str, Any]:
    """Classify the state that the unstable N_c = 10, n = 1 twisted state leaves for
    (kick 1e-4, sbdf2, dt = 2e-3): spectral lines of a free end and of a neighbour phase
    difference against two frequencies, Poincare section, near returns to a rotated copy and
    Newton-Krylov shooting from the best of them (metachron.finite.relative), and the three
    leading Lyapunov exponents (metachron.finite.drifting). Each part is cached in
    finite_data/drifting_*.json."""
    from metachron.finite import drifting as dr
    from metachron.finite.relative import ShiftedFlowMap, near_returns, shoot_relative
    from metachron.model import ArrayModel
    from metachron.schemes import get_scheme

    st = state(10, 1, EPS)
    p = st.params
    rng = np.random.default_rng(np.random.SeedSequence(2026))
    h0 = st.array_state(0.0)
    h0 = h0 + 1e-4 * np.max(np.abs(h0)) * rng.standard_normal(h0.shape)
    dt, every = DRIFT["dt"], int(DRIFT["every"])
    t_total = DRIFT["transient"] + DRIFT["record"]
    hpath = data / "drifting_state.npy"

    def record() -> dict[str, Any]:
        t0 = time.perf_counter()
        times, ends, h_end = dr.record_ring(p, h0, dt, t_total, every)
        np.save(hpath, h_end)
        late = times >= DRIFT["transient"]
        t, x = times[late], ends[late]
        step = every * dt
        phases = dr.hilbert_phases(x)
        dphi = phases[:, 1] - phases[:, 0]
        lines_end = dr.spectral_lines(x[:, 0], step, 40, 1e-5)
        lines_dphi = dr.spectral_lines(dphi, step, 40, 1e-5)
        f1, f2 = lines_end[0].omega, lines_dphi[0].omega
        tc, pts = dr.section(t, x)
        windows = [dr.mean_frequencies(t[(t >= a) & (t < a + 400.0)],
                                       x[(t >= a) & (t < a + 400.0)]).tolist()
                   for a in np.arange(DRIFT["transient"], t_total, 400.0)]
        wrapped = np.angle(np.exp(1j * (np.roll(phases[-1], -1) - phases[-1])))
        return {
            "omega_twisted": st.omega, "f1": f1, "f2": f2,
            "resolution": 2 * math.pi / (t[-1] - t[0]),
            "lines_end": [[ln.omega, ln.power, *dr.combination(ln.omega, f1, f2)]
                          for ln in lines_end],
            "lines_dphi": [[ln.omega, ln.power, *dr.combination(ln.omega, f1, f2)]
                           for ln in lines_dphi],
            "dphi_mean": float(dphi.mean()), "dphi_min": float(dphi.min()),
            "dphi_max": float(dphi.max()),
            "winding": float(np.sum(wrapped) / (2 * math.pi)),
            "window_freqs": windows, "section": pts[:, 1:3].tolist(),
            "n_section": int(tc.size), "seconds": time.perf_counter() - t0,
        }

    rec = _cached(data / "drifting_record.json", record)
    h_end = np.load(hpath)

    def lyap() -> dict[str, Any]:
        t0 = time.perf_counter()
        est = dr.lyapunov(p, h_end, dt, DRIFT["lyap_t"], count=3,
                          discard=DRIFT["lyap_discard"])
        return {"exponents": est.exponents.tolist(), "errors": est.errors.tolist(),
                "seconds": time.perf_counter() - t0}

    lya = _cached(data / "drifting_lyapunov.json", lyap)

    def rpo() -> dict[str, Any]:
        t0 = time.perf_counter()
        model = ArrayModel(p)
        stepper = get_scheme("sbdf2")(model, dt, h_end)
        frames = []
        for _ in range(int(DRIFT["window"] / (10 * dt))):
            stepper.advance(10)
            frames.append(stepper.h.copy())
        near = near_returns(np.asarray(frames), 10 * dt, 0.1, DRIFT["max_lag"])
        best = sorted(near, key=lambda r: r.distance)[: int(DRIFT["rpo_candidates"])]
        shots = []
        for r in best:
            # one Newton step per call, so that the record survives a diverging step
            flow = ShiftedFlowMap(p, r.shift, steps=max(16, round(r.lag / DRIFT["rpo_dt"])))
            h, period, residuals, note = frames[r.start], r.lag, [], "not converged"
            for _ in range(int(DRIFT["rpo_newton"])):
                try:
                    orbit, rec = shoot_relative(flow, h, period, tol=1e-9, max_newton=1)
                except (ParameterError, FloatingPointError) as exc:
                    note = f"diverged ({exc})"
                    break
                residuals.append(orbit.residuals[0])
                jump = float(np.linalg.norm(orbit.h0 - h) / np.linalg.norm(h))
                if not math.isfinite(orbit.residual):
                    note = (f"diverged: the Newton step ({rec.gmres_iterations[0]} GMRES "
                            f"iterations) is {jump:.1f} times the state's norm, and the map "
                            "blows up from there")
                    break
                h, period = orbit.h0, orbit.period
                if orbit.residual < 1e-9:
                    residuals.append(orbit.residual)
                    note = "converged"
                    break
            else:
                residuals.append(orbit.residual)
            shots.append({"shift": r.shift, "lag": r.lag, "distance": r.distance,
                          "residuals": residuals, "period": period, "note": note})
            print(f"  RPO s={r.shift} T={r.lag:.2f}: {residuals} {note}", flush=True)
        return {"near": [[r.shift, r.lag, r.distance] for r in near], "shots": shots,
                "seconds": time.perf_counter() - t0}

    shots = _cached(data / "drifting_rpo.json", rpo)
    return {**rec, "lyapunov": lya, "rpo": shots}


#: Branches continued in eps for folds: (N_c, n), over FOLD_EPS.
FOLD_BRANCHES = ((10, 1), (30, 2), (4, 1), (3, 1))
FOLD_EPS = (0.05, 0.2, 0.3, 0.4, 0.45, 0.49)


def fold_branches(data: Path) -> list[dict[str, Any]]:
    """Pseudo-arclength continuation in eps (metachron.finite.continuation.branch) of a few
    branches up to eps = 0.49, psi_0 from 0.2 to 2 pi / 3: the folds met (cached in
    finite_data/fold_branches.json)."""
    from metachron.finite.continuation import branch

    def make() -> list[dict[str, Any]]:
        out = []
        for n_c, n in FOLD_BRANCHES:
            t0 = time.perf_counter()
            br = branch(n_c, n, np.asarray(FOLD_EPS))
            out.append({"n_c": n_c, "n": n, "psi0": 2 * math.pi * n / n_c,
                        "omega": [s.omega for s in br.states], "folds": list(br.folds),
                        "steps": br.steps, "K": br.states[0].n_harmonics,
                        "seconds": time.perf_counter() - t0})
            print(f"  branch N_c={n_c} n={n}: folds {br.folds} ({br.steps} steps)", flush=True)
        return out

    result: list[dict[str, Any]] = _cached(data / "fold_branches.json", make)
    return result


def render_folds(branches: list[dict[str, Any]]) -> list[str]:
    """The section on folds of the continuation."""
    out = ["\n## Folds\n"]
    out.append(
        "The continuation in eps is pseudo-arclength (`metachron.finite.continuation`), so a "
        "fold is passed and located where d eps / ds changes sign. The routine "
        "(`arclength`, `locate_fold`, the same code that `continue_in_eps` runs) is tested on "
        "a problem with a known quadratic fold in `tests/test_finite_continuation.py`: the "
        "branch passes it (the parameter rises, then falls along the arclength), the fold is "
        "located to 1e-9 and one real exponent of the Jacobian passes through 0 there. "
        "No branch of the model met so far has one. Continued from eps = "
        f"{FOLD_EPS[0]:g} to {FOLD_EPS[-1]:g} (the ring's limit is eps < 1/2):\n")
    out.append("| N_c | n | psi_0 | K | omega at eps = " + " / ".join(f"{e:g}" for e in FOLD_EPS)
               + " | folds | continuation steps |")
    out.append("| --- | --- | --- | --- | --- | --- | --- |")
    for b in branches:
        out.append(f"| {b['n_c']} | {b['n']} | {b['psi0']:.4f} | {b['K']} | "
                   + " / ".join(f"{w:.4f}" for w in b["omega"])
                   + f" | {b['folds'] or 'none'} | {b['steps']} |")
    out.append("")
    trend = []
    for b in branches:
        d = np.diff(b["omega"])
        trend.append("stays constant to round-off" if np.max(np.abs(d)) < 1e-9 * b["omega"][0]
                     else "rises" if np.all(d > 0) else "falls" if np.all(d < 0)
                     else "is not monotone")
    out.append(
        "omega "
        + ", ".join(f"{t} (N_c = {b['n_c']}, n = {b['n']})"
                    for t, b in zip(trend, branches, strict=True))
        + " with eps: the first gain 1 - 2 eps cos psi_0 falls with eps for psi_0 < pi/2 and "
        "rises for psi_0 > pi/2, and at psi_0 = pi/2 every odd harmonic's gain is 1 (the beat "
        "has only odd harmonics), so omega = omega_iso at every eps. "
        + ("None of them has a fold up to eps = " + f"{FOLD_EPS[-1]:g}."
           if not any(b["folds"] for b in branches) else
           "Folds: " + "; ".join(f"N_c = {b['n_c']}, n = {b['n']} at eps = {b['folds']}"
                                 for b in branches if b["folds"]) + ".")
        + "\n")
    return out


def compute(out: Path) -> None:
    """Solve every state and block; write the CSV files and meta.json of finite_data/."""
    t_start = time.perf_counter()
    data = out / "finite_data"
    data.mkdir(parents=True, exist_ok=True)

    # 1. stable winding numbers at eps = 0.4
    rows: list[Row] = []
    for n_c in RINGS:
        for n in range(0, n_c // 4 + 2):
            rows.append(analyse(n_c, n, EPS))
            print(f"  N_c={n_c} n={n}: {rows[-1].max_growth:+.4g} (k={rows[-1].critical_k}) "
                  f"[{time.perf_counter() - t_start:.0f} s]", flush=True)
    t_rings = time.perf_counter() - t_start
    # 2. band against eps
    band: list[Row] = []
    for n_c in BAND_RINGS:
        for eps in BAND_EPS:
            for n in range(0, n_c // 4 + 2):
                band.append(rows[[r.n_c for r in rows].index(n_c) + n] if eps == EPS
                            else analyse(n_c, n, eps))
    # 3. direct simulation of unstable and stable states
    checks = []
    for n_c, n in ((10, 1), (30, 3), (30, 1)):
        r = next(x for x in rows if (x.n_c, x.n) == (n_c, n))
        slope, final = perturbed_growth(n_c, n)
        checks.append((n_c, n, r.max_growth, slope, final))
    closure = [[n_c, n, closure_error(state(n_c, n, EPS))] for n_c, n in ((30, 1), (100, 1))]
    t_all = time.perf_counter() - t_start
    for name, table in (("stability_eps0.4.csv", rows), ("stability_band.csv", band)):
        with (data / name).open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow([f.name for f in dataclasses.fields(Row)])
            for r in table:
                w.writerow(dataclasses.astuple(r))
    meta = {"checks": checks, "closure": closure, "t_rings": t_rings, "t_all": t_all}
    (data / "meta.json").write_text(json.dumps(meta, indent=1) + "\n")


def _read(path: Path) -> list[Row]:
    with path.open() as fh:
        return [Row(int(d["n_c"]), int(d["n"]), float(d["eps"]), float(d["psi0"]),
                    float(d["omega"]), float(d["max_growth"]), int(d["critical_k"]),
                    float(d["critical_freq"]), d["stable"] == "True")
                for d in csv.DictReader(fh)]


def render(out: Path) -> None:
    """Write the page and the figures from finite_data/ (and the phase reduction)."""
    data, figs = out / "finite_data", out / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    rows = _read(data / "stability_eps0.4.csv")
    band = _read(data / "stability_band.csv")
    meta = json.loads((data / "meta.json").read_text())
    checks = [tuple(c) for c in meta["checks"]]
    closure = {(int(a), int(b)): float(v) for a, b, v in meta["closure"]}
    t_rings, t_all = float(meta["t_rings"]), float(meta["t_all"])
    red = phase_reduce((12.0, 1.5, 0.15), n_theta=256, check_closure=False)
    gamma, omega_iso = red.gamma, red.omega

    # figures
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4))
    for n_c in RINGS:
        rr = [r for r in rows if r.n_c == n_c]
        ax.plot([r.psi0 for r in rr], [r.max_growth for r in rr], "o-", ms=3, label=f"N_c = {n_c}")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("psi_0 = 2 pi n / N_c")
    ax.set_ylabel("max growth rate over Bloch k")
    ax.set_title(f"exact twisted states, eps = {EPS}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(figs / "finite_growth.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6.5, 4))
    for n_c in BAND_RINGS:
        for n in range(0, n_c // 4 + 2):
            rr = [r for r in band if r.n_c == n_c and r.n == n]
            if n_c != 30:
                continue
            e = np.array([r.eps for r in rr])
            om = np.array([r.omega for r in rr])
            st = np.array([r.stable for r in rr])
            line = ax.plot(e, om, ":", lw=1)[0]
            ax.plot(e, np.where(st, om, np.nan), "-", lw=2, color=line.get_color(), label=f"n={n}")
    ax.set_xlabel("eps")
    ax.set_ylabel("omega")
    ax.set_title("twisted states of N_c = 30 against eps (solid: stable)")
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    fig.savefig(figs / "finite_branches.png", dpi=110)
    plt.close(fig)

    # page
    L: list[str] = []
    L.append("# Exact twisted states at finite coupling\n")
    drift, folds = drifting(data), fold_branches(data)
    t_drift = sum(float(drift[k]["seconds"]) for k in ("lyapunov", "rpo")) + drift["seconds"]
    t_fold = sum(float(b["seconds"]) for b in folds)
    L.append("*Generated by `python benchmarks/finite_coupling.py docs/` "
             f"(Secs. 1-3: {t_all / 60:.0f} min, the drifting state {t_drift / 60:.0f} min, "
             f"the folds {t_fold / 60:.0f} min on a shared 2-core VM; `--reuse` rewrites the "
             "page from the results kept in docs/finite_data/); do not edit by hand.*\n")
    L.append("The phase reduction of Sec. IV holds for eps -> 0. This page computes the "
             "twisted states of a ring exactly at the paper's eps = 0.4 (up to the grid: "
             "L = 12, dx = 0.15, c = 1.5) as periodic orbits by harmonic balance in time "
             "(`metachron twisted`, `metachron.finite`), and their stability by Floquet-Bloch "
             "analysis (Hill's method; block k = Bloch wave number q = 2 pi k / N_c). "
             f"Stable means every growth rate is below {TOL:g} omega. The checks behind the "
             "method (Eq. 8 for n = 0 to 1e-11, the ensemble's omega for N_c = 30, n = 1, the "
             "Bloch spectrum against the brute-force monodromy of a 6-ring, the weak-coupling "
             "limit against the phase model) are tests in `tests/test_finite_*.py`.\n")
    L.append(f"Isolated flagellum on this grid: omega_iso = {omega_iso:.6f}. Closure of the "
             "exact states in the simulator (sbdf2, 4096 steps per period, one period): "
             + ", ".join(f"N_c = {a}, n = {b}: {v:.2e}" for (a, b), v in closure.items())
             + " (the scheme's O(dt^2) error).\n")
    L.append("## 1. Which winding numbers are stable at eps = 0.4\n")
    L.append("| N_c | exactly stable n (n >= 0; -n is the mirror image) | phase model "
             "(reduced Gamma) | largest abs n in the simulations (docs/theory.md) |")
    L.append("| --- | --- | --- | --- |")
    for n_c in RINGS:
        st_n = [r.n for r in rows if r.n_c == n_c and r.stable]
        ph = twisted_state_stability(red.coupling, n_c, EPS, omega_iso)
        ph_n = [m for m in ph.stable if m >= 0]
        L.append(f"| {n_c} | {st_n} | 0..{max(ph_n)} (abs n < N_c/4) | {SIM_MAX_N[n_c]} |")
    L.append("")
    L.append("Per state (max growth rate over all Bloch blocks, the block that is most "
             "unstable, and the kind of its exponent):\n")
    L.append("| N_c | n | psi_0 | omega | max growth rate | critical k | kind |")
    L.append("| --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        L.append(f"| {r.n_c} | {r.n} | {r.psi0:.4f} | {r.omega:.6f} | {r.max_growth:+.4e} | "
                 f"{r.critical_k} | {kind(r) or 'stable'} |")
    L.append("")
    L.append("![growth](figures/finite_growth.png)\n")
    L.append("**Direct check in the simulator.** The ring started on the exact state plus a "
             "random relative kick of 1e-4 (sbdf2, dt = T/2000); the distance from the twisted "
             "orbit, after removing the neutral global time shift, grows or decays at the "
             "fitted rate (t = 10 to 50):\n")
    L.append("| N_c | n | Bloch max growth rate | fitted growth in the simulation | "
             "distance at t = 50 |")
    L.append("| --- | --- | --- | --- | --- |")
    for n_c, n, pred, slope, final in checks:
        L.append(f"| {n_c} | {n} | {pred:+.4f} | {slope:+.4f} | {final:.2e} |")
    L.append("")
    L.append("## 2. The stable band from eps = 0 to 0.45\n")
    L.append("| N_c | eps | stable n >= 0 | first unstable n: critical k, kind |")
    L.append("| --- | --- | --- | --- |")
    for n_c in BAND_RINGS:
        for eps in BAND_EPS:
            rr = [r for r in band if r.n_c == n_c and r.eps == eps]
            stab = [r.n for r in rr if r.stable]
            first = next((r for r in rr if not r.stable), None)
            desc = (f"n = {first.n}: k = {first.critical_k}, {kind(first)}" if first
                    else "none up to N_c/4 + 1")
            L.append(f"| {n_c} | {eps:g} | {stab} | {desc} |")
    L.append("")
    L.append("![branches](figures/finite_branches.png)\n")
    L.append("## 3. omega(n) against the gain formulas of docs/theory.md\n")
    L.append("| N_c | n | psi_0 | omega exact | gain omega/(1 - 2 eps cos psi_0) | "
             "Gamma-weighted gain |")
    L.append("| --- | --- | --- | --- | --- | --- |")
    for r in rows:
        if r.n_c not in (30, 100) or r.n > 8:
            continue
        g1 = omega_iso / (1 - 2 * EPS * math.cos(r.psi0))
        gg = omega_iso / (1 - EPS * float(gamma(np.array(r.psi0)) + gamma(np.array(-r.psi0))))
        L.append(f"| {r.n_c} | {r.n} | {r.psi0:.4f} | {r.omega:.6f} | {g1:.6f} "
                 f"({g1 / r.omega - 1:+.2e}) | {gg:.6f} ({gg / r.omega - 1:+.2e}) |")
    L.append("")
    L.append(f"Timing: all rings at eps = 0.4 took {t_rings:.0f} s, everything {t_all:.0f} s "
             "(2 shared cores).\n")
    summary = findings(rows, band, checks, gamma)
    cut = summary.index("\n## What is not computed here\n")
    L.extend(summary[:cut])
    L.extend(render_drifting(drift, figs, next(r for r in rows if (r.n_c, r.n) == (10, 1))))
    L.extend(render_folds(folds))
    L.extend(summary[cut:])
    (out / "finite-coupling.md").write_text("\n".join(L) + "\n")
    print(f"page written ({t_all:.0f} s of computation)")


def _best_rational(x: float, max_q: int = 20) -> tuple[int, int, float]:
    """The fraction ``p / q`` (``q <= max_q``) nearest ``x`` and its distance."""
    best = min(((round(q * x), q) for q in range(1, max_q + 1)),
               key=lambda f: abs(x - f[0] / f[1]))
    return best[0], best[1], abs(x - best[0] / best[1])


def render_drifting(d: dict[str, Any], figs: Path, row: Row) -> list[str]:
    """The section on the drifting state of N_c = 10, and its Poincare-section figure
    (``row``: the exact n = 1 state of N_c = 10 at eps = 0.4)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = np.asarray(d["section"])
    fig, ax = plt.subplots(figsize=(4.5, 4.2))
    ax.plot(pts[:, 0], pts[:, 1], ".", ms=2)
    ax.set_xlabel("h_1(L) at the section")
    ax.set_ylabel("h_2(L) at the section")
    ax.set_title("N_c = 10 drifting state, section h_0(L) = 0", fontsize=10)
    fig.tight_layout()
    fig.savefig(figs / "finite_drifting_section.png", dpi=110)
    plt.close(fig)

    f1, f2, res = d["f1"], d["f2"], d["resolution"]
    lya, rpo = d["lyapunov"], d["rpo"]
    win = np.asarray(d["window_freqs"])
    lines = [(name, ln) for name, key in (("h_0(L)", "lines_end"),
                                          ("phi_1 - phi_0", "lines_dphi"))
             for ln in d[key]]
    worst = max(abs(ln[4]) for _, ln in lines)
    ratio = f1 / f2
    p_, q_, dist = _best_rational(ratio)
    # a line of order |m1| + |m2| carries that many times the error of f1, f2
    per = max(abs(ln[4]) / max(1, abs(ln[2]) + abs(ln[3])) for _, ln in lines)
    ratio_err = ratio * (per / f1 + per / f2)
    lam, err = lya["exponents"], lya["errors"]
    out = ["\n## The drifting states of N_c = 10: a stable quasi-periodic torus\n"]
    out.append(
        "docs/theory.md Sec. 4 found, from limit-cycle starts at N_c = 10, drifting "
        "non-uniform states with winding +-1 and omega of about 3.28. The exact n = 1 state "
        f"of N_c = 10 beats at {d['omega_twisted']:.4f} and is unstable (Sec. 1). Kicked by "
        f"1e-4 (sbdf2, dt = {DRIFT['dt']:g}), it leaves the twisted state; after a transient "
        f"of t = {DRIFT['transient']:g} the run was recorded over t = {DRIFT['record']:g} "
        "(`benchmarks/finite_coupling.py`, `metachron.finite.drifting`). The winding stays "
        f"{d['winding']:+.0f} (the neighbour phase differences sum to "
        f"{d['winding']:+.4f} x 2 pi); the phase difference phi_1 - phi_0 of the free ends "
        f"(Hilbert phases) swings between {d['dphi_min']:.3f} and {d['dphi_max']:.3f} about "
        f"its mean {d['dphi_mean']:.4f} (2 pi / 10 = {2 * math.pi / 10:.4f}). The mean "
        "frequencies of the ten flagella (upward zero crossings) in four windows of 400 lie "
        f"in {win.min():.4f} to {win.max():.4f}; the window means are "
        + ", ".join(f"{m:.4f}" for m in win.mean(axis=1)) + ".\n")
    out.append(
        f"**Two frequencies.** The strongest line of a free end is the beat f1 = {f1:.5f}; "
        f"the strongest of the phase difference is the modulation f2 = {f2:.5f}. Every line "
        "above 1e-5 of the strongest, of both signals, is a combination m1 f1 + m2 f2 "
        f"(spectral resolution 2 pi / {DRIFT['record']:g} = {res:.4f}; each frequency refined "
        "by a parabola through the log power):\n")
    out.append("| signal | omega | relative power | m1 | m2 | omega - m1 f1 - m2 f2 |")
    out.append("| --- | --- | --- | --- | --- | --- |")
    for name, ln in lines:
        out.append(f"| {name} | {ln[0]:.5f} | {ln[1]:.2e} | {ln[2]} | {ln[3]} | "
                   f"{ln[4]:.1e} |")
    out.append("")
    out.append(
        f"All {len(lines)} lines are combinations to within {worst:.1e}, far below the "
        f"resolution. f1 / f2 = {ratio:.5f} (+- {ratio_err:.1e}, from the largest residual "
        f"per unit order, {per:.1e}); the "
        f"nearest fraction with denominator <= 20 is {p_}/{q_}, {dist:.1e} away, so no "
        "low-order locking: the two frequencies are incommensurate as far as the record "
        "resolves.\n")
    out.append(
        "**Lyapunov exponents** (Benettin's method with QR on three companions, "
        f"renormalised every 1, t = {DRIFT['lyap_discard']:g} to {DRIFT['lyap_t']:g} from "
        "the end of the record, errors from 10 blocks): "
        + ", ".join(f"{a:+.2e} +- {b:.1e}" for a, b in zip(lam, err, strict=True))
        + f". The two largest are zero within {max(err[:2]) * 2:.0e}, the third is "
        f"{lam[2]:+.3f}: so the state is not chaotic (no positive exponent), and not a "
        "periodic or relative periodic orbit either (an RPO h_j(t + T) = h_{j+s}(t) is "
        "periodic in the fixed frame, with one zero exponent, not two). Two zero exponents "
        "and a negative third are a two-torus that attracts.\n")
    near = sorted(rpo["near"], key=lambda r: r[2])
    out.append(
        "**No relative periodic orbit nearby.** Over a window of "
        f"t = {DRIFT['window']:g} the trajectory's closest returns to a rotated copy of "
        f"itself, h_j(t0 + T) = h_(j+s)(t0) with T <= {DRIFT['max_lag']:g}, are "
        + ", ".join(f"s = {s_}, T = {t_:.2f}: {dd:.3f}" for s_, t_, dd in near[:4])
        + " (relative distance). Newton-Krylov shooting on the rotated flow map "
        "(`metachron.finite.relative`, sbdf2 at dt = "
        f"{DRIFT['rpo_dt']:g}) from the best {len(rpo['shots'])}: "
        + "; ".join(f"s = {sh['shift']}, T = {sh['lag']:.2f}: closure "
                    + " -> ".join(f"{r:.1e}" for r in sh["residuals"]) + f", {sh['note']}"
                    for sh in rpo["shots"])
        + (". Neither converges: at a near return of a two-torus the closure's linearisation "
           "is nearly singular (the modulation's phase is a second neutral direction), so "
           "Newton takes a huge step" if all(sh["note"] != "converged" for sh in rpo["shots"])
           else "")
        + ". (The same shooting finds a twisted state as an RPO with s = 1, T = tau to the "
        "scheme's error, with its Bloch multipliers: `tests/test_finite_relative.py`.)\n")
    im = row.critical_freq
    alias = min((abs(im + m * row.omega) for m in range(-3, 4)), key=lambda v: abs(v - f2))
    out.append(
        "**Where f2 comes from.** The unstable complex pair of the n = 1 twisted state "
        f"(Sec. 1, block k = {row.critical_k}) has Im lambda = {im:.4f}; in a flagellum's "
        "signal such a Floquet mode shows at the frequencies abs(Im lambda + m omega), "
        f"omega = {row.omega:.4f}, of which {alias:.4f} is nearest f2 = {f2:.4f} "
        f"({alias / f2 - 1:+.1%}): the modulation is the unstable mode of the twisted state, "
        "saturated (and its frequency shifted) at finite amplitude.\n")
    out.append(
        "![section](figures/finite_drifting_section.png)\n\n"
        f"The Poincare section (h_0(L) = 0 crossed upward, {d['n_section']} crossings) lies "
        "on a closed curve, as a two-torus's does.\n")
    out.append(
        "**So:** the drifting states are a quasi-periodic modulated travelling wave, an "
        "attracting invariant two-torus with the beat f1 and the modulation f2 (the "
        "localised region of large phase difference that travels round the ring); it is "
        "stable (the third exponent, and so every transverse one, is negative). It is what "
        "the torus (Neimark-Sacker) instability of the n = 1 twisted state (Sec. 1: a "
        "complex pair in block k = 2) leads to, and its winding (+1) and beat "
        f"({f1:.3f}) are those of the drifting states that docs/theory.md Sec. 4 reached "
        "from limit-cycle starts (omega about 3.28).\n")
    return out


def findings(rows: list[Row], band: list[Row], checks: list[tuple], gamma: Any) -> list[str]:
    """The summary, with its numbers from the tables."""
    out = ["## Summary\n"]
    stable = {n_c: [r.n for r in rows if r.n_c == n_c and r.stable] for n_c in RINGS}
    edge = {n_c: next((r for r in rows if r.n_c == n_c and r.n > 0 and not r.stable), None)
            for n_c in RINGS}
    psi_max = max((r.psi0 for r in rows if r.stable and r.n > 0), default=0.0)
    psi_min_bad = min(r.psi0 for r in rows if not r.stable and r.n > 0)
    ph_max = {n_c: n_c // 4 if n_c % 4 else n_c // 4 - 1 for n_c in RINGS}
    out.append(
        "- **At eps = 0.4 the stable band is far narrower than the phase model's.** Exactly "
        "stable windings n >= 0: " + "; ".join(f"N_c = {k}: 0..{max(v)}" for k, v in stable.items())
        + ", against the phase model's 0.." + "/".join(str(ph_max[k]) for k in RINGS)
        + f". The largest stable psi_0 is {psi_max:.4f} and the smallest unstable one "
        f"{psi_min_bad:.4f} (over these rings), against the phase model's edge pi/2. The "
        "simulations' largest abs n (" + "/".join(str(SIM_MAX_N[k]) for k in RINGS)
        + ") is inside the exact band everywhere. For "
        + ", ".join(f"N_c = {k}" for k in RINGS if max(stable[k]) == SIM_MAX_N[k])
        + " the simulations reach the whole stable band; for "
        + ", ".join(f"N_c = {k}" for k in RINGS if max(stable[k]) > SIM_MAX_N[k])
        + " stable states with larger abs n exist that the simulations never reached, so "
        "basins still matter there, but the states 'stable and never reached' are "
        + ", ".join(f"{2 * (max(stable[k]) - SIM_MAX_N[k])}" for k in RINGS)
        + " rather than the phase model's "
        + ", ".join(f"{2 * (ph_max[k] - SIM_MAX_N[k])}" for k in RINGS)
        + " (docs/theory.md Sec. 4).")
    kinds = {kind(r).split(",")[0] for r in edge.values() if r is not None}
    out.append(
        "- **How they lose stability.** The first unstable state of each ring: "
        + "; ".join(f"N_c = {k}: n = {r.n}, k = {r.critical_k} ({kind(r)})"
                    for k, r in edge.items() if r is not None)
        + ". Kinds met: " + ", ".join(sorted(kinds)) + ". A complex Bloch exponent crossing "
        "at k != 0 is a secondary Hopf (torus, Neimark-Sacker) bifurcation of the travelling "
        "wave: if it is supercritical it creates a modulated, quasi-periodic wave whose "
        "phase differences are non-uniform and travel along the ring (whether it is super- "
        "or subcritical is not computed here).")
    for n_c, n, pred, slope, final in checks:
        if pred > 0:
            out.append(f"- Simulation check N_c = {n_c}, n = {n}: Bloch growth rate "
                       f"{pred:+.4f}, fitted in the simulation {slope:+.4f} "
                       f"({slope / pred - 1:+.0%}; the fit window also holds the decay of the "
                       "kick's stable components).")
        else:
            out.append(f"- Simulation check N_c = {n_c}, n = {n} (stable): the kick decays "
                       f"to {final:.1e} by t = 50, the offset of sbdf2's own orbit from the "
                       "exact one (O(dt^2)); the fitted rate is limited by that floor, not a "
                       "measurement of the exponent.")
    small = [r for r in band if r.eps == min(BAND_EPS)]
    for n_c in BAND_RINGS:
        s_small = [r.n for r in small if r.n_c == n_c and r.stable]
        out.append(f"- **Band against eps, N_c = {n_c}:** stable n at eps = {min(BAND_EPS):g}: "
                   f"{s_small} (phase model: abs n < N_c/4); at eps = 0.4: {stable[n_c]}.")
    for n_c in BAND_RINGS:
        counts = [len([r for r in band if r.n_c == n_c and r.eps == e and r.stable])
                  for e in BAND_EPS]
        if any(b > a for a, b in itertools.pairwise(counts)):
            out.append(f"- The band of N_c = {n_c} is not monotone in eps (stable counts "
                       f"{counts} at eps = {list(BAND_EPS)}): a state can lose and regain "
                       "stability as eps grows (the critical block's exponent crosses back).")
    sel = [r for r in rows if r.n_c in (30, 100) and 0 < r.n <= 8]
    iso = rows[0].omega * (1 - 2 * EPS)  # n = 0: omega_iso / (1 - 2 eps)
    err_g = [iso / (1 - 2 * EPS * math.cos(r.psi0)) / r.omega - 1 for r in sel]

    def gw(r: Row) -> float:
        total = float(gamma(np.array(r.psi0)) + gamma(np.array(-r.psi0)))
        return iso / (1 - EPS * total) / r.omega - 1

    err_w = [gw(r) for r in sel]
    n1 = next(r for r in sel if (r.n_c, r.n) == (30, 1))
    out.append(
        f"- **omega(n):** against the exact frequencies (0 < n <= 8 of N_c = 30 and 100) "
        f"the plain gain formula is off by {min(err_g):+.1e} to {max(err_g):+.1e}, the "
        f"Gamma-weighted gain by {min(err_w):+.1e} to {max(err_w):+.1e} (Sec. 3). At "
        f"N_c = 30, n = 1 the Gamma-weighted gain is {gw(n1):+.1e} off the exact omega: "
        "its closer agreement with the simulated 5.1340 (docs/theory.md Sec. 2) is partly "
        "the simulation's own time error of about that size (sbdf2 at dt = 4e-3 puts the "
        "in-phase state 1.75e-4 low), which the exact states do not have.")
    out.append("\n## What is not computed here\n")
    out.append("- The drifting state of N_c = 10 is characterised from simulations (spectral "
               "lines, section, Lyapunov exponents); the invariant torus itself is not "
               "computed as an object (e.g. by torus collocation), so it is not continued "
               "in eps, and whether the torus bifurcation of the n = 1 state is super- or "
               "subcritical is not known.")
    out.append("- No branch met has a fold (Folds), so the fold passage is tested only on a "
               "model problem.")
    out.append("- Chevrons of open chains (Newton-Krylov shooting) and the Fig. 5b question "
               "are on their own page, [chevrons](chevrons.md) (benchmarks/chevrons.py).")
    return out


if __name__ == "__main__":
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("docs")
    reuse = "--reuse" in sys.argv or "--render-only" in sys.argv
    if not (reuse and (target / "finite_data" / "meta.json").exists()):
        compute(target)
    render(target)
