"""Periodic carpets stepped in physical space: SBDF2 with the torus's 2D Hartley solve.

On a periodic square or hexagonal lattice (a torus) the coupling ``A`` is diagonal in the 2D
Hartley modes of :class:`metachron.lattice.LatticeBasis` (eigenvalues ``lambda_k``), so the
implicit SBDF2 system of every step,

    [3 (I - eps A) - 2 dt L] h^{n+1} = (I - eps A)(4 h^n - h^{n-1}) + 2 dt (2 N^n - N^{n-1}),

is, mode by mode, the pentadiagonal ``[3 (1 - eps lambda_k) - 2 dt L]`` of one flagellum: the
1D ring's physical path (:class:`metachron.schemes.embedding.PhysicalSBDF2`) with the ring's
Hartley FFT replaced by the torus's 2D one (one ``rfft2`` per grid point ``xi_i``; the ring
never needs a correction). The state is held flagella-last, ``(n, rows * cols)``, so that the
stencils, the neighbour sums of ``A`` and the substitutions all run along contiguous sites.

Noise and frequency disorder (docs/guide/robustness-model.md) take this path too, with the
modal path's discretisation multiplied by ``(I - eps A)``: the explicit term gains the detuned
advection ``-c s eta_j (h_i - h_{i-1}) / dx`` (first-order upwind, as in the modes), and the
right-hand side the physical Buckwar-Winkler increment ``3 xi_n - xi_{n-1}``,
``xi_n = sqrt(2 D dt / dx) Z_n`` with the same draws ``Z_n`` (keyed on seed, flat site index
and step) as the modal path, so both paths follow the same noisy trajectory to round-off.
The step counter ``noise_step`` is part of the state.

A tilted square torus (asymmetric coupling, :class:`metachron.lattice.AsymmetricLatticeBasis`)
takes this path too: the neighbour sum weights ``(r, c + 1)`` by ``1 + a`` and ``(r, c - 1)``
by ``1 - a``, and in the 2D Hartley modes the implicit system couples each mode ``k`` with its
partner ``p`` only, as the complex pentadiagonal ``[3 (1 - eps mu_k) - 2 dt L] z = x_k + i x_p``
for ``z = y_k + i y_p`` (the modal path's pairwise solve in the physical form), factored once
and solved with the same substitution kernel in complex arithmetic; self-partnered modes keep
the real factors. The state stays real.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from metachron.coupling import ModeBasis, PairedBasis
from metachron.lattice import LatticeBasis
from metachron.model import ArrayModel
from metachron.noise import NoiseSource
from metachron.schemes.embedding import PhysicalSBDF2
from metachron.schemes.kernels import (
    SBDF2_A,
    SBDF2_B,
    _eliminate,
    ab2_extrapolation,
    banded_factors,
    cubic_and_history_row,
    interleave_bands,
    solve_modes,
)
from metachron.types import FloatArray, IntArray

#: Smallest carpet stepped in physical space (the ring's :data:`~metachron.schemes.embedding.
#: MIN_RING`); smaller ones keep the modal path.
MIN_SITES = 64


def applies(model: ArrayModel) -> bool:
    """Whether SBDF2 on ``model`` runs as :class:`PhysicalTorusSBDF2`: a carpet with every
    axis periodic and coupled (its basis the 2D Hartley transform, tilted or not) and at least
    :data:`MIN_SITES` flagella. Depends only on the parameters."""
    basis: ModeBasis = model.basis
    if isinstance(basis, PairedBasis):
        basis = basis.symmetric
    return (isinstance(basis, LatticeBasis) and basis.transforms == ("hartley2",)
            and min(basis.lattice.shape) > 1 and basis.n_flagella >= MIN_SITES)


@numba.njit(cache=True, nogil=True)
def hartley2_last(x: FloatArray, out: FloatArray, rows: int, cols: int) -> None:
    """The orthonormal 2D Hartley transform of every row ``x[i]`` read as a ``rows x cols``
    grid (``x, out``: ``(n, rows * cols)``, row-major sites), from one ``rfft2`` per row:
    ``H = Re F - Im F``, with ``F[k1, k2] = conj(F[-k1, -k2])`` above ``cols / 2``."""
    n = x.shape[0]
    spectrum = np.fft.rfft2(x.reshape(n, rows, cols))
    half = spectrum.shape[2]
    scale = 1.0 / math.sqrt(rows * cols)
    for i in range(n):
        for k1 in range(rows):
            base = k1 * cols
            for k2 in range(half):
                f = spectrum[i, k1, k2]
                out[i, base + k2] = (f.real - f.imag) * scale
            mirror = (rows - k1) % rows
            for k2 in range(half, cols):
                f = spectrum[i, mirror, cols - k2]
                out[i, base + k2] = (f.real + f.imag) * scale


@numba.njit(inline="always")
def add_neighbour_pair(acc: FloatArray, g: FloatArray, w: float, dr: int, dc: int, rows: int,
                       cols: int) -> None:
    """``acc[(r, c)] += w (g[(r + dr, c + dc)] + g[(r - dr, c - dc)])`` on the torus
    (row-major sites), in column runs over which neither neighbour wraps, so that the loops
    vectorise."""
    shift = dc % cols
    first, second = min(shift, cols - shift), max(shift, cols - shift)
    for r in range(rows):
        dst = r * cols
        up = ((r + dr) % rows) * cols + shift
        down = ((r - dr) % rows) * cols - shift
        for part in range(3):
            lo = 0 if part == 0 else (first if part == 1 else second)
            hi = first if part == 0 else (second if part == 1 else cols)
            if lo >= hi:
                continue
            sp = up - cols if lo >= cols - shift else up  # c + shift wraps past the row end
            sm = down + cols if lo < shift else down  # c - shift wraps below 0
            for c in range(lo, hi):
                acc[dst + c] += w * (g[sp + c] + g[sm + c])


@numba.njit(inline="always")
def add_tilted_pair(acc: FloatArray, g: FloatArray, w: float, w_tilt: float, dc: int,
                    rows: int, cols: int) -> None:
    """``acc[(r, c)] += w (g[(r, c + dc)] + g[(r, c - dc)]) + w_tilt (g[(r, c + dc)] -
    g[(r, c - dc)])`` on the torus (a displacement along the rows, ``dr = 0``; ``w_tilt = w a``
    gives the weights ``w (1 +- a)``), in column runs as :func:`add_neighbour_pair`. The
    symmetric part is :func:`add_neighbour_pair`'s arithmetic, so a field uniform along the
    rows (the in-phase state) gets exactly the symmetric sum."""
    shift = dc % cols
    first, second = min(shift, cols - shift), max(shift, cols - shift)
    for r in range(rows):
        dst = r * cols
        for part in range(3):
            lo = 0 if part == 0 else (first if part == 1 else second)
            hi = first if part == 0 else (second if part == 1 else cols)
            if lo >= hi:
                continue
            sp = dst + shift - (cols if lo >= cols - shift else 0)
            sm = dst - shift + (cols if lo < shift else 0)
            for c in range(lo, hi):
                acc[dst + c] += w * (g[sp + c] + g[sm + c]) + w_tilt * (g[sp + c] - g[sm + c])


@numba.njit(inline="always")
def _step_arrays(n: int, N: int) -> tuple[FloatArray, ...]:
    """Work arrays of one torus step: ``x, work, y`` (``(n, N_c)``), ``cubic, g, coupled``."""
    return (np.empty((n, N)), np.empty((n, N)), np.empty((n, N)), np.empty(N), np.empty(N),
            np.empty(N))


@numba.njit(inline="always")
def torus_rhs(ht: FloatArray, hpt: FloatArray, cpt: FloatArray, eps: float,
              weights: FloatArray, tilt: float, displacements: IntArray, rows: int, cols: int,
              two_dt: float, inv_dx2: float, detuned: FloatArray, kick: FloatArray,
              x: FloatArray, cubic: FloatArray, g: FloatArray, coupled: FloatArray) -> None:
    """The right-hand side ``x = (I - eps A)(4 h - h_prev) + 2 dt (2 N - N_prev) [+ kick]``
    of one step (flagella-last), ``cpt`` taking the new explicit term (with the detuned
    advection when ``detuned`` is not empty); ``tilt = a`` weights the row neighbours of the
    displacement ``(0, 1)`` by ``1 +- a`` (``0``: the symmetric arithmetic)."""
    n, N = ht.shape
    disordered = detuned.shape[0] > 0
    noisy = kick.shape[0] > 0
    inv_dx = math.sqrt(inv_dx2)
    for i in range(n):
        cubic_and_history_row(ht, hpt, i, inv_dx2, cubic, g)
        if disordered:
            for j in range(N):
                left = ht[i - 1, j] if i > 0 else 0.0
                cubic[j] -= detuned[j] * ((ht[i, j] - left) * inv_dx)
        coupled[:] = 0.0
        for d in range(weights.shape[0]):
            dr, dc = displacements[d, 0], displacements[d, 1]
            if tilt != 0.0 and dr == 0 and dc == 1:
                add_tilted_pair(coupled, g, weights[d], weights[d] * tilt, dc, rows, cols)
            else:
                add_neighbour_pair(coupled, g, weights[d], dr, dc, rows, cols)
        for j in range(N):
            x[i, j] = g[j] - eps * coupled[j] + two_dt * ab2_extrapolation(cubic[j], cpt[i, j])
            if noisy:
                x[i, j] += kick[i, j]
            cpt[i, j] = cubic[j]


@numba.njit(cache=True, nogil=True)
def sbdf2_torus_tilted_steps(
    ht: FloatArray, hpt: FloatArray, cpt: FloatArray, eps: float, weights: FloatArray,
    tilt: float, displacements: IntArray, rows: int, cols: int, own: IntArray,
    first: IntArray, second: IntArray, bands_own: FloatArray, bands_pair: FloatArray,
    dt: float, inv_dx2: float, n_steps: int, detuned: FloatArray, kick: FloatArray,
) -> None:
    """:func:`sbdf2_torus_steps` on a tilted torus (module docstring): the modes ``own``
    solved with the real factors ``bands_own`` (``(n, 5, len(own))``), each pair
    ``(first[q], second[q])`` with the complex factors ``bands_pair[:, :, q]``."""
    n, N = ht.shape
    x, work, y, cubic, g, coupled = _step_arrays(n, N)
    r_own = np.empty((n, own.shape[0]))
    y_own = np.empty((n, own.shape[0]))
    r_pair = np.empty((n, first.shape[0]), dtype=np.complex128)
    y_pair = np.empty((n, first.shape[0]), dtype=np.complex128)
    for _ in range(n_steps):
        torus_rhs(ht, hpt, cpt, eps, weights, tilt, displacements, rows, cols, SBDF2_B * dt,
                  inv_dx2, detuned, kick, x, cubic, g, coupled)
        hartley2_last(x, work, rows, cols)
        for i in range(n):
            for q in range(own.shape[0]):
                r_own[i, q] = work[i, own[q]]
            for q in range(first.shape[0]):
                r_pair[i, q] = work[i, first[q]] + 1j * work[i, second[q]]
        solve_modes(bands_own, r_own, y_own)
        # the substitution kernel in complex arithmetic (numba compiles that specialization)
        solve_modes(bands_pair, r_pair, y_pair)  # type: ignore[arg-type]
        for i in range(n):
            for q in range(own.shape[0]):
                y[i, own[q]] = y_own[i, q]
            for q in range(first.shape[0]):
                y[i, first[q]] = y_pair[i, q].real
                y[i, second[q]] = y_pair[i, q].imag
        hartley2_last(y, ht, rows, cols)


@numba.njit(cache=True, nogil=True)
def sbdf2_torus_steps(
    ht: FloatArray,
    hpt: FloatArray,
    cpt: FloatArray,
    eps: float,
    weights: FloatArray,
    displacements: IntArray,
    rows: int,
    cols: int,
    bands_t: FloatArray,
    dt: float,
    inv_dx2: float,
    n_steps: int,
    detuned: FloatArray,
    kick: FloatArray,
) -> None:
    """Advance SBDF2 on a torus by ``n_steps`` steps in physical space, in place.

    ``ht, hpt`` and the previous cubic term ``cpt``: flagella-last, ``(n, N_c)``.
    ``displacements`` (``(D, 2)``, ``(dr, dc)``) and ``weights`` are the kernel's half-set of
    displacements, so ``(A g)_(r, c) = sum_d w_d (g_(r + dr, c + dc) + g_(r - dr, c - dc))``
    (wrapped); ``bands_t``: the factors of ``3 (1 - eps lambda_k) - 2 dt L`` per 2D Hartley
    mode (:func:`~metachron.schemes.kernels.interleave_bands`). ``detuned`` (``(N_c,)``, or
    empty without frequency disorder): ``c s eta_j``, whose upwind advection joins the explicit
    term; ``kick`` (``(n, N_c)``, or empty without noise): the noise increment added to the
    right-hand side (one step: ``n_steps = 1``).
    """
    n, N = ht.shape
    x, work, y, cubic, g, coupled = _step_arrays(n, N)
    for _ in range(n_steps):
        torus_rhs(ht, hpt, cpt, eps, weights, 0.0, displacements, rows, cols, SBDF2_B * dt,
                  inv_dx2, detuned, kick, x, cubic, g, coupled)
        hartley2_last(x, work, rows, cols)
        solve_modes(bands_t, work, y)
        hartley2_last(y, ht, rows, cols)


class PhysicalTorusSBDF2(PhysicalSBDF2):
    """SBDF2 in physical space on a periodic carpet (module docstring); the state keys,
    checkpoints and hand-over from the modal start-up step are :class:`PhysicalSBDF2`'s, plus
    ``noise_step`` (in the state's shape, as the modal path's) for a noisy run.

    Parameters
    ----------
    model, dt
        The carpet's model and the time step.
    noise
        The stepper's noise draws (:class:`metachron.noise.NoiseSource`, one stream per site),
        or ``None`` without noise.
    """

    def __init__(self, model: ArrayModel, dt: float, noise: NoiseSource | None = None) -> None:
        basis = model.basis
        symmetric = basis.symmetric if isinstance(basis, PairedBasis) else basis
        assert isinstance(symmetric, LatticeBasis)
        lattice = symmetric.lattice
        params = model.params
        self.eps = float(params.eps)
        self.dt = float(dt)
        self.inv_dx2 = 1.0 / model.grid.dx**2
        self.shape: tuple[int, ...] = ()
        self._arrays: dict[str, FloatArray] = {}
        self.rows, self.cols = lattice.shape
        terms = lattice.couplings
        self.weights = np.array([t.weight for t in terms])
        self.displacements = np.array([t.displacement for t in terms],
                                      dtype=np.int64).reshape(-1, 2)
        #: The tilt ``a`` (0: symmetric; else :meth:`_tilted_factors` hold the solve).
        self.tilt = float(lattice.asymmetry)
        if isinstance(basis, PairedBasis):
            self._tilted_factors(basis, model)
        else:
            self.bands_t = _mode_factors(1.0 - self.eps * basis.eigenvalues, model, self.dt)
        self.detuned = (np.ascontiguousarray(model.detuned_speeds) if params.freq_spread > 0
                        else np.zeros(0))
        self.noise = noise
        #: Index of the next step's noise draws (the modal path's ``noise_step``).
        self.noise_step = 0
        self._noise_amplitude = math.sqrt(2.0 * params.noise * self.dt / model.grid.dx)

    def _tilted_factors(self, basis: PairedBasis, model: ArrayModel) -> None:
        """Real factors of the self-partnered modes, complex ones of each pair (module
        docstring)."""
        modes = np.arange(basis.n_flagella)
        partner = basis.partner
        self.own = modes[partner == modes]
        self.first = modes[modes < partner]
        self.second = partner[self.first]
        factors = 1.0 - self.eps * basis.eigenvalues
        self.bands_own = _mode_factors(factors[self.own].real, model, self.dt)
        eye, lin = np.eye(model.grid.n), model.linear
        pairs = np.zeros((self.first.size, model.grid.n, 5), dtype=complex)
        for q, k in enumerate(self.first):
            if not _eliminate(SBDF2_A * factors[k] * eye - SBDF2_B * self.dt * lin, pairs[q]):
                raise ValueError("zero pivot in the tilted torus's banded LU")
        self.bands_pair = np.ascontiguousarray(pairs.transpose(1, 2, 0))

    def _steps(self, s: int, n_steps: int, kick: FloatArray) -> None:
        """``n_steps`` steps of batch member ``s`` by the symmetric or the tilted kernel."""
        a = self._arrays
        h, hp, cp = a["h"][s], a["h_prev"][s], a["cubic_prev"][s]
        if self.tilt == 0.0:
            sbdf2_torus_steps(h, hp, cp, self.eps, self.weights, self.displacements, self.rows,
                              self.cols, self.bands_t, self.dt, self.inv_dx2, n_steps,
                              self.detuned, kick)
            return
        sbdf2_torus_tilted_steps(h, hp, cp, self.eps, self.weights, self.tilt,
                                 self.displacements, self.rows, self.cols, self.own, self.first,
                                 self.second, self.bands_own, self.bands_pair, self.dt,
                                 self.inv_dx2, n_steps, self.detuned, kick)

    def get(self) -> dict[str, FloatArray]:
        state = super().get()
        if self.noise is not None:
            state["noise_step"] = np.full(self.shape, float(self.noise_step))
        return state

    def set(self, arrays: dict[str, FloatArray]) -> None:
        super().set(arrays)
        if "noise_step" in arrays:
            self.noise_step = int(np.asarray(arrays["noise_step"]).flat[0])

    def _kick(self) -> FloatArray:
        """``3 xi_n - xi_{n-1}`` of step ``n = noise_step``, flagella-last ``(n, N_c)``."""
        assert self.noise is not None
        amp = self._noise_amplitude
        xi, xi_prev = amp * self.noise.at(self.noise_step), amp * self.noise.at(
            self.noise_step - 1)
        return np.ascontiguousarray((3.0 * xi - xi_prev).T)

    def advance(self, n_steps: int) -> None:
        """Advance the state by ``n_steps`` SBDF2 steps (the state is held flagella-last,
        ``(batch, n, N_c)``, by :class:`PhysicalSBDF2`; each batch member steps in place; a
        noisy run, one state, step by step with its draws)."""
        if self.noise is not None:
            for _ in range(n_steps):
                self._steps(0, 1, self._kick())
                self.noise_step += 1
            return
        for s in range(self._arrays["h"].shape[0]):
            self._steps(s, n_steps, np.zeros((0, 0)))


def _mode_factors(factors: FloatArray, model: ArrayModel, dt: float) -> FloatArray:
    """Banded factors of ``3 f_k - 2 dt L`` for real ``f_k = 1 - eps lambda_k``, one per
    distinct ``f_k``, interleaved (:func:`~metachron.schemes.kernels.interleave_bands`)."""
    unique, index = np.unique(np.round(factors, 14), return_inverse=True)
    bands = banded_factors(SBDF2_A * unique, SBDF2_B * dt, model.linear)
    result: FloatArray = interleave_bands(np.ascontiguousarray(bands[index]))
    return result
