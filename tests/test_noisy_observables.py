"""Observables of noisy runs (metachron.observables.noisy) on data with known answers, and
`metachron analyze` on a real noisy simulation."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from _synthetic_runs import OMEGA, make_run
from metachron.angles import wrap_phase
from metachron.cli.main import main
from metachron.errors import ParameterError
from metachron.io import read_run, write_run
from metachron.observables import analyze
from metachron.observables.carpet_run import free_end_phases
from metachron.observables.noisy import (
    analyze_noisy,
    autocorrelation,
    beat_averaged_delays,
    correlation_length,
    instantaneous_labels,
    noisy_observables,
    order_parameter,
    phase_slip_rate,
    slip_counts,
    time_fractions,
)
from test_cli_simulate import run_cli as cli

NOISY_KEYS = {"time_fraction", "phase_slip_rate", "order_parameter", "correlation_length",
              "state", "state_share", "state_label", "twisted_share", "steady_state"}


def twisted_phases(n_flagella: int, winding: int, n_time: int, jitter: float,
                   rng: np.random.Generator) -> np.ndarray:
    """Phases of the twisted state ``n = winding`` (rotating frame), uniformly jittered."""
    return (2 * np.pi * winding * np.arange(n_flagella) / n_flagella
            + jitter * rng.uniform(-1, 1, (n_time, n_flagella)))


def delays_of(theta: np.ndarray) -> np.ndarray:
    """The ring's delays ``wrap(theta_{j+1} - theta_j) / omega``."""
    return wrap_phase(np.roll(theta, -1, axis=1) - theta) / OMEGA


# -- time fraction and state ---------------------------------------------------------------


def test_ring_time_fraction_is_exact() -> None:
    # 600 samples in n = 1, then 400 in n = -1 (phases jittered by up to 0.1 rad: every
    # wrapped difference stays far from pi, so n(t) is exactly the built one)
    rng = np.random.default_rng(3)
    theta = np.vstack([twisted_phases(12, 1, 600, 0.1, rng),
                       twisted_phases(12, -1, 400, 0.1, rng)])
    tau, times = delays_of(theta), 0.05 * np.arange(theta.shape[0])
    phases = {"theta_times": times, "theta": theta}
    obs = noisy_observables(times, tau, OMEGA, "periodic", t_burn=0.0, burn_in=0.0, **phases)
    assert obs.time_fraction == {"n=-1": 0.4, "n=1": 0.6}
    assert (obs.state, obs.state_label, obs.state_share) == ("metachronal", "n=1", 0.6)
    assert obs.twisted_share == 1.0
    # the two n = 1 -> -1 switches are not slips: each pair moves by 2 pi (-2/12) only
    assert obs.slips == 0
    # leaving out the first 200 samples (t < 10): 400 and 400, a tie goes to the first key
    late = noisy_observables(times, tau, OMEGA, "periodic", t_burn=10.0, burn_in=10.0,
                             **phases)
    assert late.time_fraction == {"n=-1": 0.5, "n=1": 0.5}
    assert (late.state_label, late.samples, late.t_start) == ("n=-1", 800, 10.0)


def test_chain_chevron_positions_are_exact() -> None:
    # open chain of 9 pairs: 300 samples of a chevron whose second domain starts at pair 4,
    # 200 at pair 6, 500 of one positive domain
    def chevron(start: int) -> np.ndarray:
        return np.where(np.arange(1, 10) < start, 0.05, -0.05)

    tau = np.vstack([np.tile(chevron(4), (300, 1)), np.tile(chevron(6), (200, 1)),
                     np.full((500, 9), 0.05)])
    assert instantaneous_labels(tau[[0, 300, 999]], OMEGA, "open") == [
        "chevron@4", "chevron@6", "metachronal"]
    assert time_fractions(instantaneous_labels(tau, OMEGA, "open")) == {
        "metachronal": 0.5, "chevron@4": 0.3, "chevron@6": 0.2}
    # noisy_observables classifies the beat-averaged delays: two moving averages of
    # round(T / 0.1) = 12 samples lose 11 samples at each end, and each switch is blurred
    # symmetrically (its label changes within a sample of the switch)
    times = 0.1 * np.arange(1000)
    obs = noisy_observables(times, tau, OMEGA, "open", t_burn=0.0, burn_in=0.0,
                            theta_times=times, theta=np.zeros((1000, 10)))
    assert obs.samples == 1000 - 22
    assert obs.time_fraction == pytest.approx(
        {"metachronal": 489 / 978, "chevron@4": 289 / 978, "chevron@6": 200 / 978},
        abs=1.01 / 978)
    assert (obs.state, obs.twisted_share, obs.order_parameter) == ("metachronal", None, 1.0)


