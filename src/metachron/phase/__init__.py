"""Phase-reduced description of the flagellar array (Sec. IV of the paper).

Coupling function Gamma (Eq. (sin-approx) and general Fourier series), the nearest-neighbour
phase model Eq. (phase-main-2), linear stability of twisted states Eq.
(linear-growth-rate-a), the continuum limit Eq. (psi-continuum) and twisted-state statistics.
Import the sub-modules directly, e.g. ``from metachron.phase.stability import ...``.
"""
