"""Shared helper of the examples: where to write outputs."""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path


def output_dir(name: str) -> Path:
    """The folder given as the first command-line argument, or a new temporary folder."""
    if len(sys.argv) > 1:
        out = Path(sys.argv[1])
        out.mkdir(parents=True, exist_ok=True)
    else:
        out = Path(tempfile.mkdtemp(prefix=f"metachron-{name}-"))
    print(f"writing into {out}")
    return out