def test_beat_average_of_a_pair_jittering_about_antiphase() -> None:
    # psi alternating between pi - 0.05 and -pi + 0.05 (a pair near antiphase) averages to
    # pi, not to 0: the phases are unwrapped in time before the average
    times = 0.1 * np.arange(200)
    psi = np.where(np.arange(200) % 2 == 0, np.pi - 0.05, -np.pi + 0.05)[:, None]
    smooth = beat_averaged_delays(times, psi / OMEGA, OMEGA) * OMEGA
    inner = smooth[np.isfinite(smooth[:, 0]), 0]
    assert np.abs(np.abs(inner) - np.pi).max() < 0.01


# -- phase slips ------------------------------------------------------------------------------


def test_pair_slip_count_and_rate_are_exact() -> None:
    # psi advances by 3.5 turns: three 2 pi slips; the rate is 3 per pair per duration
    times = np.linspace(0.0, 70.0, 7001)
    psi = wrap_phase(7 * np.pi * times / 70.0)[:, None]
    assert slip_counts(psi).tolist() == [3]
    assert phase_slip_rate(times, psi) == 3 / 70.0


def test_slips_either_way_and_jitter_about_pi() -> None:
    # up to 4.5 pi (slips at 2 pi and 4 pi), then down to -0.5 pi (slips at 2 pi and 0 from
    # the reference 4 pi): four; a pair jittering about pi (wrapped: crossing it 40 times)
    # has none
    up, down = np.linspace(0, 4.5 * np.pi, 500), np.linspace(4.5 * np.pi, -0.5 * np.pi, 500)
    jitter = np.pi + 0.5 * np.sin(np.linspace(0, 40 * np.pi, 1000))
    psi = wrap_phase(np.column_stack([np.concatenate([up, down]), jitter]))
    assert np.sum(np.abs(np.diff(psi[:, 1])) > np.pi) == 40
    assert slip_counts(psi).tolist() == [4, 0]


def test_drifting_pair_run_file_has_known_slips() -> None:
    # h_2(t) = beat(t + v t): the free-end phase difference advances by omega v per unit
    # time, so from the first to the last phase sample after t_burn the number of slips is
    # floor(omega v (t_last - t_first) / 2 pi)
    dt, t_end, v = 0.05, 40.0, 0.085
    time = np.arange(0.0, t_end + dt / 2, dt)
    ds = make_run(np.column_stack([np.zeros_like(time), v * time]), t_end=t_end,
                  record_every=dt)
    result = analyze(ds, omega=OMEGA)
    obs = analyze_noisy(ds, result.delays["time"].values, result.delays.values, OMEGA,
                        burn_in=5.0)
    centres, _ = free_end_phases(ds["h"].values[:, :, -1], time, OMEGA)
    span = centres[-1] - centres[centres >= 5.0][0]
    turns = OMEGA * v * span / (2 * np.pi)
    assert 0.2 < turns % 1 < 0.8  # the count is not at a boundary
    assert obs.slips == math.floor(turns) == 2
    assert obs.phase_slip_rate == pytest.approx(obs.slips / span, rel=1e-12)
    assert math.isnan(obs.correlation_length)  # one pair: no length along the array


# -- order parameter ----------------------------------------------------------------------


def test_order_parameter_of_splay_and_in_phase() -> None:
    t = np.linspace(0, 20, 401)[:, None]
    splay = OMEGA * t + 2 * np.pi * 3 * np.arange(12) / 12
    assert order_parameter(splay) == pytest.approx(0.0, abs=1e-14)
    assert order_parameter(OMEGA * t + 0.7 + 0 * splay) == pytest.approx(1.0, abs=1e-14)
    # two antiphase halves for the 200 samples t < 10, in phase for the other 201
    halves = np.where(np.arange(12) < 6, 0.0, np.pi) * (t < 10)
    assert order_parameter(OMEGA * t + halves) == pytest.approx(201 / 401, abs=1e-14)


def test_order_parameter_of_a_metachronal_run_file() -> None:
    # free-end phases of the twisted state n = 2 of a ring of 12: a splay, R = 0 (the
    # demodulation errs by ~4e-7 rad)
    n = 12
    ds = make_run(2 * np.pi * 2 * np.arange(n) / (OMEGA * n), t_end=20.0, record_every=0.04,
                  bc="periodic")
    result = analyze(ds)
    obs = analyze_noisy(ds, result.delays["time"].values, result.delays.values, result.omega)
    assert obs.order_parameter < 1e-5
    assert obs.time_fraction == {"n=2": 1.0}
    assert (obs.state, obs.slips) == ("metachronal", 0)


# -- correlation length ---------------------------------------------------------------------


def test_correlation_length_of_exponentially_correlated_delays() -> None:
    # stationary AR(1) along an open chain: corr(tau_j, tau_{j+r}) = exp(-r / 4.5);
    # 2000 pairs x 100 samples: the estimate is within 5 % (sampling error ~2 %, the
    # subtracted spatial mean biases it by ~2 xi / 2000)
    xi, n_pairs, n_time = 4.5, 2000, 100
    rho = math.exp(-1 / xi)
    rng = np.random.default_rng(11)
    kicks = rng.standard_normal((n_time, n_pairs))
    tau = np.empty_like(kicks)
    tau[:, 0] = kicks[:, 0]
    for j in range(1, n_pairs):
        tau[:, j] = rho * tau[:, j - 1] + math.sqrt(1 - rho**2) * kicks[:, j]
    assert correlation_length(0.01 * tau, "open") == pytest.approx(xi, rel=0.05)


