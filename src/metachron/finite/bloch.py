"""Floquet-Bloch stability of a twisted state by Hill's method (Sec. IV B at finite coupling).

Perturbations of a twisted state ``h_j(t) = H(t + j tau)`` of a ring split by Bloch wave
number ``q = 2 pi k / N_c``: ``delta h_j(t) = e^{lambda t} e^{i q j} P(t + j tau)`` with ``P``
periodic. Inserting into the linearised Eq. (1) gives, harmonic by harmonic (``P = sum_m p_m
e^{i m omega s}``, ``m = -K..K``),

    (lambda + i m omega) g_m(q) p_m = L p_m + sum_l Q_{m-l} D_2 p_l,

with ``g_m(q) = 1 - eps sum_r w_r 2 cos(r (m psi_0 + q))`` (:func:`metachron.finite.harmonic.gains`)
and ``Q_p`` the harmonics of ``3 (D_2 H)^2``. So the ``N_c n``-dimensional Floquet problem is
``N_c`` eigenproblems of one flagellum's size times ``2K + 1`` (Hill's method): ``lambda`` is an
eigenvalue of ``S_k = G_k^{-1} J_hat - i omega diag(m)``. Each Floquet exponent appears in the
truncated Hill matrix as copies ``lambda + i m omega``; the copy with ``|Im lambda| <= omega/2``
is kept (the one best resolved by the truncation: its eigenvector is centred on the low
harmonics), which removes the spurious copies near ``|m| = K``. Block ``N_c - k`` is the
complex conjugate of block ``k``, so only ``k = 0..N_c/2`` are solved.

The leading exponents of each block come from shift-invert Arnoldi (ARPACK) about ``sigma``
with a sparse LU of ``S_k - sigma I``; :func:`hill_spectrum` gives the full dense spectrum of a
block (small grids, tests). The one neutral exponent is the time-translation mode of block
``k = 0`` (``lambda = 0`` exactly, eigenvector ``dH/ds``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from metachron.errors import NotConvergedError
from metachron.finite.harmonic import ComplexArray, gains
from metachron.finite.twisted import TwistedState
from metachron.types import FloatArray

#: Relative size below which harmonics of ``3 (D_2 H)^2`` are dropped from the Hill matrix.
Q_DROP = 1e-15
#: Default Hill truncation ``K_h`` (at most the state's ``K``): the leading exponents agree
#: with ``K_h = K`` to round-off at the paper's parameters (docs/finite-coupling.md).
HILL_HARMONICS = 15
#: Default absolute tolerance of ``stable``: every growth rate below ``STABLE_TOL * omega``.
STABLE_TOL = 1e-8


def hill_matrix(state: TwistedState, k: int, n_harmonics: int | None = None) -> sp.csc_matrix:
    """Sparse Hill matrix ``S_k`` of Bloch block ``k`` (module docstring).

    Unknowns ``p_m(xi_i)``, ``m = -K_h..K_h``, ordered grid-point-major
    (``index = i (2K_h + 1) + m + K_h``); ``K_h`` = ``n_harmonics`` (default
    :data:`HILL_HARMONICS`), at most the state's ``K``; the coefficients ``Q_p`` always come
    from the whole state.
    """
    p = state.params
    eqs = state.equations()
    kk = state.n_harmonics
    kh = min(HILL_HARMONICS if n_harmonics is None else int(n_harmonics), kk)
    n = eqs.grid.n
    qp = eqs.cubic_harmonics(state.coefficients)
    q_full = np.concatenate([np.conj(qp[:0:-1]), qp])  # p = -(2K+1)..2K+1
    m = np.arange(-kh, kh + 1)
    dof = m.size
    g = gains(m, state.psi0, p.eps, 2.0 * math.pi * k / p.n_flagella, p.coupling_range,
              p.coupling_decay)
    ginv = 1.0 / g
    d2 = sp.coo_matrix(eqs.grid.d2)
    lin = sp.coo_matrix(eqs.linear)
    a, b = np.meshgrid(np.arange(dof), np.arange(dof), indexing="ij")  # row m, col l
    # harmonics of 3 (D_2 H)^2 below Q_DROP of the largest are round-off: left out (sparser)
    qmag = np.max(np.abs(q_full), axis=1)
    qmat = q_full[(m[a] - m[b]) + 2 * kk + 1]  # (row harmonic, col harmonic, xi)
    used = qmag[(m[a] - m[b]) + 2 * kk + 1] > Q_DROP * float(np.max(qmag))
    qmat = qmat[used]
    vals_nl = (qmat[:, d2.row] * ginv[a[used]][:, None] * d2.data[None, :]).ravel()
    rows_nl = (d2.row[None, :] * dof + a[used][:, None]).ravel()
    cols_nl = (d2.col[None, :] * dof + b[used][:, None]).ravel()
    idx = np.arange(dof)
    rows_l = (lin.row[:, None] * dof + idx[None, :]).ravel()
    cols_l = (lin.col[:, None] * dof + idx[None, :]).ravel()
    vals_l = (lin.data[:, None] * ginv[None, :]).ravel().astype(complex)
    diag = np.arange(n)[:, None] * dof + idx[None, :]
    vals_d = np.broadcast_to(-1j * state.omega * m, (n, dof)).ravel()
    size = n * dof
    mat = sp.coo_matrix(
        (np.concatenate([vals_nl, vals_l, vals_d]),
         (np.concatenate([rows_nl, rows_l, diag.ravel()]),
          np.concatenate([cols_nl, cols_l, diag.ravel()]))),
        shape=(size, size),
    )
    return mat.tocsc()


def _select(values: ComplexArray, vectors: ComplexArray, omega: float, n_harmonics: int,
            ) -> tuple[ComplexArray, FloatArray]:
    """The eigenvalues in the strip ``|Im lambda| <= omega/2``, and the share of each one's
    eigenvector on the harmonics ``|m| <= K/2`` (a resolved exponent is centred on the low
    harmonics; the truncation's spurious ones sit near ``|m| = K``)."""
    keep = np.abs(values.imag) <= 0.5 * omega * (1.0 + 1e-9)
    vals, vecs = values[keep], vectors[:, keep]
    dof = 2 * n_harmonics + 1
    low = np.abs(np.arange(-n_harmonics, n_harmonics + 1)) <= n_harmonics // 2
    energy = np.abs(vecs.reshape(vecs.shape[0] // dof, dof, vecs.shape[1])) ** 2
    share = energy[:, low].sum(axis=(0, 1)) / np.maximum(energy.sum(axis=(0, 1)), 1e-300)
    return vals, share


def hill_spectrum(state: TwistedState, k: int, n_harmonics: int | None = None) -> ComplexArray:
    """All resolved exponents of block ``k`` in ``|Im lambda| <= omega/2`` (dense eigensolver;
    small grids), sorted by decreasing real part."""
    mat = hill_matrix(state, k, n_harmonics)
    vals, vecs = scipy.linalg.eig(mat.toarray())
    kh = (mat.shape[0] // state.params.n_intervals - 1) // 2
    sel, share = _select(vals, vecs, state.omega, kh)
    sel = sel[share > 0.5]
    out: ComplexArray = sel[np.argsort(-sel.real)]
    return out


def leading_exponents(state: TwistedState, k: int, n_eigs: int = 10,
                      sigma: float | None = None, n_harmonics: int | None = None,
                      ) -> ComplexArray:
    """Exponents of block ``k`` with the largest real parts, in ``|Im| <= omega/2``.

    Shift-invert Arnoldi about ``sigma`` (default ``0.05 omega``) for the ``n_eigs``
    eigenvalues of the Hill matrix nearest it, keeping the resolved ones (more than half of
    the eigenvector on ``|m| <= K/2``); sorted by decreasing real part. ``n_harmonics``: the
    Hill truncation ``K_h`` (:func:`hill_matrix`).
    """
    mat = hill_matrix(state, k, n_harmonics)
    kh = (mat.shape[0] // state.params.n_intervals - 1) // 2
    shift = 0.05 * state.omega if sigma is None else sigma
    nev = min(n_eigs, mat.shape[0] - 2)
    shifted = (mat - shift * sp.identity(mat.shape[0], format="csc")).tocsc()
    lu = spla.splu(shifted, permc_spec="NATURAL")  # banded in xi: natural order fills least
    op = spla.LinearOperator(mat.shape, matvec=lu.solve, dtype=complex)
    try:
        nu, vecs = spla.eigs(op, k=nev, which="LM", tol=1e-12,
                             ncv=min(mat.shape[0], 2 * nev + 16))
    except spla.ArpackNoConvergence as exc:
        raise NotConvergedError(f"Hill eigenvalues of block k = {k} did not converge") from exc
    vals = shift + 1.0 / nu
    sel, share = _select(vals, vecs, state.omega, kh)
    sel = sel[share > 0.5]
    out: ComplexArray = sel[np.argsort(-sel.real)]
    return out


@dataclasses.dataclass(frozen=True)
class BlochSpectrum:
    """Leading Floquet exponent of every Bloch block of a twisted state.

    Attributes
    ----------
    k
        Bloch indices ``0..N_c - 1``.
    exponents
        Leading exponent of each block (for ``k = 0`` the leading one after the neutral phase
        mode).
    neutral
        The neutral exponent found in block 0 (0 up to solver tolerance).
    n_neutral
        Number of exponents over all blocks with ``|lambda| <= neutral_tol``.
    tolerance
        Absolute tolerance of ``stable`` (``STABLE_TOL * omega``).
    """

    k: np.ndarray
    exponents: ComplexArray
    neutral: complex
    n_neutral: int
    neutral_tol: float
    tolerance: float

    @property
    def growth_rates(self) -> FloatArray:
        """``Re lambda`` per block."""
        result: FloatArray = self.exponents.real
        return result

    @property
    def max_growth_rate(self) -> float:
        """Largest growth rate over all blocks (the neutral mode left out)."""
        return float(np.max(self.growth_rates))

    @property
    def critical_k(self) -> int:
        """The block with the largest growth rate."""
        return int(self.k[int(np.argmax(self.growth_rates))])

    @property
    def stable(self) -> bool:
        """Every growth rate below ``tolerance``."""
        return self.max_growth_rate < self.tolerance

    def to_list(self) -> list[dict[str, Any]]:
        """``[{k, growth_rate, frequency}, ...]`` for the JSON output."""
        return [
            {"k": int(kk), "growth_rate": float(v.real), "frequency": float(v.imag)}
            for kk, v in zip(self.k, self.exponents, strict=True)
        ]


def bloch_spectrum(state: TwistedState, n_eigs: int = 10, tol: float = STABLE_TOL,
                   neutral_tol: float = 1e-7, n_harmonics: int | None = None,
                   blocks: dict[int, ComplexArray] | None = None) -> BlochSpectrum:
    """Leading Floquet exponent of each Bloch block ``k = 0..N_c - 1`` (module docstring).

    ``neutral_tol`` (relative to ``omega``) decides which exponents count as neutral; exactly
    one is expected (block 0). Raises :class:`NotConvergedError` if none is found.
    ``n_harmonics``: the Hill truncation (:func:`hill_matrix`); ``blocks``: already computed
    :func:`leading_exponents` by ``k`` (``0..N_c/2``), reused.
    """
    n_c = state.params.n_flagella
    half = n_c // 2
    lead: dict[int, ComplexArray] = {}
    for k in range(half + 1):
        if blocks is not None and k in blocks:
            lead[k] = blocks[k]
        else:
            lead[k] = leading_exponents(state, k, n_eigs, n_harmonics=n_harmonics)
    atol = neutral_tol * state.omega
    n_neutral = 0
    for k in range(n_c):
        vals = lead[k] if k <= half else np.conj(lead[n_c - k])
        n_neutral += int(np.sum(np.abs(vals) <= atol))
    zero = lead[0]
    if zero.size == 0 or float(np.min(np.abs(zero))) > atol:
        raise NotConvergedError(
            f"no neutral exponent in block k = 0 (smallest |lambda| = "
            f"{float(np.min(np.abs(zero))) if zero.size else math.nan:.3g})"
        )
    i0 = int(np.argmin(np.abs(zero)))
    neutral = complex(zero[i0])
    rest0 = np.delete(zero, i0)
    exps = np.empty(n_c, dtype=complex)
    exps[0] = rest0[0] if rest0.size else complex(math.nan, math.nan)
    for k in range(1, n_c):
        vals = lead[k] if k <= half else np.conj(lead[n_c - k])
        exps[k] = vals[0] if vals.size else complex(math.nan, math.nan)
    return BlochSpectrum(np.arange(n_c), exps, neutral, n_neutral, atol, tol * state.omega)
