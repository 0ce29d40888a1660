"""Reproduction of the paper's Sec. III: Figs. 2-5, Supplementary Movies 1-3 and a report.

:func:`metachron.reproduce.figures.reproduce` runs (or resumes) the ensembles it needs and
writes every requested target; ``metachron reproduce`` is its command line.
"""

from metachron.reproduce.figures import FULL, QUICK, TARGETS, Preset, reproduce

__all__ = ["FULL", "QUICK", "TARGETS", "Preset", "reproduce"]
