"""Noisy ring of 30: time in twisted states and phase slips against D, simulation and phase model.

Rewrites only the block between ``<!-- noise-simulation:start -->`` and
``<!-- noise-simulation:end -->`` of docs/robustness.md (inserted before its "Frequency
disorder" section the first time), and draws docs/figures/robustness_noise_simulation.png.
Run from the repository root::

    PYTHONPATH=src nice -n 10 python benchmarks/robustness_noise.py          # the measurement
    PYTHONPATH=src python benchmarks/robustness_noise.py --quick             # a smoke run

Each simulated sample and each phase-model point is cached as JSON in
``.cache/robustness_noise/`` (``--cache``), so an interrupted run resumes; delete the folder to
measure again. The observables are those of ``metachron analyze`` on a noisy run
(:mod:`metachron.observables.noisy`), applied to the simulation's delays and to the phase
model's phase differences alike.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
START, END = "<!-- noise-simulation:start -->", "<!-- noise-simulation:end -->"
FIGURE = "figures/robustness_noise_simulation.png"
N_FLAGELLA = 30
#: The full measurement: noise intensities D of Eq. 1, samples per D, horizon, time step.
#: (At D = 0.3 a ring of 30 blew up at dt = 4e-3 by t = 36. From D = 0.05 the highest bin of
#: the spectrum of the run's last quarter is the noise's red band, at omega ~ 0.5-0.75; the
#: beat frequency is then the prewhitened spectrum's peak, metachron.observables.frequency.)
FULL = {"noises": (0.003, 0.01, 0.015, 0.02, 0.03, 0.05), "samples": 4, "t_end": 400.0,
        "dt": 4e-3, "phase_samples": 16}
#: A simulated sample whose measured beat frequency is below this is not analysable (the
#: coupled ring beats at omega ~ 4.4-5.6; below ~3 the spectrum holds the noise's red band).
#: A guard: since the prewhitened peak, no sample up to D = 0.05 falls below it.
OMEGA_FLOOR = 2.5
QUICK = {"noises": (0.01, 0.05), "samples": 1, "t_end": 40.0, "dt": 4e-3, "phase_samples": 4}
#: Phase model of docs/robustness.md's "Noise: the phase model of a ring of 30".
PHASE_EPS, PHASE_OMEGA, PHASE_ALPHA = 0.4, 1.1, -0.3 * math.pi
#: Cadence of the phase model's recorded phases (time units).
PHASE_RECORD = 0.05


def measured_dtheta_ratio(page: str) -> float:
    """Mean ``D_theta / D`` of the table "Phase diffusion of an isolated flagellum" of the page."""
    section = page.split("## Phase diffusion of an isolated flagellum", 1)
    if len(section) != 2:
        raise SystemExit("docs/robustness.md has no 'Phase diffusion' section: run "
                         "benchmarks/robustness.py first (it measures D_theta)")
    rows = re.findall(r"^\| [0-9.e+-]+ \| [0-9.e+-]+ \| [0-9.e+-]+ \| ([0-9.]+) \|",
                      section[1].split("\n## ", 1)[0], flags=re.M)
    if not rows:
        raise SystemExit("no D_theta / D column found in docs/robustness.md")
    return float(np.mean([float(r) for r in rows]))


def cached(path: Path, compute: Any) -> dict[str, Any]:
    """``compute()`` once; its JSON result is kept in ``path``."""
    if path.exists():
        result: dict[str, Any] = json.loads(path.read_text())
        return result
    t0 = time.time()
    result = compute()
    result["wall_seconds"] = time.time() - t0
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=1))
    tmp.replace(path)
    print(f"{path.name}: {result['wall_seconds']:.0f} s", flush=True)
    return result


def simulated_sample(noise: float, k: int, t_end: float, dt: float) -> dict[str, Any]:
    """Eq. 1 for the ring of 30, sample ``k``, then ``metachron analyze``'s noisy observables."""
    from metachron.errors import MetachronError
    from metachron.observables import analyze
    from metachron.observables.noisy import analyze_noisy
    from metachron.params import ModelParams
    from metachron.seeding import derive_seed
    from metachron.simulate import simulate

    seed = derive_seed(0, N_FLAGELLA, "periodic", k)
    params = ModelParams(n_flagella=N_FLAGELLA, bc="periodic", noise=noise, seed=seed)
    try:
        ds = simulate(params, t_end, scheme="sbdf2", dt=dt).to_dataset()
        result = analyze(ds)
        obs = analyze_noisy(ds, result.delays["time"].values, result.delays.values, result.omega)
    except MetachronError as exc:  # a blow-up or an unmeasurable beat: counted, not averaged
        return {"noise": noise, "sample": k, "seed": seed, "failed": str(exc)}
    return {"noise": noise, "sample": k, "seed": seed, "omega": result.omega, **obs.to_dict()}


