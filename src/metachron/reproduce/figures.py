"""The paper's Figs. 2-5 and Movies 1-3 from ensembles, and the driver :func:`reproduce`.

* Fig. 2: snapshots at ``t = 40`` of an in-phase and a metachronal state of a periodic array
  (``N_c = 50``) and the kymographs of their ``tau_j(t)`` (Eq. 5);
* Fig. 3: histograms of ``tau_s`` for periodic ``N_c = 10, 30, 100`` with dashed lines at
  ``2 pi n / (omega N_c)`` (Eq. 7, ``omega`` measured) and the percentage of metachronal
  samples versus ``N_c`` (Wilson 95 % error bars);
* Fig. 4: snapshot at ``t = 40`` and kymograph of a chevron of an open array (``N_c = 50``);
* Fig. 5: histograms of ``tau_s`` for open ``N_c = 10, 30, 50, 100``;
* Movies 1-3: the runs of Figs. 2a, 2b and 4 as GIF and MP4.

The figure runs are ensemble samples (same seed, so the same trajectory) rerun to
``fig_t_end`` with their frames recorded. If the ensemble holds no sample of a wanted state
(possible with ``--quick``'s few samples), the run starts from the twisted phases
``theta_j^0 = 2 pi j / N_c`` instead, and the caption says so.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import xarray as xr
from matplotlib.figure import Figure

from metachron.ensemble import EnsembleSpec, SampleSpec, run_ensemble, simulate_sample
from metachron.errors import MetachronError, ParameterError, RunFileError
from metachron.io import atomic_path, open_dataset, read_run, write_dataset, write_run
from metachron.observables import beat_frequency
from metachron.params import ModelParams
from metachron.phase.reduction import phase_reduce
from metachron.plotting.array import plot_kymograph, plot_snapshot
from metachron.plotting.ensemble import plot_metachronal_share, plot_tau_histogram
from metachron.reproduce.targets import TARGETS
from metachron.simulate import simulate


@dataclasses.dataclass(frozen=True)
class Preset:
    """Sizes of a reproduction (the paper's full set, or ``--quick``)."""

    name: str
    n_flagella: tuple[int, ...]
    samples: int
    t_max: float
    fig3_n: tuple[int, ...]
    fig5_n: tuple[int, ...]
    fig_n: int
    fig_t_snapshot: float
    fig_t_end: float
    pair_samples: int
    isolated_t: float
    movie_frames: int
    frame_every: float = 0.1
    master_seed: int = 0

    def ensemble_spec(self) -> EnsembleSpec:
        """Periodic and open arrays for every ``N_c`` of the preset."""
        return EnsembleSpec(n_flagella=self.n_flagella, bcs=("periodic", "open"),
                            samples=self.samples, master_seed=self.master_seed,
                            t_max=self.t_max)

    def pair_spec(self) -> EnsembleSpec:
        """Two flagella (Sec. IV B: only in-phase synchrony is stable)."""
        return EnsembleSpec(n_flagella=(2,), bcs=("open",), samples=self.pair_samples,
                            master_seed=self.master_seed, t_max=self.t_max)


FULL = Preset("full", (10, 30, 50, 70, 100), 100, 200.0, (10, 30, 100), (10, 30, 50, 100),
              50, 40.0, 100.0, 20, 100.0, 300)
QUICK = Preset("quick", (10, 20), 5, 80.0, (10, 20), (10, 20), 20, 40.0, 40.0, 4, 40.0, 50)

CAPTIONS: dict[str, str] = {
    "fig2": "Synchronized states of a periodic array of N_c = {n} flagella. (a) Snapshot at "
    "t = {t:g} of an in-phase synchronized state; (b) snapshot at t = {t:g} of a metachronal "
    "wave{note}. (c), (d) Time evolution of the time delay tau_j(t) between neighbouring "
    "flagella for (a) and (b): time t horizontal, pair j vertical, colour tau_j(t).",
    "fig3": "(a-{last}) Histograms of the steady-state system-averaged time delay tau_s under "
    "periodic boundary conditions ({counts}). Dashed lines: tau_s = 2 pi n / (omega N_c), "
    "Eq. (7), with the measured omega = {omega:.3f}. ({share}) Percentage of samples that "
    "reached metachronal-wave states for each N_c (Wilson 95 % intervals).",
    "fig4": "(a) Snapshot of the flagellar array at t = {t:g} under open boundary conditions "
    "for N_c = {n}{note}. A chevron pattern, in which positive and negative tau_j(t) coexist, "
    "emerges (sign change of the converged state at pair j = {j}). (b) Time evolution of "
    "the time delay tau_j(t) "
    "for the state shown in (a): time t horizontal, pair j vertical, colour tau_j(t).",
    "fig5": "Histograms of the steady-state system-averaged time delay tau_s under open "
    "boundary conditions ({counts}). States: {states}.",
    "movies": "Movie 1: in-phase state (Fig. 2a); Movie 2: metachronal wave (Fig. 2b); "
    "Movie 3: chevron (Fig. 4), N_c = {n}, t = 0 to {t_end:g}; GIF and MP4.",
}


def save_figure(fig: Figure, stem: Path) -> list[Path]:
    """Write ``STEM.png`` (150 dpi) and ``STEM.pdf`` atomically."""
    paths = []
    for ext, dpi in ((".png", 150), (".pdf", 72)):
        path = stem.with_suffix(ext)
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=ext[1:], dpi=dpi)
        paths.append(path)
    return paths


