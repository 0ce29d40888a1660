"""Ensembles of runs from random initial conditions (the statistics of Figs. 3 and 5).

Where each concept lives:

* :mod:`~metachron.ensemble.spec`: the parameters of an ensemble and of its samples;
* :mod:`~metachron.ensemble.manifest`: the folder's ``ensemble.json``, resuming;
* :mod:`~metachron.ensemble.parsing`: the command line's lists;
* :mod:`~metachron.ensemble.online`: the online analysis that stops a converged sample;
* :mod:`~metachron.ensemble.online_carpet`: the same for a carpet (square or hex lattice);
* :mod:`~metachron.ensemble.sample`: one sample, simulated and analyzed;
* :mod:`~metachron.ensemble.samplefile`: the checksummed sample file;
* :mod:`~metachron.ensemble.sample_carpet`: a carpet sample's file and results;
* :mod:`~metachron.ensemble.executors`: local process pool or Dask cluster;
* :mod:`~metachron.ensemble.run`: :func:`run_ensemble` and the summary of a folder;
* :mod:`~metachron.ensemble.summary`: ``summary.csv`` and its Dataset;
* :mod:`~metachron.ensemble.statistics`: shares and their intervals;
* :mod:`~metachron.ensemble.carpet_stats`: a carpet ensemble's state shares and wave vectors.

The names below are imported on first use (PEP 562), so that ``metachron ensemble --help``
and a refused command do not load the numerical stack.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from metachron._lazy import lazy_face

if TYPE_CHECKING:
    from metachron.ensemble.carpet_stats import carpet_statistics
    from metachron.ensemble.executors import (
        DEFAULT_CONNECT_TIMEOUT,
        check_workers,
        connect,
        execute,
    )
    from metachron.ensemble.manifest import MANIFEST_NAME, prepare_directory, read_manifest
    from metachron.ensemble.online import OnlineAnalysis
    from metachron.ensemble.parsing import parse_bc_list, parse_int_list
    from metachron.ensemble.run import (
        EnsembleResult,
        check_start,
        collect_summary,
        current_state,
        run_ensemble,
    )
    from metachron.ensemble.sample import (
        SampleOutcome,
        compute_sample,
        compute_samples,
        run_sample,
        simulate_sample,
    )
    from metachron.ensemble.samplefile import SAMPLE_FORMAT, read_sample, write_sample
    from metachron.ensemble.spec import AnalysisSettings, EnsembleSpec, SampleSpec
    from metachron.ensemble.summary import (
        CARPET_COLUMNS,
        COLUMNS,
        SUMMARY_NAME,
        read_summary,
        summary_dataset,
        summary_frame,
        summary_row,
        write_summary,
    )

#: Where each public name lives.
_HOMES = {
    "carpet_statistics": "metachron.ensemble.carpet_stats",
    "CARPET_COLUMNS": "metachron.ensemble.summary",
    "DEFAULT_CONNECT_TIMEOUT": "metachron.ensemble.executors",
    "check_workers": "metachron.ensemble.executors",
    "connect": "metachron.ensemble.executors",
    "execute": "metachron.ensemble.executors",
    "MANIFEST_NAME": "metachron.ensemble.manifest",
    "prepare_directory": "metachron.ensemble.manifest",
    "read_manifest": "metachron.ensemble.manifest",
    "OnlineAnalysis": "metachron.ensemble.online",
    "parse_bc_list": "metachron.ensemble.parsing",
    "parse_int_list": "metachron.ensemble.parsing",
    "EnsembleResult": "metachron.ensemble.run",
    "check_start": "metachron.ensemble.run",
    "collect_summary": "metachron.ensemble.run",
    "current_state": "metachron.ensemble.run",
    "run_ensemble": "metachron.ensemble.run",
    "SampleOutcome": "metachron.ensemble.sample",
    "compute_sample": "metachron.ensemble.sample",
    "compute_samples": "metachron.ensemble.sample",
    "run_sample": "metachron.ensemble.sample",
    "simulate_sample": "metachron.ensemble.sample",
    "SAMPLE_FORMAT": "metachron.ensemble.samplefile",
    "read_sample": "metachron.ensemble.samplefile",
    "write_sample": "metachron.ensemble.samplefile",
    "AnalysisSettings": "metachron.ensemble.spec",
    "EnsembleSpec": "metachron.ensemble.spec",
    "SampleSpec": "metachron.ensemble.spec",
    "COLUMNS": "metachron.ensemble.summary",
    "SUMMARY_NAME": "metachron.ensemble.summary",
    "read_summary": "metachron.ensemble.summary",
    "summary_dataset": "metachron.ensemble.summary",
    "summary_frame": "metachron.ensemble.summary",
    "summary_row": "metachron.ensemble.summary",
    "write_summary": "metachron.ensemble.summary",
}

__all__ = [
    "CARPET_COLUMNS",
    "COLUMNS",
    "DEFAULT_CONNECT_TIMEOUT",
    "MANIFEST_NAME",
    "SAMPLE_FORMAT",
    "SUMMARY_NAME",
    "AnalysisSettings",
    "EnsembleResult",
    "EnsembleSpec",
    "OnlineAnalysis",
    "SampleOutcome",
    "SampleSpec",
    "carpet_statistics",
    "check_start",
    "check_workers",
    "collect_summary",
    "compute_sample",
    "compute_samples",
    "connect",
    "current_state",
    "execute",
    "parse_bc_list",
    "parse_int_list",
    "prepare_directory",
    "read_manifest",
    "read_sample",
    "read_summary",
    "run_ensemble",
    "run_sample",
    "simulate_sample",
    "summary_dataset",
    "summary_frame",
    "summary_row",
    "write_sample",
    "write_summary",
]

__getattr__, __dir__ = lazy_face(__name__, globals(), _HOMES)
