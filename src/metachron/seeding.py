"""Explicit, worker-independent random seeds (numpy ``SeedSequence``).

A run draws its initial phases ``theta_j^0`` (Eq. 4) from its own integer seed. An ensemble
derives each sample's seed from a master seed and the sample's identity ``(N_c, bc, k)``, never
from the order of execution, so a sample gives the same result on any number of workers.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

_BC_CODES = {"periodic": 0, "open": 1}


def derive_seed(master_seed: int, *key: int | str) -> int:
    """Seed of one member of a family, from the master seed and an identifying key.

    Parameters
    ----------
    master_seed
        The user's seed (non-negative integer).
    *key
        Integers or array-boundary names identifying the member, e.g. ``(n_flagella, bc,
        sample)``. Strings ``"periodic"``/``"open"`` are mapped to fixed codes.

    Returns
    -------
    int
        A seed in ``[0, 2**63)``, a pure function of ``master_seed`` and ``key``.
    """
    spawn_key = tuple(_BC_CODES[k] if isinstance(k, str) else int(k) for k in key)
    ss = np.random.SeedSequence(int(master_seed), spawn_key=spawn_key)
    words = ss.generate_state(2, dtype=np.uint32)
    return int((int(words[0]) << 31) ^ int(words[1])) & (2**63 - 1)


def rng_from_seed(seed: int) -> np.random.Generator:
    """The generator every metachron random draw for ``seed`` comes from."""
    return np.random.default_rng(np.random.SeedSequence(int(seed)))


def initial_phases(seed: int, n: int) -> NDArray[np.float64]:
    """Initial phases ``theta_j^0``, independent and uniform on ``[0, 2 pi)`` (Eq. 4)."""
    phases: NDArray[np.float64] = rng_from_seed(seed).uniform(0.0, 2.0 * np.pi, size=n)
    return phases


def frequency_deviates(seed: int, n: int) -> NDArray[np.float64]:
    """``eta_j``, ``j = 0 .. n - 1``: the standard normals of the frequency disorder
    (``SeedSequence(seed, spawn_key=(1,))``, a stream of its own beside the initial phases)."""
    ss = np.random.SeedSequence(int(seed), spawn_key=(1,))
    eta: NDArray[np.float64] = np.random.default_rng(ss).standard_normal(n)
    return eta
