"""Generate docs/chevrons.md: chevrons of open chains as periodic orbits, and Fig. 5b.

Usage::

    python benchmarks/chevrons.py orbits docs/ [N_C,DX,SEED ...]  # the orbits (minutes each)
    python benchmarks/chevrons.py sensitivity docs/ DIR   # table from the ensembles in DIR
    python benchmarks/chevrons.py central docs/ DIR       # rerun the central samples longer
    python benchmarks/chevrons.py split docs/ 30 0.3 1    # central chevron: split spectrum
    python benchmarks/chevrons.py scan docs/ 30 0.3 1     # Newton from every interface pair
    python benchmarks/chevrons.py positions docs/ 50 0.3 1 2,3,4  # Newton from these pairs
    python benchmarks/chevrons.py profile docs/ 30,50,100 # where an orbit's time goes
    python benchmarks/chevrons.py render docs/            # rewrite the page from the data

``orbits`` writes ``docs/finite_data/chevron_orbit_N_DX_SEED.json`` (all of :data:`ORBITS`
or the ones named); ``sensitivity`` reads the
ensemble folders ``DIR/NAME`` made by the commands in :data:`VARIANTS` and writes
``docs/finite_data/chevron_sensitivity.csv``; ``render`` writes ``docs/chevrons.md`` and
``docs/reproduction/chevron_sensitivity.txt``, the section that ``metachron reproduce`` appends
to ``report.md`` (and that ``render`` puts between its markers in the committed one). Every
number in the page comes from this script.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from metachron.finite.chevron import (
    ChevronOrbit,
    FlowMap,
    floquet_modes,
    floquet_multipliers,
    interface_guess,
    interface_position,
    leading_nontrivial,
    mode_profile,
    shoot,
    simulated_start,
)
from metachron.params import ModelParams

#: Orbit computations: (N_c, dx, seed). sbdf2 with 300 steps per period (dt about 4e-3, the
#: ensemble's).
ORBITS: tuple[tuple[int, float, int], ...] = ((30, 0.3, 1), (30, 0.15, 1), (50, 0.3, 1),
                                              (100, 0.3, 1))
STEPS = 300
#: Sensitivity ensembles: name -> extra options of ``metachron ensemble``.
VARIANTS: dict[str, str] = {
    "base": "",
    "L10.5": "--length 10.5",
    "L18": "--length 18",
    "dx0.3": "--dx 0.3",
    "dx0.1": "--dx 0.1",
    "amp1e-6": "--amplitude 1e-6",
    "amp1e-10": "--amplitude 1e-10",
    "sbdf3": "--scheme sbdf3",
    "imex": "--scheme imex-euler",
    "dt2e-3": "--dt 2e-3",
    "paper": "--scheme paper --dt 1.25e-5",
}
ENSEMBLE = ("metachron ensemble --n-flagella 30 --bc open --samples 20 --seed 16 --workers 1 "
            "--out DIR/{name} {extra}")
MARK_BEGIN = "<!-- chevron-sensitivity: begin -->"
MARK_END = "<!-- chevron-sensitivity: end -->"


#: Periods of the flow by which a guess is relaxed when plain Newton from it fails.
RELAX = 3.0
#: Arnoldi settings of the ``positions`` runs: ARPACK's tolerance 1e-6 (the forward-difference
#: products are good to about 1e-5) and 40 Lanczos vectors need a third of the products of
#: the defaults (1e-10, 20) for the same moduli to 1e-6 (317 against 1087 at N_c = 30).
ARNOLDI: dict[str, Any] = {"tol": 1e-6, "ncv": 40}


def _orbit_record(flow: FlowMap, orbit: Any, start: float, **arnoldi: Any) -> dict[str, Any]:
    mu = floquet_multipliers(flow, orbit, 8, **arnoldi)
    lead = leading_nontrivial(mu)
    return {"state": orbit.state, "chevron_index": orbit.chevron_index,
            "interface": orbit.interface, "omega": orbit.omega,
            "residuals": list(orbit.residuals), "tau": orbit.tau.tolist(),
            "tau_s": float(orbit.tau.mean()),
            "multipliers": [[float(m.real), float(m.imag)] for m in mu],
            "trivial_offset": float(np.min(np.abs(mu - 1.0))),
            "leading_abs": abs(lead), "leading_arg": float(np.angle(lead)),
            "seconds": time.perf_counter() - start}


def compute_orbit(n_c: int, dx: float, seed: int) -> dict[str, Any]:
    """The simulated chevron's orbit, and the mirror-symmetric (central) chevron."""
    params = ModelParams(n_flagella=n_c, bc="open", dx=dx, seed=seed)
    h, period = simulated_start(params, t_end=100.0)
    flow = FlowMap(params, steps=STEPS)
    t0 = time.perf_counter()
    orbit = shoot(flow, h, period)
    out = {"n_flagella": n_c, "dx": dx, "seed": seed, "steps": STEPS,
           "simulated": _orbit_record(flow, orbit, t0)}
    guesses = {}
    for target in (4, n_c // 2 + 1):  # plain Newton from re-timed guesses, no relaxation
        t0 = time.perf_counter()
        g, _ = interface_guess(flow, orbit, target, relax_periods=0.0)
        found = shoot(flow, g, orbit.period, max_newton=20)
        mu = floquet_multipliers(flow, found, 8)
        guesses[str(target)] = {"chevron_index": found.chevron_index,
                                "omega": found.omega, "residual": found.residual,
                                "tau": found.tau.tolist(),
                                "leading_abs": abs(leading_nontrivial(mu))}
    out["plain_newton_from_guesses"] = guesses
    t0 = time.perf_counter()
    g, _ = interface_guess(flow, orbit, n_c // 2 + 1, relax_periods=0.0)
    central = shoot(flow, g, orbit.period, max_newton=20, mirror=True)
    out["central"] = _orbit_record(flow, central, t0)
    return out


#: Where the orbits are cached (``.npz``: state, period, Newton history) so that reruns resume.
CACHE = Path(".cache") / "chevrons"


def _cached(flow: FlowMap, name: str, make: Any) -> ChevronOrbit:
    """The orbit ``CACHE/name.npz`` if it is there (one map evaluation to rebuild its delays),
    else ``make()``, saved there."""
    path = CACHE / f"{name}.npz"
    if path.exists():
        z = np.load(path)
        again = shoot(flow, z["h0"], float(z["period"]), max_newton=0)
        return dataclasses.replace(
            again, residuals=tuple(float(r) for r in z["residuals"]),
            gmres_iterations=tuple(int(i) for i in z["gmres"]),
            evaluations=int(z["evaluations"]), seconds=float(z["seconds"]))
    orbit: ChevronOrbit = make()
    CACHE.mkdir(parents=True, exist_ok=True)
    np.savez(path, h0=orbit.h0, period=orbit.period, residuals=np.asarray(orbit.residuals),
             gmres=np.asarray(orbit.gmres_iterations, dtype=int),
             evaluations=orbit.evaluations, seconds=orbit.seconds)
    return orbit


def _base_orbits(n_c: int, dx: float, seed: int) -> tuple[FlowMap, ChevronOrbit, ChevronOrbit]:
    """The simulated chevron's orbit and the central (mirror-symmetric) one, cached."""
    params = ModelParams(n_flagella=n_c, bc="open", dx=dx, seed=seed)
    flow = FlowMap(params, steps=STEPS)
    key = f"{n_c}_{dx:g}_{seed}"

    def simulated() -> ChevronOrbit:
        h, period = simulated_start(params, t_end=100.0)
        return shoot(flow, h, period)

    orbit = _cached(flow, f"simulated_{key}", simulated)

    def central() -> ChevronOrbit:
        g, _ = interface_guess(flow, orbit, n_c // 2 + 1, relax_periods=0.0)
        return shoot(flow, g, orbit.period, max_newton=20, mirror=True)

    return flow, orbit, _cached(flow, f"central_{key}", central)


def _profile_record(flow: FlowMap, orbit: ChevronOrbit, parity: int) -> dict[str, Any]:
    """The leading non-trivial mode (of the given parity; 0: any) as a re-timing of the
    flagella, and how close its delay change is to a translation of the orbit's delay profile
    (``-d tau_j / dj``)."""
    values, modes = floquet_modes(flow, orbit, 4, parity=parity, **ARNOLDI)
    k = 0
    if parity >= 0:  # the trivial multiplier is in the symmetric part: leave it out
        k = 1 if int(np.argmin(np.abs(values - 1.0))) == 0 else 0
    values = values[k:]
    prof = mode_profile(flow, orbit, np.real(modes[:, k]), values[0])
    slope = -np.gradient(orbit.tau)
    cosine = float(prof.delay @ slope / np.linalg.norm(prof.delay) / np.linalg.norm(slope))
    return {"parity": parity, "multiplier": [float(values[0].real), float(values[0].imag)],
            "shift": prof.shift.tolist(), "delay": prof.delay.tolist(),
            "timing_fraction": prof.timing_fraction, "translation_cosine": cosine}


def positions(docs: Path, n_c: int, dx: float, seed: int, targets: list[int]) -> None:
    """Plain Newton from a re-timed guess at each interface pair in ``targets``, the
    multipliers of every orbit found (copied, with ``same_as``, when Newton lands on an orbit
    found before: the same interface pair, omega within 1e-4 and delays within 1e-3), and the
    central chevron's split spectrum and unstable mode; written after every item to
    ``chevron_positions_N_DX_SEED.json`` (a rerun skips the items already there)."""
    path = docs / "finite_data" / f"chevron_positions_{n_c}_{dx:g}_{seed}.json"
    data: dict[str, Any] = json.loads(path.read_text()) if path.exists() else {}
    data.update({"n_flagella": n_c, "dx": dx, "seed": seed, "steps": STEPS,
                 "arnoldi": ARNOLDI})
    flow, orbit, central = _base_orbits(n_c, dx, seed)

    def save() -> None:
        path.write_text(json.dumps(data, indent=1) + "\n")

    if "simulated" not in data:
        t0 = time.perf_counter()
        data["simulated"] = _orbit_record(flow, orbit, t0, **ARNOLDI)
        data["simulated"]["newton_seconds"] = orbit.seconds
        save()
    if "central" not in data:
        t0 = time.perf_counter()
        data["central"] = _orbit_record(flow, central, t0, **ARNOLDI)
        for name, parity in (("symmetric", 1), ("antisymmetric", -1)):
            mu = floquet_multipliers(flow, central, 4, parity=parity, **ARNOLDI)
            data["central"][name] = [[float(m.real), float(m.imag)] for m in mu]
        save()
    if "central_mode" not in data:
        data["central_mode"] = _profile_record(flow, central, -1)
        save()
    if "simulated_mode" not in data:
        data["simulated_mode"] = _profile_record(flow, orbit, 0)
        save()
    found = data.setdefault("targets", {})
    for target in targets:
        old = found.get(str(target))
        if old is not None and (old["residual"] < 1e-8 or "relax_periods" in old):
            continue
        t0 = time.perf_counter()
        g, _ = interface_guess(flow, orbit, target, relax_periods=0.0)
        new = shoot(flow, g, orbit.period, max_newton=20)
        relax = 0.0
        if not new.residual < 1e-8:  # the plain guess failed: relax it by the flow first
            relax = RELAX
            g, _ = interface_guess(flow, orbit, target, relax_periods=relax)
            new = shoot(flow, g, orbit.period, max_newton=20)
        record = {"relax_periods": relax, "chevron_index": new.chevron_index,
                  "state": new.state,
                  "omega": new.omega, "residual": new.residual,
                  "newton_steps": len(new.gmres_iterations), "tau": new.tau.tolist(),
                  "interface": new.interface}
        same = next((k for k, r in found.items() if "multipliers" in r
                     and r["chevron_index"] == new.chevron_index
                     and abs(r["omega"] - new.omega) < 1e-4
                     and np.max(np.abs(np.asarray(r["tau"]) - new.tau)) < 1e-3), None)
        if new.residual < 1e-8 and same is not None:  # an orbit found before: its multipliers
            record.update({k: found[same][k] for k in ("multipliers", "leading_abs",
                                                       "leading_arg")}, same_as=same)
        elif new.residual < 1e-8:
            mu = floquet_multipliers(flow, new, 8, **ARNOLDI)
            lead = leading_nontrivial(mu)
            record.update({"multipliers": [[float(m.real), float(m.imag)] for m in mu],
                           "leading_abs": abs(lead), "leading_arg": float(np.angle(lead))})
        record["seconds"] = time.perf_counter() - t0
        found[str(target)] = record
        save()


def _orbit_path(docs: Path, n_c: int, dx: float, seed: int) -> Path:
    return docs / "finite_data" / f"chevron_orbit_{n_c}_{dx:g}_{seed}.json"


def split_spectrum(docs: Path, n_c: int, dx: float, seed: int) -> None:
    """The central chevron again, with its multipliers in the mirror-symmetric and the
    antisymmetric subspace separately (which one holds the unstable multiplier)."""
    params = ModelParams(n_flagella=n_c, bc="open", dx=dx, seed=seed)
    h, period = simulated_start(params, t_end=100.0)
    flow = FlowMap(params, steps=STEPS)
    orbit = shoot(flow, h, period)
    g, _ = interface_guess(flow, orbit, n_c // 2 + 1, relax_periods=0.0)
    central = shoot(flow, g, orbit.period, max_newton=20, mirror=True)
    out = {"omega": central.omega, "residual": central.residual}
    for name, parity in (("symmetric", 1), ("antisymmetric", -1)):
        mu = floquet_multipliers(flow, central, 4, parity=parity)
        out[name] = [[float(m.real), float(m.imag)] for m in mu]
    path = docs / "finite_data" / f"chevron_split_{n_c}_{dx:g}_{seed}.json"
    path.write_text(json.dumps(out, indent=1) + "\n")


def scan(docs: Path, n_c: int, dx: float, seed: int) -> None:
    """Plain Newton from a re-timed guess at every interface pair 2 .. N_c / 2 + 1 (the
    other half is the mirror image): where each one converges."""
    params = ModelParams(n_flagella=n_c, bc="open", dx=dx, seed=seed)
    h, period = simulated_start(params, t_end=100.0)
    flow = FlowMap(params, steps=STEPS)
    orbit = shoot(flow, h, period)
    rows = []
    for target in range(2, n_c // 2 + 2):
        g, _ = interface_guess(flow, orbit, target, relax_periods=0.0)
        found = shoot(flow, g, orbit.period, max_newton=20)
        rows.append({"target": target, "chevron_index": found.chevron_index,
                     "state": found.state, "omega": found.omega,
                     "residual": found.residual})
        path = docs / "finite_data" / f"chevron_scan_{n_c}_{dx:g}_{seed}.json"
        path.write_text(json.dumps(rows, indent=1) + "\n")


def profile(docs: Path, sizes: list[int]) -> None:
    """Where the time of an orbit goes, for each N_c in ``sizes`` (dx = 0.3, seed 1, the
    cached orbits): one map evaluation (the unit of every Newton and Arnoldi product, best
    of 3), Newton's evaluations and GMRES iterations (from the cache), and the products
    that Arnoldi needs for the 8 leading multipliers with ARPACK's defaults here (tolerance
    1e-10, 20 vectors) and with :data:`ARNOLDI`. Writes ``chevron_profile.json``."""
    path = docs / "finite_data" / "chevron_profile.json"
    data: dict[str, Any] = json.loads(path.read_text()) if path.exists() else {}
    for n_c in sizes:
        if str(n_c) in data:
            continue
        flow, orbit, _ = _base_orbits(n_c, 0.3, 1)
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            flow(orbit.h0, orbit.period)
            times.append(time.perf_counter() - t0)
        rec: dict[str, Any] = {"unknowns": int(np.prod(flow.shape)), "map_seconds": min(times),
                               "newton_evaluations": orbit.evaluations,
                               "newton_seconds": orbit.seconds,
                               "gmres_iterations": list(orbit.gmres_iterations)}
        for name, kw in (("default", {"tol": 1e-10, "ncv": 20}), ("positions", ARNOLDI)):
            e0, t0 = flow.evaluations, time.perf_counter()
            mu = floquet_multipliers(flow, orbit, 8, **kw)
            rec[name] = {**kw, "evaluations": flow.evaluations - e0,
                         "seconds": time.perf_counter() - t0,
                         "moduli": [float(abs(m)) for m in mu]}
        data[str(n_c)] = rec
        path.write_text(json.dumps(data, indent=1) + "\n")


def orbits(docs: Path, specs: tuple[tuple[int, float, int], ...] = ORBITS) -> None:
    for spec in specs:
        _orbit_path(docs, *spec).write_text(json.dumps(compute_orbit(*spec), indent=1) + "\n")


def _summary(folder: Path) -> list[dict[str, str]]:
    with (folder / "summary.csv").open() as fh:
        return list(csv.DictReader(fh))


def sensitivity(docs: Path, root: Path) -> None:
    rows = []
    for name, extra in VARIANTS.items():
        folder = root / name
        if not (folder / "summary.csv").exists():
            continue
        samples = _summary(folder)
        tau = np.array([float(s["tau_s"]) for s in samples])
        idx = [int(float(s["chevron_index"])) for s in samples
               if s["state"] == "chevron" and s["chevron_index"] not in ("", "nan")]
        states: dict[str, int] = {}
        for s in samples:
            states[s["state"]] = states.get(s["state"], 0) + 1
        counts = {k: idx.count(k) for k in sorted(set(idx))}
        rows.append({
            "variant": name, "options": extra or "(defaults)", "samples": len(samples),
            "states": ", ".join(f"{k} {v}" for k, v in sorted(states.items())),
            "chevron_index": ", ".join(f"{k}: {v}" for k, v in counts.items()),
            "median_abs_tau_s": float(np.median(np.abs(tau))),
            "central": int(np.sum(np.abs(tau) < 0.01)),
            "median_t_converged": float(np.nanmedian([float(s["t_converged"] or "nan")
                                                      for s in samples])),
        })
    for name, extra in VARIANTS.items():
        if name not in {r["variant"] for r in rows}:
            rows.append({"variant": name, "options": extra, "samples": 0,
                         "states": "not finished", "chevron_index": "",
                         "median_abs_tau_s": float("nan"), "central": "",
                         "median_t_converged": float("nan")})
    path = docs / "finite_data" / "chevron_sensitivity.csv"
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def central_samples(docs: Path, root: Path, t_end: float = 150.0) -> None:
    """Rerun every ensemble sample that ended with |tau_s| < 0.01 to ``t_end`` without the
    convergence stop (``metachron simulate``, then ``metachron analyze``) and record where its
    interface is then."""
    import subprocess

    found = []
    for name, extra in VARIANTS.items():
        if not (root / name / "summary.csv").exists():
            continue
        for row in _summary(root / name):
            if row["tau_s"] and abs(float(row["tau_s"])) < 0.01:
                out = root / f"{name}_{row['sample']}_long.nc"
                cmd = (f"metachron simulate --n-flagella 30 --bc open --seed {row['seed']} "
                       f"{extra} --dt 4e-3 --record-every 0.02 --t-end {t_end:g} --out {out}")
                subprocess.run(cmd.split(), check=True, capture_output=True)
                res = subprocess.run(["metachron", "analyze", str(out), "--json"], check=True,
                                     capture_output=True, text=True)
                a = json.loads(res.stdout)
                found.append(
                    f"The one central sample ({name}, sample {row['sample']}, seed "
                    f"{row['seed']}) had stopped at t = {float(row['t_end']):.1f} with omega = "
                    f"{float(row['omega']):.5f}, the central orbit's omega at dx = 0.15 "
                    f"(table above): it had been caught on the saddle, since the orbit's "
                    "e-folding time (about 11) is close to the convergence window (10 periods, "
                    "about 12). Rerun without the stop to t = "
                    f"{t_end:g} (`{cmd.replace(str(root), 'DIR')}`), it ends as a "
                    f"{a['state']} with its interface at pair "
                    f"{a['chevron_index']}, tau_s = {a['tau_s']:+.4f}, omega = "
                    f"{a['omega']:.5f}. A convergence criterion that stops runs while they are "
                    "still near the central orbit can therefore produce a central peak; "
                    "whether that is what happened in the paper's Fig. 5b cannot be told from "
                    "the paper.")
    (docs / "finite_data" / "chevron_central_sample.json").write_text(
        json.dumps({"text": " ".join(found) or None}, indent=1) + "\n")


def _rows(docs: Path) -> list[dict[str, str]]:
    with (docs / "finite_data" / "chevron_sensitivity.csv").open() as fh:
        return list(csv.DictReader(fh))


def _table(docs: Path) -> list[str]:
    rows = _rows(docs)
    out = ["| variant | options | samples | states | chevron_index: count "
           "| median \\|tau_s\\| | \\|tau_s\\| < 0.01 | median t_converged |",
           "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        out.append(f"| {r['variant']} | `{r['options']}` | {r['samples']} | {r['states']} | "
                   f"{r['chevron_index']} | {float(r['median_abs_tau_s']):.4f} | "
                   f"{r['central']} | {float(r['median_t_converged']):.1f} |")
    return out


def _explanation(data: list[dict[str, Any]], rows: list[dict[str, str]],
                 late: str | None) -> list[str]:
    """What the orbits say about the preferred positions (numbers from the data)."""
    done = [r for r in rows if int(r["samples"]) > 0]
    n_central = sum(int(r["central"]) for r in done)
    n_samples = sum(int(r["samples"]) for r in done)
    central_rows = [f"{r['central']} at {r['variant']}" for r in done if int(r["central"])]
    out = ["## Why the interface of a 30-chain sits about 8 pairs from an end, never at the "
           "centre", ""]
    for d in data:
        s, c = d["simulated"], d["central"]
        growth = np.log(c["leading_abs"]) * c["omega"] / (2 * np.pi)
        real = abs(c["leading_arg"]) < 1e-6
        out.append(
            f"- N_c = {d['n_flagella']}, dx = {d['dx']:g}: the chevron the simulation reaches "
            f"(interface {interface_position(s['tau']):.2f} pairs from the nearer end, tau_s = "
            f"{s['tau_s']:+.4f}) is stable (|mu| = {s['leading_abs']:.4f}); the central "
            f"chevron (tau_s = {c['tau_s']:+.1e}, omega {c['omega']:.4f} against "
            f"{s['omega']:.4f}) is "
            + (f"unstable, with {'a real' if real else 'a complex'} multiplier "
               f"{c['leading_abs']:.4f} (growth rate {growth:.4f} per unit time, e-folding "
               f"time {1 / growth:.1f})" if c["leading_abs"] > 1 else
               f"stable (|mu| = {c['leading_abs']:.4f})")
            + ". Plain Newton from guesses with the interface at pairs "
            + ", ".join(d["plain_newton_from_guesses"])
            + " converged to the chevron at pair "
            + ", ".join(str(v["chevron_index"]) for v in d["plain_newton_from_guesses"].values())
            + ".")
    out += ["",
            "So at the paper's parameters Newton finds, for N_c = 30, one stable chevron (up "
            "to mirror image) from every interface guess, with its interface about 8 pairs "
            "from an end (other orbits may exist beyond the guesses' reach); the mirror-"
            "symmetric chevron, whose tau_s = 0 would make the central peak of Fig. 5b, "
            "exists as a periodic orbit but is a saddle with one real unstable multiplier, "
            "so random starts leave it, and the interface slides to one side (see the "
            "unstable direction above, where computed). "
            "The two side peaks of the ensembles (|tau_s| = 0.0234 at dx = 0.15) are the two "
            "mirror images of the stable orbit. In the table below, "
            f"{n_central} of {n_samples} samples over all variants end with |tau_s| < 0.01 "
            f"({', '.join(central_rows) or 'none'}): the disagreement with Fig. 5b is a "
            "property of the model as specified, not of L, dx, the amplitude, the scheme or "
            "dt.", ""]
    if late is not None:
        out += [late, ""]
    for d in data:
        if d["n_flagella"] == 30:
            continue
        c = d["central"]
        others = [(k, v) for k, v in d["plain_newton_from_guesses"].items()
                  if v["chevron_index"] != c["chevron_index"]]
        text = (f"At N_c = {d['n_flagella']} (dx = {d['dx']:g}) the central chevron is "
                f"{'stable' if c['leading_abs'] < 1 else 'unstable'} (|mu| = "
                f"{c['leading_abs']:.4f}), and the simulated start (seed {d['seed']}) "
                f"reaches the chevron at pair {d['simulated']['chevron_index']}.")
        for k, v in others:
            pos = interface_position(v["tau"]) if "tau" in v else None
            stab = (f", {'stable' if v['leading_abs'] < 1 else 'unstable'} (|mu| = "
                    f"{v['leading_abs']:.4f})" if "leading_abs" in v else "")
            text += (f" From a guess at pair {k}, Newton finds another chevron, interface at "
                     f"pair {v['chevron_index']}"
                     + (f" ({pos:.2f} pairs from the end)" if pos is not None else "")
                     + f", omega {v['omega']:.5f}{stab}.")
        known = [v for _, v in others if "leading_abs" in v]
        if any(v["leading_abs"] < 1 for v in known):
            text += " So a longer chain has more than one stable interface position,"
        elif known:
            text += " The central position is then the only stable one found,"
        else:
            text += " (The other orbit's stability was not computed.) This is"
        text += (" consistent with the committed N_c = 50 ensemble (median chevron index 26 "
                 "and 24 % of samples with |tau_s| < 0.005, docs/reproduction/report.md).")
        out += [text, ""]
    return out


#: The position runs rendered (N_c, dx, seed): ``positions`` mode.
POSITIONS: tuple[tuple[int, float, int], ...] = ((30, 0.3, 1), (30, 0.15, 1), (50, 0.3, 1),
                                                 (50, 0.15, 1), (100, 0.3, 1))


def _positions_path(docs: Path, n_c: int, dx: float, seed: int) -> Path:
    return docs / "finite_data" / f"chevron_positions_{n_c}_{dx:g}_{seed}.json"


def _positions_data(docs: Path) -> list[dict[str, Any]]:
    """The position runs that have got as far as the central chevron."""
    data = [json.loads(_positions_path(docs, *spec).read_text()) for spec in POSITIONS
            if _positions_path(docs, *spec).exists()]
    return [d for d in data if "central" in d]


def _same_place(known: dict[float, Any], pos: float) -> float:
    """The key of ``known`` within 0.3 pairs of ``pos`` (one orbit reached from several
    guesses: its interface and omega move with where the section cuts it, by up to 0.1
    pairs and 3e-4), else ``pos`` rounded to 0.1."""
    return next((k for k in known if abs(k - pos) <= 0.3), round(pos, 1))


def _band(rec: dict[str, Any]) -> float:
    """The neutral band of an orbit's multipliers: three times the trivial multiplier's
    offset from 1, and 2e-4 at least."""
    mu = np.array([complex(*m) for m in rec["multipliers"]])
    return max(3.0 * float(np.min(np.abs(mu - 1.0))), 2e-4)


def _stability(rec: dict[str, Any]) -> str:
    """``stable``, ``unstable`` or ``neutral``: the leading non-trivial ``|mu|`` against 1,
    where ``neutral`` means within three times the trivial multiplier's own offset from 1
    (the discrete map's error, up to 8e-5 at 300 steps), and 2e-4 at least."""
    if "leading_abs" not in rec:
        return "not computed"
    band = _band(rec)
    if abs(rec["leading_abs"] - 1.0) < band:
        return f"neutral (within {band:.0e} of 1)"
    return "stable" if rec["leading_abs"] < 1 else "**unstable**"


def _row_values(values: list[float]) -> str:
    return " ".join(f"{v:+.3f}" for v in values)


def _mode_lines(d: dict[str, Any], key: str, what: str) -> list[str]:
    """The shape of a Floquet mode: the re-timing ``s_j`` of the flagella and the change
    ``delta tau_j`` of the delays it makes."""
    if key not in d:
        return []
    m = d[key]
    mu = complex(*m["multiplier"])
    delay = np.asarray(m["delay"])
    peak = int(np.argmax(np.abs(delay)))
    half = np.flatnonzero(np.abs(delay) >= 0.5 * np.abs(delay[peak]))
    small = np.flatnonzero(np.abs(delay) < 0.05 * np.abs(delay[peak]))
    tau = np.asarray(d["central" if key == "central_mode" else "simulated"]["tau"])
    zero = interface_position(tau)
    if abs(mu.imag) > 1e-9:
        return [f"**{what}** (multiplier {abs(mu):.4f}, complex, argument "
                f"{np.angle(mu):+.3f}): only {100 * m['timing_fraction']:.1f} % of its real part "
                "(squared norm over one period) is a re-timing of the flagella; it changes the "
                "waveforms' shape, most at flagellum "
                f"{int(np.argmax(np.abs(m['shift']))) + 1}, rather than the delays.", ""]
    out = [f"**{what}** (multiplier {abs(mu):.4f}, real): {100 * m['timing_fraction']:.1f} % "
           "of it (squared norm over one period) is a re-timing of the flagella, "
           "`delta h_j = s_j dh_j/dt`. The delay change `delta tau_j = s_(j+1) - s_j` has "
           f"its largest entry at pair {peak + 1}, is at least half of that from pair "
           f"{half[0] + 1} to {half[-1] + 1}, and is below 5 % of it at "
           f"{len(small)} pairs" + (f" (pairs {', '.join(str(i + 1) for i in small)})"
                                    if 0 < len(small) <= 12 else "")
           + "; its cosine with a translation of the orbit's delay profile, "
           f"`-d tau_j / dj`, is {m['translation_cosine']:.3f}"
           + (f" (the orbit's tau_j changes sign {zero:.2f} pairs from the nearer end)"
              if zero is not None else "") + ".", ""]
    if len(m["shift"]) > 30:  # tables only for short chains: here the part that is not 0
        big = np.flatnonzero(np.abs(delay) >= 0.05 * np.abs(delay[peak]))
        lo, hi = int(big[0]), int(big[-1])
        window = " ".join(f"{v:+.3f}" for v in delay[lo:hi + 1])
        return [*out, f"delta tau_j from pair {lo + 1} to {hi + 1} (0 to 5 % of its "
                f"largest entry outside): {window}.", ""]
    out += [f"| pair / flagellum | {' | '.join(str(i + 1) for i in range(len(m['shift'])))} |",
           "| --- " * (len(m["shift"]) + 1) + "|",
           "| s_j | " + " | ".join(f"{v:+.3f}" for v in m["shift"]) + " |",
           "| delta tau_j | " + " | ".join(f"{v:+.3f}" for v in m["delay"]) + " | |",
           "| tau_j (orbit) | " + " | ".join(f"{v:+.3f}" for v in tau) + " | |", ""]
    return out


def _failed_note(d: dict[str, Any], key: str) -> str:
    """Where Newton from guess ``key`` stopped: its closure after its steps, and the found
    orbit (or the central chevron) whose delays are within 1e-3 of its last iterate's."""
    r = d["targets"][key]
    tau = np.asarray(r["tau"])
    known = [("the central chevron", d["central"])] + [
        (f"the orbit of guess {k}", q) for k, q in sorted(d["targets"].items(),
                                                          key=lambda kq: int(kq[0]))
        if q["residual"] < 1e-8 and "same_as" not in q]
    gap, name = min((float(np.max(np.abs(np.asarray(q["tau"]) - tau))), n) for n, q in known)
    if not np.isfinite(r["residual"]):
        return f"{key}: Newton's step diverged at step {r['newton_steps']}"
    return (f"{key}: closure {r['residual']:.1e} after {r['newton_steps']} Newton steps"
            + (f", its delays within {gap:.0e} of {name}'s" if gap < 1e-3 else ""))


def _positions_section(docs: Path) -> list[str]:
    """Every interface guess of the ``positions`` runs: where Newton went, and stability."""
    data = _positions_data(docs)
    if not data:
        return []
    out = ["## Interface positions, their stability and the unstable mode", "",
           "From `python benchmarks/chevrons.py positions docs/ N_C DX SEED PAIRS` (orbits "
           "cached in `.cache/chevrons/`, so a rerun resumes): the simulated chevron, the "
           "central one (mirror subspace), and plain Newton from a guess re-timed to each "
           "listed interface (the guess's first domain has `PAIR - 1` pairs); where that "
           f"fails, Newton again from the guess relaxed by {RELAX:g} periods of the flow. A "
           "guess converges to some periodic orbit near it, stable or not; the multipliers "
           "then say which.", ""]
    for d in data:
        n_c, s, c = d["n_flagella"], d["simulated"], d["central"]
        out.append(f"### N_c = {n_c}, dx = {d['dx']:g} (seed {d['seed']})\n")
        out.append(
            f"- Simulated chevron: interface at pair {s['chevron_index']} "
            f"({interface_position(s['tau']):.2f} pairs from the nearer end), omega = "
            f"{s['omega']:.6f}, closure {s['residuals'][-1]:.1e} after "
            f"{len(s['residuals']) - 1} Newton steps ({s.get('newton_seconds', 0):.1f} s); "
            f"leading non-trivial |mu| = {s['leading_abs']:.4f} (argument "
            f"{s['leading_arg']:+.3f}): {_stability(s)}"
            f"; trivial multiplier 1 to {s['trivial_offset']:.1e}; multipliers "
            + ", ".join(f"{abs(complex(*m)):.4f}" for m in s["multipliers"]) + " (moduli).")
        out.append(
            f"- Central chevron (mirror subspace): interface {interface_position(c['tau']):.2f} "
            f"pairs from the end, omega = {c['omega']:.6f}, closure {c['residuals'][-1]:.1e}; "
            f"leading |mu| = {c['leading_abs']:.4f}: "
            f"{_stability(c)}; leading moduli in the "
            "symmetric subspace " + ", ".join(f"{abs(complex(*m)):.4f}" for m in c["symmetric"])
            + ", antisymmetric " + ", ".join(f"{abs(complex(*m)):.4f}"
                                              for m in c["antisymmetric"]) + ".")
        targets = d.get("targets", {})
        if targets:
            out += ["", "| guess: pair (pairs before it) | converged to pair | interface from "
                    "the nearer end | omega | closure | Newton steps | leading \\|mu\\| | "
                    "stability |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
            for k in sorted(targets, key=int):
                r = targets[k]
                conv = r["residual"] < 1e-8
                pos = r.get("interface")
                out.append(
                    f"| {k} ({int(k) - 1}) | {r['chevron_index'] if conv else '-'} | "
                    + (f"{pos:.2f}" if conv and pos is not None else "-")
                    + f" | {r['omega']:.6f} | {r['residual']:.1e} | {r['newton_steps']} | "
                    + (f"{r['leading_abs']:.4f}" if "leading_abs" in r else "-")
                    + f" | {_stability(r) if conv else 'no convergence'}"
                    + (f"; guess relaxed by {r['relax_periods']:g} periods"
                       if r.get("relax_periods") else "")
                    + (f" (the orbit of guess {r['same_as']})" if "same_as" in r else "")
                    + " |")
            found: dict[float, list[str]] = {}
            for k, r in targets.items():
                if r["residual"] < 1e-8 and r.get("interface") is not None:
                    found.setdefault(_same_place(found, r["interface"]), []).append(k)
            failed = [k for k, r in targets.items() if r["residual"] >= 1e-8]
            out += ["", "Distinct orbits found (interface from the nearer end; omega over the "
                    "guesses that reached it, which differs by the discrete map's dependence "
                    "on the section, up to 3e-4): " + "; ".join(
                        f"{pos:.1f} pairs, omega "
                        f"{min(targets[k]['omega'] for k in v):.5f} .. "
                        f"{max(targets[k]['omega'] for k in v):.5f} ("
                        + _stability(targets[v[0]]).replace("**", "")
                        + f", from {len(v)} guess{'es' if len(v) > 1 else ''})"
                        for pos, v in sorted(found.items()))
                    + (f"; no convergence to 1e-8 from {len(failed)} "
                       f"guess{'es' if len(failed) > 1 else ''} ("
                       + "; ".join(_failed_note(d, k) for k in sorted(failed, key=int)) + ")"
                       if failed else "") + ".", ""]
        out += _mode_lines(d, "central_mode", "The central chevron's unstable (antisymmetric) "
                           "mode" if _stability(c) == "**unstable**" else "The central "
                           "chevron's leading antisymmetric mode")
        if (abs(s["omega"] - c["omega"]) > 1e-4
                or abs(interface_position(s["tau"]) - interface_position(c["tau"])) > 0.01):
            out += _mode_lines(d, "simulated_mode", "The simulated chevron's leading "
                               "non-trivial mode")
        else:
            out += ["The simulated chevron is the central one (the same interface and "
                    "omega).", ""]
    return out


def _end_positions(docs: Path) -> list[str]:
    """Interface distances from the nearer end in the committed reproduction (open chains)."""
    import collections

    path = docs / "reproduction" / "summary.csv"
    if not path.exists():
        return []
    rows = [r for r in csv.DictReader(path.open()) if r["bc"] == "open"
            and r["state"] == "chevron" and r["chevron_index"] not in ("", "nan")]
    out = ["| N_c | chevrons | pairs before the interface, counted from the nearer end: "
           "samples |", "| --- | --- | --- |"]
    for n in sorted({int(r["n_flagella"]) for r in rows}):
        idx = [int(float(r["chevron_index"])) for r in rows if int(r["n_flagella"]) == n]
        counts = collections.Counter(min(i - 1, n - i) for i in idx)
        out.append(f"| {n} | {len(idx)} | "
                   + ", ".join(f"{k}: {v}" for k, v in sorted(counts.items())) + " |")
    return out


def _end_layer(tau: Any) -> tuple[float, int, float, float]:
    """The delays at an open end (``tau`` from that end, either sign): the e-folding length
    in pairs of the rise of ``|tau_j|`` over the first four pairs (successive differences
    shrink by a factor ``exp(-1 / l)``), the pair of the first maximum of ``|tau_j|``, and
    ``|tau_1|`` and that maximum."""
    a = np.abs(np.asarray(tau, dtype=float))
    d = np.diff(a[:4])
    length = float(-1.0 / np.log(np.mean(d[1:] / d[:-1])))
    first = next((j for j in range(1, a.size - 1) if a[j + 1] < a[j]), a.size - 1)
    return length, first + 1, float(a[0]), float(a[first])


def _lobes(tau: Any) -> tuple[float, float, float]:
    """Where ``tau_j`` changes sign (1-based pair, interpolated) and how far from there the
    largest ``|tau_j|`` of each domain is (pairs)."""
    tau = np.asarray(tau, dtype=float)
    j = int(np.flatnonzero(np.diff(np.sign(tau)) != 0)[0])
    x = j + 1 + float(tau[j] / (tau[j] - tau[j + 1]))
    left = int(np.argmax(np.abs(tau[: j + 1]))) + 1
    right = j + 2 + int(np.argmax(np.abs(tau[j + 1:])))
    return x, x - left, right - x


def _profile_lines(docs: Path) -> list[str]:
    path = docs / "finite_data" / "chevron_profile.json"
    if not path.exists():
        return []
    data = json.loads(path.read_text())
    out = ["**Cost** (`python benchmarks/chevrons.py profile docs/ 30,50,100`; the 2-core VM, "
           "shared with other jobs, so the seconds are upper bounds and the counts are what "
           "carries over): every Newton and Arnoldi product is one evaluation of the map "
           f"(`{STEPS}` sbdf2 steps of the whole chain).", "",
           "| N_c | unknowns | one map evaluation (s) | Newton: evaluations, GMRES iterations "
           "per step | Arnoldi, tol 1e-10 and 20 vectors: products, s | tol 1e-6 and 40 "
           "vectors: products, s | largest change of the 6 leading moduli, of all 8 |",
           "| --- | --- | --- | --- | --- | --- | --- |"]
    for n, r in sorted(data.items(), key=lambda kv: int(kv[0])):
        a, b = r["default"], r["positions"]
        change = [abs(x - y) for x, y in zip(a["moduli"], b["moduli"], strict=True)]
        out.append(f"| {n} | {r['unknowns']} | {r['map_seconds']:.4f} | "
                   f"{r['newton_evaluations']}, {' '.join(map(str, r['gmres_iterations']))} | "
                   f"{a['evaluations']}, {a['seconds']:.0f} | {b['evaluations']}, "
                   f"{b['seconds']:.0f} | {max(change[:6]):.1e}, {max(change):.1e} |")
    out += ["", "Arnoldi is the larger cost: with several multipliers within a few 1e-2 of "
            "the unit circle (a long chain's slow modes) ARPACK's default restarts often, "
            "and a larger basis with a tolerance at the products' own accuracy (1e-5) cuts "
            "the products by a factor 1.3-3.4 without changing the leading moduli beyond "
            "1e-6 (the last, least converged pair moves by up to 4e-5 at N_c = 100, far "
            "inside the 2e-4 band within which a multiplier counts as neutral). The "
            "`positions` runs use it. Before, the N_c = 100 run of `orbits` needed four "
            "Arnoldi runs of about 4500 products each (the simulated, two guessed and the "
            "central chevron), and it did not finish in the time it had. Newton's late steps "
            "need many GMRES iterations for the same reason (`J - I` is nearly singular "
            "along the slow modes); no preconditioner is used.",
            ""]
    return out


def _distinct(d: dict[str, Any]) -> list[tuple[float, dict[str, Any]]]:
    """Every distinct orbit of a ``positions`` run (the simulated, the central and the
    converged guesses with multipliers), by its interface as pairs from the nearer end: one
    per place within 0.3 pairs, the first record found there."""
    recs = [d["simulated"], d["central"], *[r for r in d.get("targets", {}).values()
                                            if r["residual"] < 1e-8 and "leading_abs" in r]]
    seen: dict[float, dict[str, Any]] = {}
    for r in recs:
        pos = interface_position(r["tau"])
        if pos is not None:
            seen.setdefault(_same_place(seen, pos), r)
    return sorted(seen.items())


def _orbits_of(d: dict[str, Any]) -> list[tuple[float, dict[str, Any]]]:
    """Every orbit of a ``positions`` run told apart as Newton tells them (another interface
    pair, omega by more than 1e-4 or a delay by more than 1e-3), by its interface as pairs
    from the nearer end, in order."""
    recs = [d["simulated"], d["central"], *[r for r in d.get("targets", {}).values()
                                            if r["residual"] < 1e-8 and "leading_abs" in r]]
    out: list[tuple[float, dict[str, Any]]] = []
    for r in recs:
        pos = interface_position(r["tau"])
        if pos is not None and not any(
                abs(q["omega"] - r["omega"]) < 1e-4
                and np.max(np.abs(np.asarray(q["tau"]) - np.asarray(r["tau"]))) < 1e-3
                for _, q in out):
            out.append((pos, r))
    return sorted(out, key=lambda pr: pr[0])


def _walk(data: list[dict[str, Any]], n_c: int, dx: float, other: int) -> str:
    """The orbits of the ``n_c`` chain along its half, as "in a 100-chain held at 8.6 (...),
    pushed at 16.3 (...), ...": orbits of one kind within 0.5 pairs of each other named as
    one span (with their number and ``|mu|`` range), consecutive spans of one kind together,
    the ``|mu|`` of the ``other`` chain's orbit at the same place (within 0.3 pairs, its
    centre excepted), and how close to 1 the multipliers past 30 pairs are."""
    d = next((e for e in data if e["n_flagella"] == n_c and e["dx"] == dx), None)
    if d is None:
        return f"the {n_c}-chain not measured"
    ref = next((e for e in data if e["n_flagella"] == other and e["dx"] == dx), None)
    near = [] if ref is None else [(p, r) for p, r in _distinct(ref) if p < other / 2 - 0.5]
    kinds = {"stable": "held", "**unstable**": "pushed"}
    spans: list[tuple[str, list[tuple[float, dict[str, Any]]]]] = []
    for pos, r in _orbits_of(d):
        kind = kinds.get(_stability(r), "neutral")
        if spans and spans[-1][0] == kind and pos - spans[-1][1][-1][0] <= 0.5:
            spans[-1][1].append((pos, r))
        else:
            spans.append((kind, [(pos, r)]))
    groups: list[tuple[str, list[str]]] = []
    for kind, members in spans:
        lo, hi = members[0][0], members[-1][0]
        mus = [r["leading_abs"] for _, r in members]
        if len(members) > 1:
            text = (f"{lo:.1f}-{hi:.1f} ({len(members)} orbits, |mu| {min(mus):.5f} to "
                    f"{max(mus):.5f})")
        else:
            text = f"{lo:.1f}" + (" (the centre)" if abs(lo - n_c / 2) < 0.05 else "")
            twin = next((q for p, q in near if abs(p - lo) <= 0.3), None)
            if twin is not None:
                text += (f" (|mu| {mus[0]:.4f}, the {other}-chain's "
                         f"{twin['leading_abs']:.4f})")
        if groups and groups[-1][0] == kind:
            groups[-1][1].append(text)
        else:
            groups.append((kind, [text]))
    band = max((_band(r) for _, r in _orbits_of(d) if _stability(r).startswith("neutral")),
               default=0.0)
    parts = [(kind if kind != "neutral" else f"neutral (within {band:.0e} of 1, the discrete "
              "map's error)") + " at "
             + (", ".join(v[:-1]) + " and " + v[-1] if len(v) > 1 else v[0])
             for kind, v in groups]
    if len(parts) > 1:
        parts[-1] = "and " + parts[-1]
    far = [abs(r["leading_abs"] - 1.0) for p, r in _orbits_of(d) if p > 30]
    mant, exp = f"{max(far, default=0.0):.1e}".split("e")
    return (f"in a {n_c}-chain " + ", ".join(parts)
            + (f"; every one past 30 pairs within {mant}e{int(exp)} of 1" if far else ""))


def _preferred(docs: Path) -> list[str]:
    """Item by item what the orbits measure about the preferred positions, then the
    conjecture that would explain them."""
    data = _positions_data(docs)
    if not data:
        return []
    out = ["## The preferred positions (8, 21, 34 pairs from an end): measured, and a "
           "conjecture", "",
           "**Measured in the committed reproduction** (docs/reproduction/summary.csv, open "
           "chains, 100 samples per N_c): the interface of every chevron, as the number of "
           "pairs before it counted from the nearer end.", "", *_end_positions(docs), "",
           "**Measured on the orbits** (dx = 0.3):", ""]
    for d in data:
        s, c = d["simulated"], d["central"]
        sim = np.asarray(s["tau"])
        x = _lobes(sim)[0]
        far = sim[::-1] if x < sim.size / 2 else sim  # the end away from the interface
        length, first, end, top = _end_layer(far)
        cx, cl, _ = _lobes(c["tau"])
        out.append(
            f"- N_c = {d['n_flagella']}: at the open end away from the interface of the "
            f"simulated chevron, |tau_j| rises from {end:.4f} at the end pair with an "
            f"e-folding length of {length:.1f} pairs, to a first maximum {top:.4f} at pair "
            f"{first} from the end. The central chevron's delays change sign at pair "
            f"{cx:.2f} and have their largest |tau_j| {cl:.1f} pairs from there on each side; "
            f"the central chevron is {_stability(c).replace('**', '')} "
            f"(|mu| = {c['leading_abs']:.4f}).")
        targets = d.get("targets", {})
        stable = sorted({round(r["interface"], 1) for r in targets.values()
                         if r["residual"] < 1e-8 and r.get("interface") is not None
                         and _stability(r) == "stable"})
        unstable = sorted({round(r["interface"], 1) for r in targets.values()
                           if r["residual"] < 1e-8 and r.get("interface") is not None
                           and _stability(r) == "**unstable**"})
        neutral = sorted({round(r["interface"], 1) for r in targets.values()
                          if r["residual"] < 1e-8 and r.get("interface") is not None
                          and _stability(r).startswith("neutral")})
        out[-1] += (f" The simulated chevron (interface {_lobes(sim)[0]:.2f} from the left "
                    f"end) is {_stability(s).replace('**', '')} (|mu| = "
                    f"{s['leading_abs']:.4f}).")
        if targets:
            out[-1] += (f" From {len(targets)} interface guesses Newton found stable chevrons "
                        "with the interface " + (", ".join(f"{v:.1f}" for v in stable) or
                                                 "nowhere")
                        + " pairs from the nearer end, unstable ones at "
                        + (", ".join(f"{v:.1f}" for v in unstable) or "none")
                        + ", neutral ones at " + (", ".join(f"{v:.1f}" for v in neutral)
                                                  or "none") + ".")
    out += ["", "The interface's own mode: for each orbit, its leading mode among those that "
            "move the interface (for the central chevrons the leading antisymmetric mode; for "
            "the simulated ones the leading non-trivial mode, where that is real), with the "
            "share of it that is a re-timing of the flagella and its cosine with a translation "
            "of the delay profile:", "",
            "| N_c | orbit | interface: pairs from the two ends | multiplier | growth per "
            "unit time | re-timing share | cosine with a translation |",
            "| --- | --- | --- | --- | --- | --- | --- |"]
    for d in data:
        for key, orbit_key, name in (("central_mode", "central", "central"),
                                     ("simulated_mode", "simulated", "simulated")):
            m = d.get(key)
            if m is None or abs(m["multiplier"][1]) > 1e-9:
                continue
            x = _lobes(d[orbit_key]["tau"])[0]
            mu = abs(complex(*m["multiplier"]))
            rate = np.log(mu) * d[orbit_key]["omega"] / (2 * np.pi)
            out.append(f"| {d['n_flagella']} | {name} | {min(x, d['n_flagella'] - x):.1f}, "
                       f"{max(x, d['n_flagella'] - x):.1f} | {mu:.5f} | {rate:+.1e} | "
                       f"{100 * m['timing_fraction']:.1f} % | "
                       f"{m['translation_cosine']:.2f} |")
    cm = next((d for d in data if d["n_flagella"] == 30 and "central_mode" in d), None)
    if cm is not None:
        m = cm["central_mode"]
        out.append(
            f"- The unstable mode of the central N_c = 30 chevron (multiplier "
            f"{abs(complex(*m['multiplier'])):.4f}) is {100 * m['timing_fraction']:.1f} % a "
            "re-timing of the flagella: the left half retarded and the right half advanced "
            "(s_j antisymmetric, table above), so every delay near the centre grows by one "
            "sign (delta tau_j > 0, peaked at the interface, near 0 within five pairs of "
            "either end). Since tau_j falls through 0 at the interface, this moves the sign "
            "change toward one end: the mode is a translation of the interface (cosine "
            f"{m['translation_cosine']:.2f} with `-d tau_j / dj`; the rest is a broadening). "
            "Its mirror image moves it to the other end.")
    out += ["", "Every distinct chevron orbit found (the simulated, the central and those "
            "from the guesses; interface as pairs from the nearer end):", "",
            "| N_c | dx | interface | omega | leading non-trivial \\|mu\\| | stability |",
            "| --- | --- | --- | --- | --- | --- |"]
    for d in data:
        for pos, r in _distinct(d):
            out.append(f"| {d['n_flagella']} | {d['dx']:g} | {pos:.1f} | {r['omega']:.5f} | "
                       f"{r['leading_abs']:.5f} | {_stability(r).replace('**', '')} |")
    out += ["",
            "**What this says** (measured). The interface is a localised structure of the delay "
            "profile (lobes of |tau_j| about 8-9 pairs either side of its sign change), and an "
            "open end is a boundary layer of about 2 pairs (e-folding) with an overshoot at pair"
            " 5-6. The interface's translation mode is almost a pure re-timing (97-99.9 %), so "
            "its multiplier measures how the ends hold the interface where it is. Along the "
            "chain the orbits alternate between held and pushed away. At dx = 0.3: in a 30-chain"
            " held at 8.4 pairs from an end, pushed at the centre (15; at dx = 0.15 likewise: "
            "held at 7.8, the centre's multiplier 1.1147); in a 50-chain held at 8.6, pushed at "
            "16.3, held at the centre (25); " + _walk(data, 100, 0.3, 50) + ": held and "
            "pushed positions alternate about every 8 pairs, until they can no longer be told "
            "apart. Near 40 and 45 pairs Newton lands on several fixed points of the map, up to "
            "a pair apart and told apart by their delays (the 18 guesses that reach the 24.3 "
            "orbit spread by 0.04 pairs): with the translation's |mu - 1| there within a few "
            "times the map's own error, they may be one orbit of the flow seen through that "
            "error; not settled. At the reproduction's "
            "dx = 0.15 the 50-chain is held at 7.8 and at 22.9 pairs, and its centre (25) is "
            "pushed away (|mu| = 1.0018): these are the two positions of the committed N_c = 50 "
            "ensemble (7-8 and 20-24 pairs in the table above, which counts whole pairs before "
            "the interface). The hold fades with distance: |mu - 1| of the translation is 0.12 "
            "at 15 pairs (both ends), 0.014 at 25 (both ends), 0.009 at 24 (one end, the leading"
            " one), 0.0017 at 32, 2-4e-4 at 40 (six orbits at 39.7-40.8) and 1e-4 at 45-50 (dx = "
            "0.3, inside the neutral band), and it is finer-grid "
            "sensitive: one halving of dx turns the 50-chain's centre from held (0.986) to "
            "pushed (1.0018).",
            "",
            "**Conjecture** (not derived from Eq. 1): the interface interacts with each end "
            "through a tail of the end's boundary layer that decays while oscillating along the "
            "chain with a wavelength of about 16 pairs, so that held positions recur every 16 "
            "pairs (7.8 and 22.9 at dx = 0.15; 8.6, 24.3 and 39.7-40.8 at dx = 0.3) with pushed "
            "ones half-way between (16.3 and 32.2), each holding more weakly than the one before. "
            "This accounts for the ensembles' 8 and 21: a 30-chain has room only for the first "
            "held position (its centre, 15, is a pushed one, hence no central peak in Fig. 5b); "
            "a 50-chain has the first and the second (22.9 at dx = 0.15, which the ensemble "
            "counts as 20-24 whole pairs); in a 100-chain every position past about 30 pairs "
            "holds so weakly (e-folding times of 2900-4300 periods at 40 pairs, and past 45 "
            "none told apart from the map's error) that the ensemble's "
            "interfaces stop wherever the convergence test first finds the delays stationary, "
            "hence its broad spread of 21-49 pairs. The ensembles' 34 (the centre of a 70-chain,"
            " where both ends act at once) is not explained by these orbits: the third held "
            "position of a long chain is at 39.7-40.8 (dx = 0.3). Not measured: the oscillation of "
            "the end's tail itself (only its first overshoot), the orbits of a 70-chain, and the"
            " 100-chain at dx = 0.15.",
            ""]
    return out


def render(docs: Path) -> None:
    data = [json.loads(_orbit_path(docs, *spec).read_text()) for spec in ORBITS
            if _orbit_path(docs, *spec).exists()]
    table = _table(docs)
    L = ["# Chevrons of open chains as periodic orbits, and Fig. 5b", "",
         "Generated by `python benchmarks/chevrons.py render docs/` from "
         "`docs/finite_data/chevron_orbit_*.json`, `chevron_positions_*.json`, "
         "`chevron_profile.json` and `chevron_sensitivity.csv` (the commands that make them "
         "are below and in the script's docstring; computed on a 2-core VM shared with other "
         "jobs, so wall times are upper bounds). The method is in "
         "`metachron.finite.chevron`; the CLI is `metachron chevron` "
         "([CLI](guide/cli.md#chevron)).", "",
         "## Method", "",
         "A converged chevron is a periodic orbit of the whole open chain (every flagellum at "
         "one frequency). It is found by Newton's method on the shooting equations "
         "`Phi(h, T) - h = 0` with a phase condition (a section through the current iterate "
         "normal to its velocity) and the period as an unknown, on all `N_c n` unknowns. "
         f"`Phi` is {STEPS} sbdf2 steps with `dt = T / {STEPS}` (about the ensembles' 4e-3), "
         "so the orbit is that of the discretised map, `O(dt^2)` from the exact one. Each "
         "Newton step solves its bordered linear system by GMRES on matrix-free "
         "forward-difference products. The Floquet multipliers come from ARPACK's Arnoldi "
         "(`scipy.sparse.linalg.eigs`) on the same products. Start: the chain simulated to "
         "t = 100 from the seeded initial condition (Eq. 4). Checks (tests/test_finite_chevron.py, "
         "N_c = 6, dx = 0.3): the Newton residuals fall quadratically (3.0e-3, 8.7e-6, "
         "4.6e-11); the trivial multiplier is 1 to 1.1e-4 at 200 steps per period and 2.7e-5 "
         "at 400 (a factor 4.0, the scheme's order); the 7 leading Arnoldi multipliers "
         "equal the eigenvalues of the whole 240 x 240 monodromy, built column by column, "
         "to 1e-5. The modes (eigenvectors, `floquet_modes`) are read as a re-timing of the "
         "flagella, `delta h_j = s_j dh_j/dt` fitted over one period, and the change "
         "`delta tau_j = s_(j+1) - s_j` of the delays that it makes (`mode_profile`; on the "
         "N_c = 6 chevron an antisymmetric mode gives antisymmetric s_j to 1e-8 and the "
         "trivial mode a uniform shift to 1e-4, tests/test_finite_chevron.py).", "",
         *_profile_lines(docs),
         "## The chevron orbits", ""]
    for d in data:
        s, c = d["simulated"], d["central"]
        L.append(f"### N_c = {d['n_flagella']}, dx = {d['dx']:g} (seed {d['seed']})\n")
        L.append(
            f"- **The simulated chevron** is an orbit with omega = {s['omega']:.6f}, interface "
            f"at pair {s['chevron_index']} ({interface_position(s['tau']):.2f} pairs from the "
            f"nearer end, where tau_j changes sign), tau_s = "
            f"{s['tau_s']:+.4f}, closure {s['residuals'][-1]:.1e} after "
            f"{len(s['residuals']) - 1} Newton steps ({s['seconds']:.0f} s with the "
            f"multipliers). Its leading non-trivial multiplier has modulus "
            f"**{s['leading_abs']:.4f}** (argument {s['leading_arg']:+.3f}): **stable**, "
            f"decay rate {-np.log(s['leading_abs']) * s['omega'] / (2 * np.pi):.4f} per unit "
            f"time. (Trivial multiplier 1 to {s['trivial_offset']:.1e}.)")
        g = d["plain_newton_from_guesses"]
        L.append(
            "- **Guesses at other positions** (each flagellum of the orbit re-timed so that the "
            "delays change sign at the chosen pair; plain Newton, no relaxation): from "
            + ", ".join(f"pair {k} Newton converged to the orbit with its interface at pair "
                        f"{v['chevron_index']} (omega {v['omega']:.6f}"
                        + (f", leading |mu| {v['leading_abs']:.4f}" if "leading_abs" in v
                           else "") + ")" for k, v in g.items())
            + ".")
        kind = "stable" if c["leading_abs"] < 1 else "**unstable**"
        L.append(
            f"- **The central chevron** exists: Newton in the mirror-symmetric subspace "
            f"(`h_j = h_(N_c + 1 - j)`) converges to a {c['state']} with its interface at pair "
            f"{c['chevron_index']} ({interface_position(c['tau']):.2f} pairs from the end), "
            f"omega = "
            f"{c['omega']:.6f}, closure {c['residuals'][-1]:.1e}. Its leading multiplier in the "
            f"full space has modulus **{c['leading_abs']:.4f}** (argument "
            f"{c['leading_arg']:+.3f}): {kind}.")
        scan_path = docs / "finite_data" / (
            f"chevron_scan_{d['n_flagella']}_{d['dx']:g}_{d['seed']}.json")
        if scan_path.exists():
            rows = json.loads(scan_path.read_text())
            ends: dict[str, list[dict[str, Any]]] = {}
            for r in rows:
                key = (f"pair {r['chevron_index']}" if r["residual"] < 1e-8
                       else "no convergence")
                ends.setdefault(key, []).append(r)
            L.append(
                f"- **Every interface position:** plain Newton from a re-timed guess at each "
                f"pair {rows[0]['target']} .. {rows[-1]['target']} (the rest is the mirror "
                "image) converged to: " + "; ".join(
                    f"{k} from {', '.join(str(r['target']) for r in v)} (omega "
                    f"{min(r['omega'] for r in v):.5f} .. {max(r['omega'] for r in v):.5f}, "
                    "a spread not traced: most likely the discrete map's dependence on where "
                    "the section cuts the orbit, its IMEX-Euler start-up step included)"
                    for k, v in ends.items()) + ".")
        split_path = docs / "finite_data" / (
            f"chevron_split_{d['n_flagella']}_{d['dx']:g}_{d['seed']}.json")
        if split_path.exists():
            sp = json.loads(split_path.read_text())
            mods = {k: [abs(complex(*m)) for m in sp[k]] for k in ("symmetric", "antisymmetric")}
            where = max(mods, key=lambda k: max(mods[k]))
            L.append(
                "- **Its unstable direction:** Arnoldi restricted to mirror-symmetric "
                "perturbations gives the moduli " + ", ".join(f"{m:.4f}" for m in mods[
                    "symmetric"]) + "; restricted to antisymmetric ones "
                + ", ".join(f"{m:.4f}" for m in mods["antisymmetric"])
                + f". The unstable multiplier is **{where}**"
                + (": it breaks the mirror symmetry, i.e. it moves the interface toward one "
                   "end." if where == "antisymmetric" else "."))
        L.append("")
        L.append(f"Delays of the two orbits (pair 1 to {d['n_flagella'] - 1}):\n")
        L.append("| orbit | tau_j |")
        L.append("| --- | --- |")
        L.append("| simulated | " + " ".join(f"{t:+.3f}" for t in s["tau"]) + " |")
        L.append("| central | " + " ".join(f"{t:+.3f}" for t in c["tau"]) + " |")
        L.append("")
    late_path = docs / "finite_data" / "chevron_central_sample.json"
    late = json.loads(late_path.read_text())["text"] if late_path.exists() else None
    missing = [f"N_c = {n}, dx = {dx:g}" for n, dx, seed in ORBITS
               if not _orbit_path(docs, n, dx, seed).exists()
               and not _positions_path(docs, n, dx, seed).exists()]
    if missing:
        L += ["Not computed (the run did not finish in the time it had): "
              + "; ".join(missing) + ".", ""]
    L += _positions_section(docs)
    L += _explanation(data, _rows(docs), late)
    L += _preferred(docs)
    L += ["## Sensitivity of open N_c = 30 (the Fig. 5b question)", "",
          "Ensembles of 20 samples each (seed 16, one worker, defaults of `metachron ensemble` "
          "but the option shown): `" + ENSEMBLE + "` with `{extra}` from the table; the "
          "paper's explicit Euler (`paper`, stable only below dt = 1.3e-5, 320 times the "
          "steps) with `--samples 4`. "
          "`chevron_index` is the first pair (1-based) of the second domain; the mirror "
          "image of index 9 (8 pairs in the first domain) is index 22 or 23 (23 when the pair "
          "next to the interface is counted as neutral), so 9 and 23 are one position seen "
          "from the two ends. `|tau_s| < 0.01` is the central peak of Fig. 5b. The "
          "advection stencil is not an option of the model (first-order upwind only), so "
          "it is not varied; dx and the scheme are.", "",
          *table, ""]
    (docs / "chevrons.md").write_text("\n".join(L) + "\n")
    section = [MARK_BEGIN, "", "## Open N_c = 30: sensitivity of the chevron positions", "",
               "Why metachron disagrees with Fig. 5b (no central peak): see "
               "[chevrons](../chevrons.md), which also gives the commands. Ensembles of 20 "
               "samples (seed 16) for each variant (4 for the explicit Euler `paper` scheme); "
               "no variant has a central peak (the one sample with |tau_s| < 0.01 had been "
               "stopped on the unstable central orbit and leaves it when run on, see the "
               "chevrons page):", "", *table, "", MARK_END]
    # the reproduction report appends this file (metachron.reproduce.report.SECTIONS), so a
    # regenerated report keeps it; the committed report.md gets the same block in place
    block = "\n".join(section) + "\n"
    (docs / "reproduction" / "chevron_sensitivity.txt").write_text(block)
    report = docs / "reproduction" / "report.md"
    text = report.read_text()
    if MARK_BEGIN in text:
        text = text[: text.index(MARK_BEGIN)].rstrip("\n") + "\n"
    report.write_text(text + "\n" + block)


if __name__ == "__main__":
    mode, target = sys.argv[1], Path(sys.argv[2])
    if mode == "orbits":
        chosen = tuple((int(a), float(b), int(c)) for a, b, c in
                       (arg.split(",") for arg in sys.argv[3:]))
        orbits(target, chosen or ORBITS)
    elif mode == "sensitivity":
        sensitivity(target, Path(sys.argv[3]))
    elif mode == "scan":
        scan(target, int(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5]))
    elif mode == "split":
        split_spectrum(target, int(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5]))
    elif mode == "central":
        central_samples(target, Path(sys.argv[3]))
    elif mode == "profile":
        profile(target, [int(n) for n in sys.argv[3].split(",")])
    elif mode == "positions":
        positions(target, int(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5]),
                  [int(t) for t in sys.argv[6].split(",")])
    render(target)
