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
The step counter ``noise_step`` is part of the state. A tilted carpet (asymmetric coupling)
keeps the modal path.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from metachron.coupling import ModeBasis
from metachron.lattice import LatticeBasis
from metachron.model import ArrayModel
from metachron.noise import NoiseSource
from metachron.schemes.embedding import PhysicalSBDF2
from metachron.schemes.kernels import (
    SBDF2_A,
    SBDF2_B,
    ab2_extrapolation,
    banded_lu,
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
    axis periodic and coupled (its basis the 2D Hartley transform) and at least
    :data:`MIN_SITES` flagella. Depends only on the parameters."""
    basis: ModeBasis = model.basis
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
    disordered = detuned.shape[0] > 0
    noisy = kick.shape[0] > 0
    inv_dx = math.sqrt(inv_dx2)
    x = np.empty((n, N))
    work = np.empty((n, N))
    y = np.empty((n, N))
    cubic = np.empty(N)
    g = np.empty(N)
    coupled = np.empty(N)
    two_dt = SBDF2_B * dt
    for _ in range(n_steps):
        for i in range(n):
            cubic_and_history_row(ht, hpt, i, inv_dx2, cubic, g)
            if disordered:
                for j in range(N):
                    left = ht[i - 1, j] if i > 0 else 0.0
                    cubic[j] -= detuned[j] * ((ht[i, j] - left) * inv_dx)
            coupled[:] = 0.0
            for d in range(weights.shape[0]):
                dr, dc = displacements[d, 0], displacements[d, 1]
                add_neighbour_pair(coupled, g, weights[d], dr, dc, rows, cols)
            for j in range(N):
                x[i, j] = g[j] - eps * coupled[j] + two_dt * ab2_extrapolation(
                    cubic[j], cpt[i, j])
                if noisy:
                    x[i, j] += kick[i, j]
                cpt[i, j] = cubic[j]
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
        assert isinstance(basis, LatticeBasis)
        lattice = basis.lattice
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
        factors = 1.0 - self.eps * basis.eigenvalues
        unique, index = np.unique(np.round(factors, 14), return_inverse=True)
        eye = np.eye(model.grid.n)
        bands = np.stack([banded_lu(SBDF2_A * f * eye - SBDF2_B * self.dt * model.linear)
                          for f in unique])
        self.bands_t = interleave_bands(np.ascontiguousarray(bands[index]))
        self.detuned = (np.ascontiguousarray(model.detuned_speeds) if params.freq_spread > 0
                        else np.zeros(0))
        self.noise = noise
        #: Index of the next step's noise draws (the modal path's ``noise_step``).
        self.noise_step = 0
        self._noise_amplitude = math.sqrt(2.0 * params.noise * self.dt / model.grid.dx)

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
        a = self._arrays
        none = np.zeros((0, 0))
        if self.noise is not None:
            for _ in range(n_steps):
                sbdf2_torus_steps(a["h"][0], a["h_prev"][0], a["cubic_prev"][0], self.eps,
                                  self.weights, self.displacements, self.rows, self.cols,
                                  self.bands_t, self.dt, self.inv_dx2, 1, self.detuned,
                                  self._kick())
                self.noise_step += 1
            return
        for s in range(a["h"].shape[0]):
            sbdf2_torus_steps(a["h"][s], a["h_prev"][s], a["cubic_prev"][s], self.eps,
                              self.weights, self.displacements, self.rows, self.cols,
                              self.bands_t, self.dt, self.inv_dx2, n_steps, self.detuned,
                              none)
