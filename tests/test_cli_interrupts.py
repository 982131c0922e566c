"""Interrupted and concurrent builds, run as real ``drake-grasp build`` processes.

Ctrl-C (SIGINT to the parent) must stop the build within seconds with exit status 130 and one
line, the log must hold exactly the objects whose files exist, those files must read back, and
no worker may survive; SIGKILL of the parent must take its workers with it; a second build into
a folder in use must fail at once, naming the folder and the first build's PID.

Before: SIGINT did nothing until every queued object was built, then printed a
KeyboardInterrupt traceback over an empty log; after SIGKILL the workers went on writing into
the folder and then idled forever; two builds into one folder both said "done".
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from drake_grasp.dataset.readers import read_grasp_file

# Enough objects that some are still queued or running when the first one is logged, even when
# the test process is descheduled for seconds on a loaded machine (6 objects of 60 singles were
# once all built between two polls: about 1 s each since the labelling speed-ups).
OBJECTS = ["bucket", "crate", "stool", "tray", "saucepan", "monitor"]
SEEDS = ["0", "1", "2", "3"]
STARTUP_TIMEOUT_S = 600.0  # the machine may be shared: building the first object can be slow
EXIT_TIMEOUT_S = 60.0


def _default_sigint() -> None:
    # A test run started in the background (`cmd &` without job control, nohup) ignores SIGINT,
    # and a child inherits that: Python then installs no KeyboardInterrupt handler at all.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start_build(out: Path, *extra: str) -> subprocess.Popen:
    argv = [sys.executable, "-m", "drake_grasp.cli", "build", "--objects", *OBJECTS]
    argv += ["--object-seeds", *SEEDS]
    argv += ["--out", str(out), "--singles", "60", "--workers", "2", "--no-progress", *extra]
    # A session of its own: the signals of the test reach only the processes it names.
    return subprocess.Popen(
        argv,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
        preexec_fn=_default_sigint,
    )


def _children(pid: int) -> list[int]:
    """PIDs of the live processes whose parent is ``pid`` (Linux /proc)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            found.append(int(stat.parent.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"  # a zombie has exited; only its parent's reaping is left


def _wait_for(condition, timeout: float, what: str, process: subprocess.Popen) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if process.poll() is not None:
            out, err = process.communicate()
            pytest.fail(f"the build ended before {what}: {process.returncode}\n{err.decode()}")
        if time.monotonic() > deadline:
            process.kill()
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.2)


def _log_entries(out: Path) -> list[dict]:
    path = out / "build_log.jsonl"
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigint_stops_the_build_logs_what_finished_and_leaves_no_worker(tmp_path):
    out = tmp_path / "data"
    process = _start_build(out)
    _wait_for(lambda: len(_children(process.pid)) >= 2, STARTUP_TIMEOUT_S, "workers", process)
    _wait_for(lambda: _log_entries(out), STARTUP_TIMEOUT_S, "a finished object", process)
    workers = _children(process.pid)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=EXIT_TIMEOUT_S)
    err = err.decode()
    assert process.returncode == 130, err
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith("drake-grasp: interrupted: "), err
    deadline = time.monotonic() + 10.0
    while any(map(_alive, workers)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not [pid for pid in workers if _alive(pid)], "workers survived the interrupt"
    done = {e["name"] for e in _log_entries(out) if e["status"] == "done"}
    assert done and len(done) < len(OBJECTS) * len(SEEDS)
    files = {p.stem for p in out.glob("*.h5")}
    assert files == done, "the log and the folder disagree"
    assert not list(out.glob("*.partial")), "a partial file was left behind"
    for name in done:
        data = read_grasp_file(out / f"{name}.h5")
        assert data.format == "drake_grasp" and len(data) > 0
    # The interrupted build resumes: the finished objects are skipped, the rest built.
    resumed = subprocess.run(
        [sys.executable, "-m", "drake_grasp.cli", "build", "--objects", *OBJECTS[:1]]
        + ["--out", str(out), "--singles", "60", "--workers", "1", "--no-progress", "--resume"]
        + ["--json"],
        capture_output=True,
        timeout=STARTUP_TIMEOUT_S,
        check=False,
    )
    assert resumed.returncode == 0, resumed.stderr.decode()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_exit_when_the_parent_is_killed(tmp_path):
    out = tmp_path / "data"
    process = _start_build(out)
    _wait_for(lambda: len(_children(process.pid)) >= 2, STARTUP_TIMEOUT_S, "workers", process)
    time.sleep(3.0)  # the workers are inside their first object
    workers = _children(process.pid)
    os.kill(process.pid, signal.SIGKILL)
    process.communicate(timeout=EXIT_TIMEOUT_S)
    deadline = time.monotonic() + 5.0
    while any(map(_alive, workers)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [pid for pid in workers if _alive(pid)], "workers outlived their parent"
    files = sorted(p.name for p in out.iterdir())
    time.sleep(2.0)
    assert sorted(p.name for p in out.iterdir()) == files, "something still writes the folder"


def test_second_build_into_a_folder_in_use_fails_at_once(tmp_path):
    out = tmp_path / "data"
    _second_command_is_refused_while_the_first_holds_the_lock(
        _start_build(out),
        out,
        ["build", "--objects", "bucket", "--out", str(out), "--seed", "1", "--no-progress"],
        "the first build's lock",
    )


def _second_command_is_refused_while_the_first_holds_the_lock(
    first: subprocess.Popen, out: Path, argv: list[str], what: str
) -> str:
    """Runs ``drake-grasp ARGV`` into ``out`` once ``first`` holds its lock; asserts exit 2 with
    one line naming the folder and the first's PID; kills ``first``; returns that line."""
    lock = out / ".drake_grasp.lock"
    try:
        _wait_for(
            lambda: lock.is_file() and f"PID {first.pid}" in lock.read_text(),
            STARTUP_TIMEOUT_S,
            what,
            first,
        )
        second = subprocess.run(
            [sys.executable, "-m", "drake_grasp.cli", *argv],
            capture_output=True,
            timeout=STARTUP_TIMEOUT_S,
            check=False,
        )
    finally:
        os.killpg(first.pid, signal.SIGKILL)
        first.communicate()
    err = second.stderr.decode().strip()
    assert second.returncode == 2, err
    assert len(err.splitlines()) == 1 and str(out) in err and f"PID {first.pid}" in err
    return err


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigint_stops_the_report_and_its_lift_workers(tmp_path):
    data = tmp_path / "data"
    built = subprocess.run(
        [sys.executable, "-m", "drake_grasp.cli", "build", "--objects", "crate", "bucket"]
        + ["--out", str(data), "--singles", "30", "--workers", "1", "--no-progress"],
        capture_output=True,
        timeout=STARTUP_TIMEOUT_S,
        check=False,
    )
    assert built.returncode == 0, built.stderr.decode()
    argv = [sys.executable, "-m", "drake_grasp.cli", "report", str(data), "--out"]
    # Enough lifts that the report is still running a second after its workers start.
    argv += [str(tmp_path / "report"), "--sim-pairs", "80", "--workers", "2", "--quiet"]
    process = subprocess.Popen(
        argv,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
        preexec_fn=_default_sigint,
    )
    # The lift workers start with the first lifts (with, on Linux, the pool's resource tracker).
    _wait_for(lambda: len(_children(process.pid)) >= 2, STARTUP_TIMEOUT_S, "lifts", process)
    time.sleep(1.0)
    children = _children(process.pid)
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=EXIT_TIMEOUT_S)
    err = err.decode()
    assert process.returncode == 130, err
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith("drake-grasp: interrupted: "), err
    deadline = time.monotonic() + 10.0
    while any(map(_alive, children)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not [pid for pid in children if _alive(pid)], "lift workers survived the interrupt"


# Training (issue 24): Ctrl-C used to lose every step since the last periodic checkpoint (no run
# folder at all before the first), and two trainings into one folder both said "done".
TRAIN_STEPS = "100000"  # far more than a test waits for


def _start_training(data: Path, out: Path, config: Path):
    """A ``drake-grasp train`` process with its progress bar on, the chunks it writes to
    stderr (a list that grows) and the thread that reads them."""
    import threading

    argv = [sys.executable, "-m", "drake_grasp.cli", "train", "cgdf", "--data", str(data)]
    argv += ["--out", str(out), "--config", str(config), "--steps", TRAIN_STEPS, "--threads", "1"]
    process = subprocess.Popen(
        argv,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
        preexec_fn=_default_sigint,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    chunks: list[bytes] = []

    def read() -> None:
        while chunk := process.stderr.read1(4096):
            chunks.append(chunk)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    return process, chunks, reader


def _steps_shown(chunks: list[bytes]) -> int:
    """The last step count the progress bar showed."""
    import re

    counts = re.findall(rf"(\d+)/{TRAIN_STEPS}", b"".join(chunks).decode(errors="replace"))
    return int(counts[-1]) if counts else 0


@pytest.fixture
def no_periodic_checkpoint(tmp_path) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text("preset: tiny\ntrain: {checkpoint_steps: 0, checkpoint_minutes: 1000}\n")
    return path


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigint_saves_the_training_and_names_the_command_that_resumes_it(
    bar_learning_data, no_periodic_checkpoint, tmp_path
):
    import shlex

    import numpy as np
    import torch

    from learning.training.checkpoints import read_checkpoint
    from learning.training.loop import train

    out = tmp_path / "run"
    process, chunks, reader = _start_training(bar_learning_data, out, no_periodic_checkpoint)
    _wait_for(lambda: _steps_shown(chunks) >= 3, STARTUP_TIMEOUT_S, "3 steps", process)
    assert not (out / "checkpoint.pt").exists()  # whatever is saved, the interrupt saved
    process.send_signal(signal.SIGINT)
    process.wait(timeout=EXIT_TIMEOUT_S)
    reader.join(timeout=EXIT_TIMEOUT_S)
    err = b"".join(chunks).decode()
    assert process.returncode == 130, err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    prefix = "drake-grasp: interrupted: checkpoint of step "
    assert last.startswith(prefix), last
    step = int(last[len(prefix) :].split()[0])
    assert f"saved in {out / 'checkpoint.pt'}; resume with: drake-grasp train cgdf" in last
    record = read_checkpoint(out / "checkpoint.pt")
    assert record["step"] == step >= 3 and record["final"] is False
    assert len(record["losses"]) == step
    assert not list(out.glob(".checkpoint*")), "a temporary file was left behind"
    # The printed command resumes the run (to 3 steps more than it holds), and the resumed
    # run has the losses of one never interrupted.
    command = shlex.split(last.split("resume with: ", 1)[1])
    assert command[:2] == ["drake-grasp", "train"] and command[-1] == "--resume"
    command[command.index("--steps") + 1] = str(step + 3)
    resumed = subprocess.run(
        [sys.executable, "-m", "drake_grasp.cli", *command[1:], "--no-progress"],
        capture_output=True,
        timeout=STARTUP_TIMEOUT_S,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
        check=False,
    )
    assert resumed.returncode == 0, resumed.stderr.decode()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        reference = train(
            bar_learning_data,
            out=tmp_path / "reference",
            config=no_periodic_checkpoint,
            steps=step + 3,
            progress=False,
        )
    finally:
        torch.set_num_threads(threads)
    losses = np.array(read_checkpoint(out / "checkpoint.pt")["losses"])
    np.testing.assert_array_equal(losses, reference.losses)


def test_second_training_into_a_folder_in_use_fails_at_once(
    bar_learning_data, no_periodic_checkpoint, tmp_path
):
    out = tmp_path / "run"
    first, _, _ = _start_training(bar_learning_data, out, no_periodic_checkpoint)
    argv = ["train", "cgdf", "--data", str(bar_learning_data), "--out", str(out)]
    argv += ["--config", "tiny", "--steps", "2", "--seed", "2", "--no-progress", "--overwrite"]
    err = _second_command_is_refused_while_the_first_holds_the_lock(
        first, out, argv, "the first training's lock"
    )
    assert "drake-grasp train cgdf" in err
