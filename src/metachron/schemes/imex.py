"""Linearly implicit IMEX schemes: the stiff linear part implicit, the cubic term explicit.

In the coupling's mode basis every mode ``k`` has its own gain ``g_k``, so each implicit solve
is an ``n x n`` system ``(a I - b dt g_k L) u_k = r_k``; its inverse is computed once per
distinct gain and applied as one batched matrix product per step.
"""

from __future__ import annotations

import math
from typing import ClassVar, NamedTuple

import numpy as np
from numpy.typing import NDArray

from metachron.coupling import MatrixBasis, PairedBasis
from metachron.errors import ParameterError
from metachron.model import ArrayModel
from metachron.noise import NoiseSource, stream_key
from metachron.schemes import embedding, torus
from metachron.schemes.base import Stepper, register
from metachron.schemes.embedding import PhysicalSBDF2, PhysicalSBDF3, PhysicalState
from metachron.schemes.kernels import (
    SBDF2_A,
    SBDF2_B,
    banded_factors,
    banded_solve,
    interleave_bands,
    sbdf2_advance,
    sbdf2_rhs,
)
from metachron.schemes.sbdf3_kernels import SBDF3_A, SBDF3_B, sbdf3_advance, sbdf3_rhs
from metachron.schemes.torus import PhysicalTorusSBDF2
from metachron.types import FloatArray

#: Largest dt accepted by the IMEX schemes on any grid. The implicit part is unconditionally
#: stable; the explicit cubic term is not. Measured: SBDF2 stays bounded through saturated
#: beating (periodic N_c = 30, t = 100) up to dt = 0.024, but the amplitude is then off by
#: 25 %; 0.01 keeps the synchronized beat (period about 1.1) resolved by > 100 steps.
MAX_IMEX_DT = 0.01

#: Spawn-key tag of the simulation's noise streams (flagellum ``j``: ``(NOISE_STREAM, j)``).
NOISE_STREAM = 2


def noise_keys(seed: int, n_flagella: int) -> NDArray[np.uint64]:
    """Philox keys of the noise of flagella ``0 .. N_c - 1`` (:mod:`metachron.noise`)."""
    return np.stack([stream_key(seed, NOISE_STREAM, j) for j in range(n_flagella)])


class _ModalSolver:
    """Banded LU factors of ``a I - b dt g_k L`` for every mode ``k`` (one per distinct gain)."""

    def __init__(self, model: ArrayModel, a: float, b_dt: float) -> None:
        gains = model.gains
        unique, index = np.unique(np.round(gains, 14), return_inverse=True)
        factors = banded_factors(a, b_dt * unique, model.linear)
        #: The factors interleaved for :func:`~metachron.schemes.kernels.solve_modes`.
        self.bands_t: FloatArray = np.ascontiguousarray(interleave_bands(factors)[:, :, index])

    def apply(self, r: FloatArray) -> FloatArray:
        """``u_k = M_k^{-1} r_k`` for ``r`` of shape ``(..., K, n)``."""
        r3 = np.ascontiguousarray(r.reshape(-1, *r.shape[-2:]))
        out = np.empty_like(r3)
        banded_solve(self.bands_t, r3, out)
        return out.reshape(r.shape)


class _PairedModalSolver:
    """``M^-1`` for a tilted ring or carpet, whose coupling solve mixes modes pairwise.

    On a pair ``(u_k, u_p)``, ``p = N_c - k``, the system ``(a I - b dt G L) u = r`` is the
    complex ``(a I - b dt g_k L) z = r_k + i r_p`` for ``z = u_k + i u_p``
    (:class:`metachron.coupling.PairedBasis`); it is solved by the dense complex
    inverse, computed once, and split back into its real and imaginary parts, so the state
    stays real. Self-partnered modes (on a ring ``k = 0``, ``N_c / 2``) have real gains.
    """

    def __init__(self, model: ArrayModel, a: float, b_dt: float) -> None:
        basis = model.basis
        assert isinstance(basis, PairedBasis)
        g = basis.complex_gains(model.params.eps)
        modes = np.arange(basis.n_flagella)
        partner = basis.partner
        self.own = modes[partner == modes]
        self.first = modes[modes < partner]
        self.second = partner[self.first]
        eye = np.eye(model.grid.n)
        lin = model.linear
        self.own_inv = np.stack([np.linalg.inv(a * eye - b_dt * g[k].real * lin)
                                 for k in self.own])
        self.pair_inv = (np.stack([np.linalg.inv(a * eye - b_dt * g[k] * lin)
                                   for k in self.first]) if self.first.size
                         else np.empty((0, *eye.shape), dtype=complex))

    def apply(self, r: FloatArray) -> FloatArray:
        """``u = M^-1 r`` for real ``r`` of shape ``(..., N_c, n)``."""
        out = np.empty_like(r)
        out[..., self.own, :] = np.einsum("kij,...kj->...ki", self.own_inv, r[..., self.own, :])
        z = r[..., self.first, :] + 1j * r[..., self.second, :]
        w = np.einsum("kij,...kj->...ki", self.pair_inv, z)
        out[..., self.first, :] = w.real
        out[..., self.second, :] = w.imag
        return out


