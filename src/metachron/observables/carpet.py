"""Observables of a carpet's phase field ``theta(time, site)``: delays, wave vector, defects, state.

Everything here takes phases per flagellum on the flat site index of a
:class:`~metachron.lattice.Lattice` (shape ``(..., n_sites)``, any leading axes such as time),
so it serves the carpet phase model (:mod:`metachron.phase.carpet`) and, once a per-flagellum
phase is extracted from a simulation, the full model alike. The functions do not care where
the phase comes from; it must advance by ``2 pi`` per beat, like the phase model's ``theta``.

Conventions (those of the 1D array, :mod:`metachron.phase.phase_model` and Eq. 5):

* The phase difference along a lattice direction ``d`` (``row``: row + 1; ``col``: col + 1;
  ``diag``: the hexagonal lattice's (row + 1, col - 1)) is ``psi = wrap(theta_{i+d} -
  theta_i)`` in ``(-pi, pi]``, and the delay is ``tau = psi / omega``: ``tau > 0`` means the
  neighbour ``i + d`` leads ``i``, as ``tau_j`` of Eq. 5 along a row.
* Wave vector ``[m, n]`` of a periodic ``R x C`` carpet: the phase advances by ``2 pi m / R``
  per step down a column and by ``2 pi n / C`` per step along a row, ``m in (-R/2, R/2]``,
  ``n in (-C/2, C/2]``. ``m`` is counted along every column and ``n`` along every row as the
  1D winding number ``round(sum wrap(psi) / 2 pi)``, so on a single row ``n`` *is* the 1D
  winding number (Eq. 7) with its sign.
* Defects: a plaquette (the square's unit cell; the hexagonal lattice's up and down triangles)
  around which ``sum wrap(delta theta) = 2 pi q`` with ``q != 0`` holds a phase singularity of
  charge ``q``. The loop runs counter-clockwise in the drawn plane (``x`` along a row, rows
  going down), so ``theta = +arg(z - z_0)`` around a point ``z_0`` has charge ``+1``. Its
  position is the plaquette's centre in fractional ``(row, col)``: ``(r + 1/2, c + 1/2)`` for
  the square cell with corner ``(r, c)``, ``(r + 1/3, c + 1/3)`` and ``(r + 2/3, c + 2/3)`` for
  the two triangles.
* States (:data:`CARPET_STATES`): ``in-phase``, ``plane-wave``, ``defects`` and
  ``unsynchronized``. On a periodic carpet the field is the plane wave ``[m, n]`` when every
  phase difference lies within half a wave-vector step (``pi / R`` across rows, ``pi / C``
  along rows, ``pi / max(R, C)`` across the diagonal) of the plane wave's -- the 1D ring's
  rule -- and ``in-phase`` when that wave vector is ``[0, 0]``. On an open axis the plane wave
  is any uniform phase gradient (every difference within ``tol_phase`` of its direction's
  circular mean) and ``in-phase`` needs every ``|psi| < tol_phase``. A field with a
  singularity is ``defects``; anything else, or an unconverged field without defects, is
  ``unsynchronized``.
* Two caveats of the wrapped differences. A step of exactly ``pi`` (anti-phase neighbours,
  e.g. ``n = C/2``) has no sign: round-off picks one, and loops through it may count a spurious
  winding. On the hexagonal lattice a plane wave whose steps ``(a, b, a - b)`` do not all lie in
  ``(-pi, pi]`` at once (outside the hexagonal Brillouin zone, e.g. the 120-degree state) winds
  by ``+-2 pi`` around every triangle, alternately: :func:`defect_charges` reports those
  windings, while :func:`classify_carpet` calls the field a plane wave with no defects.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from metachron.angles import wrap_phase
from metachron.errors import ParameterError
from metachron.lattice import Lattice
from metachron.observables.states import TOL_PHASE, convergence
from metachron.types import FloatArray, IntArray

CARPET_STATES: tuple[str, ...] = ("in-phase", "plane-wave", "defects", "unsynchronized")

#: Plaquette corners as (dr, dc) offsets from their (row, col) corner, per lattice kind.
_PLAQUETTES: dict[str, tuple[tuple[tuple[int, int], ...], ...]] = {
    "chain": (),
    "square": (((0, 0), (0, 1), (1, 1), (1, 0)),),
    "hex": (((0, 0), (0, 1), (1, 0)), ((0, 1), (1, 1), (1, 0))),
}


def _phases(theta: ArrayLike, lattice: Lattice) -> FloatArray:
    th = np.asarray(theta, dtype=float)
    if th.ndim == 0 or th.shape[-1] != lattice.n_sites:
        raise ParameterError("theta", f"shape {th.shape}",
                             f"needs {lattice.n_sites} phases (one per site) on its last axis")
    return th


def phase_differences(theta: ArrayLike, lattice: Lattice) -> dict[str, FloatArray]:
    """``wrap(theta_{i+d} - theta_i)`` per direction ``d`` of the lattice, shape
    ``(..., n_pairs)`` with the pairs of :meth:`~metachron.lattice.Lattice.neighbour_pairs`."""
    th = _phases(theta, lattice)
    out = {}
    for name in lattice.directions:
        lower, upper = lattice.neighbour_pairs(name)
        out[name] = wrap_phase(th[..., upper] - th[..., lower])
    return out


def carpet_delays(theta: ArrayLike, lattice: Lattice, omega: float) -> dict[str, FloatArray]:
    """Delays ``tau = psi / omega`` per direction (``tau > 0``: the neighbour ``i + d`` leads)."""
    if not (math.isfinite(omega) and omega > 0):
        raise ParameterError("omega", omega, "must be a finite number > 0")
    return {name: psi / omega for name, psi in phase_differences(theta, lattice).items()}


def _grid(values: FloatArray, lattice: Lattice) -> FloatArray:
    return values.reshape(*values.shape[:-1], *lattice.shape)


def axis_windings(theta: ArrayLike, lattice: Lattice) -> tuple[IntArray, IntArray]:
    """``m`` counted down every column and ``n`` along every row of a periodic lattice:
    ``round(sum wrap(psi) / 2 pi)``, shapes ``(..., cols)`` and ``(..., rows)``."""
    if not lattice.periodic:
        raise ParameterError("bc", ",".join(lattice.bc), "windings need a periodic lattice")
    grid = _grid(_phases(theta, lattice), lattice)
    down = wrap_phase(np.roll(grid, -1, axis=-2) - grid)  # row + 1
    along = wrap_phase(np.roll(grid, -1, axis=-1) - grid)  # col + 1
    if lattice.kind == "chain" or lattice.rows == 1:
        down = np.zeros_like(down)
    m = np.rint(down.sum(axis=-2) / (2.0 * math.pi)).astype(np.int64)
    n = np.rint(along.sum(axis=-1) / (2.0 * math.pi)).astype(np.int64)
    return m, n


def _reduced(k: int, size: int) -> int:
    """``k`` mod ``size`` in ``(-size/2, size/2]``."""
    return int((k + (size - 1) // 2) % size - (size - 1) // 2)


def plane_wave_deviation(theta: ArrayLike, lattice: Lattice, m: int, n: int) -> FloatArray:
    """``max |wrap(psi_d - phi_d)|`` over every nearest-neighbour pair, each divided by its
    direction's half step (``pi / R``, ``pi / C``, ``pi / max(R, C)``); < 1 inside the
    plane wave ``[m, n]``'s basin of the level rule (module docstring)."""
    worst = np.zeros(np.shape(theta)[:-1])
    for name, psi in phase_differences(theta, lattice).items():
        dr, dc = {"row": (1, 0), "col": (0, 1), "diag": (1, -1)}[name]
        phi = 2.0 * math.pi * (m * dr / lattice.rows + n * dc / lattice.cols)
        half = math.pi / {"row": lattice.rows, "col": lattice.cols}.get(
            name, max(lattice.shape))
        worst = np.maximum(worst, np.max(np.abs(wrap_phase(psi - phi)), axis=-1) / half)
    return worst


