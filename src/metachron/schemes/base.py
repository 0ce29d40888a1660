"""The time-stepper contract and the registry of schemes by name.

A scheme advances the modal state ``u = P h`` (``P`` the coupling's real orthonormal mode
transform, :mod:`metachron.coupling`) of Eq. (1), in which every mode ``k`` obeys

    du_k/dt = g_k [L u_k + P (h_xixi)^3]_k,        g_k = 1 / (1 - eps lambda_k).

The right-hand side is the model's (:meth:`metachron.model.ArrayModel.modal_rhs`, its explicit
term :meth:`~metachron.model.ArrayModel.modal_nonlinear`), never a scheme's own copy. A subclass
implements :meth:`Stepper.step` only; the time loop (:mod:`metachron.simulate`) owns
everything else. Schemes are registered with :func:`register` and looked up with
:func:`get_scheme`; :mod:`metachron.schemes` imports every scheme module explicitly.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import ClassVar, TypeVar

import numpy as np

from metachron.errors import ParameterError
from metachron.model import ArrayModel
from metachron.types import FloatArray

_REGISTRY: dict[str, type[Stepper]] = {}
S = TypeVar("S", bound="type[Stepper]")


def register(name: str) -> Callable[[S], S]:
    """Class decorator registering a :class:`Stepper` subclass under ``name``."""

    def decorate(cls: S) -> S:
        if name in _REGISTRY:
            raise RuntimeError(f"scheme {name!r} registered twice")
        cls.name = name
        _REGISTRY[name] = cls
        return cls

    return decorate


def scheme_names() -> tuple[str, ...]:
    """Names of the registered schemes."""
    return tuple(sorted(_REGISTRY))


def get_scheme(name: str) -> type[Stepper]:
    """The scheme class registered as ``name``.

    Raises
    ------
    ParameterError
        If no scheme of that name exists.
    """
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):  # TypeError: an unhashable name, e.g. a TOML list
        allowed = f"must be one of {', '.join(scheme_names())}"
        raise ParameterError("scheme", name, allowed) from None


class Stepper(abc.ABC):
    """One time-stepping scheme for Eq. (1), advancing in the coupling's mode basis.

    Parameters
    ----------
    model
        The discretised model.
    dt
        Time step.
    h0
        Initial physical state, shape ``(..., N_c, n)``.
    """

    name: ClassVar[str] = ""
    #: Order of accuracy in time.
    order: ClassVar[int] = 1
    #: Default time step on the paper's grid.
    default_dt: ClassVar[float] = 1e-3
    #: Citation of the scheme, for the docs and provenance.
    reference: ClassVar[str] = ""
    #: Whether the scheme takes noise (``params.noise > 0``) and the pairwise coupling solve
    #: of a tilted ring or carpet (:attr:`metachron.model.ArrayModel.paired_gains`).
    stochastic: ClassVar[bool] = False

    def __init__(self, model: ArrayModel, dt: float, h0: FloatArray) -> None:
        self.model = model
        self.dt = float(dt)
        self.check_dt(model, self.dt)
        if not self.stochastic and (model.params.noise > 0 or model.paired_gains):
            where = "ring" if model.params.geometry.kind == "chain" else "carpet"
            what = "noise (D > 0)" if model.params.noise > 0 else f"asymmetry on a {where}"
            raise ParameterError("scheme", self.name, f"{what} needs scheme imex-euler or sbdf2")
        self._gains = model.gains[:, None]
        self.u: FloatArray = model.basis.to_modes(np.asarray(h0, dtype=float))

    # -- the scheme ------------------------------------------------------------------------
    @abc.abstractmethod
    def step(self) -> None:
        """Advance the state by one time step ``dt``."""

    def advance(self, n_steps: int) -> None:
        """Advance by ``n_steps`` steps (schemes may override with a fused kernel)."""
        for _ in range(n_steps):
            self.step()

    @classmethod
    def stability_limit(cls, model: ArrayModel) -> float:
        """Largest stable ``dt`` for ``model`` (``inf`` where the stiff part is implicit)."""
        return float("inf")

    @classmethod
    def check_dt(cls, model: ArrayModel, dt: float) -> None:
        """Refuse a ``dt`` that is not positive or above :meth:`stability_limit`."""
        if not np.isfinite(dt) or dt <= 0:
            raise ParameterError("dt", dt, "must be a finite number > 0")
        limit = cls.stability_limit(model)
        if dt > limit:
            raise ParameterError(
                "dt",
                dt,
                f"scheme {cls.name!r} is not stable or not accurate above dt = {limit:.4g} for "
                f"this grid and coupling (N_c = {model.params.n_flagella}, {model.params.bc}, "
                f"eps = {model.params.eps}); allowed range (0, {limit:.4g}]",
            )

    # -- the state -------------------------------------------------------------------------
    @property
    def h(self) -> FloatArray:
        """Current physical state, shape ``(..., N_c, n)``: a new array the caller may keep
        (so it is for every scheme)."""
        return self.model.basis.from_modes(self.u)

    def physical_view(self) -> tuple[FloatArray, bool]:
        """``h^n`` for a reader that does not keep it, and whether it is held flagella last.

        ``(h, False)``: ``h`` has the state's shape ``(..., N_c, n)``; ``(h_t, True)``: an
        unbatched state's transpose, shape ``(n, N_c)``. A scheme that stores ``h`` hands out
        a read-only view of it (no copy), valid until the state next changes; this default
        is :attr:`h`.
        """
        return self.h, False

    def get_state(self) -> dict[str, FloatArray]:
        """Every array the scheme needs to continue bit-identically (for checkpoints)."""
        return {"u": self.u.copy()}

    def set_state(self, state: dict[str, FloatArray]) -> None:
        """Restore a state saved by :meth:`get_state`."""
        self.u = np.array(state["u"], dtype=float)

    def is_finite(self) -> bool:
        """Whether the state holds no NaN or infinity."""
        return bool(np.isfinite(self.u).all())