def phase_model_point(noise: float, n_samples: int, t_end: float) -> dict[str, Any]:
    """The phase model of the ring of 30 with phase noise ``noise``, recorded every
    :data:`PHASE_RECORD`, through the same observables (``psi_j = theta_{j+1} - theta_j``)."""
    from metachron.angles import wrap_phase
    from metachron.observables.noisy import BURN_FRACTION, noisy_observables
    from metachron.phase.coupling_function import CouplingFunction
    from metachron.phase.disorder import noise_key
    from metachron.phase.phase_model import links_from_theta, sample_seeds
    from metachron.phase.stochastic import NoisyModel, advance, noisy_time_step, start_state
    from metachron.seeding import initial_phases

    gamma = CouplingFunction.sinusoidal(1.0, PHASE_ALPHA)
    _, seeds = sample_seeds(0, N_FLAGELLA, "periodic", n_samples)
    dt = noisy_time_step(gamma, PHASE_EPS, PHASE_OMEGA, noise)
    every = max(1, round(PHASE_RECORD / dt))
    dt = PHASE_RECORD / every  # a whole number of steps per record
    n_records = math.ceil(t_end / PHASE_RECORD)
    model = NoisyModel(gamma=gamma, eps=PHASE_EPS, omega=PHASE_OMEGA, bc="periodic",
                       noise=noise, asymmetry=0.0,
                       detuning=np.zeros((n_samples, N_FLAGELLA)),
                       keys=np.stack([noise_key(int(s)) for s in seeds]), dt=dt,
                       burn_steps=0, total_steps=n_records * every)
    state = start_state(np.stack([initial_phases(int(s), N_FLAGELLA) for s in seeds]),
                        "periodic")
    phis = [state.phi]
    for _ in range(n_records):
        state = advance(model, state, every)
        phis.append(state.phi)
    times = PHASE_RECORD * np.arange(n_records + 1)
    phi = np.stack(phis, axis=1)  # (samples, time, N_c), rotating frame
    burn = BURN_FRACTION * t_end
    out = []
    for s in range(n_samples):
        theta = phi[s] + PHASE_OMEGA * times[:, None]
        tau = wrap_phase(links_from_theta(theta, "periodic")) / PHASE_OMEGA
        obs = noisy_observables(times, tau, PHASE_OMEGA, "periodic", t_burn=burn,
                                burn_in=burn, theta_times=times, theta=theta)
        out.append(obs.to_dict())
    return {"noise": noise, "dt": dt, "samples": out}


