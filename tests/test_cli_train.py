"""``drake-grasp train`` never loses or silently replaces a run; checkpoints are plain data.

Before (issue 24): training into a folder holding a 15-step run left a 3-step one and exit 0;
``--resume --steps 8`` of a 15-step run said nothing; an empty checkpoint printed a traceback, a
truncated one torch's text without the file's name, a text file ``invalid literal for int()``;
and every checkpoint was read with ``torch.load(..., weights_only=False)``, so a shared one
could run any code its author pickled into it. (Ctrl-C and two runs into one folder:
``tests/test_cli_interrupts.py``.)
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from drake_grasp.cli import main
from learning.cgdf.generate import generate
from learning.registry import LEARNERS
from learning.training.checkpoints import CheckpointError, plain_data, read_checkpoint
from learning.training.loop import release_checkpoint, train

torch.set_num_threads(1)
REPOSITORY = Path(__file__).resolve().parents[1]
STEPS = 5


@pytest.fixture(scope="module")
def data(bar_learning_data):
    return bar_learning_data


@pytest.fixture(scope="module")
def run(data, tmp_path_factory):
    """A 5-step tiny CGDF run folder."""
    out = tmp_path_factory.mktemp("run")
    return train(data, out=out, config="tiny", steps=STEPS, progress=False).checkpoint


class PickledCommand:
    """Unpickling this runs a shell command: what a stranger's checkpoint can carry."""

    def __init__(self, command: str) -> None:
        self.command = command

    def __reduce__(self):
        return (os.system, (self.command,))


def _train(data, out, *extra) -> list[str]:
    argv = ["train", "cgdf", "--data", str(data), "--out", str(out), "--no-progress"]
    return argv + ["--threads", "1", *extra]


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


def test_a_folder_holding_a_run_is_refused_without_resume_or_overwrite(data, tmp_path, capsys):
    out = tmp_path / "r1"
    assert main(_train(data, out, "--config", "tiny", "--steps", "4")) == 0
    capsys.readouterr()
    before = (out / "checkpoint.pt").read_bytes()
    assert main(_train(data, out, "--config", "tiny", "--steps", "3")) == 2
    err = _one_line(capsys)
    assert str(out) in err and "--resume" in err and "--overwrite" in err
    assert (out / "checkpoint.pt").read_bytes() == before
    assert main(_train(data, out, "--steps", "5", "--resume", "--overwrite")) == 2
    assert "not allowed with" in _one_line(capsys)
    assert main(_train(data, out, "--config", "tiny", "--steps", "3", "--overwrite")) == 0
    assert read_checkpoint(out / "checkpoint.pt")["step"] == 3
    with pytest.raises(FileExistsError, match="already holds a run"):  # the library too
        train(data, out=out, config="tiny", steps=2, progress=False)


@pytest.mark.parametrize("steps", [STEPS - 2, STEPS])
def test_resume_of_a_run_already_at_the_steps_says_so_and_leaves_it(
    data, run, steps, tmp_path, capsys
):
    out = tmp_path / "r"
    out.mkdir()
    (out / "checkpoint.pt").write_bytes(run.read_bytes())
    assert main(_train(data, out, "--steps", str(steps), "--resume")) == 0
    err = _one_line(capsys)
    assert f"already holds {STEPS} steps (--steps {steps} asked): nothing to train" in err
    assert (out / "checkpoint.pt").read_bytes() == run.read_bytes()
    assert sorted(p.name for p in out.iterdir()) == [".drake_grasp.lock", "checkpoint.pt"]