def _solver(model: ArrayModel, a: float, b_dt: float) -> _ModalSolver | _PairedModalSolver:
    return (_PairedModalSolver(model, a, b_dt) if model.paired_gains
            else _ModalSolver(model, a, b_dt))


class _IMEXStepper(Stepper):
    """Base of the IMEX schemes: linear part implicit, so only :data:`MAX_IMEX_DT` limits dt.

    Noise (``params.noise = D > 0``): Eq. 1 gains ``sqrt(2 D) dW(xi, t)``, space-time white
    noise, discretised as independent increments ``sqrt(2 D dt / dx) Z`` per grid point and
    step, applied through the same coupling solve as the explicit term. ``Z`` of step ``i``
    and flagellum ``j`` come from the counter-based stream of :mod:`metachron.noise` keyed on
    ``(seed, j)`` (:func:`noise_keys`) and ``i``: the step counter ``noise_step`` is part of
    the state, so a checkpointed run resumes bit-identically.
    """

    def __init__(self, model: ArrayModel, dt: float, h0: FloatArray) -> None:
        super().__init__(model, dt, h0)
        p = model.params
        self.noise_step = 0
        self._noise: NoiseSource | None = None
        self._noise_cache: dict[int, FloatArray] = {}
        #: Whether the step leaves the paper's arithmetic (noise or an asymmetric ring).
        self._extended = p.noise > 0 or model.paired_gains
        if p.noise > 0:
            if self.u.ndim != 2:
                raise ParameterError("noise", p.noise, "a noisy run takes one state of shape "
                                     "(N_c, n), not a batch")
            self._noise = NoiseSource(noise_keys(p.seed, p.n_flagella), model.grid.n)
            self._noise_amplitude = math.sqrt(2.0 * p.noise * self.dt / model.grid.dx)

    @classmethod
    def stability_limit(cls, model: ArrayModel) -> float:
        return MAX_IMEX_DT

    def _modal_noise(self, step: int) -> FloatArray | None:
        """``P sqrt(2 D dt / dx) Z_step`` (None without noise); the last two are cached."""
        if self._noise is None:
            return None
        if step not in self._noise_cache:
            if len(self._noise_cache) >= 2:
                del self._noise_cache[min(self._noise_cache)]
            kick = self._noise_amplitude * self._noise.at(step)
            self._noise_cache[step] = self.model.basis.to_modes(kick)
        return self._noise_cache[step]

    def _euler_increment(self, n_hat: FloatArray) -> FloatArray:
        """``G (dt N + xi_n)``: the explicit part of an IMEX-Euler step (consumes ``xi_n``)."""
        xi = self._modal_noise(self.noise_step)
        self.noise_step += 1
        x = self.dt * n_hat if xi is None else self.dt * n_hat + xi
        return self.model.apply_gains(x, 1.0)

    def get_state(self) -> dict[str, FloatArray]:
        state = super().get_state()
        if self._noise is not None:  # every state array has the state's shape (checkpoints)
            state["noise_step"] = np.full(self.u.shape, float(self.noise_step))
        return state

    def set_state(self, state: dict[str, FloatArray]) -> None:
        super().set_state(state)
        if "noise_step" in state:
            self.noise_step = int(np.asarray(state["noise_step"]).flat[0])