def _mean(rows: list[dict[str, Any]], key: str) -> float:
    values = [r[key] for r in rows if r[key] is not None]
    return float(np.mean(values)) if values else math.nan


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Sample means of the observables, and the locked share (no slip while analysed)."""
    labels = sorted(r["state_label"] for r in rows)
    return {"labels": ", ".join(f"{lab} x{labels.count(lab)}" for lab in dict.fromkeys(labels)),
            "twisted": _mean(rows, "twisted_share"),
            "max_n": max((abs(int(k[2:])) for r in rows for k in r["time_fraction"]
                          if k.startswith("n=")), default=0),
            "slips": _mean(rows, "phase_slip_rate"),
            "order": _mean(rows, "order_parameter"), "cos": _mean(rows, "mean_cos_psi"),
            "share": _mean(rows, "state_share"), "corr": _mean(rows, "correlation_length"),
            "locked": float(np.mean([r["slips"] == 0 for r in rows])) if rows else math.nan}


def loss_of_order(noises: list[float], locked: list[float]) -> tuple[float, float] | None:
    """``(last D with locked share >= 1/2, first D with < 1/2)``, if order is lost in range."""
    lost = [d for d, lk in zip(noises, locked, strict=True) if lk < 0.5]
    kept = [d for d, lk in zip(noises, locked, strict=True) if lk >= 0.5 and (not lost
                                                                             or d < lost[0])]
    return (max(kept), lost[0]) if lost and kept else None


def draw(noises: list[float], sim: list[dict[str, Any]], phase: list[dict[str, Any]],
         path: Path) -> None:
    """Twisted-state share, slip rate and mean cos psi against D, both models."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    fig, (ax1, ax2, ax3) = plt.subplots(1, 3, figsize=(11, 3.2))
    for label, rows, style in (("simulation", sim, "o-"), ("phase model", phase, "s--")):
        # a D without analysable samples is NaN: a gap in the curve
        ax1.plot(noises, [r["twisted"] for r in rows], style, label=label)
        ax2.plot(noises, [max(r["slips"], 1e-7) for r in rows], style, label=label)
        ax3.plot(noises, [r["cos"] for r in rows], style, label=label)
    ax1.set(xscale="log", xlabel="noise intensity D of Eq. 1", ylabel="time share with n != 0",
            title=f"ring of {N_FLAGELLA}", ylim=(-0.02, 1.02))
    ax2.set(xscale="log", yscale="log", xlabel="noise intensity D of Eq. 1",
            ylabel="slips per pair per unit time", title="phase slips (1e-7: none)")
    ax3.set(xscale="log", xlabel="noise intensity D of Eq. 1", ylabel="mean cos psi",
            title="neighbour coherence", ylim=(-0.05, 1.05))
    for ax in (ax1, ax2, ax3):
        ax.xaxis.set_minor_formatter(NullFormatter())  # the log axis' minor labels overlap
    ax1.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


DEFINITIONS = """## Observables of a noisy run: definitions

`metachron analyze RUN.nc --json` reports these on a run with noise D > 0 (or on any run with
`--noisy`), as time averages over the analysed stretch from the run's start plus `--burn-in`
(default: a quarter of its duration) to its end (module `metachron.observables.noisy`), from
the delays tau_j(t) of Eq. 5 at every recorded frame and the wrapped phase differences
psi_j(t) = omega tau_j(t) in (-pi, pi]:

- `time_fraction`: the share of the analysed samples in each instantaneous state. Ring: keyed
  `n=<n>` by the instantaneous winding number n(t) = round(sum_j psi_j(t) / 2 pi) (Eq. 7);
  it changes only when some psi_j crosses pi. Open chain: `in-phase`, `metachronal`,
  `chevron@<k>` (the second domain starts at pair k: the chevron position) or
  `unsynchronized`, from the state rule of `analyze` (neutral band `tol_phase`) applied to
  the beat-averaged delays (two moving averages over one beat period, as in the convergence
  criterion, of psi_j unwrapped in time: without them the signs of the near-zero delays
  around a chevron's interface flip with the noise).
- `state`, `state_label`, `state_share`: the dominant key of `time_fraction`, its share, and
  its state (ring: `in-phase` for n = 0, `metachronal` otherwise; an incoherent ring also has
  n = 0 most of the time, so read `state` with the order parameter and the slip rate);
  `twisted_share` (ring): the share with n != 0. The convergence-based state of a quiet run
  moves to `steady_state`.
- `phase_slip_rate`: slips per pair per unit time, from the free-end phases theta_j(t)
  (below), continuous in time: a slip of pair j is counted each time Psi_j = theta_{j+1} -
  theta_j has moved by 2 pi, either way, from its value at the last counted slip (at the
  burn-in to start with), the noisy phase model's rule, so jitter about psi = pi is not
  counted; rate = all slips / (pairs x analysed time); `slips` is their number. (Not from
  tau_j: where a pair's two waveforms differ, as at an open chain's ends, the minimum of
  Eq. 5 hops by up to +-pi between frames, and unwrapping the hops counts spurious slips.)
- `order_parameter`: time average of the Kuramoto |(1/N_c) sum_j exp(i theta_j)|, with theta_j
  the phase of flagellum j's free-end displacement h_j(L, t) demodulated at the beat frequency
  (the carpet analysis's phase, docs/guide/carpets.md). `mean_cos_psi`: time average of
  mean_j cos psi_j.
- `correlation_length`: with delta_j = tau_j - <tau>_j (mean over pairs at each sample),
  C(r) = <delta_j delta_{j+r}> / <delta_j^2> over the samples and the pairs (ring: j + r
  modulo N_c; lags up to half the pairs); the lag, in flagellum spacings, at which C first
  falls below 1/e, interpolated linearly between integer lags; `null` if it does not within
  half the array or tau_j does not vary along it.
"""


