"""Reproduction of the paper's Sec. III: Figs. 2-5, Supplementary Movies 1-3 and a report.

:func:`metachron.reproduce.figures.reproduce` runs (or resumes) the ensembles it needs and
writes every requested target; ``metachron reproduce`` is its command line. The heavy members
are loaded on first use, so that the command line starts quickly.
"""

from typing import Any

from metachron.reproduce.targets import TARGETS

__all__ = ["FULL", "QUICK", "TARGETS", "Preset", "reproduce"]


def __getattr__(name: str) -> Any:
    if name in {"FULL", "QUICK", "Preset", "reproduce"}:
        from metachron.reproduce import figures

        return getattr(figures, name)
    raise AttributeError(f"module 'metachron.reproduce' has no attribute {name!r}")
