"""Sweep specification: the grid of parameter values, its points and its manifest.

A sweep is the Cartesian product of the values of its *axes* (always ``n_flagella`` and ``bc``,
then any model parameter of Eq. 1 that an ensemble carries: ``eps``, ``c``, ``length``...,
and the extensions ``noise``, ``freq_spread`` and ``asymmetry`` of docs/guide/robustness-model.md),
with ``samples`` runs from random initial phases (Eq. 4) at every grid point. Each grid point
is one ensemble (:class:`metachron.ensemble.EnsembleSpec`) of one ``(N_c, bc)`` with the sweep's
master seed, so sample ``k`` of a point draws its phases from
``derive_seed(master_seed, N_c, bc, k)`` exactly as ``metachron ensemble`` does: every cell of
a sweep equals ``metachron ensemble`` run at that point with the same seed, and points that
differ only in a model parameter start from the same phases.

Manifest ``DIR/sweep.json`` (``format = "metachron-sweep"``, ``format_version = 1``): ``axes``
(name -> list of values, in axis order), ``fixed`` (the other model fields an ensemble
carries), ``samples``, ``master_seed``, ``t_max``, ``scheme``, ``dt``, ``analysis``,
``metachron_version`` and ``manifest_hash`` (first 16 hex digits of the SHA-256 of the
canonical JSON of everything else). A rerun into the same folder must have the same
parameters: it then resumes.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import itertools
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from metachron import __version__
from metachron.ensemble import AnalysisSettings, EnsembleSpec
from metachron.errors import MetachronError, ParameterError
from metachron.params import ARRAY_BOUNDARIES, ModelParams

SWEEP_MANIFEST_NAME = "sweep.json"
SWEEP_FORMAT = "metachron-sweep"
SWEEP_FORMAT_VERSION = 1
POINTS_DIRNAME = "points"
#: Model parameters a sweep may vary besides ``n_flagella`` and ``bc``, in axis order.
MODEL_AXES: tuple[str, ...] = ("eps", "c", "length", "dx", "amplitude", "coupling_range",
                               "coupling_decay", "noise", "freq_spread", "asymmetry")
#: Axes whose values are integers.
INTEGER_AXES: tuple[str, ...] = ("n_flagella", "coupling_range")
#: Largest number of runs of any sweep (a guard against typos such as ``0:1:1e6``).
MAX_RUNS = 1_000_000
#: Significant digits a swept value is rounded to (``0.1:0.45:8`` gives 0.15, not
#: 0.15000000000000002, so a point equals the ensemble run with the value as typed).
VALUE_DIGITS = 12


@functools.cache
def ensemble_model_fields() -> tuple[str, ...]:
    """The model fields an ensemble passes to every sample (and so a sweep can vary)."""
    return tuple(EnsembleSpec(n_flagella=(30,), samples=1).parameters()["model"])


def _round(value: float) -> float:
    return float(f"{value:.{VALUE_DIGITS}g}")


def parse_values(name: str, text: str) -> tuple[Any, ...]:
    """Parse ``"a,b,c"`` (a list) or ``"START:STOP:COUNT"`` (``COUNT`` values, both ends included).

    ``bc`` takes ``periodic``, ``open`` or both; the integer axes (:data:`INTEGER_AXES`) need
    whole numbers (a range's values too). Values are rounded to :data:`VALUE_DIGITS`
    significant digits.

    Raises
    ------
    ParameterError
        Naming ``--NAME``: an empty list or range, a malformed number, or a repeated value.
    """
    flag = f"--{name.replace('_', '-')}"
    text = str(text).strip()
    if name == "bc":
        items = tuple(s.strip() for s in text.split(","))
        if not text or any(s not in ARRAY_BOUNDARIES for s in items) or len(set(items)) < len(
                items):
            raise ParameterError(flag, text, "periodic, open, or periodic,open")
        return items
    if not text:
        raise ParameterError(flag, text, "an empty list: give VALUE[,VALUE...] or START:STOP:COUNT")
    if ":" in text:
        parts = text.split(":")
        try:
            if len(parts) != 3:
                raise ValueError
            start, stop, count = float(parts[0]), float(parts[1]), float(parts[2])
        except ValueError:
            raise ParameterError(flag, text, "a range START:STOP:COUNT, e.g. 0.1:0.45:8") from None
        if not (math.isfinite(start) and math.isfinite(stop)) or count != int(count):
            raise ParameterError(flag, text, "START, STOP finite, COUNT a whole number")
        if count < 1:
            raise ParameterError(flag, text, f"an empty range (COUNT = {count:g}): COUNT >= 2")
        if count == 1 and start != stop:
            raise ParameterError(flag, text, "COUNT >= 2 (or give the single value)")
        if count > MAX_RUNS:
            raise ParameterError(flag, text, f"COUNT <= {MAX_RUNS}")
        raw = [float(v) for v in np.linspace(start, stop, int(count))]
    else:
        raw = []
        for s in text.split(","):
            try:
                raw.append(float(s))
            except ValueError:
                raise ParameterError(flag, text,
                                     f"a comma-separated list of numbers ({s.strip()!r} is not "
                                     "one) or START:STOP:COUNT") from None
    values: list[Any]
    if name in INTEGER_AXES:
        if any(not math.isfinite(v) or abs(v - round(v)) > 1e-9 * max(1.0, abs(v)) for v in raw):
            raise ParameterError(flag, text, "whole numbers only (a range must hit integers)")
        values = [round(v) for v in raw]
    else:
        values = [_round(v) for v in raw]
    if len(set(values)) < len(values):
        raise ParameterError(flag, text, "must not repeat a value")
    return tuple(values)


@dataclasses.dataclass(frozen=True)
class SweepPoint:
    """One grid point: its axis values, folder name and ensemble.

    Attributes
    ----------
    values
        Axis name -> value at this point, in axis order.
    key
        Folder name ``N{N_c}_{bc}[_{name}{value}...]`` under ``DIR/points/``.
    ensemble
        The point's ensemble (one ``(N_c, bc)``, the sweep's samples and master seed).
    """

    values: Mapping[str, Any]
    key: str
    ensemble: EnsembleSpec

    def path(self, out_dir: str | Path) -> Path:
        """The point's ensemble folder ``DIR/points/<key>``."""
        return Path(out_dir) / POINTS_DIRNAME / self.key