@register("imex-euler")
class IMEXEuler(_IMEXStepper):
    """First-order IMEX (SBDF1): ``(I - dt g L) u^{n+1} = u^n + dt g N^n``."""

    order: ClassVar[int] = 1
    default_dt: ClassVar[float] = 1e-3
    reference: ClassVar[str] = "Ascher, Ruuth & Wetton, SIAM J. Numer. Anal. 32, 797 (1995)"

    stochastic: ClassVar[bool] = True

    def __init__(self, model: ArrayModel, dt: float, h0: FloatArray) -> None:
        super().__init__(model, dt, h0)
        self._solver = _solver(model, 1.0, self.dt)

    def step(self) -> None:
        n_hat = self.model.modal_nonlinear(self.u)
        if self._extended:  # Euler-Maruyama in the explicit part
            self.u = self._solver.apply(self.u + self._euler_increment(n_hat))
            return
        self.u = self._solver.apply(self.u + self.dt * self._gains * n_hat)


class _PathsStepper(_IMEXStepper):
    """Base of SBDF2 and SBDF3: the state in the mode basis, or on a physical path.

    In the mode basis the state ``u`` is :attr:`_u`, and after a fused :meth:`advance` the
    kernel's physical frame ``h`` of it is kept (:attr:`_frame`, valid while
    :attr:`_frame_valid`), so that :attr:`h` and :meth:`physical_view` cost no transform. On
    a physical path (:attr:`_ring`, a :class:`metachron.schemes.embedding.PhysicalState` or
    a carpet's torus) the state is the path's, once it is started (after the start-up steps).
    """

    #: The fused kernel's arguments for the current state arrays (the subclass's own tuple).
    _fused: tuple[object, ...] | None

    def __init__(self, model: ArrayModel, dt: float, h0: FloatArray) -> None:
        self._ring: PhysicalState | None = None
        #: ``h`` of the modal state as the fused kernel left it (see :attr:`h`); valid only
        #: while ``_frame_valid``.
        self._frame: FloatArray | None = None
        self._frame_view: FloatArray | None = None  # a read-only view of it
        self._frame_valid = False
        self._fused = None
        super().__init__(model, dt, h0)
        basis = model.basis
        #: Whether the step is the paper's (the fused kernels and the embedded ring know only
        #: the paper's terms).
        self._paper = not model.params.extended
        self._transform = (
            (basis.transform_code, *basis.transform_matrices)
            if isinstance(basis, MatrixBasis) and self._paper else None
        )

    def _started_ring(self) -> PhysicalState | None:
        """The physical path, once it holds the state (after the start-up steps)."""
        ring = self._ring
        return ring if ring is not None and ring.started else None

    @property
    def u(self) -> FloatArray:
        """Modal state ``u = P h`` (computed from ``h`` on the physical path).

        In the mode basis this is the live state array: a caller may write to it, so reading
        it drops the physical frame the fused kernel left (:attr:`h` then transforms ``u``).
        """
        if self._started_ring() is not None:
            return self.model.basis.to_modes(self.h)
        self._frame_valid = False
        return self._u

    @u.setter
    def u(self, value: FloatArray) -> None:
        if self._ring is not None:
            self._ring.clear()
        self._frame_valid = False
        self._fused = None  # (the next advance would find it stale; dropped here)
        self._u = value

    @property
    def h(self) -> FloatArray:
        """Current physical state ``h = P^{-1} u``, an array the caller may keep.

        After :meth:`advance` in the mode basis, a copy of the ``h`` that the fused kernel
        computed from the final ``u`` (the same transform, so bit for bit
        :meth:`~metachron.coupling.ModeBasis.from_modes` of :attr:`u`); otherwise the
        transform of ``u``, or the physical path's state.
        """
        if (ring := self._started_ring()) is not None:
            return ring.h
        if self._frame_valid and self._frame is not None:
            return self._frame.copy()
        return self.model.basis.from_modes(self._u)

    def physical_view(self) -> tuple[FloatArray, bool]:
        """:attr:`h` without its copy: on the physical paths a read-only view of their
        flagella-last ``h^n`` (an unbatched state), after :meth:`advance` in the mode basis
        one of the fused kernel's frame
        (:meth:`metachron.schemes.base.Stepper.physical_view`)."""
        if (ring := self._started_ring()) is not None:
            view = ring.flagella_last()
            return (view, True) if view is not None else (ring.h, False)
        if self._frame_valid and self._frame_view is not None:
            return self._frame_view, False
        return self.h, False

    def _kernel_frame(self, shape: tuple[int, ...]) -> FloatArray:
        """The frame the fused kernel writes, of the state's ``shape`` (made anew, and marked
        not valid, when the shape changes)."""
        if self._frame is None or self._frame.shape != shape:
            self._frame, self._frame_valid = np.empty(shape), False
            self._frame_view = self._frame.view()
            self._frame_view.flags.writeable = False
        return self._frame

    def _drop_modal(self) -> None:
        """Free the modal state once the physical path holds the state."""
        self._u = np.empty((*self._u.shape[:-1], 0))
        self._frame, self._frame_view, self._frame_valid = None, None, False
        self._fused = None

    def advance(self, n_steps: int) -> None:
        """The start-up steps by :meth:`step`, then the rest on the physical path, or by the
        fused kernel (:meth:`_fused_advance`) where the basis has a matrix transform and the
        terms are the paper's, else step by step."""
        while n_steps > 0 and not self._started_up() and self._started_ring() is None:
            self.step()
            n_steps -= 1
        if n_steps <= 0:
            return
        if self._ring is not None:
            self._ring.advance(n_steps)
        elif self._transform is None:
            super().advance(n_steps)
        else:
            self._fused_advance(n_steps)

    def _started_up(self) -> bool:
        """Whether the start-up steps are done (in the mode basis)."""
        raise NotImplementedError

    def _fused_advance(self, n_steps: int) -> None:
        """``n_steps`` steps of the fused compiled kernel in the mode basis."""
        raise NotImplementedError

    def _set_physical_state(self, state: dict[str, FloatArray]) -> bool:
        """Set a checkpoint of the physical path (keyed ``h``, ...: :attr:`PhysicalState.keys`);
        False for a modal one (keyed ``u``, ...), which the subclass sets."""
        if PhysicalState.state_key not in state:
            return False
        if self._ring is None:
            raise ValueError("the state is of the embedded path, which this run does not use")
        self._ring.set(state)
        return True

    def is_finite(self) -> bool:
        if (ring := self._started_ring()) is not None:
            return ring.is_finite()
        return bool(np.isfinite(self._u).all())  # reads the state without handing it out