def _bad_checkpoint(kind: str, folder: Path, run: Path) -> Path:
    path = folder / f"{kind}.pt"
    if kind == "empty":
        path.write_bytes(b"")
    elif kind == "truncated":
        path.write_bytes(run.read_bytes()[: run.stat().st_size // 2])
    elif kind == "damaged":  # the zip's directory intact, a stored file cut short
        payload = run.read_bytes()
        path.write_bytes(payload[: len(payload) // 2] + payload[-300:])
    elif kind == "text":
        path.write_text("model: 3\nnot a checkpoint\n")
    elif kind == "not_ours":
        torch.save({"weights": torch.zeros(3)}, path)
    elif kind == "tensor":
        torch.save(torch.zeros(3), path)
    elif kind == "pickled_command":
        record = read_checkpoint(run)
        record["config"] = PickledCommand(f"touch {folder / 'code_ran'}")
        torch.save(record, path)
    elif kind == "old_format":  # what the package wrote before records were plain data
        record = read_checkpoint(run)
        record["losses"] = np.asarray(record["losses"], np.float32)
        record["torch_version"] = torch.__version__  # a TorchVersion
        torch.save(record, path)
    return path


BAD_KINDS = (
    "empty",
    "truncated",
    "damaged",
    "text",
    "not_ours",
    "tensor",
    "pickled_command",
    "old_format",
)


@pytest.mark.parametrize("reader", ["generate", "resume", "classifier_backbone", "dagdiff_head"])
@pytest.mark.parametrize("kind", BAD_KINDS)
def test_a_bad_checkpoint_is_one_line_naming_it_and_exit_2(
    data, run, kind, reader, tmp_path, capsys
):
    path = _bad_checkpoint(kind, tmp_path, run)
    if reader == "generate":
        argv = ["generate", "cgdf", "--ckpt", str(path), "--object", "bar", "--n", "2"]
        argv += ["--out", str(tmp_path / "g.h5")]
    elif reader == "resume":
        out = tmp_path / "run"
        out.mkdir()
        path = path.rename(out / "checkpoint.pt")
        argv = _train(data, out, "--steps", "9", "--resume")
    elif reader == "classifier_backbone":
        argv = _train(data, tmp_path / "c", "--config", "tiny", "--steps", "2")
        argv[1] = "cgdf-classifier"
        argv += ["--backbone", str(path)]
    else:
        argv = _train(data, tmp_path / "d", "--config", "tiny", "--steps", "2")
        argv[1] = "dagdiff"
        argv += ["--stage", "collision", "--backbone", str(path)]
    assert main(argv) == 2
    err = _one_line(capsys)
    assert f"checkpoint '{path}'" in err, err
    if kind in ("pickled_command", "old_format"):
        assert "python -m learning.training.convert_checkpoint" in err
    assert not (tmp_path / "code_ran").exists(), "loading the checkpoint ran its code"
    assert not (tmp_path / "g.h5").exists()


def test_checkpoints_are_plain_data_loaded_with_weights_only(run, tmp_path):
    SHIPPED_CHECKPOINTS = {
        name: spec.shipped_checkpoint for name, spec in LEARNERS.items() if spec.shipped_checkpoint
    }
    for path in (run, release_checkpoint(run, tmp_path / "r.pt"), *SHIPPED_CHECKPOINTS.values()):
        record = torch.load(path, map_location="cpu", weights_only=True)
        assert isinstance(record["torch_version"], str) and record["model"]
    assert SHIPPED_CHECKPOINTS.keys() == {"cgdf", "se3dif", "vcgs", "dagdiff"}
    for path in SHIPPED_CHECKPOINTS.values():
        assert path.stat().st_size < 4 * 2**20
    converted = plain_data({"a": np.arange(3.0, dtype=np.float32), "b": np.int64(4)})
    assert converted["a"].dtype == torch.float32 and type(converted["b"]) is int

    @dataclasses.dataclass
    class Settings:
        lr: float = 1e-3

    with pytest.raises(TypeError, match=r"record\.config is a .*Settings, not plain data"):
        plain_data({"config": Settings()})


def test_an_old_format_checkpoint_converts_once_with_the_same_weights(run, tmp_path):
    old = _bad_checkpoint("old_format", tmp_path, run)
    with pytest.raises(CheckpointError, match="convert_checkpoint"):
        read_checkpoint(old)
    new = tmp_path / "new.pt"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    command = [sys.executable, "-m", "learning.training.convert_checkpoint", str(old), str(new)]
    done = subprocess.run(command, cwd=REPOSITORY, env=env, capture_output=True, timeout=300)
    assert done.returncode == 0, done.stderr.decode()
    assert "Warning" not in done.stderr.decode()
    record, original = read_checkpoint(new), read_checkpoint(run)
    assert record["model"].keys() == original["model"].keys()
    for key, value in original["model"].items():
        copy = record["model"][key]
        assert copy.dtype == value.dtype and torch.equal(copy, value)
    a = generate(run, object="bar", n=3, seed=2)
    b = generate(new, object="bar", n=3, seed=2)
    np.testing.assert_array_equal(a.singles, b.singles)
    # What is not a record of ours is not converted.
    command[-2:] = [str(_bad_checkpoint("not_ours", tmp_path, run)), str(tmp_path / "x.pt")]
    done = subprocess.run(command, cwd=REPOSITORY, env=env, capture_output=True, timeout=300)
    err = done.stderr.decode().strip()
    assert done.returncode == 2 and len(err.splitlines()) == 1 and "not a drake-grasp" in err
    assert not (tmp_path / "x.pt").exists()
