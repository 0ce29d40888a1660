"""Time delays ``tau_j(t)`` between neighbouring flagella, Eq. (5), and the winding number.

Eq. (5) defines ``tau_j(t)`` as the shift ``tau`` that minimises

.. math:: I_j(t, \\tau) = \\int_0^L [h_{j+1}(\\xi, t) - h_j(\\xi, t + \\tau)]^2 d\\xi
          = |h_{j+1}(t)|^2 - 2 \\langle h_{j+1}(t), h_j(t + \\tau) \\rangle + |h_j(t + \\tau)|^2 .

The integral is the trapezoid rule of :meth:`~metachron.operators.FlagellumGrid.quadrature_weights`.
``I`` is evaluated exactly at every shift ``s c dt`` (integer ``s``, record interval ``dt``,
``c`` frames per shift, ``c = 1`` unless the record is much finer than the beat) inside one
beat period centred on zero, through banded cross-correlations computed as block matrix
products. The discrete minimum is then refined below the shift step by interpolating ``I``
with the polynomial through the ``2 q + 1`` shifts around it (``q = 3`` by default: degree
6) and minimising that polynomial by Newton's method. Measured on a three-harmonic beat at
``omega = 5.4``: errors of ``5e-7``, ``8e-6`` and ``1.5e-4`` time units for shift steps of
0.02, 0.03 and 0.05 (``3e-3`` of the record interval at 0.05).

Sign convention: ``tau_j > 0`` means that flagellum ``j + 1`` shows now what flagellum ``j``
will show a time ``tau_j`` later, i.e. ``j + 1`` *leads* ``j`` by the phase ``omega tau_j``.
For the travelling wave ``h_j(xi, t) = f(xi, t + j tau0)``,
``h_{j+1}(t) = f(t + (j+1) tau0) = h_j(t + tau0)``, hence ``tau_j = tau0``; the crests then
reach ``j + 1`` before ``j``, so the metachronal wave travels towards decreasing ``j``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.lib.stride_tricks import as_strided, sliding_window_view
from numpy.typing import ArrayLike, NDArray

from metachron.angles import winding_number as ring_winding
from metachron.errors import ParameterError
from metachron.lattice import Lattice
from metachron.types import FloatArray

if TYPE_CHECKING:  # xarray is imported where a DataArray is made
    import xarray as xr

IntArray = NDArray[np.intp]

#: Largest GEMM (multiply-adds) per pair and block. Small GEMMs run single-threaded in
#: OpenBLAS, which is much faster than its threaded path on small, loaded machines.
_GEMM_BUDGET = 2**18
#: Newton iterations of the sub-frame refinement.
_NEWTON_STEPS = 8


def pair_indices(n_flagella: int, bc: str) -> tuple[IntArray, IntArray]:
    """0-based indices ``(j, j + 1)`` of the neighbour pairs of an array.

    Parameters
    ----------
    n_flagella
        Number of flagella ``N_c``.
    bc
        ``"periodic"`` (``N_c`` pairs, the last one ``(N_c, 1)``) or ``"open"``
        (``N_c - 1`` pairs).

    Returns
    -------
    lower, upper
        Integer arrays: pair ``k`` compares flagellum ``upper[k]`` with ``lower[k]``.
    """
    lattice = Lattice.from_1d(max(int(n_flagella), 1), bc)  # refuses a bc it does not know
    if n_flagella < 2:
        raise ParameterError("n_flagella", n_flagella, "at least 2 flagella to form a pair")
    lower, upper = lattice.neighbour_pairs("col")
    return lower.astype(np.intp), upper.astype(np.intp)


def _block_size(stride: int, m: int, n_xi: int) -> int:
    """Output rows per block: each GEMM stays below ``_GEMM_BUDGET`` multiply-adds."""
    rows = 1
    while (rows + 1) * (rows * stride + 2 * m + 1) * n_xi <= _GEMM_BUDGET:
        rows += 1
    return max(rows, 4)


def banded_xcorr(
    a: FloatArray, b: FloatArray, stride: int, width: int, shift_step: int = 1
) -> FloatArray:
    """``C[p, i, k] = a[p, i] . b[p, i stride + k shift_step]``, ``k < width``, per pair ``p``.

    The band of ``a @ b^T`` (a read-only strided view of it); ``shift_step`` frames between
    two shifts.
    """
    prod = np.ascontiguousarray(np.matmul(a, b.transpose(0, 2, 1)))
    s0, s1, s2 = prod.strides
    shape = (a.shape[0], a.shape[1], width)
    return as_strided(prod, shape=shape, strides=(s0, s1 + stride * s2, shift_step * s2))


def _horner(x: FloatArray, rows: FloatArray) -> FloatArray:
    """``sum_k rows[k] x^k`` item by item: numpy's ``polyval(x, rows, tensor=False)``, op for op."""
    value = rows[-1] + x * 0
    for k in range(2, rows.shape[0] + 1):
        value = rows[-k] + value * x
    return value


