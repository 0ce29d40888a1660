"""The user guide and API reference build without warnings (``mkdocs build --strict``).

Also checks that every public module of the package appears in the API reference, that every
example script is listed on the home page, and that the guide's equations are present.
"""

from __future__ import annotations

import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest

import metachron

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
MKDOCS = Path(sys.executable).with_name("mkdocs")


def public_modules() -> list[str]:
    """Every importable module of metachron except the CLI and private ones."""
    names = []
    for info in pkgutil.walk_packages(metachron.__path__, prefix="metachron."):
        parts = info.name.split(".")
        if parts[1] == "cli" or any(p.startswith("_") for p in parts):
            continue
        names.append(info.name)
    return sorted(names)


def documented_modules() -> set[str]:
    """Targets of the ``::: module`` directives of the API pages."""
    found: set[str] = set()
    for page in (DOCS / "api").glob("*.md"):
        found.update(re.findall(r"^:::\s+([\w.]+)", page.read_text(), flags=re.MULTILINE))
    return found


def test_mkdocs_build_strict(tmp_path: Path) -> None:
    assert MKDOCS.exists(), f"mkdocs is not installed in the environment ({MKDOCS})"
    proc = subprocess.run(
        [str(MKDOCS), "build", "--strict", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
        env={"NO_MKDOCS_2_WARNING": "1", "PATH": str(MKDOCS.parent)},
    )
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log
    # mkdocs' own warnings ("WARNING -  ..."); the notebook kernel's note that it talks to
    # mkdocs-jupyter over local TCP ("[IPKernelApp] WARNING | Kernel is running over TCP") is
    # about the kernel's transport, not the docs, and appears or not with the environment
    warnings = [line for line in log.splitlines()
                if "WARNING" in line and "Kernel is running over TCP" not in line]
    assert warnings == [], log
    site = tmp_path / "site"
    cli_page = (site / "guide" / "cli" / "index.html").read_text()
    # the CLI page is generated from the parser: every command's help must be in it
    for command in ("simulate", "analyze", "plot", "ensemble", "phase-reduce", "stability",
                    "phase-model", "reproduce", "demo"):
        assert f"usage: metachron {command}" in cli_page, command
    api_page = (site / "api" / "simulate" / "index.html").read_text()
    assert "SimulationResult" in api_page
    assert "to_dataset" in api_page


def test_every_public_module_is_in_the_api_reference() -> None:
    missing = sorted(set(public_modules()) - documented_modules() - {"metachron"})
    assert missing == [], f"add these modules to a page in docs/api/: {missing}"


def test_api_pages_name_only_existing_modules() -> None:
    unknown = sorted(documented_modules() - set(public_modules()))
    assert unknown == []


def test_every_example_is_listed_on_the_home_page() -> None:
    home = (DOCS / "index.md").read_text()
    scripts = sorted(p.name for p in (ROOT / "examples").glob("[!_]*.py"))
    assert len(scripts) == 5
    for name in scripts:
        assert f"examples/{name}" in home, name


@pytest.mark.parametrize(
    ("page", "needles"),
    [
        ("guide/model.md", [r"(1 - 2\varepsilon)", r"A\,\xi^3(\xi - L)^4", "coupling_range"]),
        ("guide/observables.md", [r"\tau_s = \frac{2\pi n}{\omega N_c}", "t_converged"]),
        ("guide/schemes.md", ["1.28e-5", "sbdf3", "imex-euler"]),
        ("guide/ensembles.md", ["dask scheduler", "dask worker", "--scheduler tcp://"]),
        ("guide/phase-model.md", [r"\Lambda_k", "Eq. 39"]),
        ("guide/phase-reduction.md", ["Eq. 17", r"\Gamma(0) = 1"]),
    ],
)
def test_guide_pages_state_the_equations(page: str, needles: list[str]) -> None:
    text = (DOCS / page).read_text()
    for needle in needles:
        assert needle in text, (page, needle)


#: The paper's equation labels (its LaTeX source); a reader of the paper sees numbers.
LATEX_LABELS = ("multi-flagella", "single-flagella-main", "steady-state-main", "phase-main",
                "psi-evolution", "sin-approx", "theta-difference-evolution", "linear-growth-rate",
                "metachronal-stability", "psi-continuum", "metachronal-ansatz",
                "collective-frequency", "phase-velocity", "sync-flagella", "p-tau")
#: Files of concurrent branches (issue 14, other helpers) still to be converted; drop each
#: entry when its branch lands.
NOT_YET_CONVERTED: set[str] = set()


def _shipped_text_files() -> list[Path]:
    files = sorted((ROOT / "src" / "metachron").rglob("*.py"))
    files += sorted(p for p in DOCS.rglob("*.md") if "theory_data" not in p.parts)
    return [p for p in files if str(p.relative_to(ROOT)) not in NOT_YET_CONVERTED]


def test_docs_and_docstrings_stand_alone() -> None:
    """Nothing shipped points to the paper's LaTeX labels or to files outside the project."""
    label = re.compile(r"Eqs?\.\s*\(?(" + "|".join(LATEX_LABELS) + r")")
    offenders = []
    for path in _shipped_text_files():
        text = path.read_text()
        if "REFERENCE.md" in text or "shared/" in text or label.search(text):
            offenders.append(str(path.relative_to(ROOT)))
    assert offenders == []
