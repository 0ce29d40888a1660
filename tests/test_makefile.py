"""`make` finds a Python >= 3.11 on the PATH, or says in one line what is missing."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAKE = shutil.which("make")

pytestmark = pytest.mark.skipif(MAKE is None, reason="make is not installed")


def _fake_python(folder: Path, name: str, *, new_enough: bool) -> None:
    """A python on a fake PATH: this test's interpreter, or one that reports 3.9.2."""
    folder.mkdir(exist_ok=True)
    script = folder / name
    if new_enough:
        script.write_text(f'#!/bin/sh\nexec "{sys.executable}" "$@"\n')
    else:
        script.write_text('#!/bin/sh\n[ "$1" = --version ] && echo "Python 3.9.2"\nexit 1\n')
    script.chmod(0o755)


def _make(tmp_path: Path, bin_dir: Path, *args: str) -> subprocess.CompletedProcess[str]:
    assert MAKE is not None
    return subprocess.run(
        [MAKE, "--no-print-directory", "-f", str(ROOT / "Makefile"), "-C", str(tmp_path),
         "check-python", *args],
        env={"PATH": str(bin_dir)}, capture_output=True, text=True, timeout=60, check=False)


@pytest.mark.parametrize(
    ("on_path", "chosen"),
    [
        ({"python3.11": True, "python3": True}, "python3.11"),  # python3.11 first
        ({"python3": True}, "python3"),  # the fallback when it is new enough
        ({"python3": False, "python3.12": True}, "python3.12"),  # an old python3 is skipped
    ],
)
def test_picks_the_first_new_enough_python(tmp_path: Path, on_path: dict[str, bool],
                                           chosen: str) -> None:
    bin_dir = tmp_path / "bin"
    for name, new_enough in on_path.items():
        _fake_python(bin_dir, name, new_enough=new_enough)
    done = _make(tmp_path, bin_dir)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"make: using {chosen} (Python 3.")


def test_no_new_enough_python_is_one_line_and_fails(tmp_path: Path) -> None:
    bin_dir = tmp_path / "bin"
    _fake_python(bin_dir, "python3", new_enough=False)
    done = _make(tmp_path, bin_dir)
    assert done.returncode != 0
    assert done.stdout == ""
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert "no Python >= 3.11 on the PATH (tried: python3.11 python3" in lines[0]


def test_an_old_explicit_python_is_named(tmp_path: Path) -> None:
    bin_dir = tmp_path / "bin"
    _fake_python(bin_dir, "python3", new_enough=False)
    done = _make(tmp_path, bin_dir, "PYTHON=python3")
    assert done.returncode != 0
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert "PYTHON=python3 is Python 3.9.2 but metachron needs Python >= 3.11" in lines[0]


def test_a_missing_explicit_python_is_named(tmp_path: Path) -> None:
    done = _make(tmp_path, tmp_path, "PYTHON=python9")
    assert done.returncode != 0
    assert "PYTHON=python9 is not on the PATH" in done.stderr
