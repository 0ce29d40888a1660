"""Every model field reaches every ensemble sample and the manifest (longer-range coupling)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from metachron.cli.ensemble import spec_from_args
from metachron.cli.main import build_parser
from metachron.ensemble import AnalysisSettings, EnsembleSpec, prepare_directory, simulate_sample
from metachron.ensemble.manifest import manifest
from metachron.ensemble.spec import PER_SAMPLE_FIELDS, SHARED_MODEL_FIELDS
from metachron.errors import MetachronError, ParameterError
from metachron.model import ArrayModel
from metachron.observables import beat_frequency
from metachron.params import ModelParams
from metachron.simulate import simulate

#: A valid non-default value of every shared model field (a ring of 10 allows R <= 5).
NON_DEFAULT: dict[str, Any] = {"c": 1.2, "eps": 0.3, "length": 9.0, "dx": 0.1,
                               "amplitude": 1e-6, "coupling_range": 3, "coupling_decay": 2.0,
                               "noise": 1e-4, "freq_spread": 0.05, "asymmetry": 0.2}


def test_shared_fields_are_every_model_field_but_the_per_sample_ones() -> None:
    names = [f.name for f in dataclasses.fields(ModelParams)]
    assert set(SHARED_MODEL_FIELDS) == set(names) - set(PER_SAMPLE_FIELDS)
    assert set(NON_DEFAULT) == set(SHARED_MODEL_FIELDS)  # a new field must be added here too


@pytest.mark.parametrize("name", SHARED_MODEL_FIELDS)
def test_every_shared_field_reaches_the_samples_and_the_hash(name: str) -> None:
    base = EnsembleSpec(n_flagella=(10,), bcs=("periodic",), samples=2, model=ModelParams(eps=0.2))
    other = dataclasses.replace(base, model=base.model.replace(**{name: NON_DEFAULT[name]}))
    assert getattr(base.model, name) != NON_DEFAULT[name]
    for s in other.sample_specs():
        assert getattr(s.params, name) == NON_DEFAULT[name]
        assert (s.params.n_flagella, s.params.seed) == (10, s.seed)
    assert other.parameters()["model"][name] == NON_DEFAULT[name]
    assert other.manifest_hash() != base.manifest_hash()


def test_manifest_hash_of_range_3_differs_from_range_1() -> None:
    r1 = EnsembleSpec(n_flagella=(10,), samples=2, model=ModelParams(eps=0.2))
    r3 = EnsembleSpec(n_flagella=(10,), samples=2, model=ModelParams(eps=0.2, coupling_range=3))
    assert r1.manifest_hash() != r3.manifest_hash()
    assert manifest(r3)["model"]["coupling_range"] == 3
    assert manifest(r1)["model"]["coupling_range"] == 1
    # ensembles made before the coupling fields keep their hash (the landed R = 1 value)
    assert EnsembleSpec(n_flagella=(10,), samples=2).manifest_hash() == "628bf33fab570b61"


def test_manifest_without_the_coupling_fields_resumes_and_reads_them_as_defaults(
    tmp_path: Path,
) -> None:
    spec = EnsembleSpec(n_flagella=(4,), samples=1, t_max=8.0)
    prepare_directory(spec, tmp_path)
    path = tmp_path / "ensemble.json"
    old = json.loads(path.read_text())
    for key in ("coupling_range", "coupling_decay"):
        del old["model"][key]
    path.write_text(json.dumps(old))
    prepare_directory(spec, tmp_path)  # same ensemble: accepted
    longer = dataclasses.replace(spec, model=spec.model.replace(coupling_range=2, eps=0.2))
    with pytest.raises(MetachronError, match=r"model\.coupling_range: 1 there, 2 now"):
        prepare_directory(longer, tmp_path)


def _cli_spec(*extra: str) -> EnsembleSpec:
    args = build_parser().parse_args(["ensemble", "--n-flagella", "10", "--samples", "1",
                                      "--out", "unused", *extra])
    return spec_from_args(args)


def test_ensemble_cli_takes_the_coupling_flags() -> None:
    spec = _cli_spec("--eps", "0.2", "--coupling-range", "3", "--coupling-decay", "1.5")
    params = spec.sample_specs()[0].params
    assert (params.coupling_range, params.coupling_decay, params.eps) == (3, 1.5, 0.2)
    assert _cli_spec().model.coupling_range == 1


@pytest.mark.parametrize(("flags", "name"), [
    (("--coupling-range", "6"), "coupling_range"),  # > N_c // 2 for N_c = 10
    (("--coupling-decay", "-1"), "coupling_decay"),
    (("--coupling-range", "3", "--eps", "0.3"), "eps"),  # 1 / lambda_max = 3/11 < 0.3
])
def test_ensemble_cli_refuses_bad_coupling(flags: tuple[str, ...], name: str) -> None:
    with pytest.raises(ParameterError, match=name):
        _cli_spec(*flags)


def test_in_phase_ring_with_range_3_beats_at_the_rescaled_isolated_frequency() -> None:
    """Eq. 1 in phase on a ring: ``(1 - eps lambda_0) dh/dt = N(h)``, lambda_0 = 2 sum r^-p.

    With R = 3, p = 1, eps = 0.2: ``1 - eps lambda_0 = 1 - 0.2 * 2 * (1 + 1/2 + 1/3) = 4/15``,
    so the ring beats at ``omega_iso / (4/15)``. The isolated flagellum run with the step
    ``dt / (4/15)`` is the same discrete map in rescaled time (same frames, same omega fit), so
    the agreement is round-off: asserted to 1e-9 relative (measured 2e-11). The same isolated
    flagellum run with the ring's own dt differs by 4e-6 (the scheme's O(dt^2) frequency error)
    and R = 1 would give 1 / (1 - 0.4): both far outside the tolerance.
    """
    gain = 1.0 / (1.0 - 0.2 * 2 * (1 + 1 / 2 + 1 / 3))
    dt, record, t_end = 1e-3, 0.02, 24.0
    iso = ModelParams(n_flagella=1, bc="open", eps=0.0)
    isolated = simulate(iso, t_end * gain, dt=dt * gain, record_every=record * gain,
                        initial_state=ArrayModel(iso).initial_condition(np.zeros(1)))
    frames = 301  # the ensemble's buffer: buffer_time / record_every + 1
    omega_iso = beat_frequency(isolated.h[-frames:], record * gain)
    expected = omega_iso * gain
    assert abs(omega_iso - 1.117935) < 1e-5  # the isolated flagellum's beat (phase-reduce)

    ring = ModelParams(n_flagella=10, bc="periodic", eps=0.2, coupling_range=3,
                       coupling_decay=1.0)
    run = simulate(ring, t_end, dt=dt, record_every=record,
                   initial_state=ArrayModel(ring).initial_condition(np.zeros(10)))
    omega_sim = beat_frequency(run.h[-frames:], record)
    assert omega_sim == pytest.approx(expected, rel=1e-9)

    spec = _cli_spec("--eps", "0.2", "--coupling-range", "3", "--coupling-decay", "1",
                     "--dt", "1e-3", "--t-max", "24", "--no-stop")
    assert spec.analysis == AnalysisSettings(stop_on_convergence=False)
    sample = simulate_sample(spec.sample_specs()[0], initial_phases=np.zeros(10)).dataset
    assert sample.attrs["state"] == "in-phase"
    assert sample.attrs["coupling_range"] == 3
    assert sample.attrs["omega"] == pytest.approx(expected, rel=1e-9)
