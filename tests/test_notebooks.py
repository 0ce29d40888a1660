"""The example notebooks are stored without outputs and run from top to bottom (nbclient)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "examples" / "notebooks"
#: The notebooks (each runs in 5-11 s on 2 cores, so none is marked slow).
NAMES = ["01_tour.ipynb", "02_ensemble.ipynb", "03_phase_reduction.ipynb", "04_sweep.ipynb"]
#: Texts each notebook's outputs must show (numbers the model fixes exactly).
EXPECTED = {
    "01_tour.ipynb": ("'in-phase'",),
    "02_ensemble.ipynb": ("(12, 0)",),  # 12 samples computed, none failed
    # the sinusoidal Gamma: the twisted state n is stable exactly for |n| < N_c / 4
    "03_phase_reduction.ipynb": ("stable winding numbers of a ring of 30: "
                                 "[-7, -6, -5, -4, -3, -2, -1, 0, 1, 2, 3, 4, 5, 6, 7]",
                                 "converged: 40 of 40"),
    "04_sweep.ipynb": ("n_flagella: 2, bc: 1, eps: 2, sample: 2",),
}


def test_the_four_notebooks_are_stored_without_outputs() -> None:
    assert sorted(p.name for p in NOTEBOOKS.glob("*.ipynb")) == sorted(NAMES)
    for path in NOTEBOOKS.glob("*.ipynb"):
        nb = nbformat.read(path, as_version=4)
        nbformat.validate(nb)
        code = [c for c in nb.cells if c.cell_type == "code"]
        assert code, path.name
        for cell in code:
            assert cell.outputs == [], f"{path.name}: a cell has stored outputs"
            assert cell.execution_count is None, f"{path.name}: a cell has an execution count"


def execute(name: str, tmp_path: Path) -> object:
    """Run a notebook in a fresh kernel of this interpreter; any cell's error fails the test."""
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    env_path = os.environ.get("PYTHONPATH", "")
    src = str(ROOT / "src")
    os.environ["PYTHONPATH"] = src + (os.pathsep + env_path if env_path else "")
    try:
        client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                         resources={"metadata": {"path": str(tmp_path)}})
        client.execute()
    finally:
        os.environ["PYTHONPATH"] = env_path
        if not env_path:
            del os.environ["PYTHONPATH"]
    return nb


def _outputs(nb: object) -> list[str]:
    texts = []
    for cell in nb.cells:  # type: ignore[attr-defined]
        for out in cell.get("outputs", []):
            data = out.get("data", {})
            texts.append(out.get("text", "") + data.get("text/plain", ""))
            if "image/png" in data:
                texts.append("<png>")
    return texts


@pytest.mark.parametrize("name", NAMES)
def test_notebook_runs(name: str, tmp_path: Path) -> None:
    out = _outputs(execute(name, tmp_path))
    assert "<png>" in out  # every notebook draws its figures
    for text in EXPECTED[name]:
        assert any(text in t for t in out), (text, out)
