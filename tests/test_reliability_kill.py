"""Fault injection, interrupted runs: SIGKILL at random moments, then the same command again.

``metachron simulate --checkpoint-every`` killed three times at random points of its run (one
of them possibly in the middle of writing a checkpoint) and resumed each time ends with a run
file byte-identical to an uninterrupted run; at every poll, each file under a final name is
whole (the checkpoint reads back, the run file does not exist before the end). ``metachron
ensemble`` killed part-way (its whole process group: the parent and its worker processes) and
rerun gives the summary of an uninterrupted ensemble, with no sample lost or counted twice.
A killed worker of the local process pool: its samples are run again in a new pool (the end).
tests/test_checkpoint.py holds the single-kill case and in-process interruptions. See
docs/reliability.md.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import json
import math
import os
import random
import re
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from _samples import assert_same_sample
from metachron.cli.main import main
from metachron.ensemble import (
    AnalysisSettings,
    EnsembleResult,
    EnsembleSpec,
    executors,
    read_manifest,
    read_sample,
    read_summary,
    run_ensemble,
)
from metachron.ensemble.spec import SampleSpec
from metachron.io import checkpoint_path_for, frame_log_path_for, read_checkpoint

SIM_ARGS = ["simulate", "--n-flagella", "3", "--bc", "open", "--t-end", "40",
            "--checkpoint-every", "0.2", "--record-every", "0.05", "--no-progress"]
TOTAL_STEPS = 20_000  # t_end / dt = 40 / 2e-3
ENS_ARGS = ["ensemble", "--n-flagella", "6", "--samples", "12", "--t-max", "30", "--no-stop",
            "--seed", "3", "--no-progress"]  # about 0.4 s a sample
N_SAMPLES = 12
#: Samples twice as long: the parent writes its first sample files in a burst (its first
#: netCDF write imports the writer), and the kill must come while samples are still running.
PART_WAY_ARGS = [*ENS_ARGS[:5], "--t-max", "60", *ENS_ARGS[7:]]
TEMPORARY = re.compile(r"^\.(.+)\.[a-z0-9_]+\.tmp$")  # atomic_path's temporary files


def start(args: list[str], cwd: Path) -> subprocess.Popen[bytes]:
    """The command in a new session, so that killing its group also kills its workers."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.Popen([sys.executable, "-m", "metachron.cli.main", *args], cwd=cwd,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)


def kill_group(proc: subprocess.Popen[bytes]) -> None:
    """SIGKILL the process and every process it started (a node failure)."""
    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)


def check_names(directory: Path, allowed: set[str]) -> None:
    """Only final names in ``allowed`` and temporary files of those names."""
    for path in directory.iterdir():
        match = TEMPORARY.match(path.name)
        ok = path.name.startswith(".probe.") or (match is not None and match.group(1) in allowed)
        assert path.name in allowed or ok, path.name


def poll_checkpoint(proc: subprocess.Popen[bytes], out: Path, target: int) -> int:
    """Poll until the checkpoint holds step >= ``target``; check the files at every poll."""
    ckpt = checkpoint_path_for(out)
    deadline = time.monotonic() + 240
    step = -1
    while step < target:
        assert time.monotonic() < deadline, "no progress"
        if proc.poll() is not None:
            return step  # finished (or failed: the caller looks)
        assert not out.exists(), "the run file appeared before the run was complete"
        check_names(out.parent, {ckpt.name, frame_log_path_for(ckpt).name})
        if ckpt.exists():  # (FileNotFoundError: replaced meanwhile, read at the next poll)
            with contextlib.suppress(FileNotFoundError):
                step = read_checkpoint(ckpt)[0]["step"]  # a whole file under the final name
        time.sleep(0.005)
    return step


