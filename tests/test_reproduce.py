"""``reproduce``: report rows, statistics, and (slow) the whole ``reproduce all --quick``."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pandas as pd
import pytest

from metachron.cli.main import main
from metachron.ensemble import read_summary
from metachron.errors import ParameterError
from metachron.reproduce.report import ROWS, report_rows
from metachron.statistics import mean_and_error, sign_balance_p, wilson_interval

FIGURES_PAGE = Path(__file__).resolve().parents[1] / "docs" / "guide" / "figures.md"


def _documented_rows() -> list[list[str]]:
    """(quantity, paper, where) of the docs' table "The paper's numbers"."""
    text = FIGURES_PAGE.read_text()
    section = text[text.index("## The paper's numbers"):]
    table = section[section.index("| quantity | paper | where |"):].split("\n\n")[0]
    lines = table.strip().splitlines()[2:]
    return [[cell.strip() for cell in line.split("|")[1:4]] for line in lines]


def _summary(rows: list[dict[str, object]]) -> pd.DataFrame:
    base = {"status": "done", "omega": 5.4, "tau_s": 0.0, "winding_number": 0,
            "predicted_tau_s": 0.0, "chevron_index": math.nan, "converged": True,
            "wall_seconds": 1.0}
    return pd.DataFrame([{**base, **r} for r in rows])


def test_report_has_every_documented_row() -> None:
    documented = _documented_rows()
    assert len(documented) == 16
    assert [[q, paper, where] for q, paper, where, _ in ROWS] == documented


def test_wilson_interval_known_values() -> None:
    # k = 0 of n: the interval is [0, z^2 / (n + z^2)]
    lo, hi = wilson_interval(0, 100)
    assert lo == pytest.approx(0.0, abs=1e-15)
    assert hi == pytest.approx(1.959963984540054**2 / (100 + 1.959963984540054**2), rel=1e-12)
    lo, hi = wilson_interval(50, 100)
    assert (lo + hi) / 2 == pytest.approx(0.5, abs=1e-12)
    # half-width z sqrt(1/400 + z^2/40000) / (1 + z^2/100) = 0.096168 at n = 100
    assert hi - lo == pytest.approx(2 * 0.096168, abs=2e-6)
    with pytest.raises(ParameterError):
        wilson_interval(3, 2)


def test_sign_balance_and_mean_error() -> None:
    assert sign_balance_p(5, 5) == pytest.approx(1.0)
    assert sign_balance_p(10, 0) == pytest.approx(2 * 0.5**10)
    m, e, n = mean_and_error([1.0, 2.0, 3.0, math.nan])
    assert (m, n) == (2.0, 3)
    assert e == pytest.approx(1.0 / math.sqrt(3))


def test_report_verdicts_follow_their_rules() -> None:
    rows = [{"bc": "periodic", "n_flagella": 10, "sample": k, "state": "in-phase"}
            for k in range(4)]
    rows += [{"bc": "periodic", "n_flagella": 30, "sample": k, "state": "metachronal",
              "winding_number": n, "tau_s": 2 * math.pi * n / (5.4 * 30),
              "predicted_tau_s": 2 * math.pi * n / (5.4 * 30)}
             for k, n in enumerate((1, -1, 2, -2))]
    rows += [{"bc": "open", "n_flagella": 10, "sample": k, "state": "chevron", "tau_s": 1e-4,
              "winding_number": -1, "chevron_index": 5} for k in range(3)]
    pair = _summary([{"bc": "open", "n_flagella": 2, "sample": k, "state": "in-phase"}
                     for k in range(3)])
    got = {r.quantity: r for r in report_rows(_summary(rows), pair, {"omega": 1.12,
                                                                     "t_end": 40.0})}
    assert got["omega, isolated flagellum"].verdict == "agree"
    assert got["periodic, N_c = 10"].verdict == "agree"
    assert got["periodic, share of metachronal states"].verdict == "agree"  # 0 % -> 100 %
    assert got["periodic, tau_s values"].verdict == "agree"
    assert got["periodic, sign of tau_s"].verdict == "agree"  # 2 vs 2
    assert got["open, every N_c"].verdict == "agree"
    assert got["open, N_c = 10"].verdict == "agree"
    assert got["open, N_c = 50 example"].verdict == "agree"  # median 5 = N_c / 2
    assert got["pair of flagella"].verdict == "agree"
    assert got["stable twisted states, sinusoidal Gamma"].verdict == "agree"  # 2/30 < 1/4
    assert got["open, N_c = 30"].verdict == "not evaluated"
    # a metachronal N_c = 10 sample breaks the paper's "in-phase only"
    rows[0]["state"] = "metachronal"
    rows[0]["winding_number"] = 3
    got = {r.quantity: r for r in report_rows(_summary(rows), pair, {"omega": 2.0})}
    assert got["periodic, N_c = 10"].verdict == "disagree"
    assert got["stable twisted states, sinusoidal Gamma"].verdict == "disagree"  # 3/10
    assert got["omega, isolated flagellum"].verdict == "disagree"


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("reproduce") / "out"
    assert main(["reproduce", "all", "--quick", "--out", str(out), "--no-progress"]) == 0
    return out