def block(params: dict[str, Any], ratio: float, noises: list[float],
          sim: list[dict[str, Any]], phase: list[dict[str, Any]], counts: list[int],
          failed: list[str], wall: float, quick: bool,
          omegas: tuple[float, float]) -> list[str]:
    """The page's block between the markers."""
    t_end, samples = params["t_end"], params["samples"]
    command = ("PYTHONPATH=src nice -n 10 python benchmarks/robustness_noise.py"
               + (" --quick" if quick else ""))
    lines = [START, DEFINITIONS,
             f"## Noise: simulation beside the phase model, ring of {N_FLAGELLA}", "",
             f"Generated by `{command}` ({wall / 60:.0f} min of computation on a shared 2-core "
             "VM, from cached samples if any). Simulation: Eq. 1, ring of 30, paper's "
             f"parameters, `noise = D`, SBDF2, dt = {params['dt']:g}, t_end = {t_end:g}, "
             f"{samples} samples per D (seeds `derive_seed(0, 30, 'periodic', k)`), analysed by "
             "`metachron analyze`'s noisy observables after a burn-in of t_end / 4. Phase model: "
             "the ring of 30 of the section \"Noise: the phase model of a ring of 30\" (Gamma = "
             f"-sin(psi - 0.3 pi), eps = {PHASE_EPS}, omega = {PHASE_OMEGA}) with its phase "
             f"noise set to the measured D_theta = {ratio:.3f} D of an isolated flagellum "
             f"(section \"Phase diffusion\"), {params['phase_samples']} samples, the same "
             "t_end and burn-in, its phases recorded every 0.05 and put through the same "
             "observables (psi_j = theta_{j+1} - theta_j). `twisted`: time share with winding "
             "number n != 0; `slips`: per pair per unit time; `locked`: share of samples "
             "without any slip in the analysed stretch; `share`: mean share of the dominant "
             "state; `R`: order parameter; `xi`: correlation length of tau_j (flagellum "
             "spacings); `dominant sim`: each simulated sample's dominant state with its "
             f"count. The samples' beat frequencies: omega = {omegas[0]:.2f}-{omegas[1]:.2f}. "
             "From D = 0.05 the highest bin of the spectrum of the run's last quarter is the "
             "noise's red band (omega 0.3-3); the beat frequency is then taken at the peak of "
             "the prewhitened spectrum (power x omega^2, the time derivative's: "
             "`metachron.observables.frequency`), without which every sample at D = 0.05 "
             "measured omega = 0.55-0.75. A simulated sample whose measured beat frequency is "
             f"still below {OMEGA_FLOOR:g} would not be analysed (its spectral peak the noise's, "
             "the delays of Eq. 5 searched over that period meaningless) and would be listed "
             "below.", "",
             "| D | D_theta | twisted sim | twisted phase | slips sim | slips phase | locked sim "
             "| locked phase | share sim | R sim | mean cos psi sim | mean cos psi phase | xi sim "
             "| samples sim | dominant sim |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for d, s, p, n in zip(noises, sim, phase, counts, strict=True):
        if n == 0:
            lines.append(f"| {d:g} | {ratio * d:.3g} | - | {p['twisted']:.2f} | - | "
                         f"{p['slips']:.3g} | - | {p['locked']:.2f} | - | - | - | "
                         f"{p['cos']:.3f} | - | 0 | not analysable |")
            continue
        lines.append(f"| {d:g} | {ratio * d:.3g} | {s['twisted']:.2f} | {p['twisted']:.2f} | "
                     f"{s['slips']:.3g} | {p['slips']:.3g} | {s['locked']:.2f} | "
                     f"{p['locked']:.2f} | {s['share']:.2f} | {s['order']:.3f} | "
                     f"{s['cos']:.3f} | {p['cos']:.3f} | {s['corr']:.2g} | {n} | "
                     f"{s['labels']} |")
    lines.append("")
    for name, rows in (("simulation", sim), ("phase model", phase)):
        loss = loss_of_order(noises, [r["locked"] for r in rows])
        if loss is None:
            verdict = ("keeps its order over the whole range" if rows[-1]["locked"] >= 0.5
                       else "has lost its order already at the smallest D measured")
            lines.append(f"- {name}: by the locked share (>= 1/2: metachronal order kept), it "
                         f"{verdict}.")
        else:
            lines.append(f"- {name}: metachronal order (locked share >= 1/2) is lost between "
                         f"D = {loss[0]:g} and D = {loss[1]:g} (D_theta = {ratio * loss[0]:.3g} "
                         f"to {ratio * loss[1]:.3g}).")
    incoherent = [(d, r["max_n"]) for d, r in zip(noises, sim, strict=True) if r["cos"] < 0.5]
    if incoherent:
        lines.append(f"- simulation at D = {', '.join(f'{d:g}' for d, _ in incoherent)}: mean "
                     "cos psi < 0.5, the neighbours are nearly incoherent; its time share with "
                     "n != 0 there is that of a winding number wandering over many values "
                     f"(|n| up to {', '.join(str(m) for _, m in incoherent)}), not metachronal "
                     "order.")
    lines += [f"- simulated samples that failed (not averaged): {len(failed)}"
              + "".join(f"\n  - {f}" for f in failed)]
    lines += ["", "The two models share the noise through D_theta only: the phase model's "
              "Gamma is the paper's sinusoid (not the reduced one) and its omega = 1.1 is the "
              "isolated beat's, while the coupled simulation beats at its measured omega; the "
              "slip rates are per unit time of Eq. 1 in both.", "",
              f"![noise, simulation and phase model]({FIGURE})", "", END]
    return lines


def write_block(page_path: Path, lines: list[str]) -> None:
    """Replace the marked block of the page, or insert it before "Frequency disorder"."""
    page = page_path.read_text()
    text = "\n".join(lines)
    if START in page and END in page:
        head, rest = page.split(START, 1)
        page = head + text + rest.split(END, 1)[1]
    else:
        anchor = "## Frequency disorder"
        if anchor not in page:
            raise SystemExit(f"{page_path} has neither the markers nor '{anchor}'")
        head, rest = page.split(anchor, 1)
        page = head + text + "\n\n" + anchor + rest
    page_path.write_text(page)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="two D values, one sample (smoke)")
    parser.add_argument("--cache", type=Path, default=ROOT / ".cache" / "robustness_noise")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "robustness.md")
    args = parser.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    params = QUICK if args.quick else FULL
    cache = args.cache / ("quick" if args.quick else "full")
    ratio = measured_dtheta_ratio(args.out.read_text())
    noises = [float(d) for d in params["noises"]]
    sim, phase, counts, failed, wall = [], [], [], [], 0.0
    analysed: list[dict[str, Any]] = []
    for d in noises:
        point = cached(cache / f"phase_D{d:g}.json",
                       lambda d=d: phase_model_point(ratio * d, params["phase_samples"],
                                                     params["t_end"]))
        wall += point["wall_seconds"]
        phase.append(summarize(point["samples"]))
    for d in noises:
        rows = []
        for k in range(params["samples"]):
            row = cached(cache / f"sim_D{d:g}_k{k}.json",
                         lambda d=d, k=k: simulated_sample(d, k, params["t_end"], params["dt"]))
            wall += row["wall_seconds"]
            rows.append(row)
        for r in rows:
            if "failed" not in r and r["omega"] < OMEGA_FLOOR:
                r["failed"] = (f"measured beat frequency omega = {r['omega']:.3g} < "
                               f"{OMEGA_FLOOR:g}: the spectral peak is not the beat")
        ok = [r for r in rows if "failed" not in r]
        analysed += ok
        failed += [f"D = {d:g}, sample {r['sample']}: {r['failed']}" for r in rows
                   if "failed" in r]
        sim.append(summarize(ok))
        counts.append(len(ok))
    figure = args.out.parent / FIGURE
    figure.parent.mkdir(parents=True, exist_ok=True)
    draw(noises, sim, phase, figure)
    measured = [r["omega"] for r in analysed] or [math.nan]
    write_block(args.out, block(params, ratio, noises, sim, phase, counts, failed, wall,
                                args.quick, (min(measured), max(measured))))


if __name__ == "__main__":
    main()
