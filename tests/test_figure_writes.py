"""Figures of ``stability --plot``, ``twisted --plot``, ``phase-reduce --plot`` and the carpet
snapshot: an unknown format is refused before any work, and a failed write leaves no file,
whole or partial, and no temporary file (``metachron.io.atomic_path``)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

from metachron.cli.main import main
from metachron.lattice import Lattice
from metachron.plotting.carpet import save_phase_field

TWISTED_BRANCH = ["twisted", "--n-flagella", "6", "--winding", "0:1", "--eps", "0.1:0.2:2", "--dx",
                  "0.3", "--harmonics", "15"]


def _failing_savefig(self: Figure, fname: object, **kwargs: object) -> None:
    """Write a few bytes, then fail as a full disk does."""
    Path(str(fname)).write_bytes(b"\x89PNG partial")
    raise OSError(28, "No space left on device")


@pytest.mark.parametrize("command", [
    ["stability", "--n-flagella", "12"],
    TWISTED_BRANCH,
])
def test_unknown_figure_suffix_is_refused_at_once(capsys: pytest.CaptureFixture[str],
                                                  tmp_path: Path, command: list[str]) -> None:
    """Before: ``twisted --plot out.xyz`` computed the branches, then ended in matplotlib's
    ValueError traceback."""
    start = time.perf_counter()
    assert main([*command, "--plot", str(tmp_path / "out.xyz")]) == 2
    assert time.perf_counter() - start < 1.0  # refused before the computation
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "--plot = " in err
    assert "out.xyz" in err
    assert ".png, .pdf, .svg" in err
    assert list(tmp_path.iterdir()) == []


def test_twisted_plot_written_in_the_format_of_its_suffix(tmp_path: Path) -> None:
    """An upper-case suffix names the format too (``.SVG``: an SVG file, not a PNG)."""
    path = tmp_path / "branches.SVG"
    assert main([*TWISTED_BRANCH, "--plot", str(path)]) == 0
    assert b"<svg" in path.read_bytes()[:1000]
    assert [p.name for p in tmp_path.iterdir()] == [path.name]


@pytest.mark.parametrize("command", [
    ["stability", "--n-flagella", "12"],
    TWISTED_BRANCH,
])
def test_failed_figure_write_leaves_nothing(monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                            command: list[str]) -> None:
    """Before: ``twisted`` wrote ``.NAME.tmp`` and left it behind when the write failed."""
    monkeypatch.setattr(Figure, "savefig", _failing_savefig)
    assert main([*command, "--plot", str(tmp_path / "out.png")]) != 0
    assert "No space left on device" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_carpet_snapshot_write_is_atomic(monkeypatch: pytest.MonkeyPatch,
                                         tmp_path: Path) -> None:
    lattice = Lattice("square", (4, 4))
    theta = np.linspace(0.0, 2.0 * np.pi, lattice.n_sites, endpoint=False)
    path = save_phase_field(tmp_path / "field.pdf", theta, lattice)
    assert path.read_bytes()[:5] == b"%PDF-"
    monkeypatch.setattr(Figure, "savefig", _failing_savefig)
    with pytest.raises(OSError, match=r"field2\.png"):
        save_phase_field(tmp_path / "field2.png", theta, lattice)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["field.pdf"]
