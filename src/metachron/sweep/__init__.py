"""Parameter sweeps: ensembles over a grid of parameter values, and their phase diagrams.

:class:`SweepSpec` holds the grid (the Cartesian product of its axes) and the ensemble run at
every point (:mod:`metachron.sweep.spec`); :func:`run_sweep` runs or resumes it, one
:func:`metachron.ensemble.run_ensemble` per point (:mod:`metachron.sweep.runner`); the results
are the xarray Dataset ``DIR/sweep.nc`` and the table ``DIR/summary.csv``
(:mod:`metachron.sweep.dataset`).
"""

from __future__ import annotations

from metachron.config import MAX_RUNS_UNCONFIRMED
from metachron.sweep.dataset import (
    SWEEP_DATASET_NAME,
    SWEEP_SUMMARY_NAME,
    build_sweep_dataset,
    read_sweep,
    share_name,
)
from metachron.sweep.runner import SweepResult, point_done, run_sweep
from metachron.sweep.spec import (
    MODEL_AXES,
    SWEEP_MANIFEST_NAME,
    SweepPoint,
    SweepSpec,
    parse_values,
    read_sweep_manifest,
)

__all__ = [
    "MAX_RUNS_UNCONFIRMED",
    "MODEL_AXES",
    "SWEEP_DATASET_NAME",
    "SWEEP_MANIFEST_NAME",
    "SWEEP_SUMMARY_NAME",
    "SweepPoint",
    "SweepResult",
    "SweepSpec",
    "build_sweep_dataset",
    "parse_values",
    "point_done",
    "read_sweep",
    "read_sweep_manifest",
    "run_sweep",
    "share_name",
]
