"""The ensemble's online verdict is ``analyze``'s: one rule for convergence and the state."""

from __future__ import annotations

import math

import numpy as np
import pytest

from metachron.ensemble import EnsembleSpec, compute_sample, simulate_sample
from metachron.ensemble.online import delay_margin
from metachron.ensemble.summary import summary_row
from metachron.errors import ParameterError
from metachron.observables import analyze, time_delays
from metachron.observables.states import AVERAGE_PASSES, convergence, steady_state


@pytest.mark.parametrize(("bc", "k", "state"), [
    ("periodic", 38, "metachronal"),  # the reproduction's ring of 30, sample 38: n = -1
    ("open", 0, "chevron"),  # the reproduction's chain of 30, sample 0: chevron at pair 9
])
def test_analyze_of_a_sample_agrees_with_its_summary_row(bc: str, k: int, state: str) -> None:
    spec = EnsembleSpec(n_flagella=(30,), bcs=(bc,), samples=k + 1, master_seed=0,
                        t_max=60.0).sample_specs()[k]
    stored = compute_sample(spec)
    outcome = simulate_sample(spec, frame_every=spec.analysis.record_every)
    assert outcome.result is not None
    assert outcome.dataset.attrs["t_converged"] == stored.attrs["t_converged"]
    row = summary_row(stored.attrs)
    assert row["state"] == state
    assert row["converged"]
    run = outcome.result.to_dataset()
    # the same delays (frames every record_every = tau_every) and the same omega: identical
    same = analyze(run, omega=row["omega"])
    assert same.state == row["state"]
    assert same.converged == row["converged"]
    assert same.t_converged == row["t_converged"]
    assert same.tau_s == pytest.approx(row["tau_s"], rel=1e-9, abs=1e-12)
    expected_n = None if bc == "open" else row["winding_number"]
    expected_chevron = None if state != "chevron" else row["chevron_index"]
    assert same.winding_number == expected_n
    assert same.chevron_index == expected_chevron
    if bc == "periodic":
        assert same.winding_number == -1  # a real winding number -1, kept in the file
        assert stored.attrs["winding_number"] == -1
        assert math.isnan(stored.attrs["chevron_index"])
    else:
        assert same.chevron_index == 9
        assert math.isnan(stored.attrs["winding_number"])  # a chain has none: missing
    # analyze's own omega (the run's last quarter) differs by ~1e-5 relative from the sample's
    # (its last 6 time units): the verdict is the same, t_converged within one tau_j sample
    own = analyze(run)
    assert (own.state, own.converged, own.winding_number, own.chevron_index) == (
        same.state, same.converged, same.winding_number, same.chevron_index)
    assert own.t_converged is not None
    assert abs(own.t_converged - row["t_converged"]) <= spec.analysis.tau_every + 1e-9


def test_steady_state_averages_twice_and_skips_rows_before_a_gap() -> None:
    """A delay oscillating within each beat about a step: two period averages, as documented.

    ``tau = 0.03 sin(omega t)`` (an open chevron's within-beat oscillation) with a period of
    24.3 samples: one average of 24 samples leaves ~0.03 * 0.3 / 24.3 ~ 4e-4 of it, above the
    band tol = 1e-4; two leave ~5e-6, below it.
    """
    step, omega = 0.05, 2 * math.pi / (24.3 * 0.05)
    t = np.arange(0.0, 60.0, step)
    tau = (0.03 * np.sin(omega * t) + 0.2)[:, None] * np.ones((1, 3))
    period = 2 * math.pi / omega
    one = convergence(t, tau, window=10 * period, tol=1e-4, average_frames=24)
    assert not one.converged
    assert AVERAGE_PASSES == 2
    verdict = steady_state(t, tau, omega, "open", step=step, window=10 * period, tol=1e-4)
    assert verdict.converged
    assert verdict.t_converged is not None
    assert verdict.t_converged < 5.0
    assert np.allclose(verdict.steady_delays, 0.2, atol=1e-3)
    assert verdict.info.state == "metachronal"
    # rows before a NaN gap are not part of the stationary stretch
    gapped = tau.copy()
    gapped[600] = np.nan
    later = steady_state(t, gapped, omega, "open", step=step, window=10 * period, tol=1e-4)
    assert later.t_converged is not None
    assert later.t_converged > t[600]


def _margin_by_search(record_interval: float, period: float) -> int:
    """The former ``delay_margin``: ``time_delays`` on ever longer all-zero records."""
    n = 2 * (math.ceil(period / record_interval) + 16 * 3) + 1
    while True:
        try:
            frames, _ = time_delays(np.zeros((n, 2, 1)), np.ones(1), record_interval, period,
                                    "open", half_stencil=3)
            return int(frames[0])
        except ParameterError:
            n *= 2


@pytest.mark.parametrize("record_interval", [0.002, 0.004, 0.02, 0.03, 0.05, 0.1, 0.25])
@pytest.mark.parametrize("period", [0.3, 2 * math.pi / 5.4, 1.124, 1.2, 2 * math.pi / 1.1, 20.0])
def test_delay_margin_in_closed_form_equals_the_search(record_interval: float,
                                                       period: float) -> None:
    assert delay_margin(record_interval, period) == _margin_by_search(record_interval, period)
