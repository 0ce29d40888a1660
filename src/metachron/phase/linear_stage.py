"""The linear growth stage of Eq. 1 from Eq. 4's tiny start, and the phases it leaves behind.

Before the beat saturates, the array mode of wave number ``q`` of a ring grows at
``lambda / (1 - 2 eps cos q)`` (``lambda`` the unstable eigenvalue of the isolated
flagellum's linear operator; ``(1 - 2 eps cos q)`` is the coupling solve of Eq. 1 on that
mode), so the ``A = 1e-8`` start of Eq. 4 filters the random phases toward ``q = 0``.
:func:`linear_stage` measures the stage of the isolated flagellum, :func:`linear_stage_phases`
maps Eq. 4's ``theta_j^0`` to the phases at the end of the stage (a start for the phase model
that mimics the simulation's; docs/theory.md compares the two).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import ArrayLike

from metachron.model import ArrayModel
from metachron.params import ModelParams
from metachron.phase.reduction import isolated_flagellum
from metachron.types import FloatArray


@dataclasses.dataclass(frozen=True)
class LinearStage:
    """The linear growth of Eq. 1 from Eq. 4's tiny amplitude, per array mode.

    Attributes
    ----------
    lam
        Unstable eigenvalue ``lambda`` of the isolated flagellum's linear operator.
    c_plus, c_minus
        Amplitudes of the unstable eigenvector in Eq. 4's profile:
        ``a_j(0) = c_+ e^{i theta_j} + c_- e^{-i theta_j}``.
    saturation
        Mean ``|a|`` of the limit cycle ``h_0`` projected on the same eigenvector.
    eps
        Coupling strength.
    """

    lam: complex
    c_plus: complex
    c_minus: complex
    saturation: float
    eps: float

    @property
    def growth_factor(self) -> float:
        """``G = saturation / sqrt(|c_+|^2 + |c_-|^2)``."""
        return self.saturation / math.hypot(abs(self.c_plus), abs(self.c_minus))

    @property
    def t_saturation(self) -> float:
        """``t_s = ln G / Re(lambda / (1 - 2 eps))``: the in-phase mode reaches the cycle."""
        return math.log(self.growth_factor) * (1 - 2 * self.eps) / self.lam.real

    def suppression(self, q: ArrayLike) -> FloatArray:
        """Amplitude of array mode ``q`` relative to ``q = 0`` at ``t_s``."""
        qq = np.asarray(q, dtype=float)
        rate = self.lam.real * (1 / (1 - 2 * self.eps * np.cos(qq)) - 1 / (1 - 2 * self.eps))
        return np.asarray(np.exp(rate * self.t_saturation))


def linear_stage(cycle: ArrayLike, eps: float = 0.4, params: ModelParams | None = None
                 ) -> LinearStage:
    """:class:`LinearStage` of the isolated flagellum (``params``: length, c, dx, amplitude).

    ``cycle`` is the sampled limit cycle ``h_0(xi, theta_k)``, shape ``(M, n_xi)``.
    """
    p = isolated_flagellum() if params is None else params
    model = ArrayModel(isolated_flagellum(p.length, p.c, p.dx))
    lin = model.linear
    w, vecs = np.linalg.eig(lin)
    i = int(np.argmax(w.real))
    lam, v = complex(w[i]), vecs[:, i]
    wl, left = np.linalg.eig(lin.T)
    u = left[:, int(np.argmin(np.abs(wl - lam)))]
    norm = complex(u @ v)
    xi = model.grid.xi
    profile = p.amplitude * xi**3 * (xi - p.length) ** 4 * np.exp(4j * math.pi * xi / p.length)
    c_plus = complex(u @ profile) / (2j * norm)
    c_minus = -complex(u @ np.conj(profile)) / (2j * norm)
    sat = float(np.mean(np.abs(np.asarray(cycle, dtype=float) @ u / norm)))
    return LinearStage(lam, c_plus, c_minus, sat, eps)


def linear_stage_phases(stage: LinearStage, theta0: ArrayLike) -> FloatArray:
    """Phases ``arg a_j(t_s)`` after the linear stage, from Eq. 4's ``theta_j^0``.

    ``a_j(0) = c_+ e^{i theta_j} + c_- e^{-i theta_j}``; array mode ``q`` of a ring evolves as
    ``exp(lambda t / (1 - 2 eps cos q))`` (the coupling solve of Eq. 1 on the linear part).
    Shape ``(..., N_c)``.
    """
    th = np.asarray(theta0, dtype=float)
    nf = th.shape[-1]
    a0 = stage.c_plus * np.exp(1j * th) + stage.c_minus * np.exp(-1j * th)
    q = 2 * math.pi * np.fft.fftfreq(nf)
    factor = np.exp(stage.lam * stage.t_saturation / (1 - 2 * stage.eps * np.cos(q)))
    a = np.fft.ifft(np.fft.fft(a0, axis=-1) * factor, axis=-1)
    out: FloatArray = np.angle(a)
    return out