def write_caption(out: Path, name: str, text: str) -> Path:
    """Write ``DIR/NAME.txt``."""
    path = out / f"{name}.txt"
    with atomic_path(path) as tmp:
        tmp.write_text(text + "\n")
    return path


def _label(ax: Any, letter: str) -> None:
    ax.text(-0.12, 1.04, f"({letter})", transform=ax.transAxes, fontweight="bold")


# -- the figure runs ---------------------------------------------------------------------


@dataclasses.dataclass
class FigureRun:
    """A recorded run for a figure: frames, delays and how it was chosen."""

    run: xr.Dataset
    delays: xr.Dataset
    note: str
    steady: dict[str, Any] = dataclasses.field(default_factory=dict)


def _pick(summary: pd.DataFrame, n: int, bc: str, state: str) -> int | None:
    rows = summary[(summary["n_flagella"] == n) & (summary["bc"] == bc)
                   & (summary["state"] == state)]
    if state == "metachronal" and len(rows):
        rows = rows.assign(absn=rows["winding_number"].abs()).sort_values(["absn", "sample"])
    return int(rows["sample"].iloc[0]) if len(rows) else None


def figure_run(out: Path, name: str, spec: SampleSpec, preset: Preset,
               twisted: bool, note: str) -> FigureRun:
    """Run (or reuse) a figure run ``DIR/runs/NAME.nc`` and its delays ``NAME_delays.nc``."""
    run_path = out / "runs" / f"{name}.nc"
    delay_path = out / "runs" / f"{name}_delays.nc"
    meta = {"seed": spec.seed, "n_flagella": spec.n_flagella, "bc": spec.bc,
            "twisted": int(twisted), "t_end": preset.fig_t_end}
    try:
        run, delays = read_run(run_path), open_dataset(delay_path, "delays")
        if all(json.loads(str(run.attrs.get("figure_run", "{}"))).get(k) == v
               for k, v in meta.items()):
            return FigureRun(run, delays, note)
    except RunFileError:
        pass
    phases = 2.0 * np.pi * np.arange(spec.n_flagella) / spec.n_flagella if twisted else None
    outcome = simulate_sample(spec, t_end=preset.fig_t_end, frame_every=preset.frame_every,
                              stop_on_convergence=False, initial_phases=phases)
    assert outcome.result is not None
    run = outcome.result.to_dataset()
    run.attrs["figure_run"] = json.dumps(meta, sort_keys=True)
    write_dataset(outcome.dataset, delay_path)
    write_run(run, run_path)
    return FigureRun(run, outcome.dataset, note)


