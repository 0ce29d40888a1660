"""Checkpoints and resumption: bit-identical continuation, atomic files, refused checkpoints."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from _samples import assert_same_sample
from metachron.errors import RunFileError
from metachron.io import (
    checkpoint_path_for,
    frame_log_path_for,
    read_checkpoint,
    read_run,
    write_checkpoint,
)
from metachron.observers import Observer, RunContext
from metachron.params import ModelParams
from metachron.schemes import get_scheme, scheme_names
from metachron.simulate import simulate

CHAIN = ModelParams(n_flagella=3, bc="open")


class Interrupt(Observer):
    """Raise KeyboardInterrupt once ``at_step`` steps are done (a Ctrl-C in the middle)."""

    def __init__(self, dt: float, at_step: int) -> None:
        self.interval = dt
        self.at_step = at_step

    def observe(self, run: RunContext) -> None:
        if run.step >= self.at_step:
            raise KeyboardInterrupt


def settings(scheme: str) -> dict[str, float]:
    """t_end, dt, record and checkpoint intervals giving ~1000 steps for ``scheme``."""
    dt = get_scheme(scheme).default_dt
    return {"t_end": 1000 * dt, "dt": dt, "record_every": 25 * dt, "checkpoint_every": 200 * dt}


@pytest.mark.parametrize("scheme", scheme_names())
def test_interrupted_and_resumed_run_is_bit_identical(scheme: str, tmp_path: Path) -> None:
    s = settings(scheme)
    ckpt = tmp_path / "run.checkpoint.npz"
    whole = simulate(CHAIN, s["t_end"], scheme=scheme, dt=s["dt"],
                     record_every=s["record_every"])
    with pytest.raises(KeyboardInterrupt):
        simulate(CHAIN, s["t_end"], scheme=scheme, dt=s["dt"], record_every=s["record_every"],
                 checkpoint=ckpt, checkpoint_every=s["checkpoint_every"],
                 observers=[Interrupt(s["dt"], at_step=517)])
    header, _ = read_checkpoint(ckpt)
    assert header["step"] == 400  # the last checkpoint before step 517
    resumed = simulate(CHAIN, s["t_end"], scheme=scheme, dt=s["dt"],
                       record_every=s["record_every"], checkpoint=ckpt,
                       checkpoint_every=s["checkpoint_every"], resume=True)
    assert resumed.diagnostics["resumed_from_step"] == 400
    assert resumed.diagnostics["steps_this_session"] == 600
    assert resumed.steps == whole.steps == 1000
    np.testing.assert_array_equal(resumed.times, whole.times)
    assert np.array_equal(resumed.h, whole.h)


def test_run_to_t1_then_resume_to_t_end(tmp_path: Path) -> None:
    ckpt = tmp_path / "run.checkpoint.npz"
    whole = simulate(CHAIN, 2.0, dt=2e-3)
    first = simulate(CHAIN, 1.0, dt=2e-3, checkpoint=ckpt, checkpoint_every=0.5)
    assert read_checkpoint(ckpt)[0]["step"] == 500  # written at the end of the run
    second = simulate(CHAIN, 2.0, dt=2e-3, checkpoint=ckpt, checkpoint_every=0.5, resume=True)
    np.testing.assert_array_equal(first.h, whole.h[: len(first.times)])
    assert np.array_equal(second.h, whole.h)
    np.testing.assert_array_equal(second.times, whole.times)


def test_resume_without_a_checkpoint_starts_afresh(tmp_path: Path) -> None:
    ckpt = tmp_path / "none.checkpoint.npz"
    a = simulate(CHAIN, 0.2, dt=2e-3, checkpoint=ckpt, checkpoint_every=0.1, resume=True)
    b = simulate(CHAIN, 0.2, dt=2e-3)
    assert a.diagnostics["resumed_from_step"] == 0
    assert np.array_equal(a.h, b.h)


def test_checkpoint_contents_and_no_temporary_files(tmp_path: Path) -> None:
    ckpt = tmp_path / "run.checkpoint.npz"
    simulate(CHAIN, 0.3, dt=2e-3, checkpoint=ckpt, checkpoint_every=0.1)
    header, arrays = read_checkpoint(ckpt)
    assert header["format"] == "metachron-checkpoint"
    assert header["step"] == 150
    assert header["scheme"] == "sbdf2"
    assert header["dt"] == 2e-3
    assert header["params"] == CHAIN.to_dict()
    assert {"stepper.u", "recorder.times"} <= set(arrays)
    assert "recorder.frames" not in arrays  # in the frame log beside it
    assert header["frames"] == 7
    assert header["t_end"] == pytest.approx(0.3)
    assert header["initial_state"] == "eq4"
    log = frame_log_path_for(ckpt)
    assert log.stat().st_size == 7 * 3 * 80 * 8  # float64 frames, nothing else
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.checkpoint.frames",
                                                          "run.checkpoint.npz"]


def test_checkpoint_path_is_beside_the_output() -> None:
    path = checkpoint_path_for(Path("out") / "run-7.nc")
    assert path == Path("out") / "run-7.checkpoint.npz"
    assert "checkpoint" in path.name


@pytest.mark.parametrize(("change", "key"), [
    ({"params": CHAIN.replace(eps=0.3)}, "params"),
    ({"params": CHAIN.replace(seed=1)}, "params"),
    ({"dt": 1e-3}, "dt"),
    ({"scheme": "imex-euler"}, "scheme"),
    ({"record_every": 0.1}, "record_every"),
])
def test_checkpoint_from_other_settings_refused(change: dict[str, object], key: str,
                                               tmp_path: Path) -> None:
    ckpt = tmp_path / "run.checkpoint.npz"
    simulate(CHAIN, 0.2, dt=2e-3, record_every=0.05, checkpoint=ckpt, checkpoint_every=0.1)
    args: dict[str, object] = {"params": CHAIN, "dt": 2e-3, "record_every": 0.05, **change}
    params = args.pop("params")
    with pytest.raises(RunFileError, match=f"written with {key} ="):
        simulate(params, 0.4, checkpoint=ckpt, checkpoint_every=0.1,
                 resume=True, **args)


def corrupt(path: Path, how: str) -> None:
    data = path.read_bytes()
    if how == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif how == "garbage":
        path.write_bytes(b"not a checkpoint at all" * 10)
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "no-header":
        with open(path, "wb") as fh:
            np.savez(fh, a_x=np.zeros(3))
    elif how == "foreign-header":
        with open(path, "wb") as fh:
            np.savez(fh, header=np.array(json.dumps({"format": "something-else"})))
    elif how == "bad-json":
        with open(path, "wb") as fh:
            np.savez(fh, header=np.array("{not json"))


@pytest.mark.parametrize("how", ["truncated", "garbage", "empty", "no-header", "foreign-header",
                                 "bad-json"])
def test_corrupted_checkpoint_refused(how: str, tmp_path: Path) -> None:
    ckpt = tmp_path / "run.checkpoint.npz"
    simulate(CHAIN, 0.2, dt=2e-3, checkpoint=ckpt, checkpoint_every=0.1)
    corrupt(ckpt, how)
    with pytest.raises(RunFileError, match="checkpoint"):
        read_checkpoint(ckpt)
    with pytest.raises(RunFileError):
        simulate(CHAIN, 0.2, dt=2e-3, checkpoint=ckpt, checkpoint_every=0.1, resume=True)


def test_checkpoint_write_is_atomic(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    ckpt = tmp_path / "c.npz"
    write_checkpoint(ckpt, {"step": 1}, {"x": np.arange(3.0)})

    def fail(*args: object, **kwargs: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", fail)
    with pytest.raises(OSError, match="disk full"):
        write_checkpoint(ckpt, {"step": 2}, {"x": np.arange(4.0)})
    header, arrays = read_checkpoint(ckpt)  # the old one is intact
    assert header["step"] == 1
    np.testing.assert_array_equal(arrays["x"], np.arange(3.0))
    assert [p.name for p in tmp_path.iterdir()] == ["c.npz"]


# -- through the command line: SIGKILL at a random moment, then --resume ---------------------

CLI_ARGS = ["simulate", "--n-flagella", "3", "--bc", "open", "--t-end", "60",
            "--checkpoint-every", "0.25", "--record-every", "0.05", "--no-progress"]


def cli(args: list[str], cwd: Path) -> subprocess.Popen[bytes]:
    env = dict(os.environ)
    return subprocess.Popen([sys.executable, "-m", "metachron.cli.main", *args], cwd=cwd,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def test_cli_killed_at_a_random_moment_resumes_bit_identically(tmp_path: Path) -> None:
    out = tmp_path / "run.nc"
    ckpt = checkpoint_path_for(out)
    proc = cli([*CLI_ARGS, "--out", str(out)], tmp_path)
    try:
        deadline = time.monotonic() + 120
        while not ckpt.exists():
            assert proc.poll() is None, proc.communicate()
            assert not out.exists()  # the final file only appears when the run is complete
            assert time.monotonic() < deadline
            time.sleep(0.005)
        # somewhere in the run (possibly in the middle of writing a checkpoint)
        delay = random.Random(os.getpid()).uniform(0.0, 0.4)
        end = time.monotonic() + delay
        while time.monotonic() < end:
            assert not out.exists()
            time.sleep(0.002)
        assert proc.poll() is None, "the run finished before it could be killed"
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    assert not out.exists()
    killed_at = read_checkpoint(ckpt)[0]["step"]  # the checkpoint is whole (atomic writes)
    print(f"killed {delay:.3f} s after the first checkpoint, resuming from step {killed_at}")
    assert 0 < killed_at < 30000
    resumed = cli([*CLI_ARGS, "--out", str(out), "--resume", "--json"], tmp_path)
    stdout, stderr = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, stderr.decode()
    report = json.loads(stdout)
    assert report["resumed_from_step"] == killed_at
    assert not ckpt.exists()  # removed once the run file is written
    whole = simulate(CHAIN, 60.0, dt=2e-3, record_every=0.05)
    ds = read_run(out)
    assert np.array_equal(ds["h"].values, whole.h)
    np.testing.assert_array_equal(ds["time"].values, whole.times)


# -- SIGINT / SIGTERM: a checkpoint is written before exiting (issue 19, item 7) ------------

# 1.5 million steps (seconds even on an idle machine, where t_end = 150 ran in 0.2 s and
# ended before the signal), recorded every 1.0 so the files stay small
SIGNAL_T_END = 3000
SIGNAL_ARGS = ["simulate", "--n-flagella", "3", "--bc", "open", "--t-end", str(SIGNAL_T_END),
               "--record-every", "1.0", "--checkpoint-every", str(10 * SIGNAL_T_END)]


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_signal_writes_a_checkpoint_and_the_resume_is_byte_identical(
    signum: int, tmp_path: Path
) -> None:
    # --checkpoint-every > t_end: no periodic checkpoint is due, so a checkpoint exists
    # only if the signal wrote one; the progress bar (stderr) says the time loop has started
    out = tmp_path / "run.nc"
    ckpt = checkpoint_path_for(out)
    proc = cli([*SIGNAL_ARGS, "--progress", "--out", str(out)], tmp_path)
    try:
        assert proc.stderr is not None
        first = proc.stderr.read(1)  # blocks until tqdm draws its first bar
        assert first, proc.communicate()
        time.sleep(0.05)
        assert proc.poll() is None, "the run finished before the signal"
        proc.send_signal(signum)
        _, rest = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 128 + signum
    message = [line for line in rest.decode().replace("\r", "\n").splitlines()
               if line.startswith("metachron simulate:")]
    assert len(message) == 1, rest.decode()
    assert "--resume" in message[0]
    assert signal.Signals(signum).name in message[0]
    assert not out.exists()
    header, _ = read_checkpoint(ckpt)
    assert 0 < header["step"] < round(SIGNAL_T_END / 2e-3)
    assert frame_log_path_for(ckpt).stat().st_size == header["frames"] * 3 * 80 * 8
    resumed = cli([*SIGNAL_ARGS, "--no-progress", "--resume", "--json", "--out", str(out)],
                  tmp_path)
    stdout, stderr = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, stderr.decode()
    assert json.loads(stdout)["resumed_from_step"] == header["step"]
    assert not ckpt.exists()
    assert not frame_log_path_for(ckpt).exists()
    reference = tmp_path / "whole.nc"
    whole = cli([*SIGNAL_ARGS, "--no-progress", "--out", str(reference)], tmp_path)
    whole.communicate(timeout=300)
    assert whole.returncode == 0
    assert out.read_bytes() == reference.read_bytes()


def test_resume_towards_an_earlier_t_end_than_the_checkpoint_is_refused(tmp_path: Path
                                                                         ) -> None:
    # issue 19, item 4: a checkpoint at t = 0.4 resumed with t_end = 0.2 wrote a run to 0.4
    ckpt = tmp_path / "run.checkpoint.npz"
    simulate(CHAIN, 0.4, dt=2e-3, record_every=0.05, checkpoint=ckpt, checkpoint_every=0.1)
    with pytest.raises(RunFileError, match=r"at t = 0\.4, beyond t_end = 0\.2"):
        simulate(CHAIN, 0.2, dt=2e-3, record_every=0.05, checkpoint=ckpt,
                 checkpoint_every=0.1, resume=True)


def test_resume_towards_a_later_t_end_equals_an_uninterrupted_run(tmp_path: Path) -> None:
    # documented in docs/reliability.md: a longer t_end continues the run
    ckpt = tmp_path / "run.checkpoint.npz"
    simulate(CHAIN, 0.2, dt=2e-3, record_every=0.05, checkpoint=ckpt, checkpoint_every=0.1)
    resumed = simulate(CHAIN, 0.5, dt=2e-3, record_every=0.05, checkpoint=ckpt,
                       checkpoint_every=0.1, resume=True)
    whole = simulate(CHAIN, 0.5, dt=2e-3, record_every=0.05)
    assert resumed.diagnostics["resumed_from_step"] == 100
    assert np.array_equal(resumed.h, whole.h)


def test_resume_from_another_initial_state_is_refused(tmp_path: Path) -> None:
    ckpt = tmp_path / "run.checkpoint.npz"
    start = simulate(CHAIN, 0.1, dt=2e-3).final_state
    simulate(CHAIN, 0.2, dt=2e-3, initial_state=start, checkpoint=ckpt, checkpoint_every=0.1)
    with pytest.raises(RunFileError, match="written with initial_state = 'sha256:"):
        simulate(CHAIN, 0.4, dt=2e-3, checkpoint=ckpt, checkpoint_every=0.1, resume=True)
    with pytest.raises(RunFileError, match="initial_state"):
        simulate(CHAIN, 0.4, dt=2e-3, initial_state=2 * start, checkpoint=ckpt,
                 checkpoint_every=0.1, resume=True)


class SignalAtStart(Observer):
    """Set ``run.interrupted`` at step 0, as a SIGTERM caught before the first step does."""

    def __init__(self, dt: float) -> None:
        self.interval = dt

    def observe(self, run: RunContext) -> None:
        if run.step == 0:
            run.interrupted = signal.SIGTERM


def test_a_run_stopped_before_its_first_step_resumes_bit_identical(tmp_path: Path) -> None:
    # the checkpoint of a stop at step 0 holds the observers' look at step 0; resumed, they
    # looked at it a second time (a recorded frame twice, an ensemble sample's online analysis
    # one frame out of step: the rare resumed sample of test_reliability_kill.py)
    from metachron.errors import Interrupted

    s = settings("sbdf2")
    ckpt = tmp_path / "run.checkpoint.npz"
    kwargs = {"scheme": "sbdf2", "dt": s["dt"], "record_every": s["record_every"]}
    whole = simulate(CHAIN, s["t_end"], **kwargs)
    with pytest.raises(Interrupted):
        simulate(CHAIN, s["t_end"], checkpoint=ckpt, checkpoint_every=s["checkpoint_every"],
                 observers=[SignalAtStart(s["dt"])], **kwargs)
    header, _ = read_checkpoint(ckpt)
    assert (header["step"], header["frames"]) == (0, 1)
    resumed = simulate(CHAIN, s["t_end"], checkpoint=ckpt,
                       checkpoint_every=s["checkpoint_every"], resume=True, **kwargs)
    assert resumed.diagnostics["resumed_from_step"] == 0
    np.testing.assert_array_equal(resumed.times, whole.times)  # t = 0 once (twice before)
    assert np.array_equal(resumed.h, whole.h)


def test_an_ensemble_sample_stopped_at_its_first_look_resumes_bit_identical(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # the parent's stop seen at step 0 (its event set while the sample started): resumed, the
    # online analysis stored frame 0 twice and every later delay came one frame late; this
    # sample then ended with tau_s -3.39e-7 instead of -2.41e-7
    from metachron.ensemble import AnalysisSettings, EnsembleSpec
    from metachron.ensemble import sample as sample_module

    class SetAfterFirstLook:
        """A stop event that is clear when the sample starts and set from then on."""

        looks = 0

        def is_set(self) -> bool:
            self.looks += 1
            return self.looks > 1

    spec = EnsembleSpec(n_flagella=(6,), samples=10, master_seed=13, t_max=30.0,
                        analysis=AnalysisSettings(stop_on_convergence=False)).sample_specs()[9]
    path = tmp_path / "s.checkpoint.npz"
    monkeypatch.setattr(sample_module, "_STOP", SetAfterFirstLook())
    with pytest.raises(sample_module.SampleInterrupted):
        sample_module.compute_sample(spec, path)
    assert read_checkpoint(path)[0]["step"] == 0
    monkeypatch.setattr(sample_module, "_STOP", None)
    resumed = sample_module.compute_sample(spec, path)
    whole = sample_module.compute_sample(spec)
    assert resumed.attrs["tau_s"] == whole.attrs["tau_s"] == pytest.approx(-2.411398e-7, rel=1e-6)
    assert_same_sample(resumed, whole)


def test_a_blow_up_names_the_checkpoint_only_if_one_exists(tmp_path: Path) -> None:
    # before the first checkpoint (or, with an ensemble's wall pacing, before its 30 s) the
    # message said "last checkpoint kept at PATH" of a file that did not exist
    import types

    from metachron.errors import SimulationBlowUp
    from metachron.observers import FiniteGuard

    class Blown:
        name = "sbdf2"
        model = types.SimpleNamespace(params=CHAIN)

        def is_finite(self) -> bool:
            return False

    run = RunContext(stepper=Blown(), dt=1e-3, total_steps=10, step=5)  # type: ignore[arg-type]
    ckpt = tmp_path / "run.checkpoint.npz"
    guard = FiniteGuard(1e-3, ckpt)
    with pytest.raises(SimulationBlowUp) as none:
        guard.observe(run)
    assert "checkpoint" not in str(none.value)
    assert "t = 0.005" in str(none.value)
    ckpt.write_bytes(b"a checkpoint")
    with pytest.raises(SimulationBlowUp) as kept:
        guard.observe(run)
    assert f"; last checkpoint kept at {ckpt};" in str(kept.value)
