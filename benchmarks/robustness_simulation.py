"""Issue 17, sec. 5 in the simulation: disorder thresholds and asymmetric coupling.

Rewrites only the blocks between ``<!-- simulation-disorder:start -->`` /
``<!-- simulation-disorder:end -->`` and ``<!-- simulation-asymmetry:start -->`` /
``<!-- simulation-asymmetry:end -->`` in docs/robustness.md, and the figures
docs/figures/robustness_sim_*.png. Run from the repository root::

    PYTHONPATH=src python benchmarks/robustness_simulation.py             # everything
    PYTHONPATH=src python benchmarks/robustness_simulation.py --quick     # a smoke run
    PYTHONPATH=src python benchmarks/robustness_simulation.py --sections disorder

Every realisation (disorder) and every ensemble (asymmetry) is cached under ``--cache``
(default ``.cache/robustness_simulation``), so an interrupted run resumes where it stopped.

Sections:

``disorder``
    The locking threshold in eps of open chains with frequency spread ``s`` (Eq. 1 with
    ``c_j = c (1 + s eta_j)``), by geometric bisection per realisation on the locking test of
    :mod:`metachron.locking`, beside the phase model with the reduced Gamma for the same
    ``eta_j`` and initial phases (same seeds), and beside Strogatz & Mirollo's threshold for
    the odd part of that Gamma.
``asymmetry``
    (a) the share of ``n > 0`` among the metachronal final states of rings against ``a``;
    (b) the time to synchronize (``t_converged``) open chains against ``N_c`` without and with
    asymmetry, and the fitted exponents.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "robustness.md"
FIGURES = ROOT / "docs" / "figures"
MACHINE = "a shared 2-core VM (up to 8 jobs on it)"
COMMAND = "PYTHONPATH=src python benchmarks/robustness_simulation.py"

#: The disorder protocol (module docstring): spread, run length, window, step, bisection.
SPREAD = 0.03
T_RUN = 200.0
WINDOW = 50.0
DT = 4e-3
RECORD = 0.04
EPS_LOW, EPS_HIGH, STEPS = 0.01, 0.4, 6
#: The phase model's long protocol (its asymptotic threshold).
PM_LONG_T, PM_LONG_WINDOW = 2000.0, 500.0
#: Relative step in c of the finite difference d ln omega / d ln c of the isolated flagellum.
DC_REL = 0.02


# ----------------------------------------------------------------------------- caching
def cached_json(path: Path, compute: Callable[[], Any]) -> Any:
    """``compute()`` stored as JSON at ``path`` (read back when it exists)."""
    if path.exists():
        return json.loads(path.read_text())
    value = compute()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(value))
    tmp.replace(path)
    return value


def reduction(cache: Path) -> dict[str, Any]:
    """The reduced Gamma and omega of the isolated flagellum at ``c`` and ``c (1 + DC_REL)``."""
    from metachron.phase.reduction import phase_reduce

    def compute() -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, c in (("base", 1.5), ("shifted", 1.5 * (1 + DC_REL))):
            red = phase_reduce((12.0, c, 0.15))
            out[key] = {"c": c, "omega": red.omega, "cos": list(red.coupling.cos_coeffs),
                        "sin": list(red.coupling.sin_coeffs)}
        return out

    red = cached_json(cache / "reduction.json", compute)
    red["beta"] = (math.log(red["shifted"]["omega"] / red["base"]["omega"])
                   / math.log(1 + DC_REL))
    return red


def reduced_gamma(red: dict[str, Any]) -> Any:
    from metachron.phase.coupling_function import CouplingFunction

    return CouplingFunction(tuple(red["base"]["cos"]), tuple(red["base"]["sin"]),
                            name="reduced Gamma (L = 12, c = 1.5, dx = 0.15)")


# ----------------------------------------------------------------------------- disorder
def simulation_locked(n: int, seed: int, eps: float, spread: float, t_run: float,
                      window: float) -> tuple[bool, float]:
    """One run of Eq. 1 (open chain) and its locking test: ``(locked, spread of Omega_j)``."""
    from metachron.locking import FreeEndRecorder, locked, window_frequencies
    from metachron.observables.carpet_run import free_end_phases
    from metachron.observables.frequency import coarse_frequency
    from metachron.params import ModelParams
    from metachron.simulate import simulate

    params = ModelParams(n_flagella=n, bc="open", freq_spread=spread, seed=seed, eps=eps)
    t_from = max(0.0, t_run - window - 15.0)  # the phase field loses a period at each end
    rec = FreeEndRecorder(RECORD, t_from=t_from)
    simulate(params, t_run, dt=DT, record_every=t_run, observers=[rec])
    t, x = rec.as_arrays()
    omega = coarse_frequency(x, RECORD)
    centres, theta = free_end_phases(x, t, omega)
    freqs = window_frequencies(centres, theta, window)
    return locked(freqs, window), float(np.ptp(freqs))


def phase_model_locked(gamma: Any, omega: float, n: int, seed: int, eps: float,
                       spread: float, t_run: float, window: float) -> tuple[bool, float]:
    """The same test on the phase model (RK4, Eq. 24 with detuning) from the same seed."""
    from metachron.locking import locked, phase_model_frequencies
    from metachron.phase.disorder import intrinsic_frequencies
    from metachron.seeding import initial_phases

    freqs = phase_model_frequencies(
        initial_phases(seed, n), gamma, eps=eps, omega=omega, t_run=t_run, window=window,
        detuning=intrinsic_frequencies(seed, n, omega, spread) - omega)
    return locked(freqs, window), float(np.ptp(freqs))


def strogatz_mirollo(seed: int, n: int, spread: float, gamma_sin1: float) -> float:
    """Strogatz-Mirollo threshold in eps of ``Gamma = b_1 sin psi``, for ``omega_j = omega
    (1 + spread eta_j)``: ``max_i |sum_{j <= i} (omega_j - mean)| / (omega |b_1|)``."""
    from metachron.phase.disorder import intrinsic_frequencies, locking_threshold

    return float(locking_threshold(intrinsic_frequencies(seed, n, 1.0, spread))
                 / abs(gamma_sin1))


def _protocol(quick: bool) -> tuple[float, float, int]:
    return (T_RUN, WINDOW, STEPS) if not quick else (60.0, 20.0, 2)


def _realisation_path(cache: Path, part: str, n: int, k: int, quick: bool) -> Path:
    return cache / f"disorder_{'quick' if quick else 'full'}" / f"{part}_N{n}_k{k}.json"


def simulated_threshold(cache: Path, n: int, k: int, quick: bool) -> dict[str, Any]:
    """The simulation's threshold of realisation ``k`` of ``N_c = n`` (cached)."""
    from metachron.locking import bisect_threshold
    from metachron.seeding import derive_seed

    seed = derive_seed(0, n, "open", k)
    t_run, window, steps = _protocol(quick)

    def compute() -> dict[str, Any]:
        t0 = time.perf_counter()
        spreads: dict[str, float] = {}

        def sim(eps: float) -> bool:
            ok, ptp = simulation_locked(n, seed, eps, SPREAD, t_run, window)
            spreads[f"{eps:.6g}"] = ptp
            return ok

        bracket = bisect_threshold(sim, EPS_LOW, EPS_HIGH, steps)
        return {"n": n, "k": k, "seed": seed, "simulation": bracket.to_dict(),
                "simulation_spreads": spreads, "simulation_wall": time.perf_counter() - t0}

    return dict(cached_json(_realisation_path(cache, "sim", n, k, quick), compute))


