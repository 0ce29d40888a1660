"""Measurements of issue 17 (noise, frequency disorder, asymmetry); writes docs/robustness.md.

Run from the repository root (about 10 minutes on one core)::

    PYTHONPATH=src python benchmarks/robustness.py            # all sections
    PYTHONPATH=src python benchmarks/robustness.py --quick    # fewer samples (a smoke run)

Sections: the phase diffusion coefficient D_theta of an isolated flagellum against the noise
intensity D (simulation of Eq. 1); the phase model of a ring of 30 under noise; the locking
threshold of disordered open chains (phase model, Strogatz & Mirollo); the direction share and
the synchronization time under asymmetric coupling (phase model). Figures go to
docs/figures/robustness_*.png.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: Numbers one section hands to a later one (D_theta / D, the phase model's loss of order).
RESULTS: dict[str, object] = {}
FIGURES = ROOT / "docs" / "figures"


def upward_crossings(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Linearly interpolated times at which ``x`` crosses 0 upwards."""
    i = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    return t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])


def phase_diffusion(noise: float, seed: int, t_burn: float, t_run: float,
                    dt: float = 2e-3) -> tuple[float, float]:
    """``(D_theta, Omega)`` of one isolated flagellum (N_c = 1, open) from the jitter of the
    upward zero crossings of ``h(L/2, t)``: ``var(Omega (t_{m+k} - t_m - k T)) = 2 D_theta k T``,
    fitted over lags ``k = 1 .. 10``."""
    from metachron.params import ModelParams
    from metachron.simulate import simulate

    params = ModelParams(n_flagella=1, bc="open", noise=noise, seed=seed, amplitude=1e-5)
    res = simulate(params, t_burn + t_run, dt=dt, record_every=5 * dt)
    keep = res.times >= t_burn
    mid = res.h.shape[-1] // 2
    tc = upward_crossings(res.times[keep], res.h[keep, 0, mid])
    period = float(np.mean(np.diff(tc)))
    omega = 2 * math.pi / period
    lags = np.arange(1, 11)
    var = np.array([np.var(omega * (tc[k:] - tc[:-k] - k * period)) for k in lags])
    slope = float(np.polyfit(lags * period, var, 1)[0])
    return slope / 2.0, omega


def section_phase_diffusion(quick: bool) -> list[str]:
    """D_theta of an isolated flagellum against D (simulation)."""
    import matplotlib.pyplot as plt

    noises = [1e-5, 1e-4, 1e-3] if not quick else [1e-4]
    seeds = [0, 1, 2] if not quick else [0]
    t_run = 400.0 if not quick else 120.0
    rows = []
    for d in noises:
        vals = [phase_diffusion(d, s, 40.0, t_run) for s in seeds]
        dth = np.array([v[0] for v in vals])
        err = float(dth.std(ddof=1) / math.sqrt(dth.size)) if dth.size > 1 else math.nan
        rows.append((d, float(dth.mean()), err, float(np.mean([v[1] for v in vals]))))
    RESULTS["dtheta_over_d"] = float(np.mean([r[1] / r[0] for r in rows]))
    fig, ax = plt.subplots(figsize=(4.5, 3.2))
    x = np.array([r[0] for r in rows])
    y = np.array([r[1] for r in rows])
    ax.errorbar(x, y, yerr=[r[2] for r in rows], fmt="o")
    ax.plot(x, x * (y[-1] / x[-1]), "k--", lw=0.8, label="proportional to D")
    ax.set(xscale="log", yscale="log", xlabel="noise intensity D",
           ylabel=r"phase diffusion $D_\theta$", title="isolated flagellum")
    ax.legend()
    fig.tight_layout()
    fig.savefig(FIGURES / "robustness_phase_diffusion.png", dpi=120)
    plt.close(fig)
    lines = ["## Phase diffusion of an isolated flagellum", "",
             "Eq. 1 with `noise = D` for one flagellum (`N_c = 1`, open, seed 0..2, "
             "amplitude 1e-5, SBDF2, dt = 2e-3); after a burn-in of 40 time units, over "
             f"{t_run:g} more, the upward zero crossings ``t_m`` of ``h(L/2, t)`` give the "
             "phase ``theta(t_m) = 2 pi m``, and ``var(Omega (t_{m+k} - t_m - k T)) = "
             "2 D_theta k T`` fitted over lags k = 1..10 gives ``D_theta`` (mean and standard "
             "error over the seeds).", "",
             "| D | D_theta | standard error | D_theta / D | Omega |", "|---|---|---|---|---|"]
    lines += [f"| {d:g} | {m:.3g} | {e:.2g} | {m / d:.3g} | {w:.4f} |" for d, m, e, w in rows]
    lines += ["", "![D_theta against D](figures/robustness_phase_diffusion.png)", ""]
    return lines


