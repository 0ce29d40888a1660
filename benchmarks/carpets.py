"""Generate docs/carpets.md: measured statistics of simulated 2D carpets (issue 15, Sec. 5).

Run from the repository root (one process; hours on the shared 2-core machine)::

    PYTHONPATH=src python benchmarks/carpets.py                  # the PLAN, then the page
    PYTHONPATH=src python benchmarks/carpets.py --until UNIX_TIME  # no new sample after it
    PYTHONPATH=src python benchmarks/carpets.py --render         # the page from the cache only
    PYTHONPATH=src python benchmarks/carpets.py --quick OUT      # tiny smoke run into OUT

The work goes in the order of :data:`PLAN` over the carpets of :data:`BATCHES`.

Every sample is one simulation of Eq. 1 on a carpet (``metachron.simulate``, sbdf2, dt =
4e-3, the ensemble's), from the initial condition of Eq. 4 with the seed of
:func:`sample_seed`, stopped when the carpet's phase field has converged (the test of
:func:`metachron.observables.carpet.analyze_phase_field`: every delay along every lattice
direction inside a band of ``2e-3 T`` for ``10 T``, checked every :data:`CHECK_EVERY` time
units on the free-end phases of :mod:`metachron.observables.carpet_run`) or at ``t_max``.
Each finished sample is written at once to ``CACHE/samples/<batch>_<k>.json``, so a rerun
resumes where the last one stopped; the carpet phase model (:mod:`metachron.phase.carpet`)
is integrated from the same initial phases and cached beside it. ``--render`` rewrites
``docs/carpets.md`` and ``docs/figures/carpets_*`` from the cache alone.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from metachron.lattice import Lattice
from metachron.observables.carpet import CarpetAnalysis, analyze_phase_field
from metachron.observables.carpet_run import free_end_phases
from metachron.observables.frequency import beat_frequency
from metachron.observables.states import TOL_PERIOD_FRACTION, WINDOW_PERIODS
from metachron.observers import Observer, RunContext
from metachron.params import ModelParams
from metachron.seeding import derive_seed
from metachron.types import FloatArray

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
CACHE = DOCS / "carpets_data"
MASTER_SEED = 2026
DT = 4e-3
#: Recording interval of the free-end displacements (10 steps; about 33 frames per beat).
RECORD_EVERY = 0.04
#: Time units between two convergence checks of a running sample (carpets of fewer than
#: 1024 flagella; larger ones every twice that).
CHECK_EVERY = 5.0
#: Length of record (time units) on which a check first measures the beat frequency.
TAIL_GUESS = 20.0
#: Codes of the seed rule (:func:`sample_seed`).
KIND_CODES = {"square": 0, "hex": 1}
BC_CODES = {"periodic": 0, "open": 1}


@dataclasses.dataclass(frozen=True)
class Batch:
    """One family of samples: a lattice, its shape and boundaries, eps, count and t_max."""

    name: str
    kind: str
    shape: tuple[int, int]
    bc: tuple[str, str]
    eps: float
    samples: int
    t_max: float
    #: ``t_max`` of the carpet phase model (its own time units; to 20000 the 16 x 16 and
    #: 32 x 32 phase models would cost hours of the shared machine).
    pm_t_max: float = 5000.0

    @property
    def lattice(self) -> Lattice:
        """The carpet's geometry."""
        return Lattice(self.kind, self.shape, self.bc)

    def params(self, k: int) -> ModelParams:
        """Model parameters of sample ``k`` (the paper's, but the geometry, eps and seed)."""
        return ModelParams.carpet(self.kind, self.shape, ",".join(self.bc), eps=self.eps,
                                  seed=sample_seed(self, k))


#: eps of the square carpets; the hexagonal ones take the same ``eps * lambda_max(A)``.
EPS_SQUARE = 0.2
EPS_HEX = EPS_SQUARE * 4.0 / 6.0

BATCHES: tuple[Batch, ...] = (
    Batch("sq8", "square", (8, 8), ("periodic", "periodic"), EPS_SQUARE, 50, 200.0),
    Batch("sq16", "square", (16, 16), ("periodic", "periodic"), EPS_SQUARE, 50, 200.0),
    Batch("hex8", "hex", (8, 8), ("periodic", "periodic"), EPS_HEX, 50, 200.0),
    Batch("hex16", "hex", (16, 16), ("periodic", "periodic"), EPS_HEX, 50, 200.0),
    Batch("open16", "square", (16, 16), ("open", "open"), EPS_SQUARE, 2, 200.0),
    Batch("po16", "square", (16, 16), ("periodic", "open"), EPS_SQUARE, 1, 200.0),
    Batch("sq32", "square", (32, 32), ("periodic", "periodic"), EPS_SQUARE, 50, 200.0),
)


def sample_seed(batch: Batch, k: int) -> int:
    """Seed of sample ``k``: ``derive_seed(MASTER_SEED, kind, rows, cols, bc_rows, bc_cols, k)``
    (a numpy ``SeedSequence`` spawn key; kind 0 square, 1 hex; bc 0 periodic, 1 open)."""
    rows, cols = batch.shape
    return derive_seed(MASTER_SEED, KIND_CODES[batch.kind], rows, cols,
                       BC_CODES[batch.bc[0]], BC_CODES[batch.bc[1]], k)


class CarpetWatch(Observer):
    """Record the free-end displacements ``h_j(L, t)`` every ``interval``; every ``check``
    time units analyse the phase field so far and stop the run once it has converged."""

    def __init__(self, lattice: Lattice, interval: float, check: float | None,
                 t_min: float = 20.0) -> None:
        self.lattice = lattice
        self.interval = interval
        self.every = 0 if check is None else max(1, round(check / interval))
        self.t_min = t_min
        self.times: list[float] = []
        self.ends: list[FloatArray] = []
        self.analysis: CarpetAnalysis | None = None

    def observe(self, run: RunContext) -> None:
        self.times.append(run.t)
        self.ends.append(run.stepper.h[:, -1].copy())
        if self.every and len(self.times) % self.every == 0 and run.t >= self.t_min:
            self.analysis = self.analyze()
            if self.analysis is not None and self.analysis.converged:
                run.request_stop("converged")

    def analyze(self) -> CarpetAnalysis | None:
        """The carpet analysis of the end of the record (None while too short).

        Only the last ``(2 * WINDOW_PERIODS + 4) T`` are analysed: the convergence test looks
        at the delays' final stretch only, so the verdict is that of the whole record, at a
        cost that does not grow with the run (``t_converged`` of the record comes from the
        analysis of the whole record, :func:`run_sample`)."""
        t = np.asarray(self.times)
        x = np.asarray(self.ends)
        recent = t >= t[-1] - TAIL_GUESS
        omega = record_omega(t[recent], x[recent])
        keep = t >= t[-1] - (2 * WINDOW_PERIODS + 4) * 2 * math.pi / omega
        return analyze_ends(t[keep], x[keep], self.lattice)


def record_omega(times: FloatArray, ends: FloatArray) -> float:
    """Beat frequency of the last quarter of a free-end record (at least three periods are
    taken when the quarter is shorter), on at most 16 evenly spread flagella."""
    step = float(times[1] - times[0])
    picks = np.unique(np.linspace(0, ends.shape[1] - 1, min(16, ends.shape[1])).astype(int))
    start = int(0.75 * times.size)
    omega = beat_frequency(ends[start:, picks], step)
    need = math.ceil(3 * 2 * math.pi / (omega * step))
    if times.size - start < need <= times.size:
        omega = beat_frequency(ends[-need:, picks], step)
    return omega


