"""Docstrings that state facts about the code: the modules they cite exist, the run file
holds the attributes io.py lists, coarse_frequency ignores what it says it ignores."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import numpy as np
import pytest

import metachron.io
from metachron.errors import MetachronError
from metachron.observables.frequency import coarse_frequency
from metachron.params import ModelParams
from metachron.simulate import simulate

SRC = Path(__file__).resolve().parents[1] / "src" / "metachron"


def test_every_cited_module_exists() -> None:
    missing = []
    for path in sorted(SRC.rglob("*.py")):
        for name in re.findall(r":mod:`~?(metachron[\w.]*)`", path.read_text()):
            try:
                importlib.import_module(name)
            except ImportError:
                missing.append((path.name, name))
    assert missing == []


def test_run_file_attributes_are_the_documented_ones() -> None:
    doc = metachron.io.__doc__ or ""
    bullet = doc[doc.index("* attributes:"):doc.index("Checkpoints")]
    documented = set(re.findall(r"``(\w+)``", bullet)) | set(ModelParams().to_dict())
    ds = simulate(ModelParams(n_flagella=2, bc="open"), 0.02, dt=2e-3,
                  record_every=1e-2).to_dataset()
    assert set(ds.attrs) == documented
    assert "created" not in ds.attrs


def test_coarse_frequency_ignores_peaks_below_two_cycles_per_record() -> None:
    n, dt = 400, 0.05
    t = np.arange(n) * dt
    record = n * dt
    for cycles in (2.5, 6.0):
        omega = 2 * np.pi * cycles / record
        assert coarse_frequency(np.sin(omega * t), dt) == pytest.approx(omega, rel=0.05)
    # 1.0 and 1.5 cycles per record: the spectrum below two cycles is dropped, so what is
    # found is the lowest bin kept, exactly two cycles per record (the peak's leakage)
    for cycles in (1.0, 1.5):
        got = coarse_frequency(np.sin(2 * np.pi * cycles / record * t), dt)
        assert got == pytest.approx(2 * np.pi * 2.0 / record, rel=1e-12)
    with pytest.raises(MetachronError, match="no beating"):
        coarse_frequency(np.ones(n), dt)