def section_simulated_ring(quick: bool) -> list[str]:
    """Eq. 1 for a ring of 30 under noise: final winding numbers and delay spread."""
    import tempfile

    from metachron.ensemble import AnalysisSettings, EnsembleSpec, run_ensemble
    from metachron.params import ModelParams

    noises = [0.0, 1e-3, 1e-2, 1e-1] if not quick else [1e-2]
    samples, t_max = (8, 200.0) if not quick else (1, 20.0)
    rows = []
    for d in noises:
        spec = EnsembleSpec(n_flagella=(30,), bcs=("periodic",), samples=samples,
                            master_seed=0, model=ModelParams(noise=d), t_max=t_max,
                            scheme="sbdf2", dt=4e-3,
                            analysis=AnalysisSettings(stop_on_convergence=d == 0.0))
        with tempfile.TemporaryDirectory() as tmp:
            summary = run_ensemble(spec, Path(tmp) / "ens", workers=1, progress=False).summary
        n = summary["winding_number"].to_numpy()
        states = summary["state"].value_counts().to_dict()
        rows.append((d, float(np.mean(n != 0)), float(np.mean(np.abs(n))),
                     float(np.nanmean(summary["tau_std"].to_numpy())),
                     ", ".join(f"{k} {v}" for k, v in sorted(states.items()))))
    lines = ["## Noise: the simulation of a ring of 30", "",
             f"`EnsembleSpec(n_flagella=(30,), samples={samples}, model=ModelParams(noise=D), "
             f"t_max={t_max:g}, scheme='sbdf2', dt=4e-3)` (paper's parameters otherwise; the "
             "noiseless ensemble stops at convergence, the noisy ones run to t_max). Columns: "
             "share of samples whose final winding number n (from the delays tau_j of the "
             "last analysis window) is non-zero, mean |n|, mean spread of tau_j over the "
             "array (`tau_std`), and the online analysis's state counts (its convergence "
             "test asks the delays to stay in a band, which noise breaks: read the states "
             "of noisy runs with that in mind).", "",
             "| D | n != 0 | mean abs n | mean tau_std | states |", "|---|---|---|---|---|"]
    lines += [f"| {d:g} | {nz:.2f} | {an:.2f} | {ts:.3g} | {st} |" for d, nz, an, ts, st in rows]
    ratio, loss = RESULTS.get("dtheta_over_d"), RESULTS.get("phase_model_loss")
    if isinstance(ratio, float) and isinstance(loss, tuple):
        lines += ["", f"With the measured phase diffusion D_theta = {ratio:.2f} D of an isolated "
                  f"flagellum, the phase model's loss of order between a phase noise of "
                  f"{loss[0]:g} and {loss[1]:g} corresponds to D between {loss[0] / ratio:.2g} "
                  f"and {loss[1] / ratio:.2g} in Eq. 1 (the phase model's eps and omega are "
                  "the paper's; its Gamma is the paper's sinusoid, not the reduced one)."]
    lines.append("")
    return lines