def _sample_spec(ens: EnsembleSpec, n: int, bc: str, k: int) -> SampleSpec:
    base = EnsembleSpec(n_flagella=(n,), bcs=(bc,), samples=k + 1,
                        master_seed=ens.master_seed, model=ens.model, t_max=ens.t_max,
                        scheme=ens.scheme, dt=ens.dt, analysis=ens.analysis)
    return base.sample_specs()[k]


def state_run(out: Path, name: str, preset: Preset, summary: pd.DataFrame, bc: str,
              state: str) -> FigureRun:
    """The figure run of the first ensemble sample in ``state`` (twisted start if none)."""
    ens = preset.ensemble_spec()
    n = preset.fig_n
    k = _pick(summary, n, bc, state)
    if k is not None:
        note = f" (sample {k} of the ensemble, seed {_sample_spec(ens, n, bc, k).seed})"
        fr = figure_run(out, name, _sample_spec(ens, n, bc, k), preset, False, note)
        row = summary[(summary["n_flagella"] == n) & (summary["bc"] == bc)
                      & (summary["sample"] == k)].iloc[0]
        fr.steady = {"chevron_index": row["chevron_index"], "tau_s": row["tau_s"],
                     "t_converged": row["t_converged"]}
        return fr
    count = int(((summary["n_flagella"] == n) & (summary["bc"] == bc)).sum())
    note = (f" (none of the {count} random samples reached this state; initial phases "
            f"theta_j = 2 pi j / N_c)")
    return figure_run(out, name, _sample_spec(ens, n, bc, 0), preset, True, note)


def _tau(delays: xr.Dataset) -> xr.DataArray:
    return delays["tau"].astype(float)


def figure2(out: Path, preset: Preset, summary: pd.DataFrame) -> tuple[list[Path], dict[str,
                                                                                      FigureRun]]:
    """Fig. 2 (periodic in-phase and metachronal states)."""
    runs = {"in-phase": state_run(out, "fig2a", preset, summary, "periodic", "in-phase"),
            "metachronal": state_run(out, "fig2b", preset, summary, "periodic", "metachronal")}
    fig = Figure(figsize=(12.0, 8.5), layout="constrained")
    axes = fig.subplots(2, 2)
    for col, key in enumerate(runs):
        plot_snapshot(axes[0, col], runs[key].run, preset.fig_t_snapshot)
        axes[0, col].set_title(f"{key}, $N_c$ = {preset.fig_n}, t = {preset.fig_t_snapshot:g}")
        plot_kymograph(axes[1, col], _tau(runs[key].delays))
        _label(axes[0, col], "ab"[col])
        _label(axes[1, col], "cd"[col])
    paths = save_figure(fig, out / "fig2")
    caption = CAPTIONS["fig2"].format(n=preset.fig_n, t=preset.fig_t_snapshot,
                                      note=runs["metachronal"].note)
    paths.append(write_caption(out, "fig2", caption))
    return paths, runs


def figure4(out: Path, preset: Preset, summary: pd.DataFrame) -> tuple[list[Path], FigureRun]:
    """Fig. 4 (open chevron)."""
    chevron = state_run(out, "fig4", preset, summary, "open", "chevron")
    fig = Figure(figsize=(12.0, 4.6), layout="constrained")
    axes = fig.subplots(1, 2, width_ratios=[1.4, 1.0])
    plot_snapshot(axes[0], chevron.run, preset.fig_t_snapshot)
    axes[0].set_title(f"open, $N_c$ = {preset.fig_n}, t = {preset.fig_t_snapshot:g}")
    plot_kymograph(axes[1], _tau(chevron.delays))
    _label(axes[0], "a")
    _label(axes[1], "b")
    paths = save_figure(fig, out / "fig4")
    index = chevron.steady.get("chevron_index", math.nan)
    index = int(index) if index is not None and not pd.isna(index) else "none"
    caption = CAPTIONS["fig4"].format(t=preset.fig_t_snapshot, n=preset.fig_n,
                                      note=chevron.note, j=index)
    paths.append(write_caption(out, "fig4", caption))
    return paths, chevron