def phase_model_thresholds(cache: Path, red: dict[str, Any], n: int, k: int,
                           quick: bool) -> dict[str, Any]:
    """The phase model's thresholds of realisation ``k`` (both protocols) and the
    Strogatz-Mirollo threshold of the odd part (cached)."""
    from metachron.locking import bisect_threshold
    from metachron.seeding import derive_seed

    seed = derive_seed(0, n, "open", k)
    gamma = reduced_gamma(red)
    omega = red["base"]["omega"]
    pm_spread = red["beta"] * SPREAD
    t_run, window, steps = _protocol(quick)

    def compute() -> dict[str, Any]:
        def test(t: float, w: float) -> Callable[[float], bool]:
            return lambda e: phase_model_locked(gamma, omega, n, seed, e, pm_spread, t, w)[0]

        same = bisect_threshold(test(t_run, window), EPS_LOW, EPS_HIGH, steps)
        long = bisect_threshold(test(PM_LONG_T, PM_LONG_WINDOW), EPS_LOW, EPS_HIGH, steps)
        return {"n": n, "k": k, "seed": seed, "phase_model_same": same.to_dict(),
                "phase_model_long": long.to_dict(),
                "strogatz_mirollo": strogatz_mirollo(seed, n, pm_spread, red["base"]["sin"][1])}

    return dict(cached_json(_realisation_path(cache, "pm", n, k, quick), compute))