def wave_vector(theta: ArrayLike, lattice: Lattice) -> tuple[int, int] | None:
    """``(m, n)`` of one frame of a periodic carpet that is a plane wave, else ``None``."""
    th = _phases(theta, lattice)
    if th.ndim != 1:
        raise ParameterError("theta", f"shape {th.shape}", "one frame (n_sites,)")
    if not lattice.periodic:
        return None
    m_cols, n_rows = axis_windings(th, lattice)
    if np.ptp(m_cols) or np.ptp(n_rows):
        return None
    m, n = _reduced(int(m_cols[0]), lattice.rows), _reduced(int(n_rows[0]), lattice.cols)
    if lattice.kind == "chain":
        m = 0
    return (m, n) if float(plane_wave_deviation(th, lattice, m, n)) < 1.0 else None


@dataclasses.dataclass(frozen=True)
class Plaquettes:
    """The elementary loops of a lattice.

    Attributes
    ----------
    corners
        Site indices, shape ``(n_plaquettes, k)`` (``k = 4`` square, 3 hex), counter-clockwise
        in the drawn plane.
    centres
        Fractional ``(row, col)`` of each plaquette's centre, shape ``(n_plaquettes, 2)``.
    """

    corners: IntArray
    centres: FloatArray


def plaquettes(lattice: Lattice) -> Plaquettes:
    """Every plaquette whose corners exist (wrapping around periodic axes; module docstring)."""
    corners, centres = [], []
    row, col = lattice.row_col(np.arange(lattice.n_sites))
    coupled = [lattice.kind != "chain" and lattice.rows > 1, lattice.cols > 1]
    for offsets in _PLAQUETTES[lattice.kind] if all(coupled) else ():
        off = np.asarray(offsets)
        xy = lattice.cartesian(off[:, 0], off[:, 1])
        area = np.sum(xy[:, 0] * np.roll(xy[:, 1], -1) - np.roll(xy[:, 0], -1) * xy[:, 1])
        if area < 0:
            off = off[::-1]
        keep = np.ones(lattice.n_sites, dtype=bool)
        idx = []
        for dr, dc in off:
            r, c = row + dr, col + dc
            for axis, pos in ((0, r), (1, c)):
                if not lattice.periodic_axes[axis]:
                    keep &= pos < lattice.shape[axis]
            idx.append(lattice.site(r % lattice.rows, c % lattice.cols))
        corners.append(np.stack(idx, axis=1)[keep])
        centres.append(np.stack([row, col], axis=1)[keep] + off.mean(axis=0))
    if not corners:
        return Plaquettes(np.zeros((0, 0), dtype=np.int64), np.zeros((0, 2)))
    return Plaquettes(np.concatenate(corners).astype(np.int64), np.concatenate(centres))