def test_simulate_killed_three_times_resumes_byte_identical(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rng = random.Random(os.getpid())
    targets = sorted(rng.sample(range(1000, TOTAL_STEPS - 4000), 3))
    out = tmp_path / "run" / "run.nc"
    out.parent.mkdir()
    ckpt = checkpoint_path_for(out)
    killed: list[int] = []
    for i, target in enumerate(targets):
        if killed:  # the last kill may have come after this target: wait for new progress
            target = max(target, killed[-1] + 1)
            if target > TOTAL_STEPS - 2000:
                break
        args = [*SIM_ARGS, "--out", str(out)] + (["--resume"] if i else [])
        proc = start(args, tmp_path)
        seen = poll_checkpoint(proc, out, target)
        assert proc.poll() is None, f"finished before step {target}: {proc.communicate()}"
        time.sleep(rng.uniform(0.0, 0.02))  # anywhere, possibly inside a checkpoint write
        kill_group(proc)
        assert proc.returncode == -signal.SIGKILL
        assert not out.exists()
        check_names(out.parent, {ckpt.name, frame_log_path_for(ckpt).name})
        step = read_checkpoint(ckpt)[0]["step"]  # whole: written atomically
        assert step >= seen >= target
        assert not killed or step > killed[-1]
        killed.append(step)
    print(f"killed at steps {killed} (targets {targets})")
    final = start([*SIM_ARGS, "--out", str(out), "--resume", "--json"], tmp_path)
    stdout, stderr = final.communicate(timeout=300)
    assert final.returncode == 0, stderr.decode()
    assert json.loads(stdout)["resumed_from_step"] == killed[-1]
    assert not ckpt.exists()  # removed once the run file is written
    # what remains besides the run file: temporary files of checkpoint writes cut by a kill
    # (the checkpoint and its frame log are removed)
    check_names(out.parent, {out.name, ckpt.name})
    assert not frame_log_path_for(ckpt).exists()
    reference = tmp_path / "whole.nc"
    args = [a for a in SIM_ARGS if a not in ("--checkpoint-every", "0.2")]
    assert main([*args, "--out", str(reference)]) == 0
    capsys.readouterr()
    assert out.read_bytes() == reference.read_bytes()  # data, attributes and layout


def test_ensemble_killed_part_way_and_rerun_equals_uninterrupted(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # every periodic checkpoint written (no wall pacing): the samples killed in their run
    # resume from t = 20, and the samples take as long as the kill's timing was made for
    monkeypatch.setenv("METACHRON_CHECKPOINT_SECONDS", "0")
    rng = random.Random(os.getpid() + 1)
    kill_after = rng.randint(1, 4)
    out = tmp_path / "killed"
    proc = start([*PART_WAY_ARGS, "--workers", "2", "--out", str(out)], tmp_path)
    samples = out / "samples"
    deadline = time.monotonic() + 240
    checked: set[Path] = set()
    try:
        while len(checked) < kill_after:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline
            assert not (out / "summary.csv").exists()
            new = set(samples.glob("*.nc")) - checked if samples.exists() else set()
            if new:
                by_name = {s.path(out).name: s for s in read_manifest(out).sample_specs()}
            for path in sorted(new):  # every file under a final name is whole
                read_sample(path, by_name[path.name])
                checked.add(path)
            time.sleep(0.005)
        time.sleep(rng.uniform(0.0, 0.2))
    finally:
        kill_group(proc)
    names = {s.path(out).name for s in read_manifest(out).sample_specs()}
    check_names(samples, names)
    finished = len(list(samples.glob("*.nc")))
    assert 1 <= finished < N_SAMPLES, "killed too late to test a part-way ensemble"
    assert not (out / "summary.csv").exists()
    print(f"killed with {finished} of {N_SAMPLES} samples written")
    capsys.readouterr()

    assert main([*PART_WAY_ARGS, "--workers", "2", "--json", "--out", str(out)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert (report["skipped"], report["computed"]) == (finished, N_SAMPLES - finished)
    assert report["failed"] == 0
    assert main([*PART_WAY_ARGS, "--workers", "1", "--out", str(tmp_path / "whole")]) == 0
    capsys.readouterr()
    resumed, whole = read_summary(out), read_summary(tmp_path / "whole")
    assert len(resumed) == N_SAMPLES
    assert sorted(resumed["sample"]) == list(range(N_SAMPLES))  # none lost, none twice
    assert set(resumed["status"]) == {"done"}
    pd.testing.assert_frame_equal(resumed.drop(columns="wall_seconds"),
                                  whole.drop(columns="wall_seconds"))
    check_names(samples, names)


def _kill_a_worker_after_the_first_sample(
        spec: EnsembleSpec, out: Path) -> tuple[threading.Thread, dict[str, EnsembleResult]]:
    """Run the ensemble in a thread (2 workers); SIGKILL one worker once a sample file exists.

    Returns the thread and the dict that receives its :class:`EnsembleResult` as ``"r"``.
    """
    psutil = pytest.importorskip("psutil")
    outcome: dict[str, EnsembleResult] = {}
    thread = threading.Thread(
        target=lambda: outcome.update(r=run_ensemble(spec, out, workers=2, progress=False)),
        daemon=True)
    thread.start()
    deadline = time.monotonic() + 240
    while not (out / "samples").exists() or not any((out / "samples").glob("*.nc")):
        assert thread.is_alive()
        assert time.monotonic() < deadline
        time.sleep(0.005)
    workers = [p for p in psutil.Process().children(recursive=True)
               if "--multiprocessing-fork" in " ".join(p.cmdline())]
    assert len(workers) == 2
    os.kill(workers[0].pid, signal.SIGKILL)  # a pool worker this test started
    return thread, outcome


def test_local_worker_killed_its_samples_are_retried(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # every periodic checkpoint written (no wall pacing): a killed sample resumes from t = 20
    monkeypatch.setenv("METACHRON_CHECKPOINT_SECONDS", "0")
    spec = EnsembleSpec(n_flagella=(6,), bcs=("periodic",), samples=12, master_seed=13,
                        t_max=30.0, analysis=AnalysisSettings(stop_on_convergence=False))
    out = tmp_path / "ens"
    thread, outcome = _kill_a_worker_after_the_first_sample(spec, out)
    if len(list((out / "samples").glob("*.nc"))) > 8:
        thread.join(timeout=300)
        pytest.skip("the machine was too slow to kill the worker part-way")
    thread.join(timeout=300)
    result = outcome["r"]
    assert result.computed == 12  # every sample has a file: none is lost
    failed = result.failed
    assert set(result.summary["error"][result.summary["status"] == "failed"].str[:31]) <= {
        "worker failure: BrokenProcessPo"}
    retried = run_ensemble(spec, out, workers=1, progress=False, retry_failed=True)
    assert failed == 0  # the samples of the dead worker were run again in a new pool
    assert (retried.computed, retried.failed) == (0, 0)  # nothing left to recompute
    whole = run_ensemble(spec, tmp_path / "whole", workers=2, progress=False).summary
    # every column but the wall time, exactly: a killed or SIGTERMed sample resumes bit for bit
    # (the rare difference seen here, one resumed sample's online analysis a frame late, came
    # from a stop at step 0: test_checkpoint.py::test_an_ensemble_sample_stopped_at_its_first_
    # look_resumes_bit_identical)
    pd.testing.assert_frame_equal(result.summary.drop(columns="wall_seconds"),
                                  whole.drop(columns="wall_seconds"))


def test_the_worker_beside_a_killed_one_exits_and_the_pool_does_not_hang(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # the broken pool SIGTERMs the other worker; its time loop turned that into a stop of its
    # sample (checkpointed) and it went back to the pool's loop, took the tasks queued for it
    # and wrote their results into a pipe nobody read: the pool's shutdown waited for it for
    # good (2 of 3 tries on the former code; once in CI, a 300 s join that ran out)
    psutil = pytest.importorskip("psutil")
    monkeypatch.setenv("METACHRON_CHECKPOINT_SECONDS", "0")
    spec = EnsembleSpec(n_flagella=(6,), bcs=("periodic",), samples=8, master_seed=13,
                        t_max=120.0, analysis=AnalysisSettings(stop_on_convergence=False))
    thread, outcome = _kill_a_worker_after_the_first_sample(spec, tmp_path / "ens")
    thread.join(timeout=120)
    if thread.is_alive():  # release the hung pool before failing
        for proc in psutil.Process().children(recursive=True):
            with contextlib.suppress(psutil.Error):
                proc.kill()
        pytest.fail("the ensemble hung after one of its workers was killed")
    result = outcome["r"]
    assert (result.computed, result.failed) == (8, 0)


def test_a_task_that_always_kills_its_worker_fails_after_the_retries(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # a pool whose every task dies with its worker: each task is submitted 1 + MAX_TASK_RETRIES
    # times (in fresh pools), then reported as failed; none is lost or reported twice
    submitted: list[int] = []

    class DeadPool:
        def __init__(self, max_workers: int, mp_context: object, initializer: object,
                     initargs: object) -> None:
            pass

        def __enter__(self) -> DeadPool:
            return self

        def __exit__(self, *exc: object) -> None:
            pass

        def submit(self, fn: object, spec: SampleSpec,
                   checkpoint: Path | None = None) -> cf.Future[object]:
            submitted.append(spec.sample)
            fut: cf.Future[object] = cf.Future()
            fut.set_exception(BrokenProcessPool("a worker died"))
            return fut

    monkeypatch.setattr(executors.cf, "ProcessPoolExecutor", DeadPool)
    spec = EnsembleSpec(n_flagella=(4,), samples=3, t_max=4.0)
    results = list(executors.run_local(spec.sample_specs(), workers=2))
    assert sorted(s.sample for s, _ in results) == [0, 1, 2]
    assert sorted(submitted) == sorted([0, 1, 2] * (1 + executors.MAX_TASK_RETRIES))
    for _, dataset in results:
        assert dataset.attrs["status"] == "failed"
        assert dataset.attrs["error"].startswith("worker failure: BrokenProcessPool")


def _wait_for_samples(proc: subprocess.Popen[bytes], samples: Path, count: int) -> None:
    deadline = time.monotonic() + 240
    while not samples.exists() or len(list(samples.glob("*.nc"))) < count:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no sample finished"
        time.sleep(0.005)


def _alive(pids: list[int]) -> list[int]:
    psutil = pytest.importorskip("psutil")
    alive = []
    for pid in pids:
        with contextlib.suppress(psutil.NoSuchProcess):
            if psutil.Process(pid).status() != psutil.STATUS_ZOMBIE:
                alive.append(pid)
    return alive


def _check_stopped(proc: subprocess.Popen[bytes], stderr: bytes, code: int, word: str,
                   out: Path, n_samples: int) -> list[Path]:
    """The stopped ensemble's exit status and one line; its finished samples, each whole."""
    lines = stderr.decode().strip().splitlines()
    assert proc.returncode == code, stderr.decode()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"metachron ensemble: {word}"), lines
    spec = read_manifest(out)
    by_name = {s.path(out).name: s for s in spec.sample_specs()}
    finished = sorted((out / "samples").glob("*.nc"))
    assert 1 <= len(finished) < n_samples
    for path in finished:  # every finished sample is whole and kept
        assert read_sample(path, by_name[path.name]).attrs["status"] == "done"
    return finished


@pytest.mark.parametrize(("signum", "code", "word"), [(signal.SIGTERM, 143, "terminated"),
                                                      (signal.SIGINT, 130, "interrupted")])
def test_ensemble_signalled_stops_its_workers_keeps_samples_and_resumes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
    signum: int, code: int, word: str
) -> None:
    # the signal goes to the main process only (kill -TERM PID; a batch system's SIGTERM),
    # not to its process group: the workers must be stopped by the parent
    psutil = pytest.importorskip("psutil")
    # every final checkpoint written (no wall pacing), as the partial/ checks below expect:
    # with the 30 s pacing a sample finished in a worker whose file the parent had not
    # written has none, and this ensemble's fast samples were often all finished at the stop
    monkeypatch.setenv("METACHRON_CHECKPOINT_SECONDS", "0")
    out = tmp_path / "ens"
    proc = start([*ENS_ARGS, "--workers", "2", "--out", str(out)], tmp_path)
    workers: list[int] = []
    try:
        _wait_for_samples(proc, out / "samples", 1)
        workers = [p.pid for p in psutil.Process(proc.pid).children(recursive=True)]
        assert workers, "no worker processes"
        os.kill(proc.pid, signum)
        _, stderr = proc.communicate(timeout=60)
        deadline = time.monotonic() + 10  # the kernel reaps them at once; allow a slow machine
        while _alive(workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _alive(workers) == [], "worker processes outlived the ensemble"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        for pid in _alive(workers):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
    finished = _check_stopped(proc, stderr, code, word, out, N_SAMPLES)
    assert not (out / "summary.csv").exists()
    # the samples in progress, and those finished in a worker whose file the parent had not
    # written yet (their checkpoint is at the last step: a rerun only writes them)
    partial = sorted((out / "partial").glob("*.checkpoint.npz"))
    assert 1 <= len(partial) <= N_SAMPLES - len(finished), partial
    assert max(read_checkpoint(path)[0]["step"] for path in partial) > 0
    capsys.readouterr()
    assert main([*ENS_ARGS, "--workers", "1", "--json", "--out", str(out)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert (report["skipped"], report["computed"]) == (len(finished), N_SAMPLES - len(finished))
    assert report["failed"] == 0
    # resumed, written, removed
    assert not (out / "partial").exists(), sorted((out / "partial").iterdir())


def _sample_in_worker(spec: SampleSpec, path: Path, stop: object) -> None:
    from metachron.ensemble.sample import SampleInterrupted, compute_sample, set_stop_event

    set_stop_event(stop)  # as the local pool's initializer does
    try:
        compute_sample(spec, path)
    except SampleInterrupted:
        sys.exit(3)


def test_sample_stopped_in_a_worker_resumes_bit_identical(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import multiprocessing

    # every periodic checkpoint written, however fast the sample (the spawned worker reads it)
    monkeypatch.setenv("METACHRON_CHECKPOINT_SECONDS", "0")

    from metachron.ensemble.sample import CHECKPOINT_ANALYSES, compute_sample

    spec = EnsembleSpec(n_flagella=(6,), samples=1, master_seed=5, t_max=120.0,
                        analysis=AnalysisSettings(stop_on_convergence=False)).sample_specs()[0]
    periodic = round(spec.analysis.analysis_every * CHECKPOINT_ANALYSES / spec.dt)  # 5000
    path = tmp_path / "partial" / "s.checkpoint.npz"
    ctx = multiprocessing.get_context("spawn")
    stop = ctx.Event()
    proc = ctx.Process(target=_sample_in_worker, args=(spec, path, stop))
    proc.start()
    try:
        deadline = time.monotonic() + 120
        while not path.exists():  # the first periodic checkpoint, at t = 20
            assert proc.is_alive(), "the sample ended before its first checkpoint"
            assert time.monotonic() < deadline
            time.sleep(0.005)
        time.sleep(0.2)  # part-way between two periodic checkpoints
        assert proc.is_alive(), "the sample ended before the stop"
        stop.set()  # what the parent does on Ctrl-C or SIGTERM
        proc.join(60)
    finally:
        if proc.is_alive():
            proc.kill()
    assert proc.exitcode == 3  # it checkpointed, then raised SampleInterrupted
    header, arrays = read_checkpoint(path)
    step = header["step"]
    total = round(spec.t_max / spec.dt)
    assert periodic < step < total, step  # the work since the periodic checkpoint is kept
    # the ring's slots only, not the copy of its first slots kept after it (half the bytes)
    capacity = math.ceil(spec.analysis.buffer_time / spec.analysis.record_every) + 1
    assert arrays["online.buffer"].shape == (capacity, 7, 80)
    assert step % round(spec.analysis.record_every / spec.dt) == 0
    resumed = compute_sample(spec, path)
    whole = compute_sample(spec)
    assert resumed.attrs["status"] == whole.attrs["status"] == "done"
    assert resumed.attrs["steps"] == total
    assert_same_sample(resumed, whole)


def test_ctrl_c_to_the_process_group_while_workers_start_prints_one_line(tmp_path: Path) -> None:
    # a terminal's Ctrl-C reaches every process of the group: workers that are still importing
    # (or idle) printed KeyboardInterrupt tracebacks; they start with SIGINT blocked now
    psutil = pytest.importorskip("psutil")
    out = tmp_path / "ens"
    proc = start([*ENS_ARGS, "--workers", "2", "--out", str(out)], tmp_path)
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 120
        while len(workers) < 2:  # both workers spawned: they are importing metachron
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no workers started"
            workers = [p.pid for p in psutil.Process(proc.pid).children()
                       if "--multiprocessing-fork" in " ".join(p.cmdline())]
            time.sleep(0.002)
        os.killpg(proc.pid, signal.SIGINT)
        _, stderr = proc.communicate(timeout=60)
        deadline = time.monotonic() + 10
        while _alive(workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _alive(workers) == []
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130
    lines = stderr.decode().strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("metachron ensemble: interrupted; "), lines


def test_sample_resumed_from_its_final_checkpoint_gives_the_same_file(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # a worker that finished a sample whose file the parent had not written yet leaves the
    # checkpoint of its end (here: of its convergence); the rerun must give the same sample.
    # A sample shorter than the wall pacing writes none: pacing 0 writes it
    monkeypatch.setenv("METACHRON_CHECKPOINT_SECONDS", "0")
    from metachron.ensemble.sample import compute_sample

    spec = EnsembleSpec(n_flagella=(6,), samples=1, master_seed=7, t_max=60.0).sample_specs()[0]
    path = tmp_path / "s.checkpoint.npz"
    first = compute_sample(spec, path)
    assert first.attrs["stop_reason"] == "converged"
    assert first.attrs["steps"] < round(spec.t_max / spec.dt)
    header, arrays = read_checkpoint(path)
    assert header["step"] == first.attrs["steps"]
    assert arrays["online.buffer"].shape == (0, 7, 80)  # an ended sample's: no frames
    again = compute_sample(spec, path)
    whole = compute_sample(spec)
    for other in (first, again):
        assert_same_sample(other, whole)


def test_checkpoint_of_a_sample_ended_at_t_max_is_not_continued_without_frames(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # an ended sample's checkpoint holds no frames: continuing it to a later t_max (the
    # checkpoint's header allows a later final time) would search delays in zeros
    monkeypatch.setenv("METACHRON_CHECKPOINT_SECONDS", "0")  # its final checkpoint written
    from metachron.ensemble.sample import compute_sample

    def spec(t_max: float) -> Any:
        return EnsembleSpec(n_flagella=(6,), samples=1, master_seed=7, t_max=t_max,
                            analysis=AnalysisSettings(stop_on_convergence=False)
                            ).sample_specs()[0]

    path = tmp_path / "s.checkpoint.npz"
    first = compute_sample(spec(8.0), path)
    assert first.attrs["stop_reason"] == "t_max"
    assert read_checkpoint(path)[1]["online.buffer"].shape[0] == 0
    again = compute_sample(spec(8.0), path)  # the same t_max: it stops at once, same sample
    assert again["tau"].values.tobytes() == first["tau"].values.tobytes()
    later = compute_sample(spec(12.0), path)  # recorded as failed, with the reason
    assert later.attrs["status"] == "failed"
    assert "ended at t = 8: it holds no frames" in later.attrs["error"]


@pytest.mark.parametrize(("signum", "code", "word"), [(signal.SIGTERM, 143, "terminated"),
                                                      (signal.SIGINT, 130, "interrupted")])
def test_ensemble_in_one_process_stops_at_a_signal_without_failing_its_sample(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], signum: int, code: int, word: str
) -> None:
    # --workers 1 runs the samples in the main process: the running sample stops at the
    # signal and checkpoints; it was recorded as a failed sample and the run went on
    out = tmp_path / "ens"
    args = ["ensemble", "--n-flagella", "6", "--samples", "3", "--t-max", "300", "--no-stop",
            "--seed", "3", "--no-progress"]  # about a second a sample
    proc = start([*args, "--workers", "1", "--out", str(out)], tmp_path)
    try:
        _wait_for_samples(proc, out / "samples", 1)
        time.sleep(0.2)
        os.kill(proc.pid, signum)
        _, stderr = proc.communicate(timeout=60)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    finished = _check_stopped(proc, stderr, code, word, out, 3)
    (partial,) = sorted((out / "partial").glob("*.checkpoint.npz"))  # the sample it stopped
    assert read_checkpoint(partial)[0]["step"] > 0
    capsys.readouterr()
    assert main([*args, "--workers", "1", "--json", "--out", str(out)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert (report["skipped"], report["computed"], report["failed"]) == (
        len(finished), 3 - len(finished), 0)


@pytest.mark.slow
def test_ensemble_stops_at_a_sigint_sent_at_any_moment(tmp_path: Path) -> None:
    # a SIGINT that landed inside xarray's netCDF write (or the pool's locks) hung the ensemble
    # for good, in about one of three tries at random moments after the first sample
    moments = random.Random(21).sample(range(0, 300, 10), 12)  # ms after the first sample
    for k, ms in enumerate(moments):
        out = tmp_path / f"ens{k}"
        proc = start([*ENS_ARGS, "--workers", "2", "--out", str(out)], tmp_path)
        try:
            _wait_for_samples(proc, out / "samples", 1)
            time.sleep(ms / 1000)
            os.kill(proc.pid, signal.SIGINT)
            proc.communicate(timeout=60)
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
        assert proc.returncode in (0, 130), (ms, proc.returncode)  # 0: it had finished
