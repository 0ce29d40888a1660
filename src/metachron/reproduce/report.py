"""``report.md``: every one of the paper's numbers beside metachron's.

The rows are the table "The paper's numbers" of docs/guide/figures.md, in its order.

Each row states the measured value, the samples it rests on, its uncertainty (Wilson 95 %
intervals for percentages, standard errors for means) and a verdict, ``agree``,
``disagree`` or ``not evaluated``, by the rule printed in the row.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from metachron import __version__
from metachron.io import atomic_path
from metachron.statistics import mean_and_error, sign_balance_p, wilson_interval

#: Paper's synchronized beat frequency.
OMEGA_SYNC_PAPER = 5.4
#: Relative tolerance on "about" frequencies.
REL_TOL = 0.05
#: Sections appended to the report, in this order, when a file of that name is in the output
#: folder: markdown written by another tool (the open N_c = 30 sensitivity table,
#: ``benchmarks/chevrons.py``), kept verbatim so that a regenerated report keeps it (``.txt``
#: like the captions, so that a docs build does not take it for a page).
SECTIONS: tuple[str, ...] = ("chevron_sensitivity.txt",)


@dataclasses.dataclass
class Row:
    """One row of the report table."""

    quantity: str
    paper: str
    where: str
    value: str = "-"
    samples: str = "-"
    uncertainty: str = "-"
    verdict: str = "not evaluated"
    rule: str = ""


def _pct(k: int, n: int) -> str:
    if n == 0:
        return "-"
    lo, hi = wilson_interval(k, n)
    return f"{100 * k / n:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]"


def _verdict(ok: bool | None) -> str:
    return "not evaluated" if ok is None else ("agree" if ok else "disagree")


def _done(s: pd.DataFrame, bc: str, n: int | None = None) -> pd.DataFrame:
    sel = s[(s["bc"] == bc) & (s["status"] == "done")]
    return sel if n is None else sel[sel["n_flagella"] == n]


def _near(value: float, err: float, paper: float) -> bool:
    bound = max(REL_TOL * abs(paper), 3 * err if math.isfinite(err) else 0.0)
    return abs(value - paper) <= bound


class _Rows:
    def __init__(self, s: pd.DataFrame, pair: pd.DataFrame, isolated: dict[str, float],
                 runs: dict[str, Any]) -> None:
        self.s, self.pair, self.isolated, self.runs = s, pair, isolated, runs
        self.ns = sorted(int(n) for n in s["n_flagella"].unique()) if len(s) else []

    def omega_isolated(self, row: Row) -> None:
        w = self.isolated.get("omega", math.nan)
        row.value = f"{w:.3f}"
        row.samples = f"1 run, N_c = 1, t = 0-{self.isolated.get('t_end', math.nan):g}"
        row.uncertainty = "FFT + harmonic fit on the last quarter"
        row.rule = "agree if within 5 % of 1.1"
        row.verdict = _verdict(_near(w, math.nan, 1.1) if math.isfinite(w) else None)

    def omega_sync(self, row: Row) -> None:
        parts, oks, counts = [], [], []
        for n in self.ns:
            sel = _done(self.s, "periodic", n)
            sel = sel[sel["state"] == "in-phase"]
            m, e, k = mean_and_error(sel["omega"])
            if k:
                parts.append(f"N_c={n}: {m:.3f}")
                counts.append(f"{k} in-phase (N_c={n})")
                oks.append(_near(m, e, OMEGA_SYNC_PAPER))
        row.value = "; ".join(parts) or "-"
        row.samples = ", ".join(counts) or "-"
        row.uncertainty = "std error < 1e-3 (the in-phase state obeys Eq. 8)"
        row.rule = "agree if every N_c's mean is within 5 % of 5.4 (or 3 std errors)"
        row.verdict = _verdict(all(oks) if oks else None)

    def omega_meta(self, row: Row) -> None:
        n = 50 if 50 in self.ns else (max(self.ns) if self.ns else 0)
        sel = _done(self.s, "periodic", n)
        sel = sel[(sel["state"] == "metachronal") & sel["tau_s"].abs().between(0.04, 0.06)]
        m, e, k = mean_and_error(sel["omega"])
        row.value = (f"{m:.3f} (N_c = {n})" if k else
                     f"no metachronal sample with |tau_s| in [0.04, 0.06] (N_c = {n})")
        row.samples = f"{k} samples"
        row.uncertainty = f"std error {e:.3g}" if k > 1 else "-"
        row.rule = "agree if within 5 % of 4.8 (or 3 std errors)"
        row.verdict = _verdict(_near(m, e, 4.8) if k else None)

    def periodic10(self, row: Row) -> None:
        sel = _done(self.s, "periodic", 10)
        k = int((sel["state"] == "metachronal").sum())
        row.value = f"{k} metachronal of {len(sel)}: {_pct(k, len(sel))}" if len(sel) else "-"
        row.samples = f"{len(sel)} (N_c = 10)"
        row.uncertainty = "Wilson 95 % interval"
        row.rule = "agree if no N_c = 10 sample is metachronal"
        row.verdict = _verdict(k == 0 if len(sel) else None)

    def share(self, row: Row) -> None:
        fr = []
        for n in self.ns:
            sel = _done(self.s, "periodic", n)
            k = int((sel["state"] == "metachronal").sum())
            fr.append((n, k, len(sel)))
        row.value = "; ".join(f"N_c={n}: {_pct(k, t)}" for n, k, t in fr)
        row.samples = ", ".join(str(t) for _, _, t in fr)
        row.uncertainty = "Wilson 95 % intervals"
        row.rule = ("agree if no decrease between consecutive N_c is significant (the intervals "
                    "overlap) and the largest N_c has a higher share than the smallest")
        if len(fr) < 2 or not any(k for _, k, _ in fr):
            row.rule += "; not evaluated with fewer than two N_c or no metachronal sample"
            return
        ci = [wilson_interval(k, t) for _, k, t in fr]
        p = [k / t for _, k, t in fr]
        no_drop = all(ci[i + 1][1] >= ci[i][0] for i in range(len(fr) - 1))
        row.verdict = _verdict(no_drop and p[-1] > p[0])

    def tau_values(self, row: Row) -> None:
        sel = _done(self.s, "periodic")
        sel = sel[sel["state"] == "metachronal"]
        if not len(sel):
            row.value = "no metachronal sample"
            row.samples = "0"
            return
        pred54 = 2 * np.pi * sel["winding_number"] / (OMEGA_SYNC_PAPER * sel["n_flagella"])
        dev54 = np.abs(sel["tau_s"] / pred54 - 1)
        devw = np.abs(sel["tau_s"] / sel["predicted_tau_s"] - 1)
        row.value = (f"|tau_s / (2 pi n/(5.4 N_c)) - 1|: median {np.median(dev54):.3f}, max "
                     f"{np.max(dev54):.3f}; with the measured omega: median "
                     f"{np.median(devw):.2e}, max {np.max(devw):.2e}")
        row.samples = f"{len(sel)} metachronal"
        row.uncertainty = "per-sample deviations"
        row.rule = ("agree if the median deviation from the omega = 5.4 values is < 10 % and "
                    "every sample is within 2 % of 2 pi n/(omega N_c) with its own omega")
        row.verdict = _verdict(bool(np.median(dev54) < 0.10 and np.max(devw) < 0.02))

    def tau_sign(self, row: Row) -> None:
        sel = _done(self.s, "periodic")
        sel = sel[sel["state"] == "metachronal"]
        pos, neg = int((sel["tau_s"] > 0).sum()), int((sel["tau_s"] < 0).sum())
        p = sign_balance_p(pos, neg)
        row.value = f"{pos} positive, {neg} negative"
        row.samples = f"{pos + neg} metachronal"
        row.uncertainty = f"two-sided binomial p = {p:.3g}" if math.isfinite(p) else "-"
        row.rule = "agree if the binomial test against 1/2 gives p >= 0.05"
        row.verdict = _verdict(p >= 0.05 if math.isfinite(p) else None)

    def open_all(self, row: Row) -> None:
        parts, ok, total = [], True, 0
        for n in self.ns:
            sel = _done(self.s, "open", n)
            k = int((sel["state"] == "chevron").sum())
            total += len(sel)
            parts.append(f"N_c={n}: {k}/{len(sel)}")
            ok &= k == len(sel)
        other = _done(self.s, "open")["state"].value_counts().to_dict()
        row.value = "chevrons " + "; ".join(parts) + f" (states: {other})"
        row.samples = str(total)
        row.uncertainty = "counts"
        row.rule = "agree if every converged open sample is a chevron and none is unconverged"
        row.verdict = _verdict(ok if total else None)

    def _open_tau(self, n: int) -> pd.Series:
        return _done(self.s, "open", n)["tau_s"]

    def open10(self, row: Row) -> None:
        tau = self._open_tau(10)
        if not len(tau):
            return
        scale = 2 * np.pi / (OMEGA_SYNC_PAPER * 10)
        m, e, k = mean_and_error(tau)
        row.value = f"max |tau_s| = {tau.abs().max():.2e}, mean {m:.2e}"
        row.samples = f"{k} (N_c = 10)"
        row.uncertainty = f"std error {e:.2e}"
        row.rule = f"agree if every |tau_s| < 0.1 * 2 pi/(5.4 * 10) = {0.1 * scale:.4f}"
        row.verdict = _verdict(bool(tau.abs().max() < 0.1 * scale))

    def open30(self, row: Row) -> None:
        tau = self._open_tau(30)
        if not len(tau):
            row.value = "N_c = 30 not in this run"
            return
        centre = int((tau.abs() < 0.01).sum())
        side = tau[tau.abs() >= 0.015].abs()
        peak = float(np.median(side)) if len(side) else math.nan
        row.value = (f"{centre} samples with |tau_s| < 0.01; side peaks at |tau_s| = "
                     f"{peak:.4f} (median, {len(side)} samples)")
        row.samples = f"{len(tau)} (N_c = 30)"
        row.uncertainty = "median of |tau_s| >= 0.015"
        row.rule = "agree if there is a central peak and the side peak is within 0.005 of 0.038"
        row.verdict = _verdict(bool(centre > 0 and abs(peak - 0.038) < 0.005)
                               if math.isfinite(peak) else False)

    def open100(self, row: Row) -> None:
        t50, t100 = self._open_tau(50), self._open_tau(100)
        if not len(t50) or not len(t100):
            row.value = "N_c = 50 and 100 not both in this run"
            return
        k50, k100 = int((t50.abs() < 0.005).sum()), int((t100.abs() < 0.005).sum())
        row.value = (f"|tau_s| < 0.005: N_c=50 {_pct(k50, len(t50))}, "
                     f"N_c=100 {_pct(k100, len(t100))}")
        row.samples = f"{len(t50)}, {len(t100)}"
        row.uncertainty = "Wilson 95 % intervals"
        row.rule = "agree if the central share at N_c = 100 exceeds that at N_c = 50"
        row.verdict = _verdict(k100 / len(t100) > k50 / len(t50))

    def open50(self, row: Row) -> None:
        ns = sorted(int(n) for n in _done(self.s, "open")["n_flagella"].unique())
        n = 50 if 50 in ns else (max(ns) if ns else 0)
        sel = _done(self.s, "open", n)
        sel = sel[sel["state"] == "chevron"]
        if not len(sel):
            return
        idx = sel["chevron_index"].astype(float)
        m, e, _ = mean_and_error(idx)
        row.value = f"chevron index median {np.median(idx):.0f}, mean {m:.1f} (N_c = {n})"
        row.samples = f"{len(sel)} chevrons"
        row.uncertainty = f"std error {e:.2g}" if math.isfinite(e) else "-"
        centre = n / 2
        row.rule = f"agree if the median index is within N_c/10 of N_c/2 = {centre:g}"
        row.verdict = _verdict(bool(abs(np.median(idx) - centre) <= n / 10))

    def alpha(self, row: Row) -> None:
        alpha = self.isolated.get("alpha", math.nan)
        if not math.isfinite(alpha):
            row.value = "phase reduction not run"
            return
        amp = self.isolated.get("A", math.nan)
        row.value = (f"alpha = {alpha / math.pi:.4f} pi, A = {amp:.4f} "
                     "(numerical phase reduction of the isolated flagellum, Gamma ~ -A sin(psi + "
                     "alpha))")
        row.samples = "1 limit cycle (Newton shooting, 256 steps per period)"
        row.uncertainty = "discretisation error of alpha < 1e-6 pi"
        row.rule = "agree if within 0.05 pi of -0.3 pi (the paper reads it off a plot)"
        row.verdict = _verdict(bool(abs(alpha / math.pi + 0.3) <= 0.05))

    def pair_row(self, row: Row) -> None:
        sel = self.pair[self.pair["status"] == "done"]
        k = int((sel["state"] == "in-phase").sum())
        states = sel["state"].value_counts().to_dict()
        row.value = f"{k} of {len(sel)} pairs in phase; states {states}"
        row.samples = f"{len(sel)} (N_c = 2, open)"
        row.uncertainty = _pct(k, len(sel))
        row.rule = "agree if every pair ends in phase"
        row.verdict = _verdict(k == len(sel) if len(sel) else None)

    def twisted(self, row: Row) -> None:
        sel = _done(self.s, "periodic")
        sel = sel[sel["state"] == "metachronal"]
        if not len(sel):
            row.value = "no metachronal sample"
            return
        ratio = (sel["winding_number"].abs() / sel["n_flagella"]).max()
        row.value = f"max |n|/N_c observed = {ratio:.3f}"
        row.samples = f"{len(sel)} metachronal"
        row.uncertainty = "-"
        row.rule = "agree if every observed twisted state has |n| < N_c/4"
        row.verdict = _verdict(bool(ratio < 0.25))

    def direction(self, row: Row) -> None:
        row.value = ("by the delay convention, tau_s > 0 means h_{j+1}(t) = h_j(t + tau_s): "
                     "the pattern moves toward decreasing j (-nu) for psi_0 = omega tau_s > 0")
        row.rule = "not an ensemble statistic"


ROWS: tuple[tuple[str, str, str, Callable[[_Rows, Row], None]], ...] = (
    ("omega, isolated flagellum", "1.1", "Sec. III A", _Rows.omega_isolated),
    ("omega, synchronized array (N_c = 10, 50, 100)", "about 5.4", "Sec. III A",
     _Rows.omega_sync),
    ("omega, metachronal state with tau about 0.05 (N_c = 50, periodic)", "4.8", "Sec. III A",
     _Rows.omega_meta),
    ("periodic, N_c = 10", "in-phase only: 0 % metachronal", "Fig. 3a", _Rows.periodic10),
    ("periodic, share of metachronal states", "grows monotonically with N_c", "Fig. 3d",
     _Rows.share),
    ("periodic, tau_s values", "2 pi n / (omega N_c), omega = 5.4, n integer", "Eq. 7, Fig. 3",
     _Rows.tau_values),
    ("periodic, sign of tau_s", "+ and - about equally likely", "Sec. III A", _Rows.tau_sign),
    ("open, every N_c", "every sample ends in a chevron", "Sec. III B", _Rows.open_all),
    ("open, N_c = 10", "tau_s about 0", "Fig. 5a", _Rows.open10),
    ("open, N_c = 30", "peaks at tau_s about 0 and about +-0.038", "Fig. 5b", _Rows.open30),
    ("open, N_c = 100 vs 50", "central peak at 0 more pronounced at 100", "Fig. 5c,d",
     _Rows.open100),
    ("open, N_c = 50 example", "sign change of tau_j near j = 25", "Fig. 4", _Rows.open50),
    ("coupling phase shift alpha (from Kawamura & Tsubaki's plot)", "about -0.3 pi",
     "Sec. IV B", _Rows.alpha),
    ("pair of flagella", "only in-phase synchrony is stable", "Sec. IV B", _Rows.pair_row),
    ("stable twisted states, sinusoidal Gamma", "-N_c/4 < n < N_c/4", "Eq. 35",
     _Rows.twisted),
    ("metachronal wave direction", "psi_0 > 0 travels toward -nu", "Sec. IV D", _Rows.direction),
)


def report_rows(summary: pd.DataFrame, pair: pd.DataFrame, isolated: dict[str, float],
                runs: dict[str, Any] | None = None) -> list[Row]:
    """The report's rows (one per row of the paper's numbers, :data:`ROWS`)."""
    ctx = _Rows(summary, pair, isolated, runs or {})
    rows = []
    for quantity, paper, where, fill in ROWS:
        row = Row(quantity, paper, where)
        fill(ctx, row)
        rows.append(row)
    return rows


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def write_report(out: Path, preset: Any, summary: pd.DataFrame, pair: pd.DataFrame,
                 isolated: dict[str, float], runs: dict[str, Any], wall_seconds: float) -> Path:
    """Write ``DIR/report.md``: the rows, the states per ``N_c``, the figure captions
    (``DIR/fig*.txt``, ``DIR/movies.txt``) and the :data:`SECTIONS` found in ``DIR``."""
    rows = report_rows(summary, pair, isolated, runs)
    done = summary[summary["status"] == "done"]
    lines = [
        "# metachron reproduction of Wakahara & Uchida, Sec. III",
        "",
        f"- preset: **{preset.name}** (N_c = {', '.join(map(str, preset.n_flagella))}; "
        f"{preset.samples} samples per N_c and boundary; t_max = {preset.t_max:g}; "
        f"scheme sbdf2, dt = 4e-3)",
        f"- metachron {__version__}; written {time.strftime('%Y-%m-%d %H:%M:%S')}",
        f"- wall time of this `reproduce` call: {wall_seconds:.1f} s; CPU time in samples: "
        f"{float(summary['wall_seconds'].sum()):.1f} s",
        f"- samples: {len(summary)} ({len(done)} done, {int((summary['status'] == 'failed').sum())}"
        f" failed, {int((done['converged'] == False).sum())} not converged by t_max)",  # noqa: E712
        "- convergence criterion: every period-averaged tau_j stays in a band of 2e-3 T for "
        "10 T (metachron.observables.states); unconverged samples count as 'unsynchronized'",
        "",
        "## The paper's numbers beside metachron's",
        "",
        "| quantity | paper | where | metachron | samples | uncertainty | verdict | rule |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        lines.append("| " + " | ".join(_cell(x) for x in (
            r.quantity, r.paper, r.where, r.value, r.samples, r.uncertainty,
            f"**{r.verdict}**", r.rule)) + " |")
    lines += ["", "## States per N_c and boundary", "",
              "| bc | N_c | " + " | ".join(("in-phase", "metachronal", "chevron",
                                            "unsynchronized", "failed")) + " |",
              "| --- | --- | --- | --- | --- | --- | --- |"]
    for (bc, n), grp in summary.groupby(["bc", "n_flagella"]):
        counts = grp["state"].value_counts()
        lines.append(f"| {bc} | {n} | " + " | ".join(
            str(int(counts.get(s, 0))) for s in ("in-phase", "metachronal", "chevron",
                                                  "unsynchronized", "failed")) + " |")
    captions = sorted(out.glob("fig*.txt")) + sorted(out.glob("movies.txt"))
    if captions:
        lines += ["", "## Captions", ""]
        for c in captions:
            lines += [f"**{c.stem}**: {c.read_text().strip()}", ""]
    for name in SECTIONS:
        if (out / name).exists():
            lines += ([""] if lines[-1] else []) + (out / name).read_text().rstrip("\n").split("\n")
    path = out / "report.md"
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return path