def defect_charges(theta: ArrayLike, lattice: Lattice,
                   cells: Plaquettes | None = None) -> IntArray:
    """Winding ``q = round(sum wrap(delta theta) / 2 pi)`` around every plaquette, shape
    ``(..., n_plaquettes)``; non-zero entries are the defects."""
    th = _phases(theta, lattice)
    cells = plaquettes(lattice) if cells is None else cells
    if cells.corners.shape[0] == 0:
        return np.zeros((*th.shape[:-1], 0), dtype=np.int64)
    loop = th[..., cells.corners]  # (..., n_plaquettes, k)
    steps = wrap_phase(np.roll(loop, -1, axis=-1) - loop)
    result: IntArray = np.rint(steps.sum(axis=-1) / (2.0 * math.pi)).astype(np.int64)
    return result


@dataclasses.dataclass(frozen=True)
class Defect:
    """A phase singularity: centre in fractional ``(row, col)`` and its charge."""

    row: float
    col: float
    charge: int

    def to_dict(self) -> dict[str, Any]:
        """JSON form ``{"row", "col", "charge"}``."""
        return {"row": self.row, "col": self.col, "charge": self.charge}


def find_defects(theta: ArrayLike, lattice: Lattice) -> list[Defect]:
    """The defects of one frame, in plaquette order."""
    th = _phases(theta, lattice)
    if th.ndim != 1:
        raise ParameterError("theta", f"shape {th.shape}", "one frame (n_sites,)")
    cells = plaquettes(lattice)
    charges = defect_charges(th, lattice, cells)
    return [Defect(float(cells.centres[i, 0]), float(cells.centres[i, 1]), int(charges[i]))
            for i in np.flatnonzero(charges)]


def _uniform_gradient(theta: FloatArray, lattice: Lattice, tol_phase: float) -> bool:
    """Every direction's differences within ``tol_phase`` of their circular mean."""
    for psi in phase_differences(theta, lattice).values():
        if psi.size == 0:
            continue
        mean = np.angle(np.mean(np.exp(1j * psi)))
        if np.max(np.abs(wrap_phase(psi - mean))) >= tol_phase:
            return False
    return True


@dataclasses.dataclass(frozen=True)
class CarpetState:
    """Classification of one frame (:func:`classify_carpet`).

    Attributes
    ----------
    state
        One of :data:`CARPET_STATES`.
    wave_vector
        ``(m, n)`` of a plane wave (or ``(0, 0)`` in phase) on a periodic carpet, else ``None``.
    defects
        The phase singularities.
    """

    state: str
    wave_vector: tuple[int, int] | None
    defects: tuple[Defect, ...]

    @property
    def n_defects(self) -> int:
        """Number of phase singularities."""
        return len(self.defects)


