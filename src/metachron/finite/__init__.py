"""Exact states of Eq. (1) at finite coupling, beyond the phase reduction of Sec. IV.

Twisted states of a ring as periodic orbits by harmonic balance in time
(:mod:`metachron.finite.twisted`, :mod:`metachron.finite.equations`,
:mod:`metachron.finite.harmonic`), their Floquet-Bloch stability by Hill's method
(:mod:`metachron.finite.bloch`, checked in the simulator by :mod:`metachron.finite.validation`)
and their continuation in ``eps``
(:mod:`metachron.finite.continuation`, pseudo-arclength through folds); relative periodic
orbits of a ring, periodic up to a rotation (:mod:`metachron.finite.relative`), and the
diagnostics that classify a non-uniform state as such, as a quasi-periodic torus or as
chaotic (:mod:`metachron.finite.drifting`); chevrons of open chains as periodic orbits of the
whole chain by Newton-Krylov shooting, with their Floquet multipliers by Arnoldi
(:mod:`metachron.finite.chevron`). Import the sub-modules directly.
"""
