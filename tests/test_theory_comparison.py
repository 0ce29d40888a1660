"""The weak-coupling theory against the simulations: the frequency formulas and harmonic weights
(metachron.phase.frequency), the linear stage (metachron.phase.linear_stage), and the drivers,
tables and report of metachron.reproduce.theory, on exact cases, a tiny synthetic summary and the
committed reproduction (docs/reproduction/summary.csv against docs/theory_data/*.csv)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from metachron.errors import ParameterError
from metachron.phase.continuum import collective_frequency
from metachron.phase.coupling_function import CouplingFunction
from metachron.phase.frequency import (
    TheoryInputs,
    beat_harmonic_weights,
    frequency_predictions,
    gain_frequency,
    weighted_gain_frequency,
)
from metachron.phase.linear_stage import LinearStage, linear_stage_phases
from metachron.phase.phase_model import run_phase_model_ensemble
from metachron.reproduce.theory import (
    _wave_velocity,
    frequency_table,
    limit_cycle_state,
    paper_numbers,
    periodic_states,
    phase_model_windings,
    sample_agreement,
    selection_table,
    theory_report,
)

OMEGA = 1.117935
EPS = 0.4
# a Gamma with a third harmonic: Gamma(0) = a_1 + a_3 = 1
GAMMA = CouplingFunction((0.0, 0.9, 0.0, 0.1), (0.0, -0.6, 0.0, -0.05))


def _theory(gamma: CouplingFunction = GAMMA) -> TheoryInputs:
    return TheoryInputs(omega=OMEGA, gamma=gamma, eps=EPS, weights_h0=(0.9, 0.0, 0.1),
                        weights_u0=(0.5, 0.0, 0.5))


def test_gain_formula_exact_values() -> None:
    # Eq. 8: the in-phase state beats at omega / (1 - 2 eps) = 5 omega at eps = 0.4
    assert gain_frequency(OMEGA, 0.0, EPS) == pytest.approx(5.0 * OMEGA, rel=1e-14)
    # N_c = 30, n = 1 by hand
    psi = 2 * math.pi / 30
    assert gain_frequency(OMEGA, psi, EPS) == pytest.approx(
        OMEGA / (1 - 0.8 * math.cos(psi)), rel=1e-14)
    assert gain_frequency(1.11794, psi, EPS) == pytest.approx(5.1404, abs=1e-4)
    # psi0 = pi/2: the coupling drops out of the first harmonic
    assert gain_frequency(OMEGA, math.pi / 2, EPS) == pytest.approx(OMEGA, rel=1e-14)


def test_weighted_gain_reduces_to_gain_and_to_resummed_gamma() -> None:
    psi = np.array([0.0, 0.3, 1.0, -1.2])
    assert np.allclose(weighted_gain_frequency(OMEGA, psi, EPS, [1.0]),
                       gain_frequency(OMEGA, psi, EPS), rtol=1e-14)
    # weights are normalised
    assert np.allclose(weighted_gain_frequency(OMEGA, psi, EPS, [2.0, 0.0, 2.0]),
                       weighted_gain_frequency(OMEGA, psi, EPS, [0.5, 0.0, 0.5]), rtol=1e-14)
    # Gamma's cosine coefficients: omega / (1 - eps [Gamma(psi) + Gamma(-psi)])
    resummed = OMEGA / (1 - EPS * (GAMMA(psi) + GAMMA(-psi)))
    assert np.allclose(weighted_gain_frequency(OMEGA, psi, EPS, GAMMA.cos_coeffs[1:]),
                       resummed, rtol=1e-13)
    # ... whose first order in eps is Eq. 46
    small = 1e-5
    diff = (weighted_gain_frequency(OMEGA, psi, small, GAMMA.cos_coeffs[1:])
            - collective_frequency(GAMMA, psi, small, OMEGA))
    # the second-order term of 1/(1 - x) = 1 + x + x^2 + ..., x = eps [Gamma(psi) + Gamma(-psi)]
    second = OMEGA * (small * (GAMMA(psi) + GAMMA(-psi))) ** 2
    assert diff == pytest.approx(second, rel=1e-3)
    with pytest.raises(ParameterError, match="weights"):
        weighted_gain_frequency(OMEGA, psi, EPS, [])


def test_weak_coupling_frequency_at_zero_is_one_point_eight_omega() -> None:
    pred = frequency_predictions(_theory(), [0.0])
    assert pred["omega_weak"].iloc[0] == pytest.approx(OMEGA * (1 + 2 * EPS), rel=1e-14)
    for col in ("omega_gain", "omega_gain_gamma", "omega_gain_h0", "omega_gain_u0"):
        assert pred[col].iloc[0] == pytest.approx(5 * OMEGA, rel=1e-13)


def test_beat_harmonic_weights_of_a_two_harmonic_cycle() -> None:
    m_pts, n_xi = 64, 5
    theta = 2 * np.pi * np.arange(m_pts) / m_pts
    f1 = np.linspace(1.0, 2.0, n_xi)
    f2 = np.linspace(0.0, 1.0, n_xi)
    w = np.full(n_xi, 0.3)
    h = np.outer(np.cos(theta), f1) + 0.5 * np.outer(np.sin(3 * theta), f2)
    p1, p3 = 0.25 * np.dot(f1**2, w), 0.0625 * np.dot(f2**2, w)
    weights = beat_harmonic_weights(h, w, 4)
    assert weights == pytest.approx([p1 / (p1 + p3), 0.0, p3 / (p1 + p3), 0.0], abs=1e-14)
    d = beat_harmonic_weights(h, w, 4, derivative=True)
    assert d[2] / d[0] == pytest.approx(9 * p3 / p1, rel=1e-12)
    with pytest.raises(ParameterError, match="states"):
        beat_harmonic_weights(h[:5], w, 4)


def test_limit_cycle_state_interpolates_exactly() -> None:
    m_pts = 32
    theta = 2 * np.pi * np.arange(m_pts) / m_pts
    f = np.array([1.0, -2.0, 0.5])
    cycle = np.outer(np.sin(theta + 0.3), f) + np.outer(np.cos(2 * theta), f**2)
    phases = np.array([0.1, 2.0, 5.5])
    expect = np.outer(np.sin(phases + 0.3), f) + np.outer(np.cos(2 * phases), f**2)
    assert np.allclose(limit_cycle_state(cycle, phases), expect, atol=1e-13)


def test_wave_velocity_of_a_travelling_crest() -> None:
    nf, n, big_omega = 30, 1, 5.13
    psi0 = 2 * math.pi * n / nf
    t = np.arange(0.0, 4.0, 0.01)
    h = np.cos(big_omega * t[:, None] + psi0 * np.arange(nf)[None, :])
    # Eq. 50, d = 1: toward -nu for psi0 > 0
    assert _wave_velocity(h, t, n, 1.0) == pytest.approx(-big_omega / psi0, rel=1e-10)


def _synthetic_summary() -> pd.DataFrame:
    base = {"status": "done", "converged": True, "bc": "periodic"}
    om1 = gain_frequency(OMEGA, 2 * math.pi / 30, EPS) * 0.999
    rows = [
        {"n_flagella": 10, "sample": k, "state": "in-phase", "omega": 5 * OMEGA, "tau_s": 0.0,
         "winding_number": 0} for k in range(4)
    ] + [
        # winding_number NaN for n = -1 (the summary's sentinel): n is recomputed from tau_s
        {"n_flagella": 30, "sample": 0, "state": "metachronal", "omega": om1,
         "tau_s": -2 * math.pi / (30 * om1), "winding_number": math.nan},
        {"n_flagella": 30, "sample": 1, "state": "metachronal", "omega": om1,
         "tau_s": 2 * math.pi / (30 * om1), "winding_number": 1},
        {"n_flagella": 30, "sample": 2, "state": "in-phase", "omega": 5 * OMEGA, "tau_s": 1e-6,
         "winding_number": 0},
        {"n_flagella": 30, "sample": 3, "state": "unsynchronized", "omega": 3.0, "tau_s": 0.1,
         "winding_number": 2},
        {"n_flagella": 30, "sample": 4, "state": "chevron", "omega": 5.0, "tau_s": 0.0,
         "winding_number": math.nan, "bc": "open"},
    ]
    return pd.DataFrame([{**base, **r} for r in rows])


def test_periodic_states_and_frequency_table() -> None:
    states = periodic_states(_synthetic_summary())
    assert len(states) == 7  # 4 + 3 in-phase/metachronal periodic rows
    got = states.set_index(["n_flagella", "sample"])["n"]
    assert got[(30, 0)] == -1
    assert got[(30, 1)] == 1
    assert got[(10, 0)] == 0
    table = frequency_table(states, _theory()).set_index(["n_flagella", "n"])
    # the synthetic omega is 0.999 x the gain formula: error 1/0.999 - 1
    assert table.loc[(30, 1), "err_gain"] == pytest.approx(1 / 0.999 - 1, rel=1e-10)
    assert table.loc[(30, -1), "count"] == 1
    assert table.loc[(10, 0), "err_gain"] == pytest.approx(0.0, abs=1e-14)
    assert table.loc[(10, 0), "err_weak"] == pytest.approx(1.8 / 5 - 1, rel=1e-12)


def test_selection_table_shares_stability_and_gaussian() -> None:
    summary = _synthetic_summary()
    states = periodic_states(summary)
    sinus = CouplingFunction.sinusoidal(1.0, -0.3 * math.pi)
    pm = pd.DataFrame({"n_flagella": [10] * 4 + [30] * 3, "sample": [0, 1, 2, 3, 0, 1, 2],
                       "winding": [0, 1, -2, 0, 1, 0, 3], "state": ["twisted"] * 6 + ["other"]})
    table = selection_table(states, summary, {"pm": pm}, _theory(sinus)).set_index("n_flagella")
    # -N_c/4 < n < N_c/4 for a sinusoidal Gamma: n = +-1, +-2 at N_c = 10; +-1..+-7 at 30
    assert table.loc[10, "stable_nonzero"] == 4
    assert table.loc[10, "max_stable_n"] == 2
    assert table.loc[30, "max_stable_n"] == 7
    assert table.loc[30, "sim_meta"] == 2
    assert table.loc[30, "sim_n"] == 3
    assert table.loc[30, "sim_unsync"] == 1
    assert table.loc[10, "pm_meta"] == 2
    assert table.loc[10, "pm_share"] == pytest.approx(0.5)
    assert table.loc[30, "pm_n"] == 2  # the "other" sample is left out
    assert table.loc[10, "pm_max_n"] == 2
    # Wilson interval of 2 of 4
    z = 1.959963984540054
    half = z * math.sqrt(0.25 / 4 + z * z / 64) / (1 + z * z / 4)
    assert table.loc[10, "pm_high"] - table.loc[10, "pm_low"] == pytest.approx(2 * half)
    assert math.isinf(table.loc[10, "sim_k"])  # every N_c = 10 sample has n = 0
    agree = sample_agreement(states, pm).set_index("n_flagella")
    assert agree.loc[10, "same"] == 2  # samples 0 and 3
    assert agree.loc[30, "pairs"] == 2  # sample 2 is not a twisted phase-model state
    assert agree.loc[30, "same"] == 0
    assert agree.loc[30, "mirror"] == 1  # sample 0: n = -1 against +1


def test_linear_stage_filter() -> None:
    stage = LinearStage(lam=0.5 + 1.4j, c_plus=0.001 + 0j, c_minus=0.0j, saturation=10.0,
                        eps=EPS)
    assert stage.growth_factor == pytest.approx(1e4)
    assert stage.t_saturation == pytest.approx(math.log(1e4) * 0.2 / 0.5)
    q = 2 * math.pi / 10
    assert stage.suppression(q) == pytest.approx(
        math.exp(0.5 * (1 / (1 - 0.8 * math.cos(q)) - 5) * stage.t_saturation))
    assert stage.suppression(0.0) == pytest.approx(1.0)
    theta = 2 * math.pi * 3 * np.arange(12) / 12
    out = linear_stage_phases(stage, theta)
    step = np.angle(np.exp(1j * (np.roll(out, -1) - out)))
    assert step == pytest.approx(np.full(12, 2 * math.pi * 3 / 12), abs=1e-12)
    mirror = LinearStage(lam=0.5 + 1.4j, c_plus=0j, c_minus=0.001 + 0j, saturation=10.0,
                         eps=EPS)
    out = linear_stage_phases(mirror, theta)
    step = np.angle(np.exp(1j * (np.roll(out, -1) - out)))
    assert step == pytest.approx(np.full(12, -2 * math.pi * 3 / 12), abs=1e-12)


def test_phase_model_windings_match_run_ensemble() -> None:
    theory = TheoryInputs(omega=1.1, gamma=CouplingFunction.sinusoidal(1.0, -0.3 * math.pi))
    mine = phase_model_windings(theory, 8, 6, seed=3, t_max=3000.0)
    ref = run_phase_model_ensemble(8, 6, theory.gamma, eps=0.4, omega=1.1, seed=3, t_max=3000.0)
    assert list(mine["winding"]) == list(ref["winding"].values)
    assert list(mine["state"]) == list(ref["state"].values)
    with pytest.raises(ParameterError, match="start"):
        phase_model_windings(theory, 8, 2, start="sideways")


def test_paper_numbers_ratio() -> None:
    paper = paper_numbers(_theory(), 5.5887).set_index("n")
    psi = 2 * math.pi * 2 / 50
    ratio = 0.2 / (1 - 0.8 * math.cos(psi))
    assert paper.loc[2, "ratio_to_sync"] == pytest.approx(ratio, rel=1e-14)
    assert paper.loc[2, "omega_gain_scaled_to_paper"] == pytest.approx(5.4 * ratio)
    assert paper.loc[2, "omega_gain_scaled_to_paper"] == pytest.approx(4.798, abs=1e-3)


def test_theory_report_writes_tables_and_figures(tmp_path: Path) -> None:
    summary = _synthetic_summary()
    pm = pd.DataFrame({"n_flagella": [10, 10, 30, 30], "sample": [0, 1, 0, 1],
                       "winding": [0, 1, 1, 0], "state": ["twisted"] * 4})
    path = theory_report(summary, _theory(), tmp_path, phase_models={"pm": pm})
    text = path.read_text()
    assert "## Frequencies per (N_c, n)" in text
    assert (tmp_path / "figures" / "theory_frequency.png").stat().st_size > 1000
    assert (tmp_path / "figures" / "theory_selection.png").exists()
    sel = pd.read_csv(tmp_path / "theory_data" / "selection.csv").set_index("n_flagella")
    assert sel.loc[10, "pm_meta"] == 1
    assert sel.loc[30, "sim_meta"] == 2


def _csv_text(frame: pd.DataFrame) -> str:
    text: str = frame.to_csv(index=False, float_format="%.10g")
    return text


def _same_table(got: list[str], want: list[str]) -> None:
    """Rows equal field by field: text exactly, numbers to 1e-8 relative.

    The phase reduction's omega and Gamma moved by <= 1e-13 relative when its right-hand side
    became the model's (issue 14); differences of nearby numbers in the tables amplify that to
    the 10th printed digit, far below anything the tables are read for.
    """
    assert len(got) == len(want)
    for row_got, row_want in zip(got, want, strict=True):
        fields_got, fields_want = row_got.split(","), row_want.split(",")
        assert len(fields_got) == len(fields_want)
        for a, b in zip(fields_got, fields_want, strict=True):
            try:
                x, y = float(a), float(b)
            except ValueError:
                assert a == b
                continue
            assert x == pytest.approx(y, rel=1e-8, abs=1e-12) or (math.isnan(x) and math.isnan(y))


def test_tables_from_the_committed_reproduction_match_docs_theory_data() -> None:
    # docs/theory_data/*.csv were written by benchmarks/theory_vs_simulation.py on the committed
    # ensemble; the tables that need only its summary and the phase reduction must come out
    # the same (the phase-model and twisted-start parts need long runs and are left out)
    from metachron.ensemble import read_summary
    from metachron.phase.reduction import phase_reduce

    root = Path(__file__).resolve().parents[1] / "docs"
    summary = read_summary(root / "reproduction" / "summary.csv")
    theory = TheoryInputs.from_reduction(phase_reduce())
    states = periodic_states(summary)
    sync = states[states["n"] == 0]["omega"]
    paper = paper_numbers(theory, float(sync.mean()))
    _same_table(_csv_text(paper).splitlines(),
                (root / "theory_data" / "paper.csv").read_text().splitlines())
    committed = (root / "theory_data" / "frequencies.csv").read_text().splitlines()
    ensemble_rows = [line for line in committed if line.startswith("ensemble,")]
    assert len(ensemble_rows) == 18
    got = _csv_text(frequency_table(states, theory)).splitlines()
    _same_table(got, committed[:1] + ensemble_rows)
    # the simulation's 13 columns of the selection table (no phase-model columns)
    sim = selection_table(states, summary, {}, theory)
    assert list(sim.columns)[-1] == "sim_k_err"
    want = [",".join(line.split(",")[:13])
            for line in (root / "theory_data" / "selection.csv").read_text().splitlines()]
    _same_table(_csv_text(sim).splitlines(), want)


def test_theory_imports_flow_one_way() -> None:
    # phase/ never imports reproduce/ or plotting/ (nor matplotlib); plotting never imports
    # reproduce
    import subprocess
    import sys

    code = ("import sys, metachron.phase.frequency, metachron.phase.linear_stage; "
            "a = sorted(m for m in sys.modules if m.split('.')[:2] in "
            "(['metachron', 'reproduce'], ['metachron', 'plotting']) or m == 'matplotlib'); "
            "import metachron.plotting.theory; "
            "b = sorted(m for m in sys.modules if m.startswith('metachron.reproduce')); "
            "print(a, b)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[] []"
