"""The reproduction report keeps the chevron sensitivity section when it is regenerated."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import pandas as pd
import pytest

from metachron.reproduce import report
from metachron.reproduce.figures import FULL

DOCS = Path(__file__).resolve().parents[1] / "docs" / "reproduction"


def _regenerate(out: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """report.md rewritten from the committed summary.csv, captions and sensitivity section,
    with the inputs that are not committed as files set to the values the committed report
    prints: the 20 in-phase pairs, the isolated flagellum (omega 1.118, alpha -0.3161 pi,
    A 1.1913), the time stamp and the wall time of the run that wrote it."""
    for f in [*DOCS.glob("fig*.txt"), DOCS / "movies.txt", DOCS / "chevron_sensitivity.txt"]:
        shutil.copy(f, out / f.name)
    summary = pd.read_csv(DOCS / "summary.csv")
    pair = pd.DataFrame({"status": ["done"] * 20, "state": ["in-phase"] * 20})
    isolated = {"omega": 1.118, "t_end": 100.0, "alpha": -0.3161 * math.pi, "A": 1.1913}
    monkeypatch.setattr(report.time, "strftime", lambda _fmt: "2026-12-13 15:55:26")
    path = report.write_report(out, FULL, summary, pair, isolated, {}, 214.6)
    return path.read_text()


def test_regenerated_report_is_the_committed_one(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """Byte for byte: the rows, the tables, the captions and the sensitivity block (between
    its markers, from docs/reproduction/chevron_sensitivity.txt)."""
    text = _regenerate(tmp_path, monkeypatch)
    committed = (DOCS / "report.md").read_text()
    assert text == committed
    block = (DOCS / "chevron_sensitivity.txt").read_text()
    assert text.endswith("\n\n" + block)
    assert block.startswith("<!-- chevron-sensitivity: begin -->\n")
    assert block.endswith("<!-- chevron-sensitivity: end -->\n")
    assert block.count("| base | `(defaults)` | 20 |") == 1


def test_report_without_the_section_file_has_no_block(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    """Without the section file the report is the committed one up to the block (the
    sections are appended only when their file is there)."""
    text = _regenerate(tmp_path, monkeypatch)
    (tmp_path / "chevron_sensitivity.txt").unlink()
    shorter = report.write_report(tmp_path, FULL, pd.read_csv(DOCS / "summary.csv"),
                                  pd.DataFrame({"status": ["done"] * 20,
                                                "state": ["in-phase"] * 20}),
                                  {"omega": 1.118, "t_end": 100.0,
                                   "alpha": -0.3161 * math.pi, "A": 1.1913},
                                  {}, 214.6).read_text()
    assert "chevron-sensitivity" not in shorter
    assert text == shorter + (DOCS / "chevron_sensitivity.txt").read_text()