class _TwoStep(_PathsStepper):
    """A two-step IMEX scheme started by one IMEX-Euler step."""

    def __init__(self, model: ArrayModel, dt: float, h0: FloatArray) -> None:
        super().__init__(model, dt, h0)
        self._start: _ModalSolver | _PairedModalSolver | None = None  # made by the first step
        self.u_prev: FloatArray | None = None
        self.n_prev: FloatArray | None = None

    def step(self) -> None:
        n_hat = self.model.modal_nonlinear(self.u)
        if (self.u_prev is None or self.n_prev is None) and self._start is None:
            self._start = _solver(self.model, 1.0, self.dt)
        if (self.u_prev is None or self.n_prev is None) and self._extended:
            assert self._start is not None
            new = self._start.apply(self.u + self._euler_increment(n_hat))
        elif self.u_prev is None or self.n_prev is None:
            assert self._start is not None
            new = self._start.apply(self.u + self.dt * self._gains * n_hat)
        else:
            new = self._two_step(n_hat, self.u_prev, self.n_prev)
        self.u_prev, self.n_prev, self.u = self.u, n_hat, new

    def _two_step(self, n_hat: FloatArray, u_prev: FloatArray, n_prev: FloatArray) -> FloatArray:
        raise NotImplementedError

    def get_state(self) -> dict[str, FloatArray]:
        state = super().get_state()
        if self.u_prev is not None and self.n_prev is not None:
            state["u_prev"] = self.u_prev.copy()
            state["n_prev"] = self.n_prev.copy()
        return state

    def set_state(self, state: dict[str, FloatArray]) -> None:
        super().set_state(state)
        if "u_prev" in state:
            self.u_prev = np.array(state["u_prev"], dtype=float)
            self.n_prev = np.array(state["n_prev"], dtype=float)
        else:
            self.u_prev = self.n_prev = None


class _FusedCall(NamedTuple):
    """What :meth:`SBDF2.advance` keeps between calls for the current state arrays."""

    #: ``u, u_prev, n_prev`` themselves, to tell that they are still the state.
    u: FloatArray
    u_prev: FloatArray
    n_prev: FloatArray
    #: Their ``(S, K, n)`` views, which the kernel advances in place.
    u_kernel: FloatArray
    u_prev_kernel: FloatArray
    n_prev_kernel: FloatArray
    #: The kernel's fixed arguments: transform, factors, gains, ``dt``, ``1/dx^2``.
    fixed: tuple[int, FloatArray, FloatArray, FloatArray, FloatArray, float, float]
    #: The frame's ``(S, K, n)`` view.
    frame: FloatArray