def test_correlation_length_of_a_ring_cosine_is_exact() -> None:
    # tau_j = cos(2 pi j / N) on a ring: C(r) = cos(2 pi r / N) exactly, crossing 1/e at
    # r = N arccos(1/e) / 2 pi (linear interpolation errs by ~1e-4 lag)
    n = 1000
    tau = 0.02 * np.cos(2 * np.pi * np.arange(n) / n)[None, :]
    corr = autocorrelation(tau, "periodic")
    assert corr[[0, 250, 500]] == pytest.approx([1.0, 0.0, -1.0], abs=1e-12)
    expected = n * math.acos(math.exp(-1)) / (2 * math.pi)
    assert correlation_length(tau, "periodic") == pytest.approx(expected, abs=1e-3)


def test_correlation_length_undefined_for_uniform_delays() -> None:
    assert math.isnan(correlation_length(np.full((5, 8), 0.1), "periodic"))


# -- bad input -------------------------------------------------------------------------------


def test_bad_input_is_refused() -> None:
    ds = make_run(np.zeros(4), t_end=10.0, record_every=0.05, bc="periodic")
    result = analyze(ds)
    args = (ds, result.delays["time"].values, result.delays.values, result.omega)
    for burn in (-1.0, 10.0, math.nan):
        with pytest.raises(ParameterError, match="burn_in"):
            analyze_noisy(*args, burn_in=burn)
    with pytest.raises(ParameterError, match="bc"):
        instantaneous_labels(np.zeros((2, 3)), OMEGA, "ring")
    with pytest.raises(ParameterError, match="times"):
        phase_slip_rate([1.0], np.zeros((1, 2)))


# -- the command line on a real noisy simulation ------------------------------------------------


@pytest.fixture(scope="module")
def noisy_ring(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("noisy") / "ring.nc"
    assert main(["simulate", "--n-flagella", "6", "--noise", "0.01", "--t-end", "40",
                 "--dt", "4e-3", "--seed", "1", "--out", str(path), "--no-progress"]) == 0
    return path


def test_analyze_a_noisy_simulation(noisy_ring: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = cli(["analyze", str(noisy_ring), "--json"], capsys)
    assert rc == 0
    report = json.loads(out)
    assert set(report) >= NOISY_KEYS
    assert report["noise"] == 0.01
    # weak noise on a ring of 6 (seed 1): the in-phase state all the time, no slip, order
    # parameter near 1 (the phases jitter by ~0.05 rad)
    assert report["time_fraction"] == {"n=0": 1.0}
    assert (report["state"], report["state_share"], report["slips"]) == ("in-phase", 1.0, 0)
    assert report["phase_slip_rate"] == 0.0
    assert 0.99 < report["order_parameter"] <= 1.0
    assert report["noisy_t_start"] == pytest.approx(10.0, abs=0.05)  # burn-in: a quarter
    # the same numbers as the library on the same file
    ds = read_run(noisy_ring)
    result = analyze(ds)
    obs = analyze_noisy(ds, result.delays["time"].values, result.delays.values, result.omega)
    assert report["order_parameter"] == obs.order_parameter
    assert report["correlation_length"] == obs.correlation_length
    assert report["steady_state"] == result.state
    rc, out, _ = cli(["analyze", str(noisy_ring)], capsys)
    assert rc == 0
    assert "time fraction    n=0 1.000" in out


def test_noisy_observables_on_request(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    n = 12
    path = tmp_path / "ring.nc"
    write_run(make_run(2 * np.pi * np.arange(n) / (OMEGA * n), t_end=20.0, record_every=0.04,
                       bc="periodic"), path)
    rc, out, _ = cli(["analyze", str(path), "--json"], capsys)
    assert rc == 0
    assert not set(json.loads(out)) & {"time_fraction", "steady_state"}
    rc, out, _ = cli(["analyze", str(path), "--json", "--noisy", "--burn-in", "2"], capsys)
    report = json.loads(out)
    assert report["time_fraction"] == {"n=1": 1.0}
    assert report["burn_in"] == 2.0
    assert report["state"] == report["steady_state"] == "metachronal"


@pytest.mark.parametrize(("extra", "message"), [
    (["--noisy", "--burn-in", "25"], "burn_in"),
    (["--burn-in", "2"], "--burn-in"),
])
def test_bad_burn_in_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                extra: list[str], message: str) -> None:
    path, delays = tmp_path / "ring.nc", tmp_path / "delays.nc"
    write_run(make_run(np.zeros(4), t_end=20.0, record_every=0.04, bc="periodic"), path)
    rc, out, err = cli(["analyze", str(path), "--json", "--delays-out", str(delays), *extra],
                       capsys)
    assert rc != 0
    assert out == ""
    assert message in err
    assert len(err.strip().splitlines()) == 1
    assert not delays.exists()
