"""Snapshot and kymograph figures, and the `metachron plot` command."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import TwoSlopeNorm

from _synthetic_runs import DX, LENGTH, OMEGA, make_run
from metachron.cli.main import main
from metachron.errors import ParameterError
from metachron.io import write_run
from metachron.observables import delays_dataarray
from metachron.plotting.array import array_figure

PERIOD = 2 * np.pi / OMEGA
N_FLAGELLA = 6


@pytest.fixture(scope="module")
def run():
    return make_run(0.03 * np.arange(N_FLAGELLA), t_end=8.0, record_every=0.05)


def test_snapshot_lines_start_at_the_hinge(run) -> None:
    fig = array_figure(run, snapshot=4.02, spacing=3.0)
    (ax,) = fig.axes
    lines = ax.get_lines()
    assert len(lines) == N_FLAGELLA
    frame = run["h"].sel(time=4.0)  # the nearest frame to 4.02
    for j, line in enumerate(lines, start=1):
        nu, xi = line.get_data()
        assert xi[0] == 0.0
        assert nu[0] == pytest.approx(3.0 * j)  # h = 0 at the hinged end
        assert xi[-1] == pytest.approx(LENGTH)
        assert len(xi) == round(LENGTH / DX) + 1
        np.testing.assert_allclose(nu[1:], 3.0 * j + frame.sel(flagellum=j).values)
    assert ax.get_title() == "t = 4"


def test_kymograph_is_centred_on_zero(run) -> None:
    delays = delays_dataarray(run, PERIOD)
    fig = array_figure(run, delays=delays)
    ax, bar_ax = fig.axes
    (mesh,) = ax.collections
    assert isinstance(mesh.norm, TwoSlopeNorm)
    assert mesh.norm.vcenter == 0.0
    assert mesh.norm.vmin == pytest.approx(-mesh.norm.vmax)
    assert mesh.get_cmap().name == "RdBu_r"
    assert bar_ax.get_ylabel() == r"$\tau_j(t)$"
    assert ax.get_xlabel() == "time t"


def test_both_panels_and_none(run) -> None:
    fig = array_figure(run, snapshot=2.0, delays=delays_dataarray(run, PERIOD))
    assert len(fig.axes) == 3  # snapshot, kymograph, colourbar
    with pytest.raises(ParameterError, match="panels"):
        array_figure(run)


@pytest.fixture
def run_file(run, tmp_path: Path) -> Path:
    path = tmp_path / "run.nc"
    write_run(run, path)
    return path


@pytest.mark.parametrize(("name", "magic"), [("fig.png", b"\x89PNG"), ("fig.pdf", b"%PDF")])
def test_cli_plot_writes_file(run_file: Path, tmp_path: Path, name: str, magic: bytes) -> None:
    out = tmp_path / name
    assert main(["plot", str(run_file), "--snapshot", "3", "--kymograph", "-o", str(out)]) == 0
    assert out.read_bytes()[:4] == magic
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["run.nc", name])


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--snapshot", "1", "-o", "fig.svg"], "--output"),
        (["-o", "fig.png"], "--snapshot/--kymograph"),
        (["--snapshot", "1", "--spacing", "0", "-o", "fig.png"], "--spacing"),
    ],
)
def test_cli_plot_bad_options(
    run_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], extra, message: str
) -> None:
    extra = [str(tmp_path / e) if e.startswith("fig.") else e for e in extra]
    assert main(["plot", str(run_file), *extra]) == 2
    err = capsys.readouterr().err
    assert message in err
    assert err.count("\n") == 1
    assert not list(tmp_path.glob("fig.*"))


def test_cli_plot_not_a_run_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.nc"
    bad.write_text("nope")
    out = tmp_path / "fig.png"
    assert main(["plot", str(bad), "--snapshot", "1", "-o", str(out)]) == 2
    assert "Traceback" not in capsys.readouterr().err
    assert not out.exists()
