"""The manifest ``DIR/ensemble.json`` of an ensemble folder: writing, reading, resuming.

Manifest (``format = "metachron-ensemble"``, ``format_version = 1``): a JSON object holding
the ensemble's parameters (:meth:`~metachron.ensemble.spec.EnsembleSpec.parameters`:
``model``, every :class:`~metachron.params.ModelParams` field except the per-sample
``n_flagella``, ``bc`` and ``seed``; ``master_seed``, ``n_flagella`` (list), ``bcs`` (list),
``samples``, ``t_max``, ``scheme``, ``dt``, ``analysis``, the online-analysis and convergence
settings; an ensemble over carpets also ``lattice`` and ``shapes``, ``"RxC"``, with
``n_flagella`` empty), ``metachron_version`` and ``manifest_hash``
(:meth:`~metachron.ensemble.spec.EnsembleSpec.manifest_hash`). A rerun into the same folder
must have the same parameters: it then resumes; a manifest written before a model field
existed reads that field as its default.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from metachron import __version__
from metachron.ensemble.spec import (
    SAMPLES_DIRNAME,
    AnalysisSettings,
    EnsembleSpec,
    shared_model,
)
from metachron.errors import MetachronError
from metachron.io import atomic_path
from metachron.params import ModelParams

MANIFEST_NAME = "ensemble.json"
MANIFEST_FORMAT = "metachron-ensemble"
MANIFEST_FORMAT_VERSION = 1


def manifest(spec: EnsembleSpec) -> dict[str, Any]:
    """The manifest object written to ``DIR/ensemble.json``."""
    return {
        "format": MANIFEST_FORMAT,
        "format_version": MANIFEST_FORMAT_VERSION,
        **spec.parameters(),
        "manifest_hash": spec.manifest_hash(),
        "metachron_version": __version__,
    }


def spec_from_manifest(data: Mapping[str, Any]) -> EnsembleSpec:
    """Rebuild a spec from a manifest object (raises :class:`MetachronError` if foreign)."""
    if not isinstance(data, Mapping) or data.get("format") != MANIFEST_FORMAT:
        raise MetachronError(
            f"not a metachron ensemble manifest (format != {MANIFEST_FORMAT!r})"
        )
    try:
        return EnsembleSpec(
            n_flagella=tuple(data["n_flagella"]), bcs=tuple(data["bcs"]),
            samples=data["samples"], master_seed=data["master_seed"],
            model=ModelParams(**data["model"]), t_max=data["t_max"],
            scheme=data["scheme"], dt=data["dt"], analysis=AnalysisSettings(**data["analysis"]),
            lattice=data.get("lattice", "chain"), shapes=tuple(data.get("shapes", ())),
        )
    except (KeyError, TypeError) as exc:
        raise MetachronError(f"ensemble manifest is incomplete or malformed: {exc}") from exc


def read_manifest_data(out_dir: str | Path, name: str = MANIFEST_NAME,
                       kind: str = "ensemble") -> Any:
    """The parsed JSON of the manifest ``DIR/name`` of a resumable folder (an ensemble's or a
    sweep's), or a one-line :class:`~metachron.errors.MetachronError`."""
    path = Path(out_dir) / name
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise MetachronError(f"{str(out_dir)!r} holds no {kind} ({name} missing)") from None
    except (OSError, ValueError) as exc:
        raise MetachronError(f"cannot read {str(path)!r}: {exc}") from exc


def read_manifest(out_dir: str | Path) -> EnsembleSpec:
    """The spec of the ensemble in ``out_dir`` (from ``DIR/ensemble.json``)."""
    return spec_from_manifest(read_manifest_data(out_dir))


def _differences(old: Mapping[str, Any], new: Mapping[str, Any], prefix: str = "") -> list[str]:
    out: list[str] = []
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key), new.get(key)
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            out += _differences(a, b, f"{prefix}{key}.")
        elif a != b:
            out.append(f"{prefix}{key}: {a!r} there, {b!r} now")
    return out


def prepare_manifest_folder(
    out_dir: str | Path,
    new: Mapping[str, Any],
    *,
    name: str,
    fmt: str,
    kind: str,
    contents: tuple[str, str],
    normalize: Callable[[dict[str, Any]], dict[str, Any]] | None = None,
) -> None:
    """Create ``out_dir`` with the manifest ``new``, or check that it holds the same run.

    The one rule of every resumable folder (ensembles, sweeps): a manifest ``name`` of format
    ``fmt`` that must equal ``new`` (but for version and hash) to resume; no manifest while
    the results folder ``contents = (dirname, what)`` is not empty is refused.

    Raises
    ------
    MetachronError
        If ``out_dir`` holds a ``kind`` with other parameters, an unreadable manifest, or
        results without a manifest. Nothing is written in that case.
    """
    out = Path(out_dir)
    path = out / name
    if out.exists() and not out.is_dir():
        raise MetachronError(f"--out {str(out)!r} exists and is not a directory")
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise MetachronError(f"cannot read the manifest {str(path)!r}: {exc}; "
                                 "choose another --out") from exc
        if not isinstance(old, dict) or old.get("format") != fmt:
            raise MetachronError(f"{str(path)!r} is not a metachron {kind} manifest")
        if normalize is not None:
            old = normalize(old)
        skip = ("metachron_version", "manifest_hash")
        diff = _differences({k: v for k, v in old.items() if k not in skip},
                            {k: v for k, v in new.items() if k not in skip})
        if diff:
            raise MetachronError(
                f"{str(out)!r} holds {'an' if kind[0] in 'aeiou' else 'a'} {kind} with other "
                "parameters (" + "; ".join(diff[:6]) + "); nothing was changed: choose another "
                f"--out, or rerun with that {kind}'s parameters to resume it"
            )
        return
    dirname, what = contents
    if (out / dirname).exists() and any((out / dirname).iterdir()):
        raise MetachronError(f"{str(out)!r} holds {what} but no {name}; choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(new, indent=2, sort_keys=True) + "\n")


def _shared_model_of(old: dict[str, Any]) -> dict[str, Any]:
    if isinstance(old.get("model"), Mapping):
        old["model"] = shared_model(old["model"])
    return old


def prepare_directory(spec: EnsembleSpec, out_dir: str | Path) -> None:
    """Create ``out_dir`` with the ensemble's manifest, or check that it holds the same
    ensemble (:func:`prepare_manifest_folder`)."""
    prepare_manifest_folder(out_dir, manifest(spec), name=MANIFEST_NAME, fmt=MANIFEST_FORMAT,
                            kind="ensemble", contents=(SAMPLES_DIRNAME, "sample files"),
                            normalize=_shared_model_of)
