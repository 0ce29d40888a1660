"""Refuse, before a run starts, an initial state that its scheme cannot take a few steps from.

The cubic term ``(h_xixi)^3`` of Eq. (1) is explicit in every scheme, and its stiffness grows
with the square of the curvature: an initial state far above the saturated beat (curvature
~1.2), such as Eq. (4) with ``A = 1e-3`` on ``L = 12`` (curvature 380), makes any scheme
overflow within a few steps. How large a state is too large depends on the scheme, ``dt``, the
coupling gains and the grid (measured: curvature 1.3 to 10), so instead of a fixed bound the
run's own scheme is tried from the initial state for :func:`probe_steps` steps, spanning
:data:`PROBE_TIME` in units of the fastest linear growth (so that the physical instability of
Eq. (1) cannot grow a small state to a large one within the probe), in memory and thrown
away. If that fails, the run is refused with a :class:`~metachron.errors.ParameterError`
naming ``amplitude`` (with the largest amplitude that passes, found by bisection),
``initial_state`` or ``dt``, before any file is written.

The probe is deterministic (it depends only on the parameters, scheme, dt and initial state),
so whether a setting is accepted never depends on the machine or the number of workers.
"""

from __future__ import annotations

import math

import numpy as np

from metachron.errors import ParameterError
from metachron.model import ArrayModel
from metachron.schemes.base import Stepper
from metachron.types import FloatArray

#: Span of the probe in units of ``1 / g_max``, the e-folding time of the fastest linear mode
#: (rate ``g_max * max_k (2 k^2 - k^4) = g_max``): physical growth within it is below e^0.2.
PROBE_TIME = 0.2
#: Fewest and most steps of a probe (20: at least "a few steps"; 400: the paper's explicit
#: Euler, whose instabilities grow by a small factor per step, at dt = 1e-5).
MIN_PROBE_STEPS = 20
MAX_PROBE_STEPS = 400
#: A probe fails if ``max |h|`` grows by more than this factor (or becomes non-finite): no
#: physical growth does that in a probe (the fastest linear rate is ``g_max``).
GROWTH_LIMIT = 1e8


def probe_steps(model: ArrayModel, dt: float) -> int:
    """Steps of the probe: :data:`PROBE_TIME` / (``g_max dt``), within
    [:data:`MIN_PROBE_STEPS`, :data:`MAX_PROBE_STEPS`]."""
    g_max = float(np.max(model.gains))
    return int(min(MAX_PROBE_STEPS, max(MIN_PROBE_STEPS, math.ceil(PROBE_TIME / (g_max * dt)))))


def survives(stepper_cls: type[Stepper], model: ArrayModel, dt: float, h0: FloatArray,
             steps: int | None = None) -> bool:
    """Whether ``steps`` (default :func:`probe_steps`) steps of ``stepper_cls`` from ``h0``
    stay finite and bounded."""
    steps = probe_steps(model, dt) if steps is None else steps
    scale = float(np.abs(h0).max())
    if not math.isfinite(scale):
        return False
    stepper = stepper_cls(model, dt, h0)
    limit = GROWTH_LIMIT * max(scale, 1.0)
    with np.errstate(over="ignore", invalid="ignore"):
        for _ in range(steps // 8):
            stepper.advance(8)
            if not stepper.is_finite():
                return False
        stepper.advance(steps % 8)
        h = stepper.h
        return bool(np.isfinite(h).all() and np.abs(h).max() <= limit)


def largest_surviving_scale(stepper_cls: type[Stepper], model: ArrayModel, dt: float,
                            h0: FloatArray) -> float:
    """Largest ``s`` in ``(0, 1]`` (to a factor ``2^(1/4)``) such that ``s h0`` survives the
    probe; 0 if even ``1e-10 h0`` does not."""
    lo, hi = math.log(1e-10), 0.0
    if not survives(stepper_cls, model, dt, math.exp(lo) * h0):
        return 0.0
    while hi - lo > math.log(2.0) / 4:
        mid = 0.5 * (lo + hi)
        if survives(stepper_cls, model, dt, math.exp(mid) * h0):
            lo = mid
        else:
            hi = mid
    return math.exp(lo)


def curvature(model: ArrayModel, h: FloatArray) -> float:
    """``max |h_xixi|`` over the array (hinged/free closures of the grid)."""
    return float(np.abs(model.grid.second_derivative(h)).max())


def check_initial_state(stepper_cls: type[Stepper], model: ArrayModel, dt: float,
                        h0: FloatArray, *, from_amplitude: bool) -> None:
    """Refuse ``h0`` if ``stepper_cls`` at ``dt`` does not survive :func:`probe_steps` from it.

    Parameters
    ----------
    stepper_cls, model, dt
        The run's scheme, model and time step.
    h0
        Its initial state.
    from_amplitude
        ``h0`` is Eq. (4) with ``model.params.amplitude`` (the refusal then names the
        amplitude and its largest accepted value); otherwise a user's ``initial_state``.

    Raises
    ------
    ParameterError
        Naming ``amplitude``, ``initial_state`` or (if even a tiny state fails) ``dt``.
    """
    if survives(stepper_cls, model, dt, h0):
        return
    name = stepper_cls.name
    steps = probe_steps(model, dt)
    scale = largest_surviving_scale(stepper_cls, model, dt, h0)
    if scale == 0.0:
        raise ParameterError(
            "dt", dt,
            f"{name} blows up within {steps} steps from any initial state of this shape "
            f"with these parameters; use a smaller dt (default {stepper_cls.default_dt:g})"
        )
    kappa = curvature(model, h0)
    if from_amplitude:
        amplitude = model.params.amplitude
        raise ParameterError(
            "amplitude", amplitude,
            f"must be <= {amplitude * scale:.3g} for {name} at dt = {dt:g} with these "
            f"parameters (Eq. (4) then has curvature max|h_xixi| = {kappa:.3g}, and the "
            f"scheme blows up within {steps} steps); a smaller dt allows a little more"
        )
    raise ParameterError(
        "initial_state", f"max|h_xixi| = {kappa:.3g}",
        f"{name} at dt = {dt:g} blows up within {steps} steps from it; the state must be "
        f"at most {scale:.3g} times as large (curvature <= {kappa * scale:.3g}), or use a "
        "smaller dt"
    )