def refine_minimum(stencil: FloatArray, q: int) -> FloatArray:
    """Sub-frame minimiser ``u`` in ``[-1, 1]`` of the polynomial through ``I(-q..q)``."""
    nodes = np.arange(-q, q + 1, dtype=float)
    coef = stencil @ np.linalg.inv(np.vander(nodes, increasing=True)).T  # powers 0..2q
    powers = np.arange(1, 2 * q + 1, dtype=float)
    d1 = coef[:, 1:] * powers  # derivative, powers 0..2q-1
    d2 = d1[:, 1:] * powers[:-1]  # second derivative, powers 0..2q-2
    left, centre, right = stencil[:, q - 1], stencil[:, q], stencil[:, q + 1]
    curv = left - 2.0 * centre + right
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(curv > 0, 0.5 * (left - right) / curv, 0.0)
    u = np.clip(u, -1.0, 1.0)
    d1_rows, d2_rows = np.ascontiguousarray(d1.T), np.ascontiguousarray(d2.T)
    for _ in range(_NEWTON_STEPS):
        g, gg = _horner(u, d1_rows), _horner(u, d2_rows)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(gg > 0, g / gg, 0.0)
        u = np.clip(u - step, -1.0, 1.0)
    return u


def discrete_minimum(
    objective: FloatArray, q: int, first: int, stop: int
) -> tuple[IntArray, FloatArray]:
    """The discrete minimum of ``I`` on rows of shifts and the stencil that refines it.

    Parameters
    ----------
    objective
        ``I`` at consecutive shifts, shape ``(items, n_shifts)``.
    q
        Half-width of the refinement stencil.
    first, stop
        The minimum is searched among columns ``first .. stop - 1`` (their ``q`` neighbours
        on each side must be columns of ``objective``).

    Returns
    -------
    k, stencil
        The column ``k`` of each minimum, shape ``(items,)``, and ``I`` at columns
        ``k - q .. k + q``, shape ``(items, 2 q + 1)``: :func:`refine_minimum` of it gives
        the minimum at column ``k + u``.
    """
    k = np.argmin(objective[:, first:stop], axis=1) + first
    return k, np.take_along_axis(objective, k[:, None] + np.arange(-q, q + 1), axis=1)


def _block_delays(
    scaled: FloatArray, norms: FloatArray, rows: IntArray, half_window: int, q: int
) -> FloatArray:
    """Delays (in frames, shape ``(rows, pairs)``) at the equally spaced ``rows``.

    ``scaled[p]`` and ``scaled[p + 1]`` (flagellum, time, xi) are the two flagella of pair
    ``p`` (the first flagellum repeated at the end for a periodic ring); ``norms`` their
    squared norms ``|h|^2`` (flagellum, time).
    """
    m = half_window + q
    n_pairs = scaled.shape[0] - 1
    stride = int(rows[1] - rows[0]) if rows.size > 1 else 1
    a = scaled[1:, rows[0] : rows[-1] + 1 : stride]
    b = scaled[:n_pairs, rows[0] - m : rows[-1] + m + 1]
    corr = banded_xcorr(a, b, stride, 2 * m + 1)
    norm_a = norms[1:, rows]
    shifted_b = sliding_window_view(norms[:n_pairs, rows[0] - m : rows[-1] + m + 1], 2 * m + 1,
                                    axis=1)[:, rows - rows[0]]
    objective = (norm_a[..., None] - 2.0 * corr + shifted_b).reshape(-1, 2 * m + 1)
    k, stencil = discrete_minimum(objective, q, q, q + 2 * half_window + 1)
    frames = (k - m + refine_minimum(stencil, q)).reshape(norm_a.shape)
    dead = (norm_a == 0.0) | (shifted_b.max(axis=2) == 0.0)
    return np.where(dead, np.nan, frames).T