def classify_carpet(theta: ArrayLike, lattice: Lattice, *, converged: bool = True,
                    tol_phase: float = TOL_PHASE) -> CarpetState:
    """State of one frame of a carpet's phase field (rules in the module docstring)."""
    th = _phases(theta, lattice)
    k = wave_vector(th, lattice) if lattice.periodic else None
    if converged and k is not None:  # the plane wave's own triangle windings are no defects
        return CarpetState("in-phase" if k == (0, 0) else "plane-wave", k, ())
    defects = tuple(find_defects(th, lattice))
    if defects:
        state = "defects"
    elif not converged or lattice.periodic:
        state = "unsynchronized"
    elif all(np.all(np.abs(p) < tol_phase) for p in phase_differences(th, lattice).values()):
        state = "in-phase"
    else:
        state = "plane-wave" if _uniform_gradient(th, lattice, tol_phase) else "unsynchronized"
    return CarpetState(state, None, defects)


@dataclasses.dataclass(frozen=True)
class CarpetAnalysis:
    """Result of :func:`analyze_phase_field` (keys of ``metachron analyze --json`` on a carpet).

    Attributes
    ----------
    omega
        Mean angular frequency over the last ``tail`` of the record.
    tau_s
        Mean delay per direction at the last frame (``tau_s_row``, ``tau_s_col``,
        ``tau_s_diag``).
    converged, t_converged
        The 1D convergence test (:func:`metachron.observables.states.convergence`) applied to
        every direction's delays together.
    classification
        :class:`CarpetState` of the last frame.
    """

    omega: float
    tau_s: dict[str, float]
    converged: bool
    t_converged: float | None
    classification: CarpetState

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form: ``omega``, ``tau_s_<direction>``, ``state``, ``wave_vector``,
        ``n_defects``, ``defects``, ``converged``, ``t_converged``."""
        k = self.classification.wave_vector
        return {
            "omega": self.omega, **{f"tau_s_{d}": v for d, v in self.tau_s.items()},
            "state": self.classification.state,
            "wave_vector": None if k is None else [k[0], k[1]],
            "n_defects": self.classification.n_defects,
            "defects": [d.to_dict() for d in self.classification.defects],
            "converged": self.converged, "t_converged": self.t_converged,
        }


def analyze_phase_field(times: ArrayLike, theta: ArrayLike, lattice: Lattice, *,
                        window: float, tol: float, tail: float = 0.25,
                        tol_phase: float = TOL_PHASE) -> CarpetAnalysis:
    """Frequency, delays, convergence and state of a recorded phase field.

    Parameters
    ----------
    times
        Increasing record times, shape ``(n_time,)``.
    theta
        Phases (not wrapped, not in a rotating frame), shape ``(n_time, n_sites)``.
    lattice
        The carpet.
    window, tol
        Convergence: every delay stays in a band of width ``tol`` over at least ``window``.
    tail
        Fraction of the record (at its end) over which ``omega`` is measured.
    tol_phase
        As in :func:`classify_carpet`.
    """
    t = np.asarray(times, dtype=float)
    th = _phases(theta, lattice)
    if th.ndim != 2 or th.shape[0] != t.size or t.size < 2:
        raise ParameterError("theta", f"shape {th.shape}", f"(n_time = {t.size} >= 2, n_sites)")
    if not 0 < tail <= 1:
        raise ParameterError("tail", tail, "must be in (0, 1]")
    start = min(int((1.0 - tail) * t.size), t.size - 2)
    mean_phase = np.unwrap(th, axis=0).mean(axis=1)
    omega = float(np.polyfit(t[start:], mean_phase[start:], 1)[0])
    delays = carpet_delays(th, lattice, abs(omega) if omega != 0 else 1.0)
    stacked = np.concatenate(list(delays.values()), axis=-1) if delays else np.zeros((t.size, 0))
    conv = convergence(t, stacked, window=window, tol=tol)
    state = classify_carpet(th[-1], lattice, converged=conv.converged, tol_phase=tol_phase)
    tau_s = {d: float(np.mean(v[-1])) for d, v in delays.items()}
    return CarpetAnalysis(omega, tau_s, conv.converged, conv.t_converged, state)