def disorder_sizes(quick: bool) -> tuple[tuple[int, ...], int]:
    """Chain sizes and realisations per size."""
    return ((10, 20, 30, 50), 20) if not quick else ((4,), 2)


def section_disorder(cache: Path, quick: bool, log: Callable[[str], None]) -> list[str]:
    import matplotlib.pyplot as plt

    from metachron.params import max_coupling

    red = reduction(cache)
    sizes, count = disorder_sizes(quick)
    for n in sizes:  # the simulation first: the phase model is cheap and can follow
        for k in range(count):
            est = simulated_threshold(cache, n, k, quick)["simulation"]["estimate"]
            log(f"disorder simulation N={n} k={k}: {est:.4f}")
    rows = []
    for n in sizes:
        res = [{**simulated_threshold(cache, n, k, quick),
                **phase_model_thresholds(cache, red, n, k, quick)} for k in range(count)]
        log(f"disorder phase model N={n} done")
        rows.append((n, res))
    t_run, window, steps = _protocol(quick)
    keys = ("simulation", "phase_model_same", "phase_model_long")

    def stats(res: list[dict[str, Any]], key: str) -> tuple[float, float, int]:
        v = np.array([r[key]["estimate"] for r in res])
        cens = sum(1 for r in res if r[key]["censored"])
        return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else math.nan, cens

    ratio_bits = (EPS_HIGH / EPS_LOW) ** (2.0 ** -steps)
    sims = [(r["simulation"]["estimate"], n) for n, res in rows for r in res]
    top = max(sims)
    above = sum(1 for e, _ in sims if e > 0.25)
    limits = ", ".join(f"{max_coupling(n, 'open'):.4f}" for n, _ in rows)
    largest = (f"the largest estimate is {top[0]:.4f} (N_c = {top[1]}); {above} of "
               f"{len(sims)} are above 1/4")
    lines = ["## Frequency disorder in the simulation: locking threshold of open chains", "",
             f"Eq. 1 on open chains with `freq_spread = s = {SPREAD:g}` (advection speeds "
             f"`c (1 + s eta_j)`), paper's parameters otherwise (SBDF2, dt = {DT:g}, "
             f"amplitude 1e-8). Realisation k of N_c has the seed `derive_seed(0, N_c, 'open', "
             f"k)`, k = 0..{count - 1}: it fixes eta_j and the initial phases (Eq. 4).", "",
             f"**Locked** (`metachron.locking`): run to t = {t_run:g}; the phase theta_j(t) of "
             "each flagellum is the demodulated phase of its free end (as for carpets, "
             f"docs/guide/carpets.md; recorded every {RECORD:g}); `Omega_j = [theta_j(t) - "
             f"theta_j(t - W)] / W` over the last W = {window:g} of the phase record (which "
             "ends one beat period before the run: the demodulation window); locked iff "
             "`max Omega_j - min Omega_j < pi / W` (half a "
             "phase slip per window; pairs that slip less than once per window pass, so the "
             "threshold found is biased low by those).", "",
             f"**Threshold** per realisation: {steps} geometric bisections of eps in "
             f"[{EPS_LOW:g}, {EPS_HIGH:g}] (the ends taken as unlocked and locked, not run); "
             f"the estimate is the geometric mean of the final bracket, whose ratio is "
             f"{ratio_bits:.3f}. The spread s = {SPREAD:g} was chosen so that the thresholds "
             "lie well below the model's limit for open chains, eps < 1/2 (`max_coupling`: "
             f"{limits}): {largest}.", "",
             "**Phase model**, reduced Gamma (the phase reduction of the isolated flagellum, "
             f"docs/theory.md: omega = {red['base']['omega']:.6f}, Gamma(psi) = "
             f"{red['base']['cos'][1]:.4f} cos psi {red['base']['sin'][1]:+.4f} sin psi + "
             "higher harmonics), same seeds, so the same eta_j and initial phases; its "
             "intrinsic frequencies are `omega (1 + beta s eta_j)` with `beta = d ln omega / "
             f"d ln c = {red['beta']:.3f}` of the isolated flagellum (phase reduction at c = "
             f"1.5 and 1.5 (1 + {DC_REL:g})), so that they match the simulation's to first "
             "order in s. It is run with the same test twice: the simulation's protocol "
             f"(t = {t_run:g}, W = {window:g}) and a long one (t = {PM_LONG_T:g}, W = "
             f"{PM_LONG_WINDOW:g}: nearer its asymptotic threshold, which slips slower than "
             "once per window still miss). **Strogatz-Mirollo**: "
             "the exact threshold of `Gamma = b_1 sin psi` alone (the odd part), `max_i "
             "|sum_{j<=i} (omega_j - mean)| / (omega |b_1|)`.", "",
             "| N_c | realisations | simulation: mean eps_c | sd | phase model, same "
             "protocol: mean | sd | phase model, long: mean | sd | Strogatz-Mirollo (odd "
             "part): mean | simulation / phase model (same) | simulation / phase model (long) "
             "| censored (sim, pm, pm long) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    table = []
    for n, res in rows:
        (sm, ss, sc), (pm, ps, pc), (lm, ls, lc) = (stats(res, k) for k in keys)
        smir = float(np.mean([r["strogatz_mirollo"] for r in res]))
        table.append((n, sm, ss, pm, ps, lm, ls, smir))
        lines.append(f"| {n} | {len(res)} | {sm:.4f} | {ss:.4f} | {pm:.4f} | {ps:.4f} | "
                     f"{lm:.4f} | {ls:.4f} | {smir:.4f} | {sm / pm:.3f} | {sm / lm:.3f} | "
                     f"{sc}, {pc}, {lc} |")
    ratios = [r["simulation"]["estimate"] / r["phase_model_long"]["estimate"]
              for _, res in rows for r in res]
    wall = sum(r["simulation_wall"] for _, res in rows for r in res)
    first, last = table[0], table[-1]
    censored_same = sum(1 for r in rows[-1][1] if r["phase_model_same"]["censored"])
    lines += ["", f"Reading: the simulation's mean threshold goes from {first[1]:.3f} "
              f"(N_c = {first[0]}) to {last[1]:.3f} (N_c = {last[0]}); the phase model with "
              f"the reduced Gamma, run long, from {first[5]:.3f} to {last[5]:.3f}; "
              f"Strogatz-Mirollo with the odd part of that Gamma alone from {first[7]:.3f} "
              f"to {last[7]:.3f}. Run only as long as the simulation, the phase model does "
              f"not lock by eps = {EPS_HIGH:g} in {censored_same} of {len(rows[-1][1])} "
              f"realisations of N_c = {last[0]} (censored above; its mean there is a lower "
              "bound), while every simulated realisation locks within that time: the "
              "simulated chain locks faster than the first-order phase model at the same "
              "eps (docs/theory.md, Sec. 1: at eps = 0.4 the first-order theory also misses "
              "the coupled frequency by a factor 2.8).", "",
              f"Per realisation, simulation / phase model (long): median "
              f"{np.median(ratios):.3f}, range {min(ratios):.3f} .. {max(ratios):.3f} "
              f"({len(ratios)} realisations). Simulation time: {wall:.0f} s of wall time for "
              f"{len(ratios) * steps} runs on {MACHINE}.", "",
              "![locking thresholds](figures/robustness_sim_disorder.png)", ""]
    fig, ax = plt.subplots(figsize=(5.0, 3.4))
    ns = np.array([r[0] for r in table])
    for col, label, fmt in ((1, "simulation", "o"), (3, "phase model, same protocol", "s"),
                            (5, "phase model, long", "^")):
        ax.errorbar(ns, [r[col] for r in table], yerr=[r[col + 1] for r in table], fmt=fmt,
                    capsize=3, label=label)
    ax.plot(ns, [r[7] for r in table], "k--", lw=0.8, label="Strogatz-Mirollo, odd part")
    ax.set(xlabel="N_c (open chain)", ylabel="locking threshold eps_c (mean, sd)",
           title=f"frequency spread s = {SPREAD:g}")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(FIGURES / "robustness_sim_disorder.png", dpi=120)
    plt.close(fig)
    return lines


# ----------------------------------------------------------------------------- asymmetry
#: Direction share: ring size, asymmetries, samples per asymmetry.
RING, ASYMMETRIES, RING_SAMPLES = 30, (-0.2, -0.1, -0.05, 0.0, 0.05, 0.1, 0.2), 20
#: Synchronization time: chain sizes, asymmetries, samples per point, horizon.
CHAINS, SYNC_ASYMMETRIES, CHAIN_SAMPLES, SYNC_T_MAX = (10, 20, 30, 50), (0.0, 0.2), 8, 200.0


def ensemble_summary(cache: Path, sizes: tuple[int, ...], bc: str, samples: int,
                     asymmetry: float, t_max: float) -> Any:
    """``metachron.ensemble`` summary of one asymmetric ensemble (resumed from ``cache``)."""
    from metachron.ensemble import EnsembleSpec, run_ensemble
    from metachron.params import ModelParams

    spec = EnsembleSpec(n_flagella=sizes, bcs=(bc,), samples=samples, master_seed=0,
                        model=ModelParams(asymmetry=asymmetry), t_max=t_max, scheme="sbdf2",
                        dt=DT)
    name = f"{bc}_{'-'.join(map(str, sizes))}_a{asymmetry:+g}_s{samples}_t{t_max:g}"
    return run_ensemble(spec, cache / "ensembles" / name, workers=1, progress=False).summary


def phase_model_exponents() -> str:
    """The phase model's synchronization exponents, as the page's phase-model table states
    them (its row ``| exponent | x | y |``)."""
    match = re.search(r"^\| exponent \| ([-\d.]+) \| ([-\d.]+) \|$", DOC.read_text(), re.M)
    if match is None:
        return "not found on the page"
    return f"exponents {match.group(1)} without and {match.group(2)} with asymmetry"


def section_asymmetry(cache: Path, quick: bool, log: Callable[[str], None]) -> list[str]:
    import matplotlib.pyplot as plt

    from metachron.phase.synchronization import scaling_exponent
    from metachron.statistics import mean_and_error, wilson_interval

    ring, asyms, ring_samples = (RING, ASYMMETRIES, RING_SAMPLES) if not quick else (
        6, (-0.2, 0.2), 2)
    chains, sync_asyms, chain_samples, t_max = (
        (CHAINS, SYNC_ASYMMETRIES, CHAIN_SAMPLES, SYNC_T_MAX) if not quick
        else ((4, 6), (0.0, 0.2), 2, 40.0))
    share_rows = []
    for a in asyms:
        t0 = time.perf_counter()
        s = ensemble_summary(cache, (ring,), "periodic", ring_samples, a, 200.0 if not quick
                             else 40.0)
        n = s["winding_number"].dropna().to_numpy()
        pos, meta = int(np.sum(n > 0)), int(np.sum(n != 0))
        low, high = wilson_interval(pos, meta) if meta else (math.nan, math.nan)
        share_rows.append((a, pos, meta, len(s), low, high, int(s["converged"].sum()),
                           float(s["wall_seconds"].sum())))
        log(f"asymmetry ring a={a:+g}: {pos}/{meta} ({time.perf_counter() - t0:.0f} s)")
    lines = ["## Asymmetric coupling in the simulation", "",
             f"### Direction share: rings of {ring}", "",
             f"`metachron.ensemble`: `EnsembleSpec(n_flagella=({ring},), bcs=('periodic',), "
             f"samples={ring_samples}, master_seed=0, model=ModelParams(asymmetry=a), "
             "t_max=200, scheme='sbdf2', dt=4e-3)` (paper's parameters otherwise; runs stop at "
             "convergence). Share of n > 0 among the metachronal final states (n != 0, the "
             "winding number of the final delays), with 95 % Wilson intervals "
             "(`metachron.statistics.wilson_interval`). The sample counts were budgeted from "
             "the reproduction ensemble's wall time per sample (docs/reproduction/summary.csv: "
             "about 2 s per ring of 30, 2 to 8 s per chain of 10 to 50, on an idle machine).",
             "",
             "| a | samples | converged | n > 0 | n != 0 | share n > 0 | 95 % interval |",
             "|---|---|---|---|---|---|---|"]
    for a, pos, meta, tot, low, high, conv, _ in share_rows:
        share = f"{pos / meta:.3f}" if meta else "-"
        interval = f"[{low:.3f}, {high:.3f}]" if meta else "-"
        lines.append(f"| {a:+g} | {tot} | {conv} | {pos} | {meta} | {share} | {interval} |")
    neg = [r for r in share_rows if r[0] < 0]
    posr = [r for r in share_rows if r[0] > 0]
    pooled = []
    for label, group in (("a < 0", neg), ("a > 0", posr)):
        k, m = sum(r[1] for r in group), sum(r[2] for r in group)
        if m:
            lo, hi = wilson_interval(k, m)
            pooled.append(f"{label}: {k} / {m} = {k / m:.3f} [{lo:.3f}, {hi:.3f}]")
    ring_wall = sum(r[7] for r in share_rows)
    ring_count = sum(r[3] for r in share_rows)
    from metachron.statistics import sign_balance_p

    zero = [r for r in share_rows if r[0] == 0.0]
    if zero and zero[0][2]:
        z = zero[0]
        lines += ["", f"At a = 0: {z[1]} of {z[2]} metachronal states have n > 0 (two-sided "
                  f"binomial p = {sign_balance_p(z[1], z[2] - z[1]):.2g} against 1/2). The "
                  "share of metachronal states (n != 0) against a: " + ", ".join(
                      f"{r[2]}/{r[3]} at a = {r[0]:+g}" for r in share_rows) + ". The sign "
                  "is that of the phase model above (a < 0 favours n > 0)."]
    lines += ["", "Pooled over the signs of a: " + ("; ".join(pooled) if pooled else
                                                    "no metachronal final state") + ". "
              f"Wall time: {ring_wall:.0f} s for {ring_count} samples "
              f"({ring_wall / max(ring_count, 1):.1f} s each, {MACHINE}).", ""]

    sync: dict[float, list[tuple[int, float, float, int, int]]] = {}
    chain_wall = 0.0
    for a in sync_asyms:
        for n in chains:
            t0 = time.perf_counter()
            s = ensemble_summary(cache, (n,), "open", chain_samples, a, t_max)
            tc = s["t_converged"].to_numpy(dtype=float)
            mean, err, count = mean_and_error(tc)
            sync.setdefault(a, []).append((n, mean, err, count, len(s)))
            chain_wall += float(s["wall_seconds"].sum())
            log(f"asymmetry chain a={a:+g} N={n}: t_conv {mean:.1f} "
                f"({time.perf_counter() - t0:.0f} s)")
    exps = {a: scaling_exponent([r[0] for r in rows], [r[1] for r in rows])
            for a, rows in sync.items()}
    lines += ["### Synchronization time: open chains", "",
              f"The same ensembles on open chains (`bcs=('open',)`, {chain_samples} samples "
              f"per point, t_max = {t_max:g}); the time to synchronize is the ensemble's "
              "`t_converged` (docs/guide/observables.md, \"Convergence criterion\": the "
              "delays stay in a band for 10 periods; the chains end in chevrons), mean and "
              "standard error over the converged samples; the exponent is the least-squares "
              "slope of log(mean t_converged) against log(N_c) "
              "(`metachron.phase.synchronization.scaling_exponent`).", "",
              "| N_c | " + " | ".join(f"a = {a:g}: mean t_conv | se | converged"
                                     for a in sync_asyms) + " |",
              "|---|" + "---|---|---|" * len(sync_asyms)]
    for i, n in enumerate(chains):
        cells = []
        for a in sync_asyms:
            _, mean, err, count, tot = sync[a][i]
            cells.append(f"{mean:.1f} | {err:.1f} | {count} / {tot}")
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    lines.append("| exponent | " + " | ".join(f"{exps[a]:.2f} | | " for a in sync_asyms)
                 + " |")
    lines += ["", f"Phase model (section \"Asymmetric coupling\" above: Gamma = -sin psi, "
              f"time to a Kuramoto order of 0.9): {phase_model_exponents()}. "
              "The simulation's t_converged includes the linear growth from the initial "
              "amplitude 1e-8 and the criterion's window of 10 periods, both independent of "
              f"N_c. Wall time: {chain_wall:.0f} s for the chains ({MACHINE}).", "",
              "![asymmetry in the simulation](figures/robustness_sim_asymmetry.png)", ""]

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(8.0, 3.2))
    rows = [r for r in share_rows if r[2]]
    ax1.errorbar([r[0] for r in rows], [r[1] / r[2] for r in rows],
                 yerr=[[r[1] / r[2] - r[4] for r in rows], [r[5] - r[1] / r[2] for r in rows]],
                 fmt="o", capsize=3)
    ax1.axhline(0.5, color="k", lw=0.6, ls=":")
    ax1.set(xlabel="asymmetry a", ylabel="share of n > 0 (95 % Wilson)",
            title=f"rings of {ring}", ylim=(-0.02, 1.02))
    for a, rws in sync.items():
        ax2.errorbar([r[0] for r in rws], [r[1] for r in rws], yerr=[r[2] for r in rws],
                     fmt="o-", capsize=3, label=f"a = {a:g} (exponent {exps[a]:.2f})")
    ax2.set(xscale="log", yscale="log", xlabel="N_c (open chain)",
            ylabel="mean t_converged", title="time to synchronize")
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    ax2.set_xticks(list(chains))
    for axis in (ax2.xaxis, ax2.yaxis):
        axis.set_major_formatter(ScalarFormatter())
        axis.set_minor_formatter(NullFormatter())
    ax2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(FIGURES / "robustness_sim_asymmetry.png", dpi=120)
    plt.close(fig)
    return lines


