"""Periodic carpets stepped in physical space (schemes/torus.py) against the modal path."""

from __future__ import annotations

import numpy as np
import pytest

from metachron.model import ArrayModel
from metachron.params import ModelParams
from metachron.schemes import get_scheme
from metachron.schemes.torus import PhysicalTorusSBDF2, applies
from metachron.seeding import initial_phases


def stepper(params: ModelParams, *, embed: bool = True):  # type: ignore[no-untyped-def]
    model = ArrayModel(params)
    h0 = model.initial_condition(initial_phases(params.seed, params.n_flagella))
    return get_scheme("sbdf2")(model, 2e-3, h0, embed=embed)


def test_which_carpets_step_in_physical_space() -> None:
    def uses(**kw: object) -> bool:
        return applies(ArrayModel(ModelParams.carpet(**kw)))  # type: ignore[arg-type]
    assert uses(lattice="square", shape=(8, 8), eps=0.2)
    assert uses(lattice="hex", shape=(8, 8), eps=0.1)
    assert not uses(lattice="square", shape=(7, 9), eps=0.2)  # 63 < 64 sites: modal
    assert not uses(lattice="square", shape=(8, 8), bc="periodic,open", eps=0.2)
    assert not uses(lattice="square", shape=(1, 100), eps=0.2)  # one row: the 1D array
    assert uses(lattice="square", shape=(8, 8), eps=0.2, asymmetry=0.3)  # tilted
    assert not uses(lattice="square", shape=(8, 8), bc="open,periodic", eps=0.2,
                    asymmetry=0.3)
    assert not applies(ArrayModel(ModelParams(n_flagella=100)))  # the ring has its own


NOISY = {"noise": 1e-4, "freq_spread": 0.2, "seed": 3}


@pytest.mark.parametrize(("kind", "shape", "eps", "coupling_range", "extensions"), [
    ("square", (8, 12), 0.2, 1, {}), ("hex", (9, 8), 0.12, 1, {}),
    ("square", (8, 10), 0.05, 3, {}),
    ("square", (8, 8), 0.2, 1, NOISY), ("hex", (8, 9), 0.12, 1, NOISY),
    ("square", (8, 8), 0.2, 1, {"asymmetry": 0.3}),  # tilted: complex pair solves
    ("square", (8, 10), 0.2, 1, {**NOISY, "asymmetry": -0.5}),
])
def test_physical_torus_path_equals_the_modal_path(kind: str, shape: tuple[int, int],
                                                   eps: float, coupling_range: int,
                                                   extensions: dict) -> None:
    """Into saturated beating (max|h| ~ 4 at t = 4): the same scheme, the solve done by 2D
    Hartley FFTs in physical space instead of in the modes; agreement to 1e-10 relative
    (measured 1.4e-11 square, 2.3e-11 hex). With noise and frequency disorder both paths use
    the same draws ``Z`` (seed, flat site, step), the physical increments being the modal
    ones multiplied by ``I - eps A``: the same noisy trajectory, exactly in arithmetic and to
    round-off in floating point (measured 2.6e-12 relative), not only in distribution. A tilted
    torus: the complex pairwise solve of the modal path in physical form (measured 7.6e-12 and,
    with noise and disorder, 6.5e-12)."""
    params = ModelParams.carpet(kind, shape, eps=eps, amplitude=1e-5,
                                coupling_range=coupling_range, **extensions)
    fast, modal = stepper(params), stepper(params, embed=False)
    assert isinstance(fast._ring, PhysicalTorusSBDF2)
    assert modal._ring is None
    fast.advance(2000)
    modal.advance(2000)
    scale = np.abs(modal.h).max()
    assert scale > 1.0
    np.testing.assert_allclose(fast.h, modal.h, rtol=0, atol=1e-10 * scale)
    if "noise" in extensions:  # the noise is there at this tolerance
        quiet = stepper(params.replace(noise=0.0))
        quiet.advance(2000)
        assert np.abs(quiet.h - fast.h).max() > 1e-4 * scale


def test_physical_torus_path_resumes_bit_identically() -> None:
    params = ModelParams.carpet("square", (8, 8), eps=0.2, amplitude=1e-5)
    whole, first = stepper(params), stepper(params)
    whole.advance(300)
    first.advance(120)
    state = first.get_state()
    assert set(state) == {"h", "h_prev", "cubic_prev"}
    second = stepper(params)
    second.set_state(state)
    second.advance(180)
    np.testing.assert_array_equal(second.h, whole.h)


def test_tilted_in_phase_torus_is_the_symmetric_in_phase_torus() -> None:
    """The tilt leaves every row sum, so in phase a tilted torus beats as the symmetric one
    (whose frequency omega_iso / (1 - 4 eps) tests/test_carpet_model.py checks to 1e-9): the
    tilted physical path's neighbour sum is the symmetric one plus ``a w (g_+ - g_-)``, zero on
    a uniform field. Equal to 1e-12 relative into saturated beating (measured 1.1e-14; the
    start-up step's pairwise solve differs in round-off) and exactly in phase."""
    runs = []
    for a in (0.0, 0.5):
        params = ModelParams.carpet("square", (8, 8), eps=0.1, asymmetry=a, amplitude=1e-5)
        model = ArrayModel(params)
        step = get_scheme("sbdf2")(model, 1e-3, model.initial_condition(np.zeros(64)))
        assert isinstance(step._ring, PhysicalTorusSBDF2)
        step.advance(6000)
        runs.append(step.h)
    scale = np.abs(runs[0]).max()
    assert scale > 1.0
    np.testing.assert_allclose(runs[1], runs[0], rtol=0, atol=1e-12 * scale)
    assert np.ptp(runs[1], axis=0).max() == 0.0