def search_window(record_interval: float, period: float,
                  shift_phase_step: float = 0.16) -> tuple[int, int]:
    """``(c, w)`` of :func:`time_delays`: frames per shift and half window in shifts.

    ``c`` is the largest integer with ``omega c dt <= shift_phase_step`` (at least 1), ``w =
    max(1, floor(T / (2 c dt)))``: the discrete minimum is searched at shifts ``-w .. w``.
    """
    c = _shift_step(record_interval, period, shift_phase_step)
    return c, max(1, int(np.floor(0.5 * period / (c * record_interval))))


def wrap_delay(tau: FloatArray, period: float) -> FloatArray:
    """Delays wrapped into ``(-T/2, T/2]``, as :func:`time_delays` returns them."""
    tau = np.where(tau > 0.5 * period, tau - period, tau)
    return np.where(tau <= -0.5 * period, tau + period, tau)


def _shift_step(record_interval: float, period: float, phase_step: float) -> int:
    """Frames per shift of the search grid: the largest ``c`` with ``omega c dt <= phase_step``."""
    omega = 2.0 * np.pi / period
    return max(1, int(np.floor(phase_step / (omega * record_interval))))


def time_delays(
    h: ArrayLike,
    weights: ArrayLike,
    record_interval: float,
    period: float,
    bc: str,
    *,
    stride: int = 1,
    half_stencil: int = 3,
    shift_phase_step: float = 0.16,
) -> tuple[IntArray, FloatArray]:
    """Time delays ``tau_j(t)`` of Eq. (5) for every neighbour pair and recorded frame.

    Parameters
    ----------
    h
        Waveforms, shape ``(n_time, N_c, n_xi)``, sampled every ``record_interval``.
    weights
        Quadrature weights in ``xi`` (length ``n_xi``), e.g.
        :meth:`~metachron.operators.FlagellumGrid.quadrature_weights`.
    record_interval
        Time between frames.
    period
        Beat period ``T = 2 pi / omega``; the search covers ``tau`` in ``(-T/2, T/2]``.
    bc
        ``"periodic"`` (pairs ``(j, j+1)``, ``j = 1..N_c``, wrapping ``N_c -> 1``) or ``"open"``.
    stride
        Evaluate every ``stride``-th frame only (the resolution in ``tau`` is unaffected).
    half_stencil
        ``q``: the sub-frame refinement uses the ``2 q + 1`` shifts around the discrete
        minimum.
    shift_phase_step
        Largest beat phase (rad) between two shifts of the search grid. When the record is
        finer than that, the shifts are every ``c``-th frame (``omega c dt <= 0.16`` by
        default; the polynomial refinement then errs by about ``1e-5`` time units on a
        three-harmonic beat), computed frame by frame on the ``c`` interleaved sub-records.

    Returns
    -------
    frames, tau
        ``frames`` (int, shape ``(n_out,)``): the frame index of each output time; only
        frames whose whole window ``+-(T/2 + q c dt)`` is recorded are returned.
        ``tau`` (shape ``(n_out, n_pairs)``): ``tau_j`` in time units, ``tau > 0`` meaning
        flagellum ``j + 1`` leads ``j`` (module docstring); NaN where a waveform vanishes.
    """
    data = np.asarray(h, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    if data.ndim != 3 or w.shape != (data.shape[2],):
        raise ParameterError("h", data.shape, "shape (n_time, N_c, n_xi) with len(weights) = n_xi")
    if not record_interval > 0 or not period > 0 or not shift_phase_step > 0:
        raise ParameterError(
            "record_interval, period, shift_phase_step",
            (record_interval, period, shift_phase_step),
            "all positive",
        )
    if stride < 1 or half_stencil < 1:
        raise ParameterError("stride, half_stencil", (stride, half_stencil), "positive integers")
    c, half_window = search_window(record_interval, period, shift_phase_step)
    m = half_window + half_stencil
    n_time = data.shape[0]
    frames = np.arange(c * m + c - 1, n_time - c * m - c + 1, stride)
    if frames.size == 0:
        raise ParameterError(
            "run length", f"{n_time} frames", f"more than {2 * c * m + 2 * c - 1} frames "
            f"(one period {period:g} plus the refinement stencil)"
        )
    n_pairs = pair_indices(data.shape[1], bc)[0].size
    # pair p compares scaled[p + 1] with scaled[p]: the first flagellum repeated for a ring
    scaled = np.empty((n_pairs + 1, n_time, data.shape[2]))
    for p in range(n_pairs + 1):
        np.multiply(data[:, p % data.shape[1]], np.sqrt(w), out=scaled[p])
    norms = np.einsum("ftx,ftx->ft", scaled, scaled)
    tau = np.empty((frames.size, n_pairs))
    for residue in range(c):
        positions = np.flatnonzero(frames % c == residue)
        if positions.size == 0:
            continue
        local = (frames[positions] - residue) // c
        local_stride = int(local[1] - local[0]) if local.size > 1 else 1
        block = _block_size(local_stride, m, data.shape[2])
        sub, sub_norms = scaled[:, residue::c], norms[:, residue::c]
        for first in range(0, local.size, block):
            rows = local[first : first + block]
            tau[positions[first : first + rows.size]] = _block_delays(
                sub, sub_norms, rows, half_window, half_stencil
            )
    tau *= c * record_interval
    return frames, wrap_delay(tau, period)


def delays_dataarray(
    ds: xr.Dataset,
    period: float,
    *,
    stride: int = 1,
    half_stencil: int = 3,
    shift_phase_step: float = 0.16,
) -> xr.DataArray:
    """:func:`time_delays` of a run-file dataset, as a labelled ``tau`` with dims ``(time, pair)``.

    Parameters
    ----------
    ds
        A run-file dataset (see :mod:`metachron.runfile` and :mod:`metachron.io`).
    period
        Beat period ``T``; ``tau`` is searched in ``(-T/2, T/2]``.
    stride, half_stencil, shift_phase_step
        As in :func:`time_delays`.

    Returns
    -------
    xarray.DataArray
        ``tau_j(t)`` of Eq. (5); coordinate ``pair`` is ``j = 1..n_pairs`` (pair
        ``(j, j+1)``, with ``j + 1`` taken modulo ``N_c``), plus ``lower``/``upper`` flagellum
        labels per pair.
    """
    time = np.asarray(ds["time"].values, dtype=float)
    record_interval = float(np.mean(np.diff(time)))
    dx = float(ds.attrs["dx"])
    weights = np.full(ds.sizes["xi"], dx)
    weights[-1] = 0.5 * dx
    bc = str(ds.attrs["bc"])
    frames, tau = time_delays(
        ds["h"].values,
        weights,
        record_interval,
        period,
        bc,
        stride=stride,
        half_stencil=half_stencil,
        shift_phase_step=shift_phase_step,
    )
    flagella = np.asarray(ds["flagellum"].values)
    lower, upper = pair_indices(flagella.size, bc)
    import xarray as xr

    return xr.DataArray(
        tau,
        dims=("time", "pair"),
        coords={
            "time": time[frames],
            "pair": np.arange(1, lower.size + 1),
            "lower": ("pair", flagella[lower]),
            "upper": ("pair", flagella[upper]),
        },
        name="tau",
        attrs={
            "long_name": "time delay tau_j(t) between flagella j and j+1, Eq. (5)",
            "sign": "tau_j > 0: flagellum j+1 leads j (h_{j+1}(t) = h_j(t + tau_j))",
            "period": period,
            "bc": bc,
        },
    )


def winding_number(tau: ArrayLike, omega: float) -> int:
    """Winding number ``n`` of a periodic ring: ``sum_j omega tau_j = 2 pi n``, Eq. 7.

    Parameters
    ----------
    tau
        Delays of all ``N_c`` pairs of the ring (including the wrap ``N_c -> 1``).
    omega
        Beat angular frequency.

    Returns
    -------
    int
        :func:`metachron.angles.winding_number` of the phases ``omega tau_j``: each wrapped
        into ``(-pi, pi]``, summed and divided by ``2 pi``, rounded.
    """
    return int(ring_winding(omega * np.asarray(tau, dtype=float)))


def predicted_delay(n: int, omega: float, n_flagella: int) -> float:
    """Steady delay of a twisted state on a periodic ring, Eq. (7): ``2 pi n / (omega N_c)``."""
    return 2.0 * np.pi * n / (omega * n_flagella)
