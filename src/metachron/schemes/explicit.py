"""The paper's scheme: explicit (forward) Euler with the coupling solved every step."""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from metachron.model import ArrayModel
from metachron.schemes.base import Stepper, register


@register("paper")
class ExplicitEuler(Stepper):
    """Forward Euler for ``du_k/dt = g_k [L u_k + (h_xixi)^3_k]`` (Sec. III: dt = 1e-5).

    Stable only while ``|1 + dt g_k mu| <= 1`` for every decaying eigenvalue ``mu`` of ``L``
    and every gain ``g_k``; see :meth:`stability_limit`.
    """

    order: ClassVar[int] = 1
    default_dt: ClassVar[float] = 1e-5
    reference: ClassVar[str] = "Wakahara & Uchida, Sec. III (explicit Euler)"

    def step(self) -> None:
        self.u = self.u + self.dt * self._gains * self.model.modal_rhs(self.u)

    @classmethod
    def stability_limit(cls, model: ArrayModel) -> float:
        """``min 2 |Re mu| / (g_max |mu|^2)`` over the decaying eigenvalues ``mu`` of ``L``.

        On the paper's grid the stiffest eigenvalue, ``|mu| = 3.1e4``, is the interior one,
        ``16/dx^4 - 8/dx^2`` (the ghost-point closures add no stiffer mode; see
        docs/guide/model.md, "Choices the paper leaves open"); the coupling multiplies every
        rate by up to
        ``g_max = 1 / (1 - eps lambda_max)``, five for a ring at eps = 0.4. The cubic term is
        not included (it only adds dissipation of order ``3 (h_xixi)^2 |D2|``, small against
        ``|D4|`` on this grid).
        """
        mu = np.linalg.eigvals(model.linear)
        mu = mu[mu.real < 0]
        g_max = float(np.max(model.gains))
        return float(np.min(2.0 * np.abs(mu.real) / np.abs(mu) ** 2) / g_max)
