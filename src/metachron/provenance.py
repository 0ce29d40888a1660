"""Provenance of the files metachron writes: its version and, from a checkout, the git commit."""

from __future__ import annotations

import functools
import subprocess
from pathlib import Path

from metachron import __version__

#: Seconds ``git`` may take before the commit is reported as unknown.
GIT_TIMEOUT = 5.0


def checkout_commit(root: str | Path) -> str:
    """The commit of the git working tree at ``root``, or ``""`` if there is none.

    Asks ``git describe --always --dirty`` for the full commit hash (never a tag), only when
    ``root/.git`` exists; a ``-dirty`` suffix means uncommitted changes. Anything else (no
    ``.git``, no ``git`` binary, an error of it) gives ``""``. Never raises.
    """
    root = Path(root)
    try:
        if not (root / ".git").exists():
            return ""
        done = subprocess.run(
            ["git", "-C", str(root), "describe", "--always", "--dirty", "--abbrev=40",
             "--exclude=*"],
            capture_output=True, text=True, timeout=GIT_TIMEOUT, check=False,
        )
    except (OSError, subprocess.SubprocessError, ValueError):
        return ""
    text = done.stdout.strip()
    return text if done.returncode == 0 and text.isprintable() else ""


@functools.lru_cache(maxsize=1)
def git_commit() -> str:
    """The commit of the source checkout this package runs from, or ``""`` when installed.

    The checkout is ``<root>`` of ``<root>/src/metachron`` (an editable install or
    ``PYTHONPATH=src``); an installed wheel has no ``.git`` there (:func:`checkout_commit`).
    """
    return checkout_commit(Path(__file__).resolve().parents[2])


def provenance() -> dict[str, str]:
    """``metachron_version`` and ``git_commit`` (``""`` when not run from a checkout)."""
    return {"metachron_version": __version__, "git_commit": git_commit()}
