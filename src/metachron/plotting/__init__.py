"""Figures of metachron results, built on :class:`matplotlib.figure.Figure` objects (no global
backend state). Nothing in the library imports this package; the command line does.
"""

#: Display spacing d between flagella along nu: Fig. 4 puts pair j ~ 25 at nu ~ 70
#: (docs/guide/model.md, "Choices the paper leaves open").
DEFAULT_SPACING = 2.8