def section_noisy_ring(quick: bool) -> list[str]:
    """Phase model of a ring of 30 under noise: time averages against D."""
    import matplotlib.pyplot as plt

    from metachron.phase.coupling_function import CouplingFunction
    from metachron.phase.stochastic import run_noisy_ensemble

    gamma = CouplingFunction.sinusoidal(1.0, -0.3 * math.pi)
    noises = [0.0025, 0.005, 0.01, 0.02, 0.04, 0.08, 0.16] if not quick else [0.01, 0.08]
    samples, t_max = (32, 1500.0) if not quick else (4, 200.0)
    rows = []
    for d in noises:
        res = run_noisy_ensemble(30, samples, gamma, seed=0, noise=d, t_max=t_max)
        twisted = float(np.mean(res.winding != 0))
        rows.append((d, float(np.mean(res.mean_cos_psi)), float(np.mean(res.order_parameter)),
                     float(np.mean(res.phase_slips)), float(np.mean(res.locked)), twisted))
    fig, ax = plt.subplots(figsize=(4.5, 3.2))
    x = [r[0] for r in rows]
    ax.plot(x, [r[1] for r in rows], "o-", label="mean cos psi")
    ax.plot(x, [r[4] for r in rows], "s-", label="locked share")
    ax.plot(x, [r[5] for r in rows], "^-", label="final |n| > 0 share")
    ax.set(xscale="log", xlabel="noise intensity D", title="phase model, ring of 30")
    ax2 = ax.twinx()
    ax2.plot(x, [r[3] for r in rows], "k:", label="slips per link per time")
    ax2.set_ylabel("phase slips per link per unit time")
    ax.legend(fontsize=7, loc="center left")
    fig.tight_layout()
    fig.savefig(FIGURES / "robustness_noisy_ring.png", dpi=120)
    plt.close(fig)
    lines = ["## Noise: the phase model of a ring of 30", "",
             f"`run_noisy_ensemble(30, {samples}, Gamma = -sin(psi - 0.3 pi), eps = 0.4, "
             f"omega = 1.1, t_max = {t_max:g})`, averages after t_max / 4 "
             "(docs/guide/phase-model.md, \"Observables\"); `locked`: no slip in the last "
             "quarter of the window; the last column is the share of samples whose final "
             "winding number is non-zero.", "",
             "| D | mean cos psi | order parameter | slips / link / time | locked | final n != 0 |",
             "|---|---|---|---|---|---|"]
    lines += [f"| {d:g} | {c:.4f} | {r:.4f} | {p:.3g} | {lk:.2f} | {tw:.2f} |"
              for d, c, r, p, lk, tw in rows]
    lost = [r[0] for r in rows if r[4] < 0.5]
    kept = [r[0] for r in rows if r[4] >= 0.5 and (not lost or r[0] < lost[0])]
    if lost and kept:
        RESULTS["phase_model_loss"] = (max(kept), lost[0])
        lines += ["", f"Metachronal order (locked states, no slips) is lost between D = "
                  f"{max(kept):g} (locked share >= 1/2) and D = {lost[0]:g} (< 1/2)."]
    lines += ["", "![noisy ring](figures/robustness_noisy_ring.png)", ""]
    return lines


def section_disorder(quick: bool) -> list[str]:
    """Locking threshold of disordered open chains (phase model, exact criterion)."""
    from metachron.phase.disorder import (
        BRIDGE_SUP_MEAN,
        intrinsic_frequencies,
        locking_threshold,
    )
    from metachron.seeding import derive_seed

    sizes = [10, 20, 40, 80, 160] if not quick else [10, 40]
    n_real = 2000 if not quick else 200
    omega, spread = 1.1, 0.05
    lines = ["## Frequency disorder: locking threshold of open chains", "",
             "Phase model with Gamma = -A sin psi: an open chain locks iff K = eps omega A >= "
             "max_i |sum_{j<=i} (omega_j - mean omega)| (Strogatz & Mirollo 1988; checked "
             "sample by sample by tests/test_phase_robust.py). The locking threshold in eps for "
             f"A = 1 is that maximum over omega; {n_real} realisations per size (s = {spread}, "
             "omega = 1.1).", "",
             "| N_c | mean eps threshold | per omega s sqrt(N_c) | limit |", "|---|---|---|---|"]
    for n in sizes:
        w = np.stack([intrinsic_frequencies(derive_seed(3, n, "open", k), n, omega, spread)
                      for k in range(n_real)])
        th = locking_threshold(w)
        lines.append(f"| {n} | {float(np.mean(th)) / omega:.4f} | "
                     f"{float(np.mean(th)) / (omega * spread * math.sqrt(n)):.4f} | "
                     f"{BRIDGE_SUP_MEAN:.4f} |")
    lines += ["", "The simulation's threshold (20 realisations per point) is in the next "
              "section (benchmarks/robustness_simulation.py).", ""]
    return lines


