"""benchmarks/robustness_noise.py rewrites only its marked block of docs/robustness.md."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_SPEC = importlib.util.spec_from_file_location("robustness_noise",
                                               ROOT / "benchmarks" / "robustness_noise.py")
assert _SPEC is not None
assert _SPEC.loader is not None
generator = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(generator)


def test_block_is_inserted_before_disorder_then_replaced(tmp_path: Path) -> None:
    page = tmp_path / "robustness.md"
    before, after = "# Title\n\n## Noise\n\ntext\n\n", "## Frequency disorder\n\nmore\n"
    page.write_text(before + after)
    generator.write_block(page, [generator.START, "first", generator.END])
    assert page.read_text() == (before + f"{generator.START}\nfirst\n{generator.END}\n\n"
                                + after)
    generator.write_block(page, [generator.START, "second", generator.END])
    assert page.read_text() == (before + f"{generator.START}\nsecond\n{generator.END}\n\n"
                                + after)


def test_page_without_anchor_is_refused(tmp_path: Path) -> None:
    page = tmp_path / "robustness.md"
    page.write_text("# Title\n")
    with pytest.raises(SystemExit, match="Frequency disorder"):
        generator.write_block(page, [generator.START, generator.END])


def test_dtheta_ratio_is_read_from_the_phase_diffusion_table() -> None:
    page = ("## Phase diffusion of an isolated flagellum\n\n| D | D_theta | standard error | "
            "D_theta / D | Omega |\n|---|---|---|---|---|\n| 1e-05 | 4.3e-06 | 6.2e-07 | 0.43 | "
            "1.1180 |\n| 0.001 | 0.000404 | 8.4e-05 | 0.404 | 1.1193 |\n\n## Next\n\n"
            "| 1 | 2 | 3 | 9.9 |\n")
    assert generator.measured_dtheta_ratio(page) == pytest.approx(0.417, abs=1e-12)


def test_loss_of_order_brackets_the_first_unlocked_noise() -> None:
    assert generator.loss_of_order([0.01, 0.03, 0.1], [1.0, 0.5, 0.25]) == (0.03, 0.1)
    assert generator.loss_of_order([0.01, 0.03], [1.0, 0.75]) is None
