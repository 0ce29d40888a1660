"""Figures of metachron results, built on :class:`matplotlib.figure.Figure` objects (no global
backend state). Nothing in the library imports this package; the command line does.
"""
