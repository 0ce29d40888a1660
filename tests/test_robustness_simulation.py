"""benchmarks/robustness_simulation.py: its block rewriting, and a --quick run into tmp_path."""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _script(name: str = "robustness_simulation") -> ModuleType:
    path = ROOT / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_replace_block_rewrites_only_between_its_markers() -> None:
    script = _script()
    text = ("head\n<!-- simulation-disorder:start -->\nold\nlines\n"
            "<!-- simulation-disorder:end -->\ntail <!-- other:start -->x<!-- other:end -->\n")
    got = script.replace_block(text, "simulation-disorder", ["new"])
    assert got == ("head\n<!-- simulation-disorder:start -->\nnew\n"
                   "<!-- simulation-disorder:end -->\ntail <!-- other:start -->x"
                   "<!-- other:end -->\n")
    with pytest.raises(SystemExit, match="simulation-asymmetry:start"):
        script.replace_block(text, "simulation-asymmetry", ["new"])


def test_the_docs_page_has_both_blocks() -> None:
    text = (ROOT / "docs" / "robustness.md").read_text()
    for name in ("simulation-disorder", "simulation-asymmetry"):
        assert text.count(f"<!-- {name}:start -->") == 1
        assert text.count(f"<!-- {name}:end -->") == 1


@pytest.mark.slow
def test_quick_run_writes_both_blocks_and_figures(tmp_path: Path) -> None:
    doc = tmp_path / "robustness.md"
    shutil.copy(ROOT / "docs" / "robustness.md", doc)
    before = doc.read_text()
    script = _script()
    status = script.main(["--quick", "--cache", str(tmp_path / "cache"), "--doc", str(doc),
                          "--figures", str(tmp_path / "fig")])
    assert status == 0
    after = doc.read_text()
    # outside the two blocks the page is unchanged
    head = before.split("<!-- simulation-disorder:start -->")[0]
    tail = before.split("<!-- simulation-asymmetry:end -->")[1]
    assert after.startswith(head)
    assert after.endswith(tail)
    assert "| 4 | 2 |" in after  # the disorder table's row: N_c = 4, two realisations
    assert "| -0.2 | 2 | " in after  # the direction-share row of a = -0.2, two samples
    assert "| exponent |" in after
    for name in ("disorder", "asymmetry"):
        png = tmp_path / "fig" / f"robustness_sim_{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # cached: a second run recomputes nothing and writes the same numbers
    assert script.main(["--quick", "--cache", str(tmp_path / "cache"), "--doc", str(doc),
                        "--figures", str(tmp_path / "fig"), "--sections", "disorder"]) == 0
    block = after.split("<!-- simulation-disorder:start -->")[1].split("took")[0]
    assert block in doc.read_text()


def test_the_phase_model_generator_keeps_the_other_generators_blocks() -> None:
    """benchmarks/robustness.py rewrites the page; the blocks of the other two survive it."""
    module = _script("robustness")
    page = (ROOT / "docs" / "robustness.md").read_text()
    for name in module.KEPT_BLOCKS.values():
        block = module.kept_block(page, name)
        assert block[0] == f"<!-- {name}:start -->"
        assert block[-2] == f"<!-- {name}:end -->"
        assert "\n".join(block[:-1]) in page
        assert len(block) > 5
    assert module.kept_block("no markers here", "noise-simulation") == []
