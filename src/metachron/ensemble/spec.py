"""Ensemble specification: the parameters of an ensemble and of each of its samples.

An ensemble is the set of runs of Eq. (1) from random initial conditions (Eq. 4) that the
paper's statistics (Figs. 3 and 5) are made of: ``samples`` runs for every number of flagella
``N_c`` in ``n_flagella`` and every array boundary in ``bcs``. Sample ``k`` of ``(N_c, bc)``
draws its initial phases from the seed ``derive_seed(master_seed, N_c, bc, k)``
(:func:`metachron.seeding.derive_seed`), a pure function of its identity, so a sample gives the
same result on any number of workers and in any order.

An ensemble over carpets (``lattice`` ``"square"`` or ``"hex"``) has ``shapes`` ``(R, C)``
instead of ``n_flagella``, and each of its ``bcs`` is one boundary for both axes or one per axis
(``"periodic,open"``, rows first). Sample ``k`` of ``(shape, bc)`` draws its phases for the flat
site index from :func:`carpet_seed`: ``derive_seed(master_seed, R C, bc, R, C, k)`` (the rule
of the carpet phase-model benchmark; square and hexagonal carpets of one shape and boundary
share their initial phases), except that a square lattice of one row is the 1D array and takes
the 1D seed ``derive_seed(master_seed, C, bc, k)``. A 1D ensemble's parameters, hash and sample
keys are those it had before carpets existed.

The ensemble's identity is :meth:`EnsembleSpec.parameters` (every
:class:`~metachron.params.ModelParams` field except the per-sample ``n_flagella``, ``bc`` and
``seed``: :data:`SHARED_MODEL_FIELDS`; the seeds, sizes, times, scheme and analysis settings)
and its hash :meth:`EnsembleSpec.manifest_hash`, which the manifest
(:mod:`metachron.ensemble.manifest`) and every sample file record.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from metachron.config import MAX_SAMPLES, SCHEME_NAMES
from metachron.errors import ParameterError
from metachron.lattice import parse_bc, parse_shape
from metachron.params import ARRAY_BOUNDARIES, ModelParams
from metachron.seeding import derive_seed
from metachron.timegrid import total_steps

SAMPLES_DIRNAME = "samples"
#: Model fields that vary per sample: its identity ``(N_c, bc)`` and its derived seed, and the
#: geometry fields ``lattice`` and ``shape`` (the ensemble's ``lattice`` and one of its
#: ``shapes``).
PER_SAMPLE_FIELDS: tuple[str, ...] = ("n_flagella", "bc", "seed", "lattice", "shape")
#: Model fields shared by all samples: every :class:`ModelParams` field but the per-sample ones
#: (derived from the dataclass, so that a new model field reaches every sample and the hash).
SHARED_MODEL_FIELDS: tuple[str, ...] = tuple(
    f.name for f in dataclasses.fields(ModelParams) if f.name not in PER_SAMPLE_FIELDS
)
#: The shared fields of format version 1's hash; any other field enters the manifest hash only
#: when it differs from its default, so that the hash of an ensemble made before it is kept.
_HASHED_V1_FIELDS: tuple[str, ...] = ("c", "eps", "length", "dx", "amplitude")
_MODEL_DEFAULTS = ModelParams()
#: Lattice kinds an ensemble samples besides the 1D ``"chain"``.
CARPET_KINDS: tuple[str, ...] = ("square", "hex")
#: ``derive_seed`` codes of a boundary per axis (rows first) that differs between the axes; a
#: boundary shared by both axes uses its 1D name (code 0 periodic, 1 open).
_MIXED_BC_CODES = {("periodic", "open"): 2, ("open", "periodic"): 3}


def carpet_bc(bc: str) -> str:
    """A carpet's boundary in its one spelling: ``"periodic"``, ``"open"`` (both axes) or
    ``"periodic,open"`` / ``"open,periodic"`` (rows first)."""
    rows, cols = parse_bc(bc)
    return rows if rows == cols else f"{rows},{cols}"


def carpet_seed(master_seed: int, shape: tuple[int, int], bc: str, sample: int) -> int:
    """Seed of sample ``k`` of a carpet ``(shape, bc)`` (module docstring).

    ``derive_seed(master_seed, R C, bc, R, C, k)``, with ``bc`` coded 0 (periodic), 1 (open),
    2 (periodic rows, open cols) or 3 (open rows, periodic cols); a square lattice of one row
    (shape ``1 x C``) takes the 1D seed ``derive_seed(master_seed, C, bc_cols, k)``, so that
    it gives the 1D array's sample.
    """
    rows, cols = shape
    axes = parse_bc(bc)
    if rows == 1:
        return derive_seed(master_seed, cols, axes[1], sample)
    code: int | str = axes[0] if axes[0] == axes[1] else _MIXED_BC_CODES[axes]
    return derive_seed(master_seed, rows * cols, code, rows, cols, sample)


def shape_text(shape: tuple[int, int] | None) -> str:
    """``"RxC"`` (empty for None, the 1D array)."""
    return "" if shape is None else f"{shape[0]}x{shape[1]}"


def _is_multiple(name: str, value: float, unit: float, unit_name: str) -> None:
    ratio = value / unit
    if not math.isfinite(ratio) or round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-6 * ratio:
        raise ParameterError(
            name, value, f"must be a positive whole multiple of {unit_name} = {unit:g}"
        )


def _divides(name: str, value: float, whole: float, whole_name: str) -> None:
    """Refuse ``value`` (naming it) unless ``whole`` is a positive whole multiple of it."""
    ratio = whole / value
    if not math.isfinite(ratio) or round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-6 * ratio:
        raise ParameterError(
            name, value, f"must divide {whole_name} = {whole:g} a whole number of times "
            f"({whole:g}/k for k = 1, 2, 3, ...: at most {whole:g})"
        )


#: ``tau_every`` of the default settings (a user of the command line cannot change it).
_DEFAULT_TAU_EVERY = 0.02
#: ``dt`` of the default ensemble.
_DEFAULT_DT = 4e-3


@dataclasses.dataclass(frozen=True)
class AnalysisSettings:
    """Online analysis of a sample and its convergence criterion.

    Parameters
    ----------
    record_every
        Interval (time units) at which the online analysis buffers frames; a multiple of
        ``dt``. ``tau_j`` (Eq. 5) is interpolated below it by the observables.
    tau_every
        Cadence of the ``tau_j(t)`` history the convergence criterion uses; a multiple of
        ``record_every`` (fine, so that the period average removes the within-beat
        oscillation of ``tau_j``, large near the ends of an open array).
    store_every
        Cadence of the ``tau_j(t)`` history stored in the sample file (float32, compressed);
        a multiple of ``tau_every``.
    analysis_every
        How often (time units) the buffered frames are analysed and the convergence criterion
        is checked; a multiple of ``tau_every``.
    buffer_time
        Length (time units) of the ring buffer of recent frames; must exceed ``analysis_every``
        by at least one beat period (default 6: ``analysis_every`` + 4).
    window_periods
        Stationary window of the convergence criterion, in beat periods
        (:func:`metachron.observables.convergence`).
    tol_period_fraction
        Band width of the convergence criterion, as a fraction of the beat period.
    tol_phase
        Phase (rad) below which ``|omega tau_j|`` counts as zero
        (:func:`metachron.observables.classify_state`).
    stop_on_convergence
        Stop a sample as soon as it has converged (else run to ``t_max``).
    """

    record_every: float = 0.02
    tau_every: float = _DEFAULT_TAU_EVERY
    store_every: float = 0.1
    analysis_every: float = 2.0
    buffer_time: float = 6.0
    window_periods: float = 10.0
    tol_period_fraction: float = 2e-3
    tol_phase: float = 0.02
    stop_on_convergence: bool = True

    def __post_init__(self) -> None:
        for name in ("record_every", "tau_every", "store_every", "analysis_every", "buffer_time",
                     "window_periods", "tol_period_fraction", "tol_phase"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ParameterError(name, value, "must be a real number")
            if not math.isfinite(value) or value <= 0:
                raise ParameterError(name, value, "must be a finite number > 0")
            object.__setattr__(self, name, float(value))
        if self.tau_every == _DEFAULT_TAU_EVERY:  # the internal cadence: blame record_every
            _divides("record_every", self.record_every, self.tau_every, "tau_every")
        _is_multiple("tau_every", self.tau_every, self.record_every, "record_every")
        _is_multiple("store_every", self.store_every, self.tau_every, "tau_every")
        _is_multiple("analysis_every", self.analysis_every, self.store_every, "store_every")
        if self.buffer_time < self.analysis_every + 1.0:
            raise ParameterError(
                "buffer_time", self.buffer_time,
                f"must be >= analysis_every + 1 = {self.analysis_every + 1.0:g} (time units)",
            )
        if not isinstance(self.stop_on_convergence, bool):
            raise ParameterError("stop_on_convergence", self.stop_on_convergence, "True or False")

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (JSON, netCDF attributes)."""
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class SampleSpec:
    """Everything one sample needs; picklable, so it can travel to any worker.

    Attributes
    ----------
    n_flagella, bc, sample, seed
        The sample's identity ``(N_c, bc, k)`` and its derived seed.
    master_seed
        The ensemble's master seed.
    model
        The shared model fields (:data:`SHARED_MODEL_FIELDS`).
    t_max, scheme, dt
        Final time (unless converged earlier), time-stepper and time step.
    analysis
        Online-analysis settings.
    manifest_hash
        Hash of the ensemble's manifest; stored in the sample file.
    lattice, shape
        The geometry: ``"chain"`` and None for the 1D array, else the carpet's kind and
        ``(rows, cols)`` (``bc`` is then its boundary, :func:`carpet_bc`).
    """

    n_flagella: int
    bc: str
    sample: int
    seed: int
    master_seed: int
    model: tuple[tuple[str, Any], ...]
    t_max: float
    scheme: str
    dt: float
    analysis: AnalysisSettings
    manifest_hash: str
    lattice: str = "chain"
    shape: tuple[int, int] | None = None

    @property
    def carpet(self) -> bool:
        """Whether the sample is a carpet (a square or hexagonal lattice)."""
        return self.lattice != "chain"

    @property
    def params(self) -> ModelParams:
        """The model parameters of this sample (its own ``N_c``, ``bc`` and seed)."""
        fields: dict[str, Any] = dict(self.model)
        if self.carpet:
            fields.update(lattice=self.lattice, shape=self.shape)
        return ModelParams(n_flagella=self.n_flagella, bc=self.bc,  # type: ignore[arg-type]
                           seed=self.seed, **fields)

    @property
    def key(self) -> str:
        """File stem ``N{N_c}_{bc}_{k:04d}`` (a carpet: :func:`carpet_sample_key`)."""
        if self.carpet and self.shape is not None:
            return carpet_sample_key(self.lattice, self.shape, self.bc, self.sample)
        return sample_key(self.n_flagella, self.bc, self.sample)

    def path(self, out_dir: str | Path) -> Path:
        """The sample file ``DIR/samples/N{N_c}_{bc}_{k:04d}.nc``."""
        return Path(out_dir) / SAMPLES_DIRNAME / f"{self.key}.nc"