@register("sbdf2")
class SBDF2(_TwoStep):
    """Second-order semi-implicit BDF (IMEX BDF2), the default scheme.

    ``(3 u^{n+1} - 4 u^n + u^{n-1}) / (2 dt) = g L u^{n+1} + g (2 N^n - N^{n-1})``.
    Its implicit part damps the stiff bending modes strongly (L-stable), so the step is limited
    only by the explicit cubic term.

    On a large nearest-neighbour array (:func:`metachron.schemes.embedding.applies`) the steps
    after the first run in physical space, each implicit solve done inside a periodic ring of
    FFT-friendly length with a low-rank correction for the links in which it differs from the
    array (:class:`metachron.schemes.embedding.PhysicalSBDF2`): linear in ``N_c`` where the
    array's own mode transform is not. The state is then the physical ``h, h_prev,
    cubic_prev`` (also in checkpoints); :attr:`u` is derived from it. A large periodic carpet
    (:func:`metachron.schemes.torus.applies`) steps in physical space the same way, with the
    torus's 2D Hartley solve (:class:`metachron.schemes.torus.PhysicalTorusSBDF2`).

    Parameters
    ----------
    model, dt, h0
        As for :class:`~metachron.schemes.base.Stepper`.
    embed
        Allow the physical paths (``False`` keeps every step in the mode basis).
    """

    order: ClassVar[int] = 2
    default_dt: ClassVar[float] = 2e-3
    reference: ClassVar[str] = "Ascher, Ruuth & Wetton, SIAM J. Numer. Anal. 32, 797 (1995)"
    stochastic: ClassVar[bool] = True

    #: The fused kernel's arguments for the current state arrays (:meth:`_fused_arguments`).
    _fused: _FusedCall | None

    def __init__(
        self, model: ArrayModel, dt: float, h0: FloatArray, *, embed: bool = True
    ) -> None:
        super().__init__(model, dt, h0)
        if embed and self._paper and embedding.applies(model):
            self._ring = PhysicalSBDF2(model, self.dt)
        elif embed and torus.applies(model):  # a periodic carpet: its 2D Hartley solve
            self._ring = PhysicalTorusSBDF2(model, self.dt, self._noise)
        # the mode-basis factors, which the physical paths never use
        self._solver = None if self._ring is not None else _solver(
            model, SBDF2_A, SBDF2_B * self.dt)

    # -- the state: modal, or physical on the embedded path ----------------------------
    def _enter_physical(self) -> None:
        """Hand the modal state after the start-up step to the embedded path."""
        assert self._ring is not None
        assert self.u_prev is not None
        assert self.n_prev is not None
        basis = self.model.basis
        self._ring.set({"h": basis.from_modes(self._u), "h_prev": basis.from_modes(self.u_prev),
                         "cubic_prev": basis.from_modes(self.n_prev)})
        if isinstance(self._ring, PhysicalTorusSBDF2):  # noise and disorder take this path
            self._ring.noise_step = self.noise_step
        # the modal state and start-up factors are not used on the embedded path: freed
        self.u_prev = self.n_prev = self._start = None
        self._drop_modal()

    def get_state(self) -> dict[str, FloatArray]:
        if (ring := self._started_ring()) is not None:
            return ring.get()
        return super().get_state()

    def set_state(self, state: dict[str, FloatArray]) -> None:
        if self._set_physical_state(state):
            return
        super().set_state(state)
        if self._ring is not None and self.u_prev is not None:
            self._enter_physical()

    # -- stepping --------------------------------------------------------------------------
    def _two_step(self, n_hat: FloatArray, u_prev: FloatArray, n_prev: FloatArray) -> FloatArray:
        assert self._solver is not None  # the embedded path never steps in the mode basis
        if self._extended:
            return self._solver.apply(self._stochastic_rhs(n_hat, u_prev, n_prev))
        shape = self.u.shape
        u, up, n, n_p = (np.ascontiguousarray(a.reshape(-1, *shape[-2:]))
                         for a in (self.u, u_prev, n_hat, n_prev))
        rhs = np.empty_like(u)
        sbdf2_rhs(u, up, n, n_p, self.model.gains, self.dt, rhs)
        return self._solver.apply(rhs.reshape(shape))

    def _stochastic_rhs(self, n_hat: FloatArray, u_prev: FloatArray,
                        n_prev: FloatArray) -> FloatArray:
        """``4 u^n - u^{n-1} + G [2 dt (2 N^n - N^{n-1}) + 3 xi_n - xi_{n-1}]``: SBDF2 with the
        additive-noise BDF2 increments of Buckwar & Winkler (SIAM J. Numer. Anal. 44, 779,
        2006), strong order 1 in the noise."""
        x = (2.0 * self.dt) * (2.0 * n_hat - n_prev)
        xi, xi_prev = self._modal_noise(self.noise_step), self._modal_noise(self.noise_step - 1)
        if xi is not None and xi_prev is not None:
            x = x + 3.0 * xi - xi_prev
        self.noise_step += 1
        return 4.0 * self.u - u_prev + self.model.apply_gains(x, 1.0)

    def step(self) -> None:
        if (ring := self._started_ring()) is not None:
            ring.advance(1)
            return
        super().step()  # in the mode basis (on the embedded path: the start-up step)
        if self._ring is not None:
            self._enter_physical()

    def advance(self, n_steps: int) -> None:
        """Advance ``n_steps`` steps with the fused compiled kernel.

        The kernel applies the basis's own mode transform (dense or folded product, or FFT, see
        :attr:`metachron.coupling.MatrixBasis.transform_code`), or on the embedded path
        the ring solve, so it is bit-identical to :meth:`step`, which it uses for the first
        (start-up) step. The kernel leaves ``h`` of the final state in :attr:`h`'s frame,
        where the next call starts from it (one transform per step, as before).
        """
        super().advance(n_steps)

    def _started_up(self) -> bool:
        return self.u_prev is not None

    def _fused_advance(self, n_steps: int) -> None:
        call = self._fused
        if call is None or not (call.u is self._u and call.u_prev is self.u_prev
                                and call.n_prev is self.n_prev):
            call = self._fused_arguments()
        _, _, _, u, u_prev, n_prev, fixed, frame = call  # unpacked: cheaper than attributes
        sbdf2_advance(u, u_prev, n_prev, *fixed, n_steps, frame, self._frame_valid)
        self._frame_valid = True

    def _fused_arguments(self) -> _FusedCall:
        """The arguments of :func:`~metachron.schemes.kernels.sbdf2_advance` for the state
        arrays as they are, made once and kept in :attr:`_fused` (:class:`_FusedCall`).

        The kernel works in place, so the state arrays stay the same objects from call to
        call and the next call reuses these; whatever replaces one of them (:meth:`step`,
        :meth:`set_state`, an assignment to :attr:`u`) makes the next call build them anew.
        """
        assert self.u_prev is not None
        assert self.n_prev is not None
        assert self._transform is not None
        assert isinstance(self._solver, _ModalSolver)
        shape = self._u.shape
        u = np.ascontiguousarray(self._u.reshape(-1, *shape[-2:]))
        u_prev = np.ascontiguousarray(self.u_prev.reshape(u.shape))
        n_prev = np.ascontiguousarray(self.n_prev.reshape(u.shape))
        frame = self._kernel_frame(shape)
        self._u, self.u_prev, self.n_prev = (
            u.reshape(shape),
            u_prev.reshape(shape),
            n_prev.reshape(shape),
        )
        fixed = (*self._transform, self._solver.bands_t, self.model.gains, self.dt,
                 1.0 / self.model.grid.dx**2)
        self._fused = _FusedCall(self._u, self.u_prev, self.n_prev, u, u_prev, n_prev, fixed,
                                 frame.reshape(u.shape))
        return self._fused


