"""Synchronization observables of a run: time delays (Eq. 5), ``tau_s`` (Eq. 6), the winding
number and Eq. (7), the beat frequency, convergence and the classification of the state.
"""

from metachron.observables.analysis import Analysis, analyze
from metachron.observables.delays import (
    delays_dataarray,
    pair_indices,
    predicted_delay,
    time_delays,
    winding_number,
)
from metachron.observables.frequency import beat_frequency, coarse_frequency
from metachron.observables.states import (
    STATES,
    Convergence,
    StateInfo,
    classify_state,
    convergence,
    period_average,
)
from metachron.runfile import (
    REQUIRED_ATTRS,
    RUN_FORMAT,
    validate_run_dataset,
)

__all__ = [
    "REQUIRED_ATTRS",
    "RUN_FORMAT",
    "STATES",
    "Analysis",
    "Convergence",
    "StateInfo",
    "analyze",
    "beat_frequency",
    "classify_state",
    "coarse_frequency",
    "convergence",
    "delays_dataarray",
    "pair_indices",
    "period_average",
    "predicted_delay",
    "time_delays",
    "validate_run_dataset",
    "winding_number",
]