def analyze_ends(times: FloatArray, ends: FloatArray, lattice: Lattice,
                 min_periods: float = 2 * WINDOW_PERIODS) -> CarpetAnalysis | None:
    """:func:`analyze_phase_field` of the free-end phases of a record (the rule of
    ``metachron analyze`` on a carpet run), or None if the record spans fewer than
    ``min_periods`` beat periods (the running check waits for two convergence windows)."""
    omega = record_omega(times, ends)
    period = 2 * math.pi / omega
    if times[-1] - times[0] < min_periods * period:
        return None
    centres, theta = free_end_phases(ends, times, omega)
    return analyze_phase_field(centres, theta, lattice, window=WINDOW_PERIODS * period,
                               tol=TOL_PERIOD_FRACTION * period)


def _rounded(values: FloatArray, digits: int) -> list[float]:
    return [round(float(v), digits) for v in np.asarray(values).ravel()]


def run_sample(batch: Batch, k: int) -> dict[str, Any]:
    """Simulate sample ``k`` of ``batch``; its analysis and final fields as a JSON record."""
    from metachron.seeding import initial_phases
    from metachron.simulate import simulate

    params = batch.params(k)
    lattice = params.geometry
    check = CHECK_EVERY if lattice.n_sites < 1024 else 2 * CHECK_EVERY
    watch = CarpetWatch(lattice, RECORD_EVERY, check)
    start = time.perf_counter()
    res = simulate(params, batch.t_max, dt=DT, record_every=check, observers=[watch])
    wall = time.perf_counter() - start
    t = np.asarray(watch.times)
    x = np.asarray(watch.ends)
    a = analyze_ends(t, x, lattice, min_periods=4.0)
    if a is None:
        raise RuntimeError(f"{batch.name} sample {k}: record too short to analyse")
    centres, theta = free_end_phases(x, t, a.omega)
    final = res.h[-1]
    mid = final.shape[-1] // 2
    return {
        "batch": batch.name, "sample": k, "seed": params.seed, "kind": batch.kind,
        "shape": list(batch.shape), "bc": list(batch.bc), "eps": batch.eps,
        "t_max": batch.t_max, "dt": DT, **a.to_dict(),
        "t_end": float(t[-1]), "steps": res.steps, "wall_seconds": wall,
        "stop_reason": res.diagnostics["stop_reason"] or "t_max",
        "theta0": _rounded(initial_phases(params.seed, lattice.n_sites), 6),
        "theta_final": _rounded(theta[-1], 5), "t_theta_final": float(centres[-1]),
        "h_end_final": _rounded(final[:, -1], 5), "h_mid_final": _rounded(final[:, mid], 5),
        "xi_mid": float(res.xi[mid]), "t_final": float(res.times[-1]),
    }


