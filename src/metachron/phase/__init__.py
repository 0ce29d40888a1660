"""Phase-reduced description of the flagellar array (Sec. IV of the paper).

Coupling function Gamma (Eq. 26 and general Fourier series), the nearest-neighbour
phase model Eq. 24, linear stability of twisted states Eq.
32, the continuum limit Eq. 39 and twisted-state statistics.
Import the sub-modules directly, e.g. ``from metachron.phase.stability import ...``.
"""