EXPECTED = [f"fig{i}.{ext}" for i in (2, 3, 4, 5) for ext in ("png", "pdf", "txt")] + [
    f"movie{i}.{ext}" for i in (1, 2, 3) for ext in ("gif", "mp4")] + [
    "movies.txt", "report.md", "ensemble/summary.csv", "ensemble/ensemble.json",
    "pair/summary.csv"]


@pytest.mark.slow
def test_quick_reproduce_writes_every_file(quick: Path) -> None:
    for name in EXPECTED:
        assert (quick / name).stat().st_size > 0, name
    assert (quick / "fig2.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (quick / "fig3.pdf").read_bytes()[:5] == b"%PDF-"
    assert (quick / "movie1.gif").read_bytes()[:6] == b"GIF89a"
    assert (quick / "movie1.mp4").read_bytes()[4:8] == b"ftyp"


@pytest.mark.slow
def test_quick_report_rows_and_numbers(quick: Path) -> None:
    report = (quick / "report.md").read_text()
    summary = read_summary(quick / "ensemble")
    assert len(summary) == 2 * 2 * 5  # periodic + open, N_c = 10, 20, 5 samples each
    for quantity, paper, *_ in ROWS:
        line = next(x for x in report.splitlines() if x.startswith(f"| {quantity} |"))
        assert re.search(r"\*\*(agree|disagree|not evaluated)\*\*", line), quantity
        assert paper.replace("|", "\\|") in line
    # the states table agrees with the summary
    for (bc, n), grp in summary.groupby(["bc", "n_flagella"]):
        counts = grp["state"].value_counts()
        cells = [str(int(counts.get(s, 0))) for s in
                 ("in-phase", "metachronal", "chevron", "unsynchronized", "failed")]
        assert f"| {bc} | {n} | " + " | ".join(cells) + " |" in report
    periodic = summary[(summary["bc"] == "periodic") & (summary["state"] == "in-phase")]
    assert f"N_c=10: {periodic[periodic['n_flagella'] == 10]['omega'].mean():.3f}" in report


@pytest.mark.slow
def test_quick_reproduce_resumes_without_recomputing(quick: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    before = (quick / "ensemble" / "samples").stat().st_mtime_ns
    stamps = {p: p.stat().st_mtime_ns for p in (quick / "ensemble" / "samples").iterdir()}
    assert main(["reproduce", "fig3", "--quick", "--out", str(quick), "--no-progress"]) == 0
    capsys.readouterr()
    assert {p: p.stat().st_mtime_ns for p in (quick / "ensemble" / "samples").iterdir()} == stamps
    assert (quick / "ensemble" / "samples").stat().st_mtime_ns == before


def test_reproduce_refuses_unknown_target(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["reproduce", "fig9", "--out", "/nonexistent/x"])
    assert "invalid choice: 'fig9'" in capsys.readouterr().err