#: The five modal arrays of SBDF3 after its start-up (:meth:`SBDF3._modal_arrays`).
_Five = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]


class _FusedCall3(NamedTuple):
    """What :meth:`SBDF3.advance` keeps between calls for the current state arrays."""

    #: ``u, u_hist[0], u_hist[1], n_hist[0], n_hist[1]`` themselves, to tell that they are
    #: still the state.
    state: _Five
    #: Their ``(S, K, n)`` views, which the kernel advances in place.
    kernel: _Five
    #: The kernel's fixed arguments: transform, factors, gains, ``dt``, ``1/dx^2``.
    fixed: tuple[int, FloatArray, FloatArray, FloatArray, FloatArray, float, float]
    #: The frame's ``(S, K, n)`` view.
    frame: FloatArray


@register("sbdf3")
class SBDF3(_PathsStepper):
    """Third-order semi-implicit BDF: fewer steps than SBDF2 at equal or better accuracy.

    ``(11 u^{n+1} - 18 u^n + 9 u^{n-1} - 2 u^{n-2}) / (6 dt)
    = g L u^{n+1} + g (3 N^n - 3 N^{n-1} + N^{n-2})``, started by two steps of
    :attr:`startup_substeps` SBDF2 sub-steps each. (Crank-Nicolson/Adams-Bashforth was tried
    and rejected: CN barely damps the stiff bending modes, and with the explicit cubic term it
    blows up in saturated beating at every dt down to 5e-4.)

    After the start-up, :meth:`advance` runs as SBDF2's does: in the mode basis one compiled
    loop (:func:`metachron.schemes.sbdf3_kernels.sbdf3_advance`, bit-identical to
    :meth:`step`) where the basis has a matrix transform; on a large nearest-neighbour array
    (:func:`metachron.schemes.embedding.applies`) in physical space, each solve inside a ring
    (:class:`metachron.schemes.embedding.PhysicalSBDF3`), whose state ``h, h_prev, h_prev2,
    cubic_prev, cubic_prev2`` is then also the checkpoint's. Frequency disorder, a tilt and
    carpets keep the step-by-step path.

    Parameters
    ----------
    model, dt, h0
        As for :class:`~metachron.schemes.base.Stepper`.
    embed
        Allow the physical path (``False`` keeps every step in the mode basis).
    """

    order: ClassVar[int] = 3
    default_dt: ClassVar[float] = 2e-3
    reference: ClassVar[str] = "Ascher, Ruuth & Wetton, SIAM J. Numer. Anal. 32, 797 (1995)"

    #: Fewest SBDF2 sub-steps per start-up step.
    min_startup_substeps: ClassVar[int] = 8

    #: The fused kernel's arguments for the current state arrays (:meth:`_fused_arguments`).
    _fused: _FusedCall3 | None

    @property
    def startup_substeps(self) -> int:
        """SBDF2 sub-steps for each of the two start-up steps: ``max(8, ceil(dt^-1/2))``.

        The sub-stepper starts with one IMEX-Euler step whose error, ``O((dt/m)^2)``, stays
        below the scheme's ``O(dt^3)`` only if ``m >= dt^(-1/2)`` (found by a test: a fixed
        ``m = 8`` made the scheme second order below dt ~ 2e-3).
        """
        return max(self.min_startup_substeps, math.ceil(self.dt**-0.5))

    def __init__(
        self, model: ArrayModel, dt: float, h0: FloatArray, *, embed: bool = True
    ) -> None:
        super().__init__(model, dt, h0)
        self.u_hist: list[FloatArray] = []  # u^{n-1}, u^{n-2}
        self.n_hist: list[FloatArray] = []  # N^{n-1}, N^{n-2}
        self._sub: SBDF2 | None = None
        if embed and self._paper and embedding.applies(model):
            self._ring = PhysicalSBDF3(model, self.dt)
        # the mode-basis factors, which the physical path never uses
        self._solver = None if self._ring is not None else _ModalSolver(
            model, SBDF3_A, SBDF3_B * self.dt)

    # -- the state: modal, or physical on the embedded path ----------------------------
    def _enter_physical(self) -> None:
        """Hand the modal state after the two start-up steps to the embedded path."""
        assert self._ring is not None
        basis = self.model.basis
        arrays = (self._u, *self.u_hist, *self.n_hist)
        self._ring.set({key: basis.from_modes(a)
                        for key, a in zip(embedding.SBDF3_STATE_KEYS, arrays, strict=True)})
        self.u_hist, self.n_hist = [], []
        self._drop_modal()

    def get_state(self) -> dict[str, FloatArray]:
        if (ring := self._started_ring()) is not None:
            return ring.get()
        state = super().get_state()
        for i, (uh, nh) in enumerate(zip(self.u_hist, self.n_hist, strict=True)):
            state[f"u_hist{i}"] = uh.copy()
            state[f"n_hist{i}"] = nh.copy()
        if self._sub is not None:
            state.update({f"sub.{k}": v for k, v in self._sub.get_state().items()})
        return state

    def set_state(self, state: dict[str, FloatArray]) -> None:
        if self._set_physical_state(state):
            self.u_hist, self.n_hist, self._sub = [], [], None
            return
        super().set_state(state)
        count = sum(1 for k in state if k.startswith("u_hist"))
        self.u_hist = [np.array(state[f"u_hist{i}"], dtype=float) for i in range(count)]
        self.n_hist = [np.array(state[f"n_hist{i}"], dtype=float) for i in range(count)]
        self._sub = None
        if "sub.u" in state:
            self._sub = SBDF2(self.model, self.dt / self.startup_substeps, self.h,
                              embed=False)
            self._sub.set_state({k[4:]: v for k, v in state.items() if k.startswith("sub.")})
        if self._ring is not None and len(self.u_hist) == 2:
            self._enter_physical()

    # -- stepping --------------------------------------------------------------------------
    def _start_up_step(self) -> None:
        """One of the first two steps: ``startup_substeps`` SBDF2 sub-steps."""
        if self._sub is None:
            self._sub = SBDF2(self.model, self.dt / self.startup_substeps, self.h,
                              embed=False)
        self.u_hist = [self.u, *self.u_hist]
        self.n_hist = [self.model.modal_nonlinear(self.u), *self.n_hist]
        for _ in range(self.startup_substeps):
            self._sub.step()
        self.u = self._sub.u.copy()
        if len(self.u_hist) == 2:
            self._sub = None
            if self._ring is not None:
                self._enter_physical()

    def step(self) -> None:
        if (ring := self._started_ring()) is not None:
            ring.advance(1)
            return
        if len(self.u_hist) < 2:
            self._start_up_step()
            return
        assert self._solver is not None  # the embedded path never steps in the mode basis
        n_hat = self.model.modal_nonlinear(self.u)
        u, (u1, u2), (n1, n2) = self.u, self.u_hist, self.n_hist
        shape = u.shape
        f = [np.ascontiguousarray(a.reshape(-1, *shape[-2:])) for a in (u, u1, u2, n_hat, n1, n2)]
        rhs = np.empty_like(f[0])
        sbdf3_rhs(f[0], f[1], f[2], f[3], f[4], f[5], self.model.gains, self.dt, rhs)
        self.u_hist = [u, u1]
        self.n_hist = [n_hat, n1]
        self.u = self._solver.apply(rhs.reshape(shape))

    def advance(self, n_steps: int) -> None:
        """Advance ``n_steps`` steps, after the start-up steps (:meth:`step`) with the fused
        compiled kernel in the mode basis or the embedded path's, as :meth:`SBDF2.advance`:
        bit-identical to :meth:`step` in the mode basis, the frame ``h`` left for :attr:`h`."""
        super().advance(n_steps)

    def _started_up(self) -> bool:
        return len(self.u_hist) == 2

    def _fused_advance(self, n_steps: int) -> None:
        call = self._fused
        if call is None or not all(a is b for a, b in zip(call.state, self._modal_arrays(),
                                                          strict=True)):
            call = self._fused_arguments()
        u, u1, u2, n1, n2 = call.kernel
        sbdf3_advance(u, u1, u2, n1, n2, *call.fixed, n_steps, call.frame, self._frame_valid)
        self._frame_valid = True

    def _modal_arrays(self) -> _Five:
        """``u, u^{n-1}, u^{n-2}, N^{n-1}, N^{n-2}``: the modal state after the start-up."""
        (u1, u2), (n1, n2) = self.u_hist, self.n_hist
        return self._u, u1, u2, n1, n2

    def _fused_arguments(self) -> _FusedCall3:
        """The arguments of :func:`~metachron.schemes.sbdf3_kernels.sbdf3_advance` for the
        state arrays as they are, kept in :attr:`_fused` until one of them is replaced (as
        :meth:`SBDF2._fused_arguments`); an array that shares memory with another is copied,
        as the kernel writes them in place."""
        assert self._transform is not None
        assert isinstance(self._solver, _ModalSolver)
        shape = self._u.shape
        kernel: list[FloatArray] = []
        for a in self._modal_arrays():
            flat = np.ascontiguousarray(a.reshape(-1, *shape[-2:]))
            if any(np.may_share_memory(flat, b) for b in kernel):
                flat = flat.copy()
            kernel.append(flat)
        frame = self._kernel_frame(shape)
        k0, k1, k2, k3, k4 = kernel
        state = (k0.reshape(shape), k1.reshape(shape), k2.reshape(shape), k3.reshape(shape),
                 k4.reshape(shape))
        self._u, self.u_hist, self.n_hist = state[0], [state[1], state[2]], [state[3], state[4]]
        fixed = (*self._transform, self._solver.bands_t, self.model.gains, self.dt,
                 1.0 / self.model.grid.dx**2)
        self._fused = _FusedCall3(state, (k0, k1, k2, k3, k4), fixed,
                                  frame.reshape(k0.shape))
        return self._fused
