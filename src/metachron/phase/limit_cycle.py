"""Limit cycles of the phase reduction: the names of its four modules in one place.

The limit cycle ``h_0(xi, theta)`` of Eq. 13 is found on the simulation's own discretisation
from four pieces, each in its own module:

:mod:`metachron.phase.system`
    :class:`OscillatorSystem`, the protocol: an ODE, its Jacobian and an inner product.
:mod:`metachron.phase.radau`
    Radau IIA steps with their exact step-map derivatives (:func:`radau_step`,
    :func:`integrate_orbit`, :func:`integrate`).
:mod:`metachron.phase.shooting`
    Newton shooting for the periodic orbit (:func:`find_limit_cycle`, :class:`LimitCycle`)
    and the period estimate that seeds it (:func:`crossing_times`).
:mod:`metachron.phase.fourier`
    :func:`spectral_derivative` and :class:`FourierInterpolant` of periodic samples.

Importing from here keeps working; new code may import from the modules themselves.
"""

from __future__ import annotations

from metachron.phase.fourier import FourierInterpolant, spectral_derivative
from metachron.phase.radau import (
    RADAU_A,
    RADAU_C,
    Orbit,
    RadauStep,
    integrate,
    integrate_orbit,
    radau_step,
)
from metachron.phase.shooting import LimitCycle, crossing_times, find_limit_cycle
from metachron.phase.system import OscillatorSystem

__all__ = [
    "RADAU_A",
    "RADAU_C",
    "FourierInterpolant",
    "LimitCycle",
    "Orbit",
    "OscillatorSystem",
    "RadauStep",
    "crossing_times",
    "find_limit_cycle",
    "integrate",
    "integrate_orbit",
    "radau_step",
    "spectral_derivative",
]
