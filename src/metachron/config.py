"""Run configuration: model parameters plus run settings, from TOML files or keywords.

A config file holds a ``[model]`` table (fields of :class:`~metachron.params.ModelParams`) and a
``[run]`` table (fields of :class:`RunSettings`)::

    [model]
    n_flagella = 30
    bc = "periodic"
    eps = 0.4

    [run]
    t_end = 100.0
    scheme = "sbdf2"
    dt = 0.004

Unknown tables or keys are refused, never ignored.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from metachron.errors import ParameterError
from metachron.params import ModelParams

#: Names of the registered time-steppers and the default one, known without importing
#: :mod:`metachron.schemes` (which compiles numba kernels): the command line's ``--help`` and
#: its validation use them. A test checks them against the registry.
SCHEME_NAMES: tuple[str, ...] = ("imex-euler", "paper", "sbdf2", "sbdf3")
DEFAULT_SCHEME = "sbdf2"
#: Largest number of samples per array size of an ensemble (``ensemble``, ``phase-model``).
MAX_SAMPLES = 1_000_000
#: Largest number of runs (grid points x samples) started without ``--yes`` / ``allow_large``.
MAX_RUNS_UNCONFIRMED = 1000
#: Seconds to wait for a Dask scheduler before giving up (``--connect-timeout``).
DEFAULT_CONNECT_TIMEOUT = 10.0


@dataclasses.dataclass(frozen=True)
class RunSettings:
    """How to run a simulation (everything but the model).

    Parameters
    ----------
    t_end
        Final time (> 0).
    scheme
        Time-stepper name.
    dt
        Time step (None: the scheme's default).
    record_every
        Recording interval (a multiple of dt; None: about 0.05).
    checkpoint_every
        Checkpoint interval, or None for no checkpoints.
    """

    t_end: float = 40.0
    scheme: str = DEFAULT_SCHEME
    dt: float | None = None
    record_every: float | None = None
    checkpoint_every: float | None = None

    def __post_init__(self) -> None:
        for name in ("t_end", "record_every", "checkpoint_every", "dt"):
            value = getattr(self, name)
            if value is None and name in ("checkpoint_every", "dt", "record_every"):
                continue
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ParameterError(name, value, "must be a number")
            if not math.isfinite(value) or value <= 0:
                raise ParameterError(name, value, "must be a finite number > 0")
            object.__setattr__(self, name, float(value))
        if self.scheme not in SCHEME_NAMES:
            raise ParameterError("scheme", self.scheme, f"must be one of {', '.join(SCHEME_NAMES)}")

    @property
    def resolved_dt(self) -> float:
        """The time step actually used."""
        from metachron.schemes import get_scheme

        return self.dt if self.dt is not None else get_scheme(self.scheme).default_dt


def _check_keys(table: str, data: Mapping[str, Any], cls: type) -> None:
    names = {f.name for f in dataclasses.fields(cls)}
    for key in data:
        if key not in names:
            raise ParameterError(
                f"[{table}].{key}", data[key], f"unknown key; known: {sorted(names)}"
            )


def load_config(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """Read a TOML config file into ``(model_fields, run_fields)`` dictionaries.

    Raises
    ------
    ParameterError
        For a missing or malformed file, an unknown table or an unknown key.
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise ParameterError("--config", str(p), "file does not exist") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError, OSError) as exc:
        raise ParameterError("--config", str(p), f"must be a valid TOML file ({exc})") from None
    unknown = sorted(set(data) - {"model", "run"})
    if unknown:
        raise ParameterError(
            "--config", str(p), f"unknown table [{unknown[0]}]; use [model], [run]"
        )
    if not all(isinstance(data.get(table, {}), dict) for table in ("model", "run")):
        raise ParameterError("--config", str(p), "[model] and [run] must be TOML tables")
    model = dict(data.get("model", {}))
    run = dict(data.get("run", {}))
    _check_keys("model", model, ModelParams)
    _check_keys("run", run, RunSettings)
    return model, run
