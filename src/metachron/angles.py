"""Phase angles: the package's one wrapping convention and the winding number of a ring.

Convention. Every phase (or phase difference) that metachron wraps lands in the half-open
interval ``(-pi, pi]``: ``wrap_phase(x) = pi - mod(pi - x, 2 pi)``. A difference of exactly
half a beat therefore counts as ``+pi`` (flagellum ``j + 1`` half a period *ahead*), never
``-pi``. The delays of Eq. 5 are searched in the matching window ``(-T/2, T/2]``.

The winding number of a periodic ring of ``N_c`` oscillators is
``n = round(sum_j wrap(psi_j) / 2 pi)`` over its ``N_c`` phase differences
``psi_j = theta_{j+1} - theta_j`` (the last one ``theta_1 - theta_{N_c}``); the sum of the
wrapped differences is an exact multiple of ``2 pi`` up to round-off, and a twisted state
``psi_j = 2 pi n / N_c`` (Eq. 7) has winding number ``n``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from metachron.errors import ParameterError
from metachron.types import FloatArray

__all__ = ["winding_number", "wrap_phase"]


def wrap_phase(x: ArrayLike) -> FloatArray:
    """Phase(s) wrapped into ``(-pi, pi]``, elementwise.

    Parameters
    ----------
    x
        Phases in rad, any shape.

    Returns
    -------
    numpy.ndarray
        ``pi - mod(pi - x, 2 pi)``: equal to ``x`` modulo ``2 pi``, in ``(-pi, pi]``
        (``wrap_phase(pi) = wrap_phase(-pi) = pi``).
    """
    arr = np.asarray(x, dtype=float)
    result: FloatArray = math.pi - np.mod(math.pi - arr, 2.0 * math.pi)
    return result


def winding_number(psi: ArrayLike) -> NDArray[np.int64]:
    """Winding number ``round(sum_j wrap(psi_j) / 2 pi)`` of rings, along the last axis.

    Parameters
    ----------
    psi
        Phase differences of each ring's ``N_c`` neighbour pairs, including the wrap
        ``N_c -> 1``, shape ``(..., N_c)``; unwrapped values are allowed.

    Returns
    -------
    numpy.ndarray of int64
        Shape ``psi.shape[:-1]`` (a 0-d array for one ring): the integer ``n`` of
        ``sum_j wrap(psi_j) = 2 pi n``, each ``psi_j`` wrapped into ``(-pi, pi]``.

    Raises
    ------
    ParameterError
        If a phase difference is not finite (a ring with an undefined pair has no winding
        number).
    """
    total = np.sum(wrap_phase(psi), axis=-1)
    if not np.all(np.isfinite(total)):
        raise ParameterError("psi", "non-finite phase differences", "finite values")
    return np.rint(total / (2.0 * math.pi)).astype(np.int64)