def section_asymmetry(quick: bool) -> list[str]:
    """Direction share and synchronization time under asymmetric coupling (phase model)."""
    import matplotlib.pyplot as plt

    from metachron.phase.coupling_function import CouplingFunction
    from metachron.phase.phase_model import run_phase_model_ensemble
    from metachron.phase.synchronization import scaling_exponent, synchronization_times
    from metachron.statistics import wilson_interval

    paper = CouplingFunction.sinusoidal(1.0, -0.3 * math.pi)
    values = [-0.3, -0.2, -0.1, -0.05, 0.0, 0.05, 0.1, 0.2, 0.3] if not quick else [-0.2, 0.2]
    samples = 200 if not quick else 20
    shares = []
    for a in values:
        ds = run_phase_model_ensemble(12, samples, paper, seed=7, asymmetry=a, t_max=5000.0)
        q = ds["winding"].values
        pos, tot = int(np.sum(q > 0)), int(np.sum(q != 0))
        shares.append((a, pos, tot, *wilson_interval(pos, tot)))
    sine = CouplingFunction.sinusoidal(1.0, 0.0)
    sizes = np.array([16, 32, 64, 128] if not quick else [16, 32])
    sync = {}
    for a in (0.0, 0.3):
        sync[a] = np.array([np.mean(synchronization_times(int(n), 16, sine, seed=1,
                                                          asymmetry=a)[1]) for n in sizes])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(8, 3.2))
    ax1.errorbar([s[0] for s in shares], [s[1] / s[2] for s in shares],
                 yerr=[[s[1] / s[2] - s[3] for s in shares], [s[4] - s[1] / s[2] for s in shares]],
                 fmt="o")
    ax1.axhline(0.5, color="k", lw=0.5)
    ax1.set(xlabel="asymmetry a", ylabel="share of n > 0 among n != 0", title="ring of 12")
    for a, t in sync.items():
        ax2.loglog(sizes, t, "o-", label=f"a = {a}")
    ax2.set(xlabel="N_c", ylabel="time to R >= 0.9", title="open chain, Gamma = -sin psi")
    ax2.legend()
    fig.tight_layout()
    fig.savefig(FIGURES / "robustness_asymmetry.png", dpi=120)
    plt.close(fig)
    lines = ["## Asymmetric coupling", "",
             f"Direction share: rings of 12, paper's Gamma, {samples} samples (seed 7), the share "
             "of n > 0 among the metachronal final states (n != 0), with 95 % Wilson bounds.", "",
             "| a | n > 0 | n != 0 | share | 95 % interval |", "|---|---|---|---|---|"]
    lines += [f"| {a:g} | {p} | {t} | {p / t:.3f} | [{lo:.3f}, {hi:.3f}] |"
              for a, p, t, lo, hi in shares]
    lines += ["", "Synchronization time (Hickey, Golestanian & Vilfan 2023): open chains, Gamma = "
              "-sin psi, mean over 16 samples of the first time the Kuramoto order parameter "
              "reaches 0.9.", "", "| N_c | " + " | ".join(f"a = {a}" for a in sync) + " |",
              "|---|" + "---|" * len(sync)]
    for i, n in enumerate(sizes):
        lines.append(f"| {n} | " + " | ".join(f"{sync[a][i]:.1f}" for a in sync) + " |")
    lines.append("| exponent | " + " | ".join(f"{scaling_exponent(sizes, sync[a]):.2f}"
                                             for a in sync) + " |")
    lines += ["", "![asymmetry](figures/robustness_asymmetry.png)", ""]
    return lines


#: The blocks that other generators write into this page (benchmarks/robustness_noise.py,
#: benchmarks/robustness_simulation.py), by the section they follow: a regeneration of this
#: page keeps them as they are.
KEPT_BLOCKS = {"simulated_ring": "noise-simulation", "disorder": "simulation-disorder",
               "asymmetry": "simulation-asymmetry"}


def kept_block(old_page: str, name: str) -> list[str]:
    """The lines of ``old_page`` from ``<!-- NAME:start -->`` to ``<!-- NAME:end -->``, the
    markers included, and an empty line after; no lines if the page has no such block."""
    start, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    i, j = old_page.find(start), old_page.find(end)
    if i < 0 or j < i:
        return []
    return [*old_page[i:j + len(end)].split("\n"), ""]


SECTIONS = {"phase_diffusion": section_phase_diffusion, "noisy_ring": section_noisy_ring,
            "simulated_ring": section_simulated_ring,
            "disorder": section_disorder, "asymmetry": section_asymmetry}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="fewer samples (smoke run)")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "robustness.md")
    args = parser.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    FIGURES.mkdir(parents=True, exist_ok=True)
    lines = ["# Robustness: noise, frequency disorder and asymmetric coupling", "",
             "Generated by `PYTHONPATH=src python benchmarks/robustness.py` (issue 17, sec. 5); "
             "the models are defined in docs/guide/robustness-model.md (simulation) and "
             "docs/guide/phase-model.md (phase model).", ""]
    old_page = args.out.read_text() if args.out.exists() else ""
    timings = []
    for name, section in SECTIONS.items():
        t0 = time.time()
        lines += section(args.quick)
        timings.append(f"{name} {time.time() - t0:.0f} s")
        print(timings[-1], flush=True)
        if name in KEPT_BLOCKS:
            lines += kept_block(old_page, KEPT_BLOCKS[name])
    lines += ["## Not measured", "",
              "- The simulation's side of noise, disorder and asymmetry is in the blocks that "
              "benchmarks/robustness_noise.py and benchmarks/robustness_simulation.py write "
              "into this page; not measured there: disorder thresholds of chains longer than "
              "50 or at other spreads s, and direction shares of rings other than 30.", "",
              f"Run time of this page's sections: {', '.join(timings)}.", ""]
    args.out.write_text("\n".join(lines))


if __name__ == "__main__":
    main()
