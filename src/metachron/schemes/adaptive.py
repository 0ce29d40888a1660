"""SBDF2 with step-size control: variable-step coefficients and a local error estimate.

The scheme's ``dt`` is the time loop's step (the recording grid's unit); each such step is
made of sub-steps ``h = dt / 2^j`` chosen from a local error estimate, so that every loop step
ends exactly on its time and the implicit factors are needed for a few sizes only. The
variable-step SBDF2 rule with ``w = h_n / h_{n-1}`` (Wang & Ruuth, J. Comput. Math. 26, 838
(2008)) is, in every mode ``k`` of Eq. (1),

    (1 + 2w)/(1 + w) u^{n+1} - (1 + w) u^n + w^2/(1 + w) u^{n-1}
        = h g_k [L u^{n+1} + (1 + w) N^n - w N^{n-1}],

the fixed-step SBDF2 of :class:`metachron.schemes.imex.SBDF2` at ``w = 1``. Its local error
has two parts, both ``O(h^3)``, and both are estimated:

- the explicit term's extrapolation, ``e_x = M^{-1} h g [N(u^{n+1}) - N^*]`` (``M`` the
  step's implicit matrix, ``N^*`` the extrapolated term): one extra banded solve, and
  ``N(u^{n+1})`` is the next step's explicit term anyway;
- the BDF2 part, by Milne's device (Hairer, Norsett & Wanner, *Solving Ordinary Differential
  Equations I*, Sec. III.7): the difference between the solution (less ``e_x``) and the
  quadratic extrapolation ``u_p`` of the last three states, scaled by ``C / (C + C_p)``, the
  ratio of the two formulas' error constants for the actual step sizes
  (:func:`milne_factor`).

A sub-step is accepted if ``|e| <= rtol |u^{n+1}|`` (2-norms over the whole state), else
redone at half the size; after an accepted step whose error would stay below half the
tolerance at twice the size (``8 |e|``), the size doubles where the loop step's grid allows.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from metachron.errors import ParameterError
from metachron.model import ArrayModel
from metachron.schemes.base import register
from metachron.schemes.imex import _IMEXStepper, _ModalSolver
from metachron.types import FloatArray

#: Largest sub-step: SBDF2 stays bounded in saturated beating up to dt = 0.024 (see
#: :data:`metachron.schemes.imex.MAX_IMEX_DT`); the controller never goes above 0.02.
MAX_SUBSTEP = 0.02
#: The first sub-steps (started by one IMEX-Euler step, whose error is ``O(h^2)``) are at most
#: this long.
START_SUBSTEP = 1e-3
#: Finest level: sub-steps no shorter than ``dt / 2^MAX_LEVEL``.
MAX_LEVEL = 24
#: Growth only when ``8 |e|`` (the error at twice the step, third order) stays below this
#: fraction of the tolerance.
GROW_MARGIN = 0.5


def vsbdf2_coefficients(w: float) -> tuple[float, float, float, float, float]:
    """``(a, c0, c1, e0, e1)`` of the variable-step SBDF2 rule with step ratio ``w``:
    ``a u^{n+1} - h g L u^{n+1} = c0 u^n - c1 u^{n-1} + h g (e0 N^n - e1 N^{n-1})``."""
    return (1.0 + 2.0 * w) / (1.0 + w), 1.0 + w, w * w / (1.0 + w), 1.0 + w, w


def milne_factor(h: float, h1: float, h2: float) -> float:
    """``C / (C + C_p)`` for the step ``h`` after steps ``h1, h2``.

    On ``u = t^3 / 6`` (third derivative 1) with exact history, ``C`` is the error of the
    variable-step BDF2 formula, ``C = [(h + h1)^3 w^2 / (1 + w) - (1 + w) h^3] / (6 a)``,
    and ``-C_p`` that of the quadratic extrapolation through the last three states,
    ``C_p = h (h + h1) (h + h1 + h2) / 6``: the formula's error is ``C / (C + C_p)`` times the
    difference of the two. At equal steps ``C = 2 h^3 / 9``, ``C_p = h^3`` and the factor is
    ``2/11``.
    """
    w = h / h1
    a = (1.0 + 2.0 * w) / (1.0 + w)
    c = ((h + h1) ** 3 * w * w / (1.0 + w) - (1.0 + w) * h**3) / (6.0 * a)
    c_p = h * (h + h1) * (h + h1 + h2) / 6.0
    return c / (c + c_p)


def quadratic_extrapolation(u: FloatArray, u1: FloatArray, u2: FloatArray, h: float,
                            h1: float, h2: float) -> FloatArray:
    """The quadratic through ``u`` (at ``t_n``), ``u1`` (``t_n - h1``) and ``u2``
    (``t_n - h1 - h2``), evaluated at ``t_n + h``."""
    s1, s2 = -h1, -h1 - h2
    w0 = (h - s1) * (h - s2) / ((0.0 - s1) * (0.0 - s2))
    w1 = h * (h - s2) / (s1 * (s1 - s2))
    w2 = h * (h - s1) / (s2 * (s2 - s1))
    result: FloatArray = w0 * u + w1 * u1 + w2 * u2
    return result


@register("sbdf2-adaptive")
class AdaptiveSBDF2(_IMEXStepper):
    """SBDF2 with sub-steps chosen from a local error estimate (this module's rule).

    Parameters
    ----------
    model, h0
        As for :class:`~metachron.schemes.base.Stepper`.
    dt
        The loop's step: each :meth:`step` advances by exactly ``dt``, in sub-steps
        ``dt / 2^j`` no longer than :data:`MAX_SUBSTEP`.
    rtol
        Local error tolerance per sub-step, relative to the state's 2-norm, in ``(0, 0.1]``;
        default :attr:`default_rtol`.

    Attributes
    ----------
    substeps, rejected
        Accepted and rejected sub-steps so far.
    """

    order: ClassVar[int] = 2
    #: The loop's step; the sub-steps are chosen by the controller.
    default_dt: ClassVar[float] = 0.05
    #: Default local error tolerance.
    default_rtol: ClassVar[float] = 1e-5
    reference: ClassVar[str] = ("Wang & Ruuth, J. Comput. Math. 26, 838 (2008); Hairer, "
                                "Norsett & Wanner, Solving ODEs I, Sec. III.7")

    def __init__(self, model: ArrayModel, dt: float, h0: FloatArray, *,
                 rtol: float | None = None) -> None:
        super().__init__(model, dt, h0)
        rtol = self.default_rtol if rtol is None else float(rtol)
        if not 0.0 < rtol <= 0.1:
            raise ParameterError("rtol", rtol, "must be in (0, 0.1]")
        self.rtol = rtol
        #: Coarsest level: ``dt / 2^j <= MAX_SUBSTEP``.
        self.min_level = max(0, math.ceil(math.log2(self.dt / MAX_SUBSTEP) - 1e-12))
        self.level = max(self.min_level, math.ceil(math.log2(self.dt / START_SUBSTEP) - 1e-12))
        self._solvers: dict[tuple[int, int], _ModalSolver] = {}
        self._history: list[FloatArray] = []  # u^{n-1}, u^{n-2}
        self._steps: list[float] = []  # h_{n-1}, h_{n-2}
        self._n_hat: FloatArray | None = None  # N^n, computed at the end of the last step
        self._n_prev: FloatArray | None = None  # N^{n-1}
        self.substeps = 0
        self.rejected = 0

    # -- the implicit factors, one per (size, ratio) ---------------------------------------
    def _solver(self, level: int, w: float) -> _ModalSolver:
        """Factors of ``a(w) I - h g L``; ``w = 0`` keys the IMEX-Euler start (``a = 1``)."""
        key = (level, round(math.log2(w)) if w > 0 else -99)
        if key not in self._solvers:
            a = vsbdf2_coefficients(w)[0] if w > 0 else 1.0
            self._solvers[key] = _ModalSolver(self.model, a, self.dt / 2**level)
        return self._solvers[key]

    def _substep(self, level: int) -> tuple[FloatArray, FloatArray, float]:
        """One trial sub-step at ``level``: the new state, its explicit term, and the error
        estimate relative to the tolerance (0 while there is too little history)."""
        h = self.dt / 2**level
        u = self.u
        n_hat = self._n_hat if self._n_hat is not None else self.model.modal_nonlinear(u)
        self._n_hat = n_hat
        gh = h * self._gains
        if not self._history or self._n_prev is None:  # IMEX Euler starts the scheme
            new = self._solver(level, 0.0).apply(u + gh * n_hat)
            return new, self.model.modal_nonlinear(new), 0.0
        h1 = self._steps[0]
        w = h / h1
        _, c0, c1, e0, e1 = vsbdf2_coefficients(w)
        solver = self._solver(level, w)
        extrapolated = e0 * n_hat - e1 * self._n_prev
        new = solver.apply(c0 * u - c1 * self._history[0] + gh * extrapolated)
        n_new = self.model.modal_nonlinear(new)
        if len(self._history) < 2:
            return new, n_new, 0.0
        e_x = solver.apply(gh * (n_new - extrapolated))
        predicted = quadratic_extrapolation(u, self._history[0], self._history[1], h, h1,
                                            self._steps[1])
        e = milne_factor(h, h1, self._steps[1]) * (new - e_x - predicted) + e_x
        scale = self.rtol * float(np.linalg.norm(new))
        return new, n_new, float(np.linalg.norm(e)) / scale if scale > 0 else 0.0

    def error_estimate(self, level: int) -> tuple[FloatArray, FloatArray]:
        """The trial state of one sub-step at ``level`` and its local error estimate, without
        taking the step (for tests)."""
        new, _, ratio = self._substep(level)
        return new, np.asarray(ratio * self.rtol * np.linalg.norm(new))

    # -- the loop step ---------------------------------------------------------------------
    def step(self) -> None:
        """Advance by exactly ``dt``, in controlled sub-steps."""
        finest = 2**MAX_LEVEL
        position = 0  # in units of dt / 2^MAX_LEVEL
        while position < finest:
            level = self.level
            new, n_new, err = self._substep(level)
            if err > 1.0 and level < MAX_LEVEL:
                self.level += 1
                self.rejected += 1
                continue
            h = self.dt / 2**level
            self._history = [self.u, *self._history][:2]
            self._steps = [h, *self._steps][:2]
            self._n_prev, self._n_hat = self._n_hat, n_new
            self.u = new
            self.substeps += 1
            position += 2 ** (MAX_LEVEL - level)
            aligned = position % 2 ** (MAX_LEVEL - level + 1) == 0
            if (len(self._history) == 2 and 8.0 * err < GROW_MARGIN and aligned
                    and level > self.min_level):
                self.level -= 1

    # -- the state -------------------------------------------------------------------------
    def get_state(self) -> dict[str, FloatArray]:
        """The states, explicit terms and step sizes of the history, and the controller's
        level and counts (packed into a ``control`` array of the state's shape, as every
        array of a scheme's state must be)."""
        state = super().get_state()
        for i, u in enumerate(self._history):
            state[f"u_hist{i}"] = u.copy()
        if self._n_hat is not None:
            state["n_hat"] = self._n_hat.copy()
        if self._n_prev is not None:
            state["n_prev"] = self._n_prev.copy()
        control = np.zeros(self.u.shape)
        steps = [*self._steps, 0.0, 0.0][:2]
        control.flat[:5] = [self.level, self.substeps, self.rejected, *steps]
        state["control"] = control
        return state

    def set_state(self, state: dict[str, FloatArray]) -> None:
        super().set_state(state)
        count = sum(1 for k in state if k.startswith("u_hist"))
        self._history = [np.array(state[f"u_hist{i}"], dtype=float) for i in range(count)]
        self._n_hat = np.array(state["n_hat"], dtype=float) if "n_hat" in state else None
        self._n_prev = np.array(state["n_prev"], dtype=float) if "n_prev" in state else None
        if "control" in state:
            level, substeps, rejected, *steps = np.asarray(state["control"]).flat[:5]
            self.level, self.substeps, self.rejected = int(level), int(substeps), int(rejected)
            self._steps = [float(h) for h in steps[:count]]

    @classmethod
    def stability_limit(cls, model: ArrayModel) -> float:
        """Any loop step: the sub-steps are at most :data:`MAX_SUBSTEP`."""
        return math.inf