def sync_omega(summary: pd.DataFrame) -> float:
    """Mean ``omega`` of the in-phase periodic samples (the paper's 5.4); NaN if none."""
    rows = summary[(summary["bc"] == "periodic") & (summary["state"] == "in-phase")]
    return float(rows["omega"].mean()) if len(rows) else math.nan


def _histograms(out: Path, name: str, summary: pd.DataFrame, bc: str, ns: Sequence[int],
                omega: float | None, share: bool) -> tuple[Figure, list[str]]:
    ns = [n for n in ns if ((summary["n_flagella"] == n) & (summary["bc"] == bc)).any()]
    if not ns:
        raise MetachronError(f"{name}: the ensemble holds no {bc} samples")
    panels = len(ns) + (1 if share else 0)
    cols = 2 if panels > 1 else 1
    rows = math.ceil(panels / cols)
    fig = Figure(figsize=(5.5 * cols, 4.0 * rows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols)).ravel()
    counts = []
    for i, n in enumerate(ns):
        sel = summary[(summary["n_flagella"] == n) & (summary["bc"] == bc)
                      & (summary["status"] == "done")]
        plot_tau_histogram(axes[i], sel["tau_s"].to_numpy(float), n, omega=omega)
        _label(axes[i], "abcdefgh"[i])
        counts.append(f"({'abcdefgh'[i]}) N_c = {n}, {len(sel)} samples")
    if share:
        per_n = summary[(summary["bc"] == bc) & (summary["status"] == "done")]
        all_n = sorted(per_n["n_flagella"].unique())
        k = [int((per_n[per_n["n_flagella"] == n]["state"] == "metachronal").sum())
             for n in all_n]
        tot = [int((per_n["n_flagella"] == n).sum()) for n in all_n]
        plot_metachronal_share(axes[len(ns)], all_n, k, tot)
        _label(axes[len(ns)], "abcdefgh"[len(ns)])
    for ax in axes[panels:]:
        ax.set_visible(False)
    return fig, counts


def figure3(out: Path, preset: Preset, summary: pd.DataFrame) -> list[Path]:
    """Fig. 3 (periodic histograms and metachronal share)."""
    omega = sync_omega(summary)
    fig, counts = _histograms(out, "fig3", summary, "periodic", preset.fig3_n,
                              omega if math.isfinite(omega) else None, True)
    paths = save_figure(fig, out / "fig3")
    letters = "abcdefgh"
    caption = CAPTIONS["fig3"].format(last=letters[len(counts) - 1], counts="; ".join(counts),
                                      omega=omega, share=letters[len(counts)])
    paths.append(write_caption(out, "fig3", caption))
    return paths


def figure5(out: Path, preset: Preset, summary: pd.DataFrame) -> list[Path]:
    """Fig. 5 (open histograms)."""
    fig, counts = _histograms(out, "fig5", summary, "open", preset.fig5_n, None, False)
    paths = save_figure(fig, out / "fig5")
    open_rows = summary[summary["bc"] == "open"]
    states = ", ".join(f"{k}: {v}" for k, v in open_rows["state"].value_counts().items())
    paths.append(write_caption(out, "fig5", CAPTIONS["fig5"].format(counts="; ".join(counts),
                                                                    states=states)))
    return paths


def movies(out: Path, preset: Preset, runs: dict[str, FigureRun]) -> list[Path]:
    """Movies 1-3 (GIF and MP4) from the figure runs."""
    from metachron.reproduce.movies import write_movie

    paths: list[Path] = []
    for number, (key, title) in enumerate(
        (("in-phase", "in-phase (periodic)"), ("metachronal", "metachronal (periodic)"),
         ("chevron", "chevron (open)")), start=1):
        paths += write_movie(runs[key].run, out / f"movie{number}", title=title,
                             max_frames=preset.movie_frames)
    paths.append(write_caption(out, "movies", CAPTIONS["movies"].format(
        n=preset.fig_n, t_end=preset.fig_t_end)))
    return paths


