"""Shared test fixtures (kept small: each test module owns its own helpers)."""

from __future__ import annotations

import numpy as np
import pytest

from metachron.params import ModelParams
from metachron.simulate import simulate

#: Three flagella in an open chain with the paper's parameters (gains 1/(1 -+ 0.4 sqrt 2), 1).
SATURATED_CHAIN = ModelParams(n_flagella=3, bc="open")


@pytest.fixture(scope="session")
def saturated_chain_state() -> np.ndarray:
    """A saturated beating state of :data:`SATURATED_CHAIN`, shape ``(3, 80)``.

    Eq. (4) (A = 1e-8, seed 0) run with sbdf2, dt = 2e-3, to t = 60: grown from |h| ~ 3e-3 to
    the saturated beat (max |h| about 4). About 1 s; computed once per session.
    """
    h = simulate(SATURATED_CHAIN, 60.0, scheme="sbdf2", dt=2e-3).final_state
    assert np.abs(h).max() > 1.0
    h.setflags(write=False)
    return h