def _describe(values: Mapping[str, Any]) -> str:
    return ", ".join(f"{k} = {v}" for k, v in values.items())


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """Parameters of a sweep (module docstring); validated on construction, at every point.

    Parameters
    ----------
    axes
        Axis name -> values. ``n_flagella`` is required (integers >= 2); ``bc`` defaults to
        ``("periodic",)``; the others are among :data:`MODEL_AXES` and must be carried by the
        ensemble (:func:`ensemble_model_fields`). Axes are stored in the order ``n_flagella``,
        ``bc``, then :data:`MODEL_AXES`.
    samples
        Samples per grid point.
    master_seed
        Master seed of the sample seeds (as in ``metachron ensemble``).
    fixed
        Values of model fields that are not swept (default: the paper's, ``ModelParams()``).
    t_max, scheme, dt, analysis
        As in :class:`metachron.ensemble.EnsembleSpec`.
    """

    axes: Mapping[str, Sequence[Any]]
    samples: int
    master_seed: int = 0
    fixed: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    t_max: float = 200.0
    scheme: str = "sbdf2"
    dt: float = 4e-3
    analysis: AnalysisSettings = dataclasses.field(default_factory=AnalysisSettings)
    _points: tuple[SweepPoint, ...] = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        carried = ensemble_model_fields()
        axes = {k: tuple(v) for k, v in dict(self.axes).items()}
        axes.setdefault("bc", ("periodic",))
        known = ("n_flagella", "bc", *MODEL_AXES)
        for name in axes:
            if name not in known:
                raise ParameterError(name, list(axes[name]), f"not a sweep axis; one of "
                                     f"{', '.join(known)}")
            if name in MODEL_AXES and name not in carried:
                raise ParameterError(name, list(axes[name]), "not yet carried by the ensemble "
                                     "to its samples, so it cannot be swept")
        if "n_flagella" not in axes:
            raise ParameterError("n_flagella", None, "required: the numbers of flagella")
        for name, values in axes.items():
            if not values:
                raise ParameterError(name, [], "an empty list of values")
            if len(set(values)) < len(values):
                raise ParameterError(name, list(values), "must not repeat a value")
        ordered = {k: axes[k] for k in known if k in axes}
        object.__setattr__(self, "axes", ordered)
        fixed = dict(self.fixed)
        for name in fixed:
            if name not in carried or name in ordered:
                raise ParameterError(name, fixed[name], "a fixed model field must be one the "
                                     f"ensemble carries ({', '.join(carried)}) and not swept")
        defaults = ModelParams()
        object.__setattr__(self, "fixed", {k: fixed.get(k, getattr(defaults, k))
                                           for k in carried if k not in ordered})
        n_points = math.prod(len(v) for v in ordered.values())
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 1:
            raise ParameterError("samples", self.samples, "a positive integer")
        if n_points * self.samples > MAX_RUNS:
            raise ParameterError("samples", self.samples, f"grid of {n_points} points x "
                                 f"{self.samples} samples; at most {MAX_RUNS} runs in all")
        object.__setattr__(self, "_points", self._make_points())

    @property
    def n_points(self) -> int:
        """Number of grid points."""
        return len(self.points())

    @property
    def n_runs(self) -> int:
        """Number of runs: grid points x samples."""
        return self.n_points * self.samples

    def points(self) -> list[SweepPoint]:
        """Every grid point, the last axis varying fastest."""
        return list(self._points)

    def _make_points(self) -> tuple[SweepPoint, ...]:
        names = list(self.axes)
        out = []
        for combo in itertools.product(*self.axes.values()):
            values = dict(zip(names, combo, strict=True))
            fields = {**self.fixed, **{k: v for k, v in values.items()
                                       if k not in ("n_flagella", "bc")}}
            try:
                model = ModelParams(n_flagella=values["n_flagella"], bc=values["bc"], **fields)
                ens = EnsembleSpec(n_flagella=(values["n_flagella"],), bcs=(values["bc"],),
                                   samples=self.samples, master_seed=self.master_seed,
                                   model=model, t_max=self.t_max, scheme=self.scheme,
                                   dt=self.dt, analysis=self.analysis)
            except ParameterError as exc:
                raise ParameterError(exc.name, exc.value,
                                     f"{exc.allowed} (at the grid point {_describe(values)})"
                                     ) from None
            key = "_".join([f"N{values['n_flagella']}", str(values["bc"])]
                           + [f"{k}{v:.{VALUE_DIGITS}g}" for k, v in values.items()
                              if k not in ("n_flagella", "bc")])
            out.append(SweepPoint(values=values, key=key, ensemble=ens))
        return tuple(out)

    # -- manifest -----------------------------------------------------------------------

    def parameters(self) -> dict[str, Any]:
        """The manifest's parameters (everything that determines the results)."""
        return {
            "axes": {k: list(v) for k, v in self.axes.items()},
            "fixed": dict(self.fixed),
            "samples": self.samples,
            "master_seed": self.master_seed,
            "t_max": self.t_max,
            "scheme": self.scheme,
            "dt": self.dt,
            "analysis": self.analysis.to_dict(),
        }

    def manifest_hash(self) -> str:
        """First 16 hex digits of the SHA-256 of the canonical JSON of :meth:`parameters`."""
        text = json.dumps(self.parameters(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def manifest(self) -> dict[str, Any]:
        """The object written to ``DIR/sweep.json``."""
        return {"format": SWEEP_FORMAT, "format_version": SWEEP_FORMAT_VERSION,
                **self.parameters(), "manifest_hash": self.manifest_hash(),
                "metachron_version": __version__}

    @classmethod
    def from_manifest(cls, data: Mapping[str, Any]) -> SweepSpec:
        """Rebuild a spec from a manifest object (raises :class:`MetachronError` if foreign)."""
        if not isinstance(data, Mapping) or data.get("format") != SWEEP_FORMAT:
            raise MetachronError(f"not a metachron sweep manifest (format != {SWEEP_FORMAT!r})")
        try:
            return cls(axes=data["axes"], samples=data["samples"],
                       master_seed=data["master_seed"], fixed=data["fixed"],
                       t_max=data["t_max"], scheme=data["scheme"], dt=data["dt"],
                       analysis=AnalysisSettings(**data["analysis"]))
        except (KeyError, TypeError) as exc:
            raise MetachronError(f"sweep manifest is incomplete or malformed: {exc}") from exc


def read_sweep_manifest(out_dir: str | Path) -> SweepSpec:
    """The spec of the sweep in ``out_dir`` (from ``DIR/sweep.json``)."""
    from metachron.ensemble.manifest import read_manifest_data

    return SweepSpec.from_manifest(read_manifest_data(out_dir, SWEEP_MANIFEST_NAME, "sweep"))


def prepare_sweep_directory(spec: SweepSpec, out_dir: str | Path) -> None:
    """Create ``out_dir`` with the sweep's manifest, or check that it holds the same sweep
    (the ensemble's rule: :func:`metachron.ensemble.manifest.prepare_manifest_folder`)."""
    from metachron.ensemble.manifest import prepare_manifest_folder

    prepare_manifest_folder(out_dir, spec.manifest(), name=SWEEP_MANIFEST_NAME, fmt=SWEEP_FORMAT,
                            kind="sweep", contents=(POINTS_DIRNAME, "point folders"))