def isolated_omega(out: Path, preset: Preset) -> dict[str, float]:
    """The isolated flagellum (``N_c = 1``, open): ``omega`` of a simulation and the phase
    reduction's ``omega``, ``A`` and ``alpha`` (Sec. IV A), cached in ``runs/isolated.json``."""
    path = out / "runs" / "isolated.json"
    try:
        data = json.loads(path.read_text())
        if data.get("t_end") == preset.isolated_t and "alpha" in data:
            return {k: float(v) for k, v in data.items()}
    except (OSError, ValueError):
        pass
    result = simulate(ModelParams(n_flagella=1, bc="open"), preset.isolated_t, dt=4e-3,
                      record_every=0.02)
    tail = result.h[result.h.shape[0] * 3 // 4:]
    reduction = phase_reduce()
    data = {"omega": beat_frequency(tail, 0.02), "t_end": preset.isolated_t,
            "omega_reduction": reduction.omega, "A": reduction.A, "alpha": reduction.alpha}
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data))
    return data


def reproduce(
    target: str,
    out_dir: str | Path,
    *,
    quick: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool | None = None,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run (or resume) the ensembles and write the figures, movies and ``report.md``.

    Parameters
    ----------
    target
        ``fig2``, ``fig3``, ``fig4``, ``fig5``, ``movies`` or ``all``.
    out_dir
        Output folder: ``ensemble/``, ``pair/``, ``runs/``, ``figN.{png,pdf,txt}``,
        ``movieN.{gif,mp4}``, ``report.md``.
    quick
        The small :data:`QUICK` preset (about two minutes on two cores) instead of
        :data:`FULL` (the paper's 100 samples per ``N_c``).
    workers, scheduler
        Execution of the ensembles (:func:`metachron.ensemble.run_ensemble`).
    progress
        Progress bars (None: on a terminal).
    log
        Called with one line per step.

    Returns
    -------
    dict
        ``files`` (paths written), ``wall_seconds``, ``preset``.
    """
    from metachron.reproduce.report import write_report

    if target not in TARGETS:
        raise ParameterError("target", target, f"one of {', '.join(TARGETS)}")
    say = log or (lambda _msg: None)
    preset = QUICK if quick else FULL
    out = Path(out_dir)
    start = time.perf_counter()
    say(f"ensemble ({preset.name}): {len(preset.ensemble_spec().sample_specs())} samples")
    ens = run_ensemble(preset.ensemble_spec(), out / "ensemble", workers=workers,
                       scheduler=scheduler, progress=progress)
    say(f"pair ensemble: {preset.pair_samples} samples")
    pair = run_ensemble(preset.pair_spec(), out / "pair", workers=workers,
                        scheduler=scheduler, progress=progress)
    summary = ens.summary
    files: list[Path] = []
    wanted = set(TARGETS[:-1]) if target == "all" else {target}
    runs: dict[str, FigureRun] = {}
    if wanted & {"fig2", "movies"}:
        say("figure 2 runs")
        paths, two = figure2(out, preset, summary)
        runs.update(two)
        files += paths if "fig2" in wanted or target == "all" else []
    if wanted & {"fig4", "movies"}:
        say("figure 4 run")
        paths, chevron = figure4(out, preset, summary)
        runs["chevron"] = chevron
        files += paths
    if "fig3" in wanted:
        files += figure3(out, preset, summary)
    if "fig5" in wanted:
        files += figure5(out, preset, summary)
    if "movies" in wanted:
        say("movies")
        files += movies(out, preset, runs)
    say("report")
    isolated = isolated_omega(out, preset)
    wall = time.perf_counter() - start
    files.append(write_report(out, preset, summary, pair.summary, isolated, runs, wall))
    return {"files": [str(p) for p in files], "wall_seconds": time.perf_counter() - start,
            "preset": preset.name}
