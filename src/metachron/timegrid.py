"""The time grid of a run: how many steps, and how often something happens along them.

Light on purpose (only the standard library): the command line checks ``t_end``, ``dt`` and
the recording interval with these rules before it imports the numerical stack.
"""

from __future__ import annotations

import math

from metachron.errors import ParameterError

#: Default recording interval (rounded to a multiple of dt): 20 frames per isolated period.
DEFAULT_RECORD_EVERY = 0.05

#: Largest number of time steps one run accepts (a guard against t_end / dt typos).
MAX_STEPS = 10**10


def steps_per_interval(name: str, interval: float, dt: float) -> int:
    """Number of time steps in ``interval``, which must be a positive multiple of ``dt``."""
    if not math.isfinite(interval) or interval <= 0:
        raise ParameterError(name, interval, "must be a finite number > 0")
    ratio = interval / dt
    if not math.isfinite(ratio):
        raise ParameterError(name, interval, f"must be a whole multiple of dt = {dt:g} (ratio inf)")
    stride = round(ratio)
    if stride < 1 or abs(ratio - stride) > 1e-6 * max(1.0, ratio):
        raise ParameterError(
            name, interval, f"must be a positive whole multiple of dt = {dt:g} (ratio {ratio:.6g})"
        )
    return stride


def total_steps(t_end: float, dt: float) -> int:
    """Number of steps to reach ``t_end`` (rounded up to a whole step)."""
    if not math.isfinite(t_end) or t_end <= 0:
        raise ParameterError("t_end", t_end, "must be a finite number > 0")
    ratio = t_end / dt
    if not ratio <= MAX_STEPS:  # before rounding: the ratio may overflow to infinity
        raise ParameterError(
            "t_end", t_end, f"needs {ratio:.3g} steps of dt = {dt:g}; max {MAX_STEPS}"
        )
    return math.ceil(ratio - 1e-9)


def default_record_every(dt: float) -> float:
    """The multiple of ``dt`` nearest to :data:`DEFAULT_RECORD_EVERY` (at least ``dt``)."""
    return dt * max(1, round(DEFAULT_RECORD_EVERY / dt))


def check_recording(t_end: float, dt: float, record_every: float) -> int:
    """Refuse a recording interval that leaves the run with only its first frame.

    Returns the number of frames the run records (``t = 0`` and every ``record_every``).
    """
    steps = total_steps(t_end, dt)
    if dt > t_end:
        raise ParameterError("dt", dt, f"must be at most t_end = {t_end:g}")
    stride = steps_per_interval("record_every", record_every, dt)
    if stride > steps:
        raise ParameterError(
            "record_every", record_every,
            f"must be at most t_end = {t_end:g}: the run would record only t = 0",
        )
    return steps // stride + 1