# ----------------------------------------------------------------------------- the doc
def replace_block(text: str, name: str, lines: list[str]) -> str:
    """``text`` with the lines between ``<!-- NAME:start -->`` and ``<!-- NAME:end -->``
    replaced by ``lines`` (the markers kept)."""
    start, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    pattern = re.compile(re.escape(start) + r".*?" + re.escape(end), re.S)
    if not pattern.search(text):
        raise SystemExit(f"{DOC}: markers {start} / {end} not found")
    body = "\n".join([start, *lines, end])
    return pattern.sub(lambda _: body, text, count=1)


def main(argv: list[str] | None = None) -> int:
    global FIGURES
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny sizes and counts (smoke run)")
    ap.add_argument("--sections", nargs="+", default=["disorder", "asymmetry"],
                    choices=["disorder", "asymmetry"])
    ap.add_argument("--cache", type=Path, default=ROOT / ".cache" / "robustness_simulation")
    ap.add_argument("--doc", type=Path, default=DOC, help="the page to rewrite the blocks of")
    ap.add_argument("--figures", type=Path, default=FIGURES, help="folder of the figures")
    args = ap.parse_args(argv)
    FIGURES = args.figures
    FIGURES.mkdir(parents=True, exist_ok=True)
    args.cache.mkdir(parents=True, exist_ok=True)

    def log(msg: str) -> None:
        print(time.strftime("%H:%M:%S"), msg, flush=True)

    text = args.doc.read_text()
    for name in args.sections:
        t0 = time.perf_counter()
        lines = {"disorder": section_disorder, "asymmetry": section_asymmetry}[name](
            args.cache, args.quick, log)
        lines += ["", f"Regenerate: `{COMMAND} --sections {name}` ({MACHINE}; this section "
                  f"took {time.perf_counter() - t0:.0f} s from its cache folder).", ""]
        text = replace_block(text, f"simulation-{name}", ["", *lines])
        args.doc.write_text(text)
        log(f"section {name} written")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