def _write_json(path: Path, data: Any) -> None:
    """Write ``data`` as JSON atomically (a rerun never sees half a record)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data) + "\n")
    tmp.replace(path)


def sample_path(cache: Path, batch: Batch, k: int) -> Path:
    """Cache file of one simulated sample."""
    return cache / "samples" / f"{batch.name}_{k:03d}.json"


def simulate_batch(batch: Batch, cache: Path, until: float | None = None,
                   log: Any = sys.stdout) -> int:
    """Simulate the samples of ``batch`` missing from the cache, in order; stop starting new
    ones once the wall clock passes ``until`` (a Unix time). Returns the samples now cached."""
    done = 0
    for k in range(batch.samples):
        path = sample_path(cache, batch, k)
        if path.exists():
            done += 1
            continue
        if until is not None and time.time() > until:
            break
        rec = run_sample(batch, k)
        _write_json(path, rec)
        done += 1
        print(f"{time.strftime('%H:%M:%S')} {batch.name} {k}: {rec['state']} "
              f"{rec['wave_vector']} defects {rec['n_defects']} t_end {rec['t_end']:.1f} "
              f"wall {rec['wall_seconds']:.0f} s", file=log, flush=True)
    return done


# --------------------------------------------------------------------- the phase model
def reduced_gamma(cache: Path) -> dict[str, Any]:
    """The phase reduction of the isolated flagellum (``phase_reduce()``, the paper's L, c,
    dx), cached as ``CACHE/gamma.json``: ``omega``, the Fourier coefficients, ``A``, ``alpha``."""
    path = cache / "gamma.json"
    if path.exists():
        data: dict[str, Any] = json.loads(path.read_text())
        return data
    from metachron.phase.reduction import phase_reduce

    red = phase_reduce()
    data = {"source": "phase_reduce() of the isolated flagellum (L = 12, c = 1.5, dx = 0.15)",
            "omega": red.omega, "cos": list(red.coupling.cos_coeffs),
            "sin": list(red.coupling.sin_coeffs), "A": red.A, "alpha": red.alpha}
    _write_json(path, data)
    return data


#: Harmonics of the reduced Gamma with both coefficients below this are dropped before the
#: phase model runs (every even harmonic, 1e-28, and m >= 5, at most 1.5e-5): each kept
#: harmonic costs one sine per link and step.
GAMMA_DROP = 1e-4


def gamma_of(data: dict[str, Any]) -> Any:
    """The :class:`~metachron.phase.coupling_function.CouplingFunction` of a Gamma record,
    without the harmonics below :data:`GAMMA_DROP`."""
    from metachron.phase.coupling_function import CouplingFunction

    a = [0.0 if max(abs(c), abs(s)) < GAMMA_DROP else c
         for c, s in zip(data["cos"], data["sin"], strict=True)]
    b = [0.0 if max(abs(c), abs(s)) < GAMMA_DROP else s
         for c, s in zip(data["cos"], data["sin"], strict=True)]
    a[0] = data["cos"][0]
    return CouplingFunction(tuple(a), tuple(b), name=data["source"])


def sinusoidal_gamma(omega: float = 1.117935, alpha_over_pi: float = -0.3) -> dict[str, Any]:
    """A Gamma record of ``-sin(psi + alpha)`` (the quick mode's: no phase reduction)."""
    alpha = alpha_over_pi * math.pi
    return {"source": f"sinusoidal Gamma = -sin(psi + alpha), alpha = {alpha_over_pi:g} pi",
            "omega": omega, "cos": [0.0, -math.sin(alpha)], "sin": [0.0, -math.cos(alpha)],
            "A": 1.0, "alpha": alpha}


def pm_path(cache: Path, batch: Batch) -> Path:
    """Cache file of a batch's phase-model predictions."""
    return cache / "phase_model" / f"{batch.name}.json"


def phase_model_batch(batch: Batch, cache: Path, gamma: dict[str, Any],
                      samples: list[int]) -> dict[str, Any]:
    """The carpet phase model from the initial phases of Eq. 4 of the given samples of
    ``batch`` (the same seeds, the same phases per flat site index), integrated until the
    phases lock (the integrator's test, ``tol = 1e-6``) or ``t_max``, and classified.

    Cached per sample in ``CACHE/phase_model/<batch>.json``; only the samples missing there
    are integrated (a locked sample is frozen, so its result does not depend on its batch).
    """
    from metachron.observables.carpet import classify_carpet, wave_vector
    from metachron.phase.carpet import integrate_carpet, random_carpet_phases

    path = pm_path(cache, batch)
    data: dict[str, Any] = (json.loads(path.read_text()) if path.exists() else
                            {"batch": batch.name, "gamma": gamma["source"],
                             "omega": gamma["omega"], "eps": batch.eps,
                             "t_max": batch.pm_t_max,
                             "gamma_drop": GAMMA_DROP, "wall_seconds": 0.0, "samples": {}})
    todo = [k for k in samples if str(k) not in data["samples"]]
    if not todo:
        return data
    lat = batch.lattice
    theta0 = random_carpet_phases(lat, [sample_seed(batch, k) for k in todo])
    start = time.perf_counter()
    run, _ = integrate_carpet(theta0, lat, gamma_of(gamma), eps=batch.eps,
                              omega=gamma["omega"], t_max=data["t_max"])
    data["wall_seconds"] += time.perf_counter() - start
    data["dt"] = run.dt
    for i, k in enumerate(todo):
        cls = classify_carpet(run.phi[i], lat, converged=bool(run.converged[i]))
        heading = wave_vector(run.phi[i], lat) if lat.periodic else None
        data["samples"][str(k)] = {
            "state": cls.state, "n_defects": cls.n_defects,
            "wave_vector": None if cls.wave_vector is None else list(cls.wave_vector),
            "heading": None if heading is None else list(heading),
            "converged": bool(run.converged[i]), "t": float(run.t[i]),
            "phi_final": _rounded(run.phi[i], 5)}
    _write_json(path, data)
    return data


# --------------------------------------------------------------------- the driver
#: The order of the work: (batch, samples to have simulated) or (batch, "pm") for the phase
#: model of the batch's simulated samples (those missing from its cache). On the shared
#: machine the 32 x 32 batch gets its first samples before the second half of the others.
PLAN: tuple[tuple[str, int | str], ...] = (
    ("sq8", 50), ("hex8", 50), ("sq16", 50), ("sq32", 5), ("hex16", 25), ("open16", 2),
    ("po16", 1), ("hex16", 50), ("sq32", 10),
    ("sq8", "pm"), ("hex8", "pm"), ("sq16", "pm"), ("hex16", "pm"), ("open16", "pm"),
    ("po16", "pm"), ("sq32", "pm"), ("sq32", 50), ("sq32", "pm"),
)


def simulated(cache: Path, batch: Batch) -> list[int]:
    """The samples of ``batch`` in the cache."""
    return [k for k in range(batch.samples) if sample_path(cache, batch, k).exists()]


def run_plan(batches: tuple[Batch, ...], plan: tuple[tuple[str, int | str], ...], cache: Path,
             gamma: dict[str, Any], until: float | None, log: Any = sys.stdout) -> None:
    """Work through ``plan`` (see :data:`PLAN`); no new simulation starts after ``until``."""
    by = {b.name: b for b in batches}
    for name, what in plan:
        batch = by[name]
        if what == "pm":
            data = phase_model_batch(batch, cache, gamma, simulated(cache, batch))
            print(f"{time.strftime('%H:%M:%S')} {name} phase model: "
                  f"{len(data['samples'])} samples, {data['wall_seconds']:.0f} s",
                  file=log, flush=True)
        else:
            simulate_batch(dataclasses.replace(batch, samples=int(what)), cache, until, log)


# --------------------------------------------------------------------- the page
def load_samples(cache: Path, batch: Batch) -> list[dict[str, Any]]:
    """The cached simulation records of ``batch``, by sample index."""
    return [json.loads(sample_path(cache, batch, k).read_text())
            for k in simulated(cache, batch)]


def load_pm(cache: Path, batch: Batch) -> dict[str, Any] | None:
    """The cached phase-model predictions of ``batch`` (None if not run)."""
    path = pm_path(cache, batch)
    return json.loads(path.read_text()) if path.exists() else None


def share(count: int, total: int) -> str:
    """``count (p %, lo-hi %)`` with the 95 % Wilson interval."""
    from metachron.statistics import wilson_interval

    if total == 0:
        return "-"
    lo, hi = wilson_interval(count, total)
    return f"{count} ({100 * count / total:.0f} %, {100 * lo:.0f}-{100 * hi:.0f} %)"


def _median(values: list[float]) -> str:
    return f"{float(np.median(values)):.1f}" if values else "-"


def _quartiles(values: list[float]) -> str:
    if not values:
        return "-"
    q1, q2, q3 = np.percentile(values, [25, 50, 75])
    return f"{q2:.1f} ({q1:.1f}-{q3:.1f})"


def describe(batch: Batch) -> str:
    """``square 16x16 periodic`` and the like."""
    bc = batch.bc[0] if batch.bc[0] == batch.bc[1] else ",".join(batch.bc)
    return f"{batch.kind} {batch.shape[0]}x{batch.shape[1]} {bc}"


def state_counts(records: list[dict[str, Any]]) -> collections.Counter[str]:
    """How many records end in each state."""
    return collections.Counter(r["state"] for r in records)


def state_rows(batches: list[Batch], cache: Path) -> list[str]:
    """The measured table of final states (one row per batch)."""
    out = ["| carpet | eps | samples | in-phase | plane-wave | defects | unsynchronized | "
           "converged | median t_conv (quartiles) | median t_end | wall per sample (s) |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for b in batches:
        rec = load_samples(cache, b)
        n = len(rec)
        c = state_counts(rec)
        conv = [r["t_converged"] for r in rec if r["converged"]]
        cells = [share(c[s], n) for s in ("in-phase", "plane-wave", "defects",
                                          "unsynchronized")]
        out.append(f"| {describe(b)} | {b.eps:.4g} | {n} of {b.samples} | " + " | ".join(cells)
                   + f" | {share(len(conv), n)} | {_quartiles(conv)} | "
                   f"{_median([r['t_end'] for r in rec])} | "
                   f"{_median([r['wall_seconds'] for r in rec])} |")
    return out


def hex_norm(m: int, n: int) -> int:
    """``m^2 + n^2 - m n``: the squared length of a hexagonal wave vector (in units of the
    shortest), the same on every vector the lattice's 60-degree rotations relate."""
    return m * m + n * n - m * n


def shell_of(batch: Batch, k: tuple[int, int]) -> tuple[int, int]:
    """The wave vector's class under the lattice's symmetries: ``(|m|, |n|)`` sorted on the
    square lattice (axis exchange and reversals), ``(m^2 + n^2 - m n, 0)`` on the hexagonal."""
    m, n = k
    if batch.kind == "hex":
        return (hex_norm(m, n), 0)
    a, b = sorted((abs(m), abs(n)))
    return (a, b)


def gain_omega(batch: Batch, k: tuple[int, int], omega_iso: float) -> float:
    """``omega_iso / (1 - eps lambda_k)``: the beat frequency of the plane wave ``k`` by the
    gain formula of docs/theory.md (exact for ``k = 0``), ``lambda_k`` the eigenvalue of the
    lattice's adjacency for the wave vector."""
    a = 2 * math.pi * k[0] / batch.shape[0]
    b = 2 * math.pi * k[1] / batch.shape[1]
    lam = 2 * math.cos(a) + 2 * math.cos(b)
    if batch.kind == "hex":
        lam += 2 * math.cos(a - b)
    return omega_iso / (1 - batch.eps * lam)


def wave_lines(batches: list[Batch], cache: Path, omega_iso: float) -> list[str]:
    """Wave-vector distribution per periodic batch: ranked listing, classes, frequencies."""
    from metachron.statistics import wilson_interval

    out = ["| carpet | waves (plane or in-phase) | most frequent | its share | "
           "wave vectors: count | classes: count |",
           "|---|---|---|---|---|---|"]
    freq = ["| carpet | class | samples | measured omega (mean) | gain formula |",
            "|---|---|---|---|---|"]
    for b in batches:
        rec = [r for r in load_samples(cache, b) if r["wave_vector"] is not None]
        waves = collections.Counter(tuple(r["wave_vector"]) for r in rec)
        if not waves:
            out.append(f"| {describe(b)} | 0 | - | - | - | - |")
            continue
        ranked = sorted(waves.items(), key=lambda kv: (-kv[1], kv[0]))
        classes: collections.Counter[tuple[int, int]] = collections.Counter()
        for k, c in waves.items():
            classes[shell_of(b, k)] += c
        top, top_n = ranked[0]
        lo, hi = wilson_interval(top_n, len(rec))
        out.append(
            f"| {describe(b)} | {len(rec)} | [{top[0]}, {top[1]}] | {top_n} of {len(rec)} "
            f"({100 * lo:.0f}-{100 * hi:.0f} %) | "
            + ", ".join(f"[{m}, {n}]: {c}" for (m, n), c in ranked) + " | "
            + ", ".join(f"{_class_name(b, k)}: {c}" for k, c in sorted(classes.items()))
            + " |")
        for cls in sorted(classes):
            members = [r for r in rec if shell_of(b, tuple(r["wave_vector"])) == cls]
            k0 = tuple(members[0]["wave_vector"])
            freq.append(f"| {describe(b)} | {_class_name(b, cls)} | {len(members)} | "
                        f"{np.mean([r['omega'] for r in members]):.4f} | "
                        f"{gain_omega(b, k0, omega_iso):.4f} |")
    return [*out, "", *freq]


def _class_name(batch: Batch, cls: tuple[int, int]) -> str:
    if batch.kind == "hex":
        return f"length^2 {cls[0]}"
    return f"{{{cls[0]}, {cls[1]}}}"


def pm_rows(batches: list[Batch], cache: Path) -> list[str]:
    """The phase model's predictions from the same initial phases, against the simulations."""
    out = ["| carpet | samples | phase model: in-phase | plane-wave | defects | "
           "unsynchronized | locked by its t_max | its median t_lock | last frame a plane "
           "wave | same state as the simulation | same wave vector |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for b in batches:
        rec = {r["sample"]: r for r in load_samples(cache, b)}
        pm = load_pm(cache, b)
        if pm is None:
            out.append(f"| {describe(b)} | 0 | not run | | | | | | | | |")
            continue
        both = [k for k in rec if str(k) in pm["samples"]]
        p = [pm["samples"][str(k)] for k in both]
        c = state_counts(p)
        n = len(p)
        same = sum(pm["samples"][str(k)]["state"] == rec[k]["state"] for k in both)
        waves = [k for k in both if rec[k]["wave_vector"] is not None]
        same_k = sum(pm["samples"][str(k)]["heading"] == rec[k]["wave_vector"]
                     for k in waves)
        locked = [q["t"] for q in p if q["converged"]]
        out.append(f"| {describe(b)} | {n} | "
                   + " | ".join(share(c[s], n) for s in ("in-phase", "plane-wave", "defects",
                                                          "unsynchronized"))
                   + f" | {len(locked)} (t_max {pm['t_max']:g}) | {_median(locked)} | "
                   f"{sum(q.get('heading') is not None for q in p)} | "
                   f"{share(same, n)} | {same_k} of {len(waves)} |")
    return out


#: Converged samples a size needs for its median to enter a growth exponent.
MIN_CONVERGED = 5


def convergence_lines(batches: list[Batch], cache: Path) -> tuple[list[str], list[Any]]:
    """Median convergence time per size (converged samples) and the growth exponent between
    successive sizes of one lattice kind, ``log(t2 / t1) / log(N2 / N1)``."""
    out = ["| carpet | flagella N | converged | median t_conv | median t_conv in beats | "
           "growth exponent from the previous size |", "|---|---|---|---|---|---|"]
    points = []
    previous: dict[tuple[str, tuple[str, str]], tuple[int, float, int]] = {}
    for b in batches:
        rec = load_samples(cache, b)
        conv = [r for r in rec if r["converged"]]
        n_sites = b.shape[0] * b.shape[1]
        if not conv:
            out.append(f"| {describe(b)} | {n_sites} | 0 of {len(rec)} | - | - | - |")
            continue
        t = float(np.median([r["t_converged"] for r in conv]))
        beats = float(np.median([r["t_converged"] * r["omega"] / (2 * math.pi) for r in conv]))
        key = (b.kind, b.bc)
        slope = "-"
        if key in previous:
            n0, t0, c0 = previous[key]
            slope = (f"{math.log(t / t0) / math.log(n_sites / n0):.2f}"
                     if min(c0, len(conv)) >= MIN_CONVERGED else
                     f"- (fewer than {MIN_CONVERGED} converged)")
        previous[key] = (n_sites, t, len(conv))
        points.append((b, [r["t_converged"] for r in conv]))
        out.append(f"| {describe(b)} | {n_sites} | {len(conv)} of {len(rec)} | {t:.1f} | "
                   f"{beats:.1f} | {slope} |")
    return out, points


# --------------------------------------------------------------------- figures
def _figure(width: float, height: float) -> Any:
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), layout="constrained")


def wave_vector_figure(batches: list[Batch], cache: Path, path: Path) -> bool:
    """Counts of the final wave vectors ``[m, n]`` of every periodic batch, as maps."""
    shown = [b for b in batches if any(r["wave_vector"] is not None
                                       for r in load_samples(cache, b))]
    if not shown:
        return False
    fig = _figure(3.0 * len(shown), 3.0)
    for ax, b in zip(np.atleast_1d(fig.subplots(1, len(shown))), shown, strict=True):
        waves = collections.Counter(tuple(r["wave_vector"]) for r in load_samples(cache, b)
                                    if r["wave_vector"] is not None)
        reach = max(2, max(max(abs(m), abs(n)) for m, n in waves))
        grid = np.zeros((2 * reach + 1, 2 * reach + 1))
        for (m, n), c in waves.items():
            grid[m + reach, n + reach] = c
        im = ax.imshow(np.where(grid > 0, grid, np.nan), origin="lower", cmap="viridis",
                       extent=(-reach - 0.5, reach + 0.5, -reach - 0.5, reach + 0.5),
                       vmin=0, vmax=max(waves.values()))
        for (m, n), c in waves.items():
            ax.text(n, m, str(c), ha="center", va="center", color="white", fontsize=8)
        ax.set(xlabel="n (along a row)", ylabel="m (down a column)", title=describe(b))
        fig.colorbar(im, ax=ax, shrink=0.8)
    fig.savefig(path, dpi=100)
    return True


def convergence_figure(points: list[Any], path: Path) -> bool:
    """Convergence times of the converged samples against the number of flagella."""
    if not points:
        return False
    fig = _figure(4.5, 3.2)
    ax = fig.add_subplot()
    colours = {"square": "tab:blue", "hex": "tab:orange"}
    seen = set()
    for b, times in points:
        if b.bc != ("periodic", "periodic"):
            continue
        n = b.shape[0] * b.shape[1] * (1.15 if b.kind == "hex" else 1.0)  # side by side
        jitter = np.exp(np.linspace(-0.05, 0.05, len(times)))
        label = None if b.kind in seen else b.kind
        seen.add(b.kind)
        ax.scatter(n * jitter, times, s=10, alpha=0.6, color=colours[b.kind], label=label)
        ax.scatter([n], [np.median(times)], marker="_", s=300, color="black")
    ax.set(xscale="log", yscale="log", xlabel="flagella N = rows x cols",
           ylabel="t_converged")
    ax.set_title("converged samples (bar: median; hex shifted right)", fontsize=9)
    ax.legend()
    fig.savefig(path, dpi=100)
    return True


def snapshot_figure(batch: Batch, record: dict[str, Any], path: Path) -> None:
    """Phase field (defects marked) and the waveform seen from above, ``h_j(L)`` and
    ``h_j(L/2)``, of one sample's last frame."""
    from metachron.observables.carpet import find_defects
    from metachron.plotting.carpet import plot_lattice_field, plot_phase_field

    lat = batch.lattice
    fig = _figure(12.0, 3.6)
    a1, a2, a3 = fig.subplots(1, 3)
    theta = np.asarray(record["theta_final"])
    plot_phase_field(a1, theta, lat)
    k = record["wave_vector"]
    a1.set_title(f"phase at t = {record['t_theta_final']:.1f}: {record['state']}"
                 + (f" [{k[0]}, {k[1]}]" if k is not None else "")
                 + f"; {len(find_defects(theta, lat))} defects in this frame", fontsize=9)
    plot_lattice_field(a2, np.asarray(record["h_end_final"]), lat, label=r"$h_j(L)$")
    a2.set_title(f"free end h_j(L) at t = {record['t_final']:.1f}", fontsize=9)
    plot_lattice_field(a3, np.asarray(record["h_mid_final"]), lat,
                       label=rf"$h_j({record['xi_mid']:g})$")
    a3.set_title(f"mid-length h_j(xi = {record['xi_mid']:g})", fontsize=9)
    fig.suptitle(f"{describe(batch)}, eps = {batch.eps:.4g}, sample {record['sample']} "
                 f"(seed {record['seed']})", fontsize=10)
    fig.savefig(path, dpi=90)


def delay_fields(batch: Batch, record: dict[str, Any]) -> dict[str, FloatArray]:
    """Delays ``tau = psi / omega`` of the last frame per direction, on the grid of the
    link's first site (NaN where a direction has no link, e.g. the last row of an open
    axis)."""
    from metachron.observables.carpet import carpet_delays

    lat = batch.lattice
    theta = np.asarray(record["theta_final"])
    out = {}
    for d, tau in carpet_delays(theta, lat, record["omega"]).items():
        low, _ = lat.neighbour_pairs(d)
        grid = np.full(lat.n_sites, np.nan)
        grid[low] = tau
        out[d] = grid
    return out


def open_figure(batch: Batch, records: list[dict[str, Any]], path: Path) -> None:
    """Open carpets: the phase field and the delay fields along rows and columns per sample."""
    from metachron.observables.carpet import find_defects
    from metachron.plotting.carpet import plot_lattice_field, plot_phase_field

    lat = batch.lattice
    fig = _figure(10.0, 3.0 * len(records))
    axes = np.atleast_2d(fig.subplots(len(records), 3))
    for row, r in zip(axes, records, strict=True):
        plot_phase_field(row[0], np.asarray(r["theta_final"]), lat)
        theta = np.asarray(r["theta_final"])
        row[0].set_title(f"sample {r['sample']}: {r['state']}; "
                         f"{len(find_defects(theta, lat))} defects in this frame", fontsize=9)
        fields = delay_fields(batch, r)
        limit = max(float(np.nanmax(np.abs(f))) for f in fields.values()) or 1.0
        for ax, d in zip(row[1:], ("col", "row"), strict=True):
            plot_lattice_field(ax, fields[d], lat, limit=limit, label=f"tau_{d}")
            ax.set_title(f"tau_{d}: to the {'right' if d == 'col' else 'next row'} "
                         "neighbour", fontsize=9)
    fig.savefig(path, dpi=80)


def interface_shape(lines: FloatArray) -> str:
    """What the sign changes of the delays along parallel lines of links draw (each row of
    ``lines`` is one line): no interface, a straight one, a bent one, or two per line."""
    flips = [np.flatnonzero(np.diff(np.sign(line)) != 0) + 1 for line in lines]
    counts = np.array([len(f) for f in flips])
    if np.mean(counts == 0) >= 0.8:
        sign = "+" if np.mean(lines) > 0 else "-"
        return f"no interface (tau {sign} on most links: one direction of travel)"
    single = [int(f[0]) for f in flips if len(f) == 1]
    if np.mean(counts == 1) >= 0.8:
        spread = max(single) - min(single)
        where = f"at site {min(single)}" + (f"-{max(single)}" if spread else "")
        return ("a straight interface " if spread <= 2 else "a bent interface ") + where
    if np.mean(counts == 2) >= 0.5:
        return "two interfaces per line (a V, corner or closed interface)"
    return f"irregular ({int(np.sum(counts))} sign changes over {len(flips)} lines)"


def open_pattern(batch: Batch, record: dict[str, Any]) -> str:
    """Numbers of an open carpet's last frame: per direction the mean delay, the share of
    positive delays and where the delays change sign (the 1D chevron's interface) along
    each line of links."""
    lat = batch.lattice
    fields = delay_fields(batch, record)
    rows, cols = lat.shape
    parts = []
    for d, name, lines in (("col", "along rows", "rows"), ("row", "down columns", "columns")):
        grid = fields[d].reshape(rows, cols)
        grid = grid[:, :-1] if d == "col" else grid[:-1, :].T  # one line of links per row
        flips = [np.flatnonzero(np.diff(np.sign(line)) != 0) + 1 for line in grid]
        where = collections.Counter(int(f) for fl in flips for f in fl)
        ranked = ", ".join(f"{p}: {c}" for p, c in sorted(where.items(),
                                                         key=lambda kv: (-kv[1], kv[0]))[:4])
        parts.append(
            f"tau_{d} ({name}): {interface_shape(grid)}; mean {np.mean(grid):+.4f}, "
            f"{100 * np.mean(grid > 0):.0f} % "
            f"positive, {sum(len(f) > 0 for f in flips)} of {len(flips)} {lines} change "
            f"sign ({sum(len(f) for f in flips)} changes; at site: count {ranked or '-'})")
    return "; ".join(parts)


def movie(batch: Batch, record: dict[str, Any], stem: Path, frames: int = 120,
          t_end: float | None = None) -> list[Path]:
    """Re-simulate one sample from Eq. 4 and write ``STEM.gif`` and ``STEM.mp4``: its phase
    field and its free end seen from above, ``frames`` frames to ``t_end`` (default the
    sample's stopping time)."""
    from metachron.plotting.carpet import carpet_movie_frames
    from metachron.reproduce.movies import write_gif, write_mp4
    from metachron.simulate import simulate

    lat = batch.lattice
    t_end = record["t_end"] if t_end is None else t_end
    watch = CarpetWatch(lat, RECORD_EVERY, None)
    simulate(batch.params(record["sample"]), t_end, dt=DT, record_every=t_end,
             observers=[watch])
    t = np.asarray(watch.times)
    x = np.asarray(watch.ends)
    centres, theta = free_end_phases(x, t, record["omega"])
    picks = np.unique(np.linspace(0, centres.size - 1, frames).round().astype(int))
    index = np.searchsorted(t, centres[picks])
    images = carpet_movie_frames(centres[picks], theta[picks], x[index], lat,
                                 title=describe(batch), dpi=50)
    return [write_gif(images, stem.with_suffix(".gif"), fps=12),
            write_mp4(images, stem.with_suffix(".mp4"), fps=12)]


def class_uniformity(batch: Batch, records: list[dict[str, Any]]) -> tuple[str, float | None]:
    """Whether the plane waves of the most populated non-zero class spread evenly over the
    class's wave vectors (the lattice's symmetry makes them equivalent): a sentence and the
    chi-square p (``("", None)`` without plane waves to test)."""
    from scipy.stats import chisquare

    from metachron.phase.carpet import wave_vectors

    waves = collections.Counter(tuple(r["wave_vector"]) for r in records
                                if r["wave_vector"] not in (None, [0, 0]))
    if not waves:
        return "", None
    classes: collections.Counter[tuple[int, int]] = collections.Counter()
    for k, c in waves.items():
        classes[shell_of(batch, k)] += c
    best = max(classes, key=lambda c: (classes[c], c))
    members = [k for k in wave_vectors(batch.lattice) if shell_of(batch, k) == best]
    counts = [waves.get(k, 0) for k in members]
    if len(members) < 2:
        return "", None
    p = float(chisquare(counts).pvalue)
    return (f"{describe(batch)}: the class {_class_name(batch, best)} ({len(members)} wave "
            f"vectors) holds {classes[best]} plane wave(s), counts "
            + ", ".join(f"[{m}, {n}]: {waves.get((m, n), 0)}" for m, n in members)
            + f"; chi-square test of equal shares p = {p:.2f}"
            + (" (fewer than 5 expected per wave vector: a rough test)."
               if classes[best] < 5 * len(members) else ".")), p


def unconverged_lines(batches: list[Batch], cache: Path) -> list[str]:
    """The samples that had not converged by t_max and have no defects: the wave vector
    their last frame already has (within half a step on every link), if any."""
    from metachron.observables.carpet import axis_windings, wave_vector

    out = []
    for b in batches:
        for r in load_samples(cache, b):
            if r["state"] != "unsynchronized":
                continue
            theta = np.asarray(r["theta_final"])
            k = wave_vector(theta, b.lattice)
            m, n = axis_windings(theta, b.lattice)
            text = (f"* {describe(b)}, sample {r['sample']}: not converged at t = "
                    f"{r['t_end']:.0f}, no defects; ")
            if k is not None:
                text += (f"its last frame is the plane wave [{k[0]}, {k[1]}] within half a "
                         "step on every link (still drifting).")
            elif np.unique(m).size == 1 and np.unique(n).size == 1:
                text += (f"every column winds by m = {int(m.flat[0])} and every row by n = "
                         f"{int(n.flat[0])}: topologically the twisted state "
                         f"[{int(m.flat[0])}, {int(n.flat[0])}], but its phase differences "
                         "are not yet all within half a step of the plane wave's.")
            else:
                text += "its columns and rows wind by different numbers."
            out.append(text)
    if not out:
        return []
    return ["Samples without defects that had not converged by t_max:", "", *out, ""]


def summary(batches: list[Batch], cache: Path, omega_iso: float) -> list[str]:
    """The page's findings, each from the numbers of the sections below."""
    from metachron.statistics import wilson_interval

    out = ["## Summary", ""]
    for b in batches:
        rec = load_samples(cache, b)
        if not rec:
            continue
        c = state_counts(rec)
        n = len(rec)
        out.append(f"* **{describe(b)}** ({n} samples): " + ", ".join(
            f"{s} {c[s]}" for s in ("in-phase", "plane-wave", "defects", "unsynchronized")
            if c[s]) + ".")
    waves = {b.name: collections.Counter(tuple(r["wave_vector"]) for r in load_samples(cache, b)
                                         if r["wave_vector"] not in (None, [0, 0]))
             for b in batches}
    for b in batches:
        w = waves[b.name]
        rec = load_samples(cache, b)
        if not w:
            continue
        (top, top_n), = sorted(w.items(), key=lambda kv: (-kv[1], kv[0]))[:1]
        zero = sum(r["wave_vector"] == [0, 0] for r in rec)
        lo, hi = wilson_interval(zero, len(rec))
        larger = ("larger than" if zero > top_n else "smaller than" if zero < top_n
                  else "as large as")
        out.append(
            f"* {describe(b)}: {sum(w.values())} plane wave(s) over {len(w)} wave "
            f"vector(s); the most frequent, [{top[0]}, {top[1]}], holds {top_n}. The in-phase "
            f"state's basin, {zero} of {len(rec)} ({100 * lo:.0f}-{100 * hi:.0f} %), is "
            f"{larger} that.")
    tests = [(b, class_uniformity(b, load_samples(cache, b))[1]) for b in batches]
    tests = [(b, pv) for b, pv in tests if pv is not None]
    if tests:
        even = all(pv > 0.05 for _, pv in tests)
        out.append(
            "* Does one wave dominate (Solovev & Friedrich 2022 find one dominant wave in "
            "their carpets)? Within the most populated class of non-zero wave vectors, "
            "equal shares of the symmetry partners give chi-square p = "
            + ", ".join(f"{pv:.2f} ({describe(b)})" for b, pv in tests)
            + (": no wave dominates its symmetry partners. In this model the carpet's axes "
               "are equivalent (the same nearest-neighbour coupling along both, and a "
               "flagellum has no direction in the carpet's plane), so a dominant wave "
               "could only come from the initial phases; a carpet whose cilia beat along a "
               "common direction is not symmetric in that way." if even else
               ": the partners are not equally frequent (see the counts below)."))
    conv_line = []
    for b in batches:
        rec = load_samples(cache, b)
        if rec:
            t = [r["t_converged"] for r in rec if r["converged"]]
            conv_line.append(f"{describe(b)} {len(t)} of {len(rec)}"
                             + (f" (median t_conv {np.median(t):.1f})" if t else ""))
    if conv_line:
        out.append("* Converged by t_max: " + "; ".join(conv_line) + ".")
    agree = []
    for b in batches:
        rec = {r["sample"]: r for r in load_samples(cache, b)}
        pm = load_pm(cache, b)
        if pm is None or not rec:
            continue
        both = [k for k in rec if str(k) in pm["samples"]]
        same = sum(pm["samples"][str(k)]["state"] == rec[k]["state"] for k in both)
        agree.append(f"{describe(b)} {same} of {len(both)}")
    if agree:
        out.append("* The phase model from the same initial phases ends in the same state "
                   "as the simulation in: " + "; ".join(agree) + ".")
    dev, sync = [], []
    for b in batches:
        for r in load_samples(cache, b):
            if r["wave_vector"] is not None and r["converged"]:
                k = (r["wave_vector"][0], r["wave_vector"][1])
                dev.append(abs(r["omega"] / gain_omega(b, k, omega_iso) - 1))
                if k == (0, 0):
                    sync.append(r["omega"])
    if dev:
        out.append(f"* The measured beat frequency of every converged wave is within "
                   f"{100 * max(dev):.2f} % of the gain formula `omega_iso / (1 - eps "
                   "lambda_k)` (Wave vectors, below)"
                   + (f"; the in-phase states beat at {min(sync):.4f}-{max(sync):.4f} against "
                      f"the exact {5 * omega_iso:.4f}, the time error of sbdf2 at dt = {DT:g} "
                      "that [docs/theory.md](theory.md) measures on rings" if sync else "") + ".")
    return [*out, ""]


def render(batches: tuple[Batch, ...], cache: Path, docs: Path, quick: bool = False) -> Path:
    """Write ``docs/carpets.md`` and ``docs/figures/carpets_*`` from the cache."""
    figures = docs / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    gamma = json.loads((cache / "gamma.json").read_text())
    omega_iso = gamma["omega"]
    periodic = [b for b in batches if b.bc == ("periodic", "periodic")]
    open_ = [b for b in batches if b.bc != ("periodic", "periodic")]
    counts = {b.name: len(simulated(cache, b)) for b in batches}
    machine = ("the shared 2-core development VM (one process at nice 10; samples 25-49 of "
               "32 x 32 two processes side by side; beside up to seven other jobs; load "
               "average 3-10)") if not quick else "the test machine"
    command = ("PYTHONPATH=src python benchmarks/carpets.py" if not quick
               else "python benchmarks/carpets.py --quick OUT")
    L = ["# 2D carpets: states, waves, convergence and the phase model", "",
         f"Generated by `{command}` (`--render` rewrites this page and its figures from the "
         f"cache `{cache.relative_to(docs.parent) if cache.is_relative_to(docs.parent) else cache}`"
         " alone; a rerun without it simulates the samples missing from the cache and "
         f"resumes). Computed on {machine}, {time.strftime('%Y-%m-%d')}. How to simulate, "
         "analyse and plot a carpet: [the carpets guide](guide/carpets.md).", "",
         "## What was run", "",
         "Each sample is one simulation of the full model (Eq. 1) on a carpet with the "
         "paper's flagellum (L = 12, c = 1.5, dx = 0.15), sbdf2 with dt = "
         f"{DT:g} (the ensembles' step), from the initial condition of Eq. 4: phases "
         "`theta_j^0` uniform and independent, drawn for the flat site index "
         "`j = row * cols + col` exactly as for `rows * cols` flagella in 1D. The seed of "
         f"sample `k` is `derive_seed({MASTER_SEED}, kind, rows, cols, bc_rows, bc_cols, k)` "
         "(`metachron.seeding`: a numpy `SeedSequence` with that spawn key; kind 0 square, "
         "1 hexagonal; bc 0 periodic, 1 open).", "",
         f"* Square carpets at eps = {EPS_SQUARE:g}; hexagonal ones at eps = "
         f"{EPS_SQUARE:g} x 4/6 = {EPS_HEX:.4f}, the same `eps * lambda_max(A)` = "
         f"{EPS_SQUARE * 4:.1f} (lambda_max = 4 on the periodic square lattice, 6 on the "
         "hexagonal one), so both sit at the same fraction of their limit `1/lambda_max` "
         "and their in-phase states beat at the same `omega_iso / (1 - 0.8) = 5 omega_iso`.",
         "* The phase of flagellum `j` is that of its free end `h_j(L, t)` demodulated at "
         "the beat frequency (the rule of `metachron analyze` on a carpet, "
         "`metachron.observables.carpet_run`), recorded every "
         f"{RECORD_EVERY:g}. Every {CHECK_EVERY:g} time units ({2 * CHECK_EVERY:g} on "
         "32 x 32) the end of the record is analysed "
         "(`metachron.observables.carpet.analyze_phase_field`) and the run stops once every "
         "delay along every lattice direction has stayed in a band of `2e-3 T` for `10 T` "
         "(the 1D convergence test); otherwise it runs to t_max = "
         f"{max(b.t_max for b in batches):g}. The state, wave vector, defects and "
         "`t_converged` are those of the whole record at the stop.",
         "* States: `in-phase` (wave vector [0, 0]), `plane-wave` (a twisted state [m, n]: "
         "the phase advances by 2 pi m / rows per step down a column and 2 pi n / cols per "
         "step along a row), `defects` (phase singularities, whether converged or not) and "
         "`unsynchronized`.",
         "* Samples run (the cache holds every finished one; a rerun completes the rest): "
         + ", ".join(f"{describe(b)}: {counts[b.name]} of {b.samples}" for b in batches)
         + ".", ""]
    L += summary(periodic, cache, omega_iso)
    L += ["## Final states", "",
          "Counts, share and 95 % Wilson interval (`metachron.statistics`); t in the model's "
          "time units (the in-phase beat period is 2 pi / (5 omega_iso) = "
          f"{2 * math.pi / (5 * omega_iso):.3f}).", "", *state_rows(periodic, cache), ""]
    L += ["## Wave vectors", "",
          "Plane waves and in-phase states by wave vector `[m, n]`, and by class: on the "
          "square lattice the wave vectors that axis exchange and reversal relate (class "
          "`{a, b}`: the wave vectors `[+-a, +-b]` and `[+-b, +-a]`), on the hexagonal one "
          "those of equal length (class `length^2 q`: `m^2 + n^2 - m n = q`, which the "
          "60-degree rotations preserve). The model is symmetric under those "
          "operations (isotropic nearest-neighbour coupling, and the flagellum has no "
          "direction in the carpet's plane), so the members of a class are equally likely "
          "a priori.", "", *wave_lines(periodic, cache, omega_iso), "",
          "The gain formula is `omega_iso / (1 - eps lambda_k)` with `lambda_k` the "
          "adjacency's eigenvalue of the wave vector (`2 cos a + 2 cos b`, plus "
          "`2 cos(a - b)` on the hexagonal lattice; a = 2 pi m / rows, b = 2 pi n / cols): "
          "the formula of [docs/theory.md](theory.md) for rings carried over to the "
          "lattices, exact for the "
          "in-phase state.", ""]
    L += unconverged_lines(periodic, cache)
    uniform = [class_uniformity(b, load_samples(cache, b))[0] for b in periodic]
    L += ["Symmetry partners within the most populated class:", ""]
    L += [f"* {u}" for u in uniform if u] or ["* (no plane waves other than in-phase)"]
    L += [""]
    if wave_vector_figure(periodic, cache, figures / "carpets_wave_vectors.png"):
        L += ["![wave vectors](figures/carpets_wave_vectors.png)", ""]
    conv, points = convergence_lines(periodic, cache)
    L += ["## Time to converge", "",
          "Median `t_converged` of the converged samples (the start of the final stationary "
          "stretch of the delays) per carpet, in time units and in beats "
          "(`t omega / 2 pi`), and the exponent `log(t2 / t1) / log(N2 / N1)` between "
          "successive sizes of one lattice. Samples that end with defects do not converge "
          "by t_max and are not in these medians.", "", *conv, ""]
    if convergence_figure(points, figures / "carpets_convergence.png"):
        L += ["![convergence times](figures/carpets_convergence.png)", ""]
    pm_t = ", ".join(f"{describe(b)}: {b.pm_t_max:g}" for b in batches)
    L += ["## The phase model from the same initial phases", "",
          "The carpet phase model (`metachron.phase.carpet.integrate_carpet`: "
          "`d theta_i / dt = omega + eps omega sum_j A_ij Gamma(theta_i - theta_j)`, "
          "Sec. IV B on the lattice) is integrated from each simulated sample's own "
          "initial phases `theta_j^0` of Eq. 4, at the sample's eps, until its phases lock "
          f"(the integrator's test, tol 1e-6) or t_max ({pm_t}), and classified by the same "
          f"rules. Gamma: {gamma['source']}, omega = {omega_iso:.6f}, first harmonic "
          f"A = {gamma['A']:.4f}, alpha / pi = {gamma['alpha'] / math.pi:.4f}; harmonics whose "
          f"coefficients are all below {GAMMA_DROP:g} are dropped (the even ones, 1e-28, "
          "and m >= 5). `same state` compares the final states, `same wave vector` the "
          "wave vector of each sample whose simulation ends in a plane wave or in phase with "
          "the phase model's last frame's (its wave vector when every link is within half "
          "a step of a plane wave's, locked or not). "
          "The phase model's time is its own (its coupling is `eps omega Gamma`, the first "
          "order of the full model's), so its t_lock is not comparable with t_converged; "
          "in the full model the coupling multiplies every harmonic's rate by the gain "
          "`1/(1 - eps lambda_k)`, up to 5 here.", "", *pm_rows(list(batches), cache), "",
          "Why the two can differ sample by sample: the simulation starts from Eq. 4's tiny "
          "amplitude, and while the beat grows the carpet's mode `k` grows at "
          "`lambda / (1 - eps lambda_k)` (`lambda` the isolated flagellum's unstable "
          "eigenvalue), five times faster for the in-phase mode than alone. This linear stage "
          "filters the random phases toward the in-phase state before the phase dynamics "
          "starts; the phase model from Eq. 4's phases does not see it. On rings "
          "[docs/theory.md](theory.md) shows that the phase model started from the phases the "
          "linear stage leaves (`metachron.phase.linear_stage`) reproduces the simulations' "
          "statistics where the plain one does not. That start is not computed here for the "
          "carpets (the module's transform is the ring's).", ""]
    L += pictures(batches, cache, figures, quick)
    L += open_section(open_, cache, figures)
    out = docs / "carpets.md"
    out.write_text("\n".join(L) + "\n")
    return out


def _pick(batches: tuple[Batch, ...], cache: Path, order: tuple[str, ...],
          test: Any) -> tuple[Batch, dict[str, Any]] | None:
    """The first record passing ``test`` in the batches named by ``order`` (then the rest)."""
    by = {b.name: b for b in batches}
    names = [n for n in order if n in by] + [b.name for b in batches if b.name not in order]
    for name in names:
        for r in load_samples(cache, by[name]):
            if test(r):
                return by[name], r
    return None


def pictures(batches: tuple[Batch, ...], cache: Path, figures: Path, quick: bool) -> list[str]:
    """Phase-field snapshots with the waveform seen from above, and the movie."""
    L = ["## Pictures", "",
         "Left: the phase field of the last frame (colour = phase mod 2 pi on a cyclic map; "
         "`o` a +1 defect, `x` a -1 defect, at the plaquette's centre). Middle and right: the "
         "waveform seen from above at the last recorded frame, the displacement of every "
         "flagellum's free end `h_j(L)` and at mid-length `h_j(L/2)` over the lattice. The "
         "snapshot's phases are demodulated at the analysis' fitted mean frequency, whose "
         "two-period window differs a little from the one the analysis itself used (the "
         "beat frequency of 16 free ends), so the snapshot's last frame lies a few frames "
         "from the analysis' last frame: for a converged field they agree; in a field whose "
         "defects still drift the defects' number and places can differ a little between "
         "the tables (analysis) and the pictures (snapshot).", ""]
    order = ("sq16", "hex16", "sq32", "sq8", "hex8")
    choices = (
        ("plane_wave", "a plane wave",
         lambda r: r["state"] == "plane-wave" and r["bc"] == ["periodic", "periodic"]),
        ("defects", "a state with defects", lambda r: r["state"] == "defects"),
        ("hex", "a plane wave on a hexagonal carpet",
         lambda r: r["kind"] == "hex" and r["state"] == "plane-wave"),
    )
    movie_pick = None
    for stem, what, test in choices:
        found = _pick(batches, cache, order, test)
        if found is None:
            L += [f"(No sample ends in {what}: no picture.)", ""]
            continue
        b, r = found
        path = figures / f"carpets_{stem}.png"
        snapshot_figure(b, r, path)
        L += [f"**{what.capitalize()}:** {describe(b)}, sample {r['sample']}: {r['state']}"
              + (f" [{r['wave_vector'][0]}, {r['wave_vector'][1]}]" if r["wave_vector"] else "")
              + f", {r['n_defects']} defects, omega = {r['omega']:.4f}, stopped at t = "
              f"{r['t_end']:.1f} ({r['stop_reason']}).", "",
              f"![{what}](figures/{path.name})", ""]
        if stem == "plane_wave":
            movie_pick = (b, r)
    if movie_pick is None:  # no plane wave (the quick mode): the first periodic sample
        movie_pick = _pick(batches, cache, order, lambda r: r["bc"] == ["periodic"] * 2)
    if movie_pick is not None:
        b, r = movie_pick
        stem = figures / "carpets_movie"
        if quick or not stem.with_suffix(".mp4").exists():
            movie(b, r, stem, frames=8 if quick else 72)
        sizes = {p.suffix: p.stat().st_size for p in (stem.with_suffix(".gif"),
                                                      stem.with_suffix(".mp4"))}
        L += [f"**Movie** ([mp4](figures/carpets_movie.mp4), {sizes['.mp4'] / 1e6:.2f} MB; "
              f"[gif](figures/carpets_movie.gif), {sizes['.gif'] / 1e6:.2f} MB): the same "
              f"{describe(b)} sample re-simulated from Eq. 4 to t = {r['t_end']:.1f}, "
              "the phase field and the free end seen from above. The phase is demodulated at "
              "the final beat frequency, so while the beat still grows from Eq. 4's small "
              "amplitude (and beats at another frequency) the whole field drifts; the "
              "pattern is what matters.", "", "![movie](figures/carpets_movie.gif)", ""]
    return L


def open_section(batches: list[Batch], cache: Path, figures: Path) -> list[str]:
    """Open carpets: states, delays and where they change sign, with the figures."""
    from metachron.observables.carpet import find_defects

    L = ["## Open carpets: do the chevrons become 2D patterns?", "",
         "On an open chain the delays change sign at one interface (a chevron, "
         "[docs/chevrons.md](chevrons.md)). Here `tau_col` is the delay to the right "
         "neighbour (along a "
         "row) and `tau_row` to the next row's (Eq. 5's convention: tau > 0 when the "
         "neighbour leads), from the last frame's phases; a sign change along a line of "
         "links is that line's chevron interface, placed at the site `p` (0-based along "
         "the line) whose two links have delays of opposite signs.", ""]
    for b in batches:
        rec = load_samples(cache, b)
        if not rec:
            L += [f"{describe(b)}: not run.", ""]
            continue
        L += [f"### {describe(b)}, eps = {b.eps:g}", "",
              "| sample | state | defects (analysis) | net charge (snapshot) | defects in the "
              "snapshot at (row, col): charge | converged | t_end | omega | tau_s_col | "
              "tau_s_row |",
              "|---|---|---|---|---|---|---|---|---|---|"]
        centre = ((b.shape[0] - 1) / 2, (b.shape[1] - 1) / 2)
        for r in rec:
            found = find_defects(np.asarray(r["theta_final"]), b.lattice)
            where = ", ".join(f"({d.row:g}, {d.col:g}): {d.charge:+d}" for d in found) or "-"
            L.append(f"| {r['sample']} | {r['state']} | {r['n_defects']} | "
                     f"{sum(d.charge for d in found):+d} | {where} | "
                     f"{r['converged']} | {r['t_end']:.1f} | {r['omega']:.4f} | "
                     f"{r['tau_s_col']:+.4f} | {r['tau_s_row']:+.4f} |")
        L += ["", f"(The carpet's centre is at (row, col) = ({centre[0]:g}, {centre[1]:g}); on "
              "an open carpet the charges need not cancel: their sum is the phase's winding "
              "around the carpet's edge. A single defect is the centre of a rotating, "
              "spiral-like wave.)"]
        L += [""] + [f"* sample {r['sample']}: {open_pattern(b, r)}" for r in rec] + [""]
        path = figures / f"carpets_open_{b.name}.png"
        open_figure(b, rec, path)
        L += [f"![{describe(b)}](figures/{path.name})", ""]
    everything = [r for b in batches for r in load_samples(cache, b)]
    if everything:
        c = state_counts(everything)
        lines = sum("straight interface" in open_pattern(b, r)
                    for b in batches for r in load_samples(cache, b))
        L += ["**Answer, from these samples:** of "
              f"{len(everything)} open or half-open 16 x 16 carpets, "
              + ", ".join(f"{c[s]} end in the state {s}" for s in (
                  "in-phase", "plane-wave", "defects", "unsynchronized") if c[s])
              + f" at t_max; {lines} show a straight interface line along either axis. "
              + ("Where the field holds defects, the 1D chevron's single interface does not "
                 "carry over as a line: the delays change sign many times along the rows and "
                 "columns (counts above), around the defects' rotating waves. "
                 if c["defects"] else "")
              + "Few samples: this says what these runs show, not how often each pattern "
              "occurs.", ""]
    return L


#: The quick mode's batches (a smoke run of every code path in seconds).
QUICK_BATCHES: tuple[Batch, ...] = (
    Batch("sq4", "square", (4, 4), ("periodic", "periodic"), EPS_SQUARE, 2, 30.0, 300.0),
    Batch("hex4", "hex", (4, 4), ("periodic", "periodic"), EPS_HEX, 2, 30.0, 300.0),
    Batch("open4", "square", (4, 4), ("open", "open"), EPS_SQUARE, 1, 30.0, 300.0),
)
QUICK_PLAN: tuple[tuple[str, int | str], ...] = tuple(
    item for b in QUICK_BATCHES for item in ((b.name, b.samples), (b.name, "pm")))


def main(argv: list[str] | None = None) -> Path:
    """Command line (module docstring); returns the page written."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", type=Path, default=None, metavar="OUT",
                        help="tiny carpets, 2 samples, t_max 30, into OUT (a smoke run)")
    parser.add_argument("--render", action="store_true", help="only rewrite the page")
    parser.add_argument("--until", default=None, metavar="UNIX_TIME", type=float,
                        help="start no simulation after this wall-clock time")
    args = parser.parse_args(argv)
    if args.quick is not None:
        docs, cache, batches, plan = args.quick, args.quick / "cache", QUICK_BATCHES, QUICK_PLAN
        cache.mkdir(parents=True, exist_ok=True)
        _write_json(cache / "gamma.json", sinusoidal_gamma())
    else:
        docs, cache, batches, plan = DOCS, CACHE, BATCHES, PLAN
    gamma = reduced_gamma(cache)
    if not args.render:
        run_plan(batches, plan, cache, gamma, args.until)
    return render(batches, cache, docs, quick=args.quick is not None)


if __name__ == "__main__":
    print(main())