def sample_key(n_flagella: int, bc: str, sample: int) -> str:
    """File stem of a sample: ``N{N_c}_{bc}_{k:04d}``."""
    return f"N{n_flagella}_{bc}_{sample:04d}"


def carpet_sample_key(lattice: str, shape: tuple[int, int], bc: str, sample: int) -> str:
    """File stem of a carpet sample: ``{lattice}{R}x{C}_{bc}_{k:04d}``, a boundary per axis
    written with ``-`` (``square8x8_periodic-open_0003``)."""
    return f"{lattice}{shape_text(shape)}_{bc.replace(',', '-')}_{sample:04d}"


def _int_field(name: str, value: Any, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ParameterError(name, value, "must be an integer")
    if not low <= value <= high:
        raise ParameterError(name, value, f"must be in [{low}, {high}]")
    return value


@dataclasses.dataclass(frozen=True)
class EnsembleSpec:
    """Parameters of an ensemble (module docstring); validated on construction.

    Parameters
    ----------
    n_flagella
        Numbers of flagella ``N_c >= 2`` (distinct), e.g. ``(10, 30, 50, 70, 100)``.
    bcs
        Array boundaries, a subset of ``("periodic", "open")``.
    samples
        Samples per ``(N_c, bc)`` (the paper: 100).
    master_seed
        Master seed of the sample seeds.
    model
        The model fields shared by all samples (default: the paper's, ``ModelParams()``).
    t_max
        Final time of a sample that does not converge earlier (default 200).
    scheme, dt
        Time-stepper and time step (default ``sbdf2`` with ``dt = 4e-3``).
    analysis
        Online-analysis and convergence settings.
    lattice
        ``"chain"`` (the 1D array, the default), or ``"square"`` / ``"hex"``: an ensemble over
        carpets of ``shapes`` (``n_flagella`` is then empty).
    shapes
        A carpet ensemble's ``(rows, cols)`` (or ``"RxC"``), distinct; its ``bcs`` are
        carpet boundaries (:func:`carpet_bc`: ``"periodic"``, ``"open"``, ``"periodic,open"``,
        ``"open,periodic"``).
    """

    n_flagella: tuple[int, ...] = ()
    bcs: tuple[str, ...] = ("periodic",)
    samples: int = 100
    master_seed: int = 0
    model: ModelParams = dataclasses.field(default_factory=ModelParams)
    t_max: float = 200.0
    scheme: str = "sbdf2"
    dt: float = _DEFAULT_DT
    analysis: AnalysisSettings = dataclasses.field(default_factory=AnalysisSettings)
    lattice: str = "chain"
    shapes: tuple[tuple[int, int], ...] = ()

    @property
    def carpet(self) -> bool:
        """Whether this is an ensemble over carpets."""
        return self.lattice != "chain"

    def _check_geometry(self) -> None:
        """Validate ``n_flagella`` and ``bcs`` (1D) or ``shapes`` and ``bcs`` (carpets)."""
        set_ = object.__setattr__
        if self.lattice not in ("chain", *CARPET_KINDS):
            raise ParameterError("lattice", self.lattice, "must be chain, square or hex")
        bcs = (self.bcs,) if isinstance(self.bcs, str) else tuple(self.bcs)
        if not self.carpet:
            if self.shapes:
                raise ParameterError("shapes", list(self.shapes), "needs lattice square or hex")
            ns = tuple(self.n_flagella)
            if not ns:
                raise ParameterError("n_flagella", list(ns), "at least one number of flagella")
            for n in ns:
                _int_field("n_flagella", n, 2, 100_000)
            if len(set(ns)) != len(ns):
                raise ParameterError("n_flagella", list(ns), "must not repeat a value")
            set_(self, "n_flagella", ns)
            if not bcs or any(b not in ARRAY_BOUNDARIES for b in bcs) or len(set(bcs)) != len(
                    bcs):
                raise ParameterError("bc", ",".join(map(str, bcs)),
                                     "one or both of 'periodic', 'open' (no repeats)")
            set_(self, "bcs", bcs)
            return
        if tuple(self.n_flagella):
            raise ParameterError("n_flagella", list(self.n_flagella),
                                 f"not with lattice {self.lattice!r}: give its shapes (RxC)")
        given = (self.shapes,) if isinstance(self.shapes, str) else tuple(self.shapes)
        shapes = tuple(parse_shape(s) if isinstance(s, str) else tuple(s) for s in given)
        if not shapes:
            raise ParameterError("shapes", [], f"at least one shape (RxC) for {self.lattice}")
        if len(set(shapes)) != len(shapes):
            raise ParameterError("shapes", [f"{s[0]}x{s[1]}" for s in shapes],
                                 "must not repeat a value")
        for rows, cols in shapes:
            if rows * cols < 2:
                raise ParameterError("shape", f"{rows}x{cols}", "needs at least 2 flagella")
        set_(self, "shapes", shapes)
        bcs = tuple(carpet_bc(b) for b in bcs)
        if not bcs or len(set(bcs)) != len(bcs):
            raise ParameterError("bc", ";".join(bcs), "at least one boundary, no repeats")
        set_(self, "bcs", bcs)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        self._check_geometry()
        _int_field("samples", self.samples, 1, MAX_SAMPLES)
        _int_field("master_seed", self.master_seed, 0, 2**63 - 1)
        if self.scheme not in SCHEME_NAMES:
            raise ParameterError("scheme", self.scheme, f"one of {', '.join(SCHEME_NAMES)}")
        for name in ("t_max", "dt"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not (
                math.isfinite(value) and value > 0
            ):
                raise ParameterError(name, value, "must be a finite number > 0 (time units)")
            set_(self, name, float(value))
        if self.dt != _DEFAULT_DT:  # a dt given: it must fit the recording interval
            _divides("dt", self.dt, self.analysis.record_every, "record_every")
        _is_multiple("record_every", self.analysis.record_every, self.dt, "dt")
        try:  # a t_max / dt beyond MAX_STEPS is refused up front, not sample by sample
            total_steps(self.t_max, self.dt)
        except ParameterError as exc:
            raise ParameterError("t_max", self.t_max, exc.allowed) from None
        if self.t_max < self.analysis.analysis_every:
            raise ParameterError("t_max", self.t_max,
                                 f"must be >= analysis_every = {self.analysis.analysis_every:g}")
        for shape, n in self._sizes():  # validates eps against every (N_c or shape, bc)
            for bc in self.bcs:
                self._model_of(n, shape, bc)

    def _sizes(self) -> list[tuple[tuple[int, int] | None, int]]:
        """``(shape, N_c)`` of every size (``shape`` None for the 1D array)."""
        if self.carpet:
            return [(s, s[0] * s[1]) for s in self.shapes]
        return [(None, n) for n in self.n_flagella]

    def _model_of(self, n: int, shape: tuple[int, int] | None, bc: str) -> ModelParams:
        if shape is None:
            return self.model.replace(n_flagella=n, bc=bc, seed=0, lattice="chain", shape=None)
        return self.model.replace(n_flagella=n, bc=bc, seed=0, lattice=self.lattice,
                                  shape=shape)

    # -- samples ------------------------------------------------------------------------

    def sample_specs(self) -> list[SampleSpec]:
        """All samples, ordered by ``bc``, then ``N_c`` (a carpet: shape), then ``k``."""
        model = tuple((k, getattr(self.model, k)) for k in SHARED_MODEL_FIELDS)
        digest = self.manifest_hash()
        common: dict[str, Any] = {
            "master_seed": self.master_seed, "model": model, "t_max": self.t_max,
            "scheme": self.scheme, "dt": self.dt, "analysis": self.analysis,
            "manifest_hash": digest}
        if self.carpet:  # ordered by bc, then shape, then k
            return [
                SampleSpec(n_flagella=n, bc=bc, sample=k,
                           seed=carpet_seed(self.master_seed, shape, bc, k),
                           lattice=self.lattice, shape=shape, **common)
                for bc in self.bcs
                for shape, n in self._sizes()
                for k in range(self.samples)
                if shape is not None
            ]
        return [
            SampleSpec(n_flagella=n, bc=bc, sample=k, seed=derive_seed(self.master_seed, n, bc, k),
                       **common)
            for bc in self.bcs
            for n in self.n_flagella
            for k in range(self.samples)
        ]

    # -- identity -----------------------------------------------------------------------

    def parameters(self) -> dict[str, Any]:
        """The ensemble's parameters (everything that determines the results; the manifest)."""
        out = {
            "model": shared_model(self.model),
            "master_seed": self.master_seed,
            "n_flagella": list(self.n_flagella),
            "bcs": list(self.bcs),
            "samples": self.samples,
            "t_max": self.t_max,
            "scheme": self.scheme,
            "dt": self.dt,
            "analysis": self.analysis.to_dict(),
        }
        if self.carpet:  # a 1D ensemble's parameters (and hash) are those it always had
            out["lattice"] = self.lattice
            out["shapes"] = [shape_text(s) for s in self.shapes]
        return out

    def manifest_hash(self) -> str:
        """First 16 hex digits of the SHA-256 of the canonical JSON of :meth:`parameters`.

        A model field added after format version 1 (``coupling_range``, ``coupling_decay``)
        enters the hash only when it differs from its default, so that an ensemble made
        before it keeps its hash and resumes.
        """
        hashed = self.parameters()
        hashed["model"] = {k: v for k, v in hashed["model"].items()
                           if k in _HASHED_V1_FIELDS or v != getattr(_MODEL_DEFAULTS, k)}
        text = json.dumps(hashed, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def shared_model(model: ModelParams | Mapping[str, Any]) -> dict[str, Any]:
    """The shared model fields (:data:`SHARED_MODEL_FIELDS`) of ``model``.

    A mapping (a manifest's ``model``) may lack fields added after it was written: they read
    as their defaults (its other keys are kept, so that a comparison shows them).
    """
    if isinstance(model, ModelParams):
        return {k: getattr(model, k) for k in SHARED_MODEL_FIELDS}
    return {**shared_model(_MODEL_DEFAULTS), **model}
