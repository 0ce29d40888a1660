"""Synchronization observables of a run: time delays (Eq. 5), ``tau_s`` (Eq. 6), the winding
number and Eq. (7), the beat frequency, convergence and the classification of the state.

The names below are imported on first use (PEP 562), so that importing one submodule, or this
package for one name, does not load the others' dependencies (xarray, scipy).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from metachron._lazy import lazy_face

if TYPE_CHECKING:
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
    from metachron.runfile import REQUIRED_ATTRS, RUN_FORMAT, validate_run_dataset

#: Where each public name lives.
_HOMES = {
    "Analysis": "metachron.observables.analysis",
    "analyze": "metachron.observables.analysis",
    "delays_dataarray": "metachron.observables.delays",
    "pair_indices": "metachron.observables.delays",
    "predicted_delay": "metachron.observables.delays",
    "time_delays": "metachron.observables.delays",
    "winding_number": "metachron.observables.delays",
    "beat_frequency": "metachron.observables.frequency",
    "coarse_frequency": "metachron.observables.frequency",
    "STATES": "metachron.observables.states",
    "Convergence": "metachron.observables.states",
    "StateInfo": "metachron.observables.states",
    "classify_state": "metachron.observables.states",
    "convergence": "metachron.observables.states",
    "period_average": "metachron.observables.states",
    "REQUIRED_ATTRS": "metachron.runfile",
    "RUN_FORMAT": "metachron.runfile",
    "validate_run_dataset": "metachron.runfile",
}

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


__getattr__, __dir__ = lazy_face(__name__, globals(), _HOMES)
