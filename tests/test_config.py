"""Run configuration: TOML files ([model], [run]) and RunSettings validation."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from metachron.config import RunSettings, load_config
from metachron.errors import ParameterError
from metachron.params import ModelParams


def toml(tmp_path: Path, text: str | bytes) -> Path:
    path = tmp_path / "config.toml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


def test_load_config_valid(tmp_path: Path) -> None:
    path = toml(tmp_path, '[model]\nn_flagella = 10\nbc = "open"\neps = 0.3\n'
                          '[run]\nt_end = 50.0\nscheme = "paper"\ndt = 1e-5\n')
    model, run = load_config(path)
    assert model == {"n_flagella": 10, "bc": "open", "eps": 0.3}
    assert run == {"t_end": 50.0, "scheme": "paper", "dt": 1e-5}
    params = ModelParams.from_dict(model)
    settings = RunSettings(**run)
    assert (params.n_flagella, params.eps, settings.resolved_dt) == (10, 0.3, 1e-5)


def test_empty_config_gives_defaults(tmp_path: Path) -> None:
    model, run = load_config(toml(tmp_path, ""))
    assert (model, run) == ({}, {})
    assert ModelParams.from_dict(model) == ModelParams()
    assert RunSettings(**run) == RunSettings()


@pytest.mark.parametrize(("text", "name", "fragment"), [
    ("[model]\nepsilon = 0.3\n", "[model].epsilon", "unknown key"),
    ("[run]\nt_final = 3.0\n", "[run].t_final", "unknown key"),
    ("[run]\nresume = true\n", "[run].resume", "unknown key"),
    ("[solver]\ndt = 1\n", "--config", "unknown table [solver]"),
    ("[model\n", "--config", "valid TOML"),
    ("[model]\neps = \n", "--config", "valid TOML"),
    ("[model]\neps = 0.1\neps = 0.2\n", "--config", "valid TOML"),
])
def test_bad_config_files(tmp_path: Path, text: str, name: str, fragment: str) -> None:
    with pytest.raises(ParameterError) as info:
        load_config(toml(tmp_path, text))
    assert info.value.name == name
    assert fragment in str(info.value)


def test_missing_and_undecodable_files(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="does not exist") as info:
        load_config(tmp_path / "nope.toml")
    assert info.value.name == "--config"
    assert "nope.toml" in str(info.value)
    with pytest.raises(ParameterError, match="valid TOML"):
        load_config(toml(tmp_path, b"[model]\nbc = \"\xff\xfe\"\n"))
    with pytest.raises(ParameterError):
        load_config(tmp_path)  # a directory


@pytest.mark.parametrize("text", ["model = 3\n", 'run = "fast"\n', "model = [1, 2]\n"])
def test_tables_that_are_not_tables(tmp_path: Path, text: str) -> None:
    with pytest.raises(ParameterError) as info:
        load_config(toml(tmp_path, text))
    assert info.value.name == "--config"


def test_config_values_validated_by_the_models(tmp_path: Path) -> None:
    model, run = load_config(toml(tmp_path, '[model]\neps = 0.6\n[run]\nscheme = ["sbdf2"]\n'))
    with pytest.raises(ParameterError, match=r"eps = 0\.6"):
        ModelParams.from_dict(model)
    with pytest.raises(ParameterError) as info:
        RunSettings(**run)
    assert info.value.name == "scheme"


BAD_SETTINGS: list[tuple[str, Any]] = [
    ("t_end", 0.0), ("t_end", -1.0), ("t_end", math.nan), ("t_end", math.inf),
    ("t_end", None), ("t_end", "10"), ("t_end", True),
    ("dt", 0.0), ("dt", -1e-3), ("dt", math.nan), ("dt", "1e-3"), ("dt", False),
    ("record_every", 0.0), ("record_every", math.inf), ("record_every", "0.05"),
    ("checkpoint_every", -1.0), ("checkpoint_every", math.nan), ("checkpoint_every", True),
    ("scheme", "rk4"), ("scheme", ""), ("scheme", 3),
]


@pytest.mark.parametrize(("name", "value"), BAD_SETTINGS)
def test_bad_run_settings(name: str, value: Any) -> None:
    with pytest.raises(ParameterError) as info:
        RunSettings(**{name: value})
    assert info.value.name == name
    assert str(info.value).startswith(f"{name} = {value!r} is not allowed: ")


def test_run_settings_defaults_and_resolved_dt() -> None:
    s = RunSettings()
    assert s.scheme == "sbdf2"
    assert s.dt is None
    assert s.resolved_dt == 2e-3
    assert RunSettings(scheme="paper").resolved_dt == 1e-5
    assert RunSettings(dt=4e-3).resolved_dt == 4e-3
    assert type(RunSettings(t_end=10).t_end) is float
