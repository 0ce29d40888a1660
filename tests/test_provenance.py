"""Provenance: the git commit of a checkout, and nothing (never an error) elsewhere."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from metachron import __version__
from metachron.params import ModelParams
from metachron.provenance import checkout_commit, git_commit, provenance
from metachron.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]
HAS_GIT = shutil.which("git") is not None and (ROOT / ".git").exists()


@pytest.mark.skipif(not HAS_GIT, reason="needs git and a git checkout")
def test_checkout_commit_is_head() -> None:
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                          text=True, check=True).stdout.strip()
    commit = checkout_commit(ROOT)
    assert len(head) == 40
    assert commit in (head, f"{head}-dirty")


def test_no_checkout_gives_empty(tmp_path: Path) -> None:
    assert checkout_commit(tmp_path) == ""
    (tmp_path / ".git").write_text("gitdir: /nonexistent\n")  # a broken checkout
    assert checkout_commit(tmp_path) == ""
    assert checkout_commit(tmp_path / "missing" / "dir") == ""


@pytest.mark.skipif(not HAS_GIT, reason="needs a git checkout")
def test_no_git_binary_gives_empty(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PATH", "")
    assert checkout_commit(ROOT) == ""


def test_run_file_records_version_and_commit() -> None:
    attrs = simulate(ModelParams(n_flagella=3, seed=1), 0.02, dt=4e-3,
                     record_every=4e-3).to_dataset().attrs
    assert attrs["metachron_version"] == __version__
    assert attrs["git_commit"] == git_commit()
    assert provenance() == {"metachron_version": __version__, "git_commit": git_commit()}


def test_ensemble_samples_carry_the_commit() -> None:
    from metachron.ensemble import EnsembleSpec, compute_sample
    from metachron.ensemble.samplefile import identity_attrs

    spec = EnsembleSpec(n_flagella=(4,), samples=1, master_seed=1, t_max=2.0).sample_specs()[0]
    ds = compute_sample(spec)
    assert ds.attrs["git_commit"] == git_commit()
    assert "git_commit" not in identity_attrs(spec)  # another commit's samples still resume
