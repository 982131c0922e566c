"""The learning commands' inputs (issue 24): data folders mixing grippers, the classifiers'
backbone, config files of the wrong type, and the torch thread count.

Data: the learners' tiny bar data set (``conftest.bar_learning_data``: Franka hands) and one
bar file built for the Robotiq 2F-85 (about 3 s). Trainings are ``tiny`` and a few steps.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import pytest
import torch

import learning.training.threads as threads
from drake_grasp.cli import main
from drake_grasp.commands.common import import_learning, load_yaml_config
from drake_grasp.config_types import typed_value
from drake_grasp.pipeline import BuildConfig
from drake_grasp.reporting.report_config import ReportConfig
from learning.cgdf.config import load_config, preset_config
from learning.classifiers.config import DEFAULT_BACKBONE
from learning.classifiers.config import load_config as classifier_config
from learning.dagdiff.config import load_config as dagdiff_config
from learning.data.objects import CACHE_FOLDER, ObjectDataset, learned_gripper
from learning.data.pairs import PairDataset
from learning.registry import learner_spec
from learning.training.loop import train
from learning.vcgs.config import load_config as vcgs_config

TINY = ["--config", "tiny", "--steps", "2", "--threads", "1", "--no-progress"]


@pytest.fixture(autouse=True)
def one_thread():
    """Each test starts and ends with one torch thread (a training sets the process's count)."""
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(1)


@pytest.fixture(scope="module")
def franka(bar_learning_data):
    return bar_learning_data


@pytest.fixture(scope="module")
def mixed(franka, tmp_path_factory):
    """A folder of a Franka file (bar_s0) and a Robotiq one (bar_s5)."""
    robotiq = tmp_path_factory.mktemp("robotiq")
    argv = ["build", "--objects", "bar", "--object-seeds", "5", "--singles", "40"]
    argv += ["--max-passing", "20", "--gripper", "robotiq_2f85", "--out", str(robotiq)]
    assert main([*argv, "--workers", "1", "--no-progress"]) == 0
    out = tmp_path_factory.mktemp("mixed") / "data"
    out.mkdir()
    shutil.copy(franka / "bar_s0.h5", out)
    shutil.copy(robotiq / "bar_s5.h5", out)
    return out


def one_line(capsys) -> str:
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    return err


# Item 6: a data folder mixing grippers.


@pytest.mark.parametrize("learner", ["cgdf", "pointnetgpd"])
def test_a_folder_mixing_grippers_is_refused_before_any_file_is_read(
    learner, mixed, tmp_path, capsys
):
    out = tmp_path / "run"
    argv = ["train", learner, "--data", str(mixed), "--out", str(out), *TINY]
    assert main(argv) == 2
    err = one_line(capsys)
    assert "mixes gripper" in err and "bar_s0.h5" in err and "bar_s5.h5" in err
    assert "panda_hand" in err and "robotiq_2f85" in err and "folder of their own" in err
    assert not (out / "checkpoint.pt").exists()
    assert not (mixed / CACHE_FOLDER).exists()  # refused before any SDF cache was computed


def test_the_learned_gripper_is_one_every_file_carries():
    files = [Path("a.h5"), Path("b.h5")]
    # The first file's left gripper is not in b.h5, its right one is in both: learned.
    assert learned_gripper(files, [("robotiq_2f85", "panda_hand")] * 2, "", "d") == "robotiq_2f85"
    both = [("robotiq_2f85", "panda_hand"), ("panda_hand", "panda_hand")]
    assert learned_gripper(files, both, "", "d") == "panda_hand"
    with pytest.raises(ValueError, match="b.h5 has panda_hand"):
        learned_gripper(files, both, "robotiq_2f85", "d")
    with pytest.raises(ValueError, match="no file has the gripper 'other'"):
        learned_gripper(files, both, "other", "d")


def test_the_summary_counts_the_files_used(franka, capsys):
    config = preset_config("tiny").data
    config.held_out_seeds = [1]
    dataset = ObjectDataset(franka, config, progress=True)
    assert [o.name for o in dataset.objects] == ["bar_s0"]
    assert "data set: 1 of 2 files used (1 held out)" in capsys.readouterr().err
    pairs = PairDataset(franka, config, split="all", progress=True)
    assert len(pairs.objects) == 2 and pairs.grippers == ("panda_hand", "panda_hand")
    assert "data set: 2 of 2 files used\n" in capsys.readouterr().err


# Item 8: the classifiers' backbone.


def test_pointnetgpd_records_no_backbone_and_refuses_one(franka, tmp_path):
    result = train(franka, out=tmp_path / "p", learner="pointnetgpd", config="tiny", steps=2,
                   threads=1, progress=False)  # fmt: skip
    record = torch.load(result.checkpoint, weights_only=True)
    assert record["backbone_record"] is None and record["config"]["backbone"] == ""
    path = tmp_path / "p.yaml"
    path.write_text(f"preset: tiny\nbackbone: {DEFAULT_BACKBONE}\n")
    with pytest.raises(ValueError, match="Dual-PointNetGPD reads no backbone"):
        learner_spec("pointnetgpd").load_config(path)


def test_the_cgdf_classifier_default_backbone_is_stated():
    assert learner_spec("cgdf-classifier").load_config("tiny").backbone == DEFAULT_BACKBONE
    assert classifier_config("tiny").backbone == ""  # the shared config: no backbone


def test_train_help_names_the_default_backbone(capsys):
    assert main(["train", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "default: the shipped learning/checkpoints/cgdf_small.pt" in text


def test_the_cgdf_classifier_names_its_backbone_and_warns_on_another_data_set(
    franka, tmp_path, capsys
):
    backbone = train(franka, out=tmp_path / "b", config="tiny", steps=2, threads=1,
                     progress=False)  # fmt: skip
    hash12 = backbone.dataset_hash[:12]
    argv = ["train", "cgdf-classifier", "--backbone", str(backbone.checkpoint), *TINY[:-1]]
    assert main([*argv, "--data", str(franka), "--out", str(tmp_path / "same")]) == 0
    err = capsys.readouterr().err
    assert f"backbone {backbone.checkpoint}, 2 steps on data set {hash12}" in err
    assert "warning" not in err
    other = tmp_path / "other"
    other.mkdir()
    shutil.copy(franka / "bar_s1.h5", other)
    assert main([*argv, "--data", str(other), "--out", str(tmp_path / "other_run")]) == 0
    err = capsys.readouterr().err
    assert f"warning: the backbone {backbone.checkpoint} was trained on data set {hash12}" in err


# Item 13: config files of the wrong type.


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("train: {lr: fast}", "train.lr: expected a number, got 'fast'"),
        ("train: {checkpoint_steps: 100.7}", "checkpoint_steps: expected an integer, got 100.7"),
        ("train: {bogus: 1}", "train.bogus: unknown field 'bogus'"),
        ("data: {held_out_seeds: [1, x]}", r"data.held_out_seeds\[1\]: expected an integer"),
        ("train: {sdf_clip: [0.1]}", "train.sdf_clip: expected a list of 2 numbers"),
        ("data: {augment: 3}", "data.augment: expected a string, got 3"),
        ("train: [1", "is not YAML"),
    ],
)  # fmt: skip
def test_a_mistyped_config_file_names_the_file_and_the_key(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(f"preset: tiny\n{text}\n")
    with pytest.raises(ValueError, match=message) as error:
        load_config(path)
    assert str(path) in str(error.value)


def test_integral_floats_and_exponents_are_read_as_their_fields_type(tmp_path):
    path = tmp_path / "ok.yaml"
    path.write_text("preset: tiny\ntrain: {checkpoint_steps: 100.0, lr: 1e-4, grad_clip: 2}\n")
    config = load_config(path)
    assert config.train.checkpoint_steps == 100 and isinstance(config.train.checkpoint_steps, int)
    assert config.train.lr == 1e-4 and isinstance(config.train.grad_clip, float)


@pytest.mark.parametrize("loader", [classifier_config, dagdiff_config, vcgs_config])
def test_every_learners_config_is_type_checked(loader, tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("preset: tiny\ntrain: {objects_per_batch: 2.5}\n")
    with pytest.raises(ValueError, match="train.objects_per_batch: expected an integer, got 2.5"):
        loader(path)


def test_typed_values():
    assert typed_value(None, int | None, "w") is None
    assert typed_value([1, 2], tuple[float, float], "w") == (1.0, 2.0)
    with pytest.raises(ValueError, match="w: expected an integer, got True"):
        typed_value(True, int, "w")
    with pytest.raises(ValueError, match="expected true or false, got 'yes please'"):
        typed_value("yes please", bool, "w")
    with pytest.raises(ValueError, match="expected an integer, got inf"):
        typed_value(float("inf"), int, "w")


def test_train_with_a_mistyped_config_is_one_line_exit_2(franka, tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text("preset: tiny\ntrain: {lr: fast}\n")
    argv = ["train", "cgdf", "--data", str(franka), "--out", str(tmp_path / "r")]
    assert main([*argv, "--config", str(path), "--steps", "2", "--no-progress"]) == 2
    err = one_line(capsys)
    assert str(path) in err and "train.lr: expected a number, got 'fast'" in err


def test_core_config_files_are_type_checked(tmp_path, capsys):
    path = tmp_path / "build.yaml"
    path.write_text("seed: fast\n")
    argv = ["build", "--objects", "bar", "--out", str(tmp_path / "o"), "--config", str(path)]
    assert main(argv) == 2
    assert "seed: expected an integer, got 'fast'" in one_line(capsys)
    path.write_text("sampling: {num_grasps: 100.7}\n")
    with pytest.raises(ValueError, match=r"build.yaml: sampling.num_grasps: expected an integer"):
        load_yaml_config(BuildConfig, str(path))
    path.write_text("sampling: {num_grasps: 100.0}\n")
    assert load_yaml_config(BuildConfig, str(path)).sampling.num_grasps == 100
    # A data set file's meta/config: its build entry is checked.
    path.write_text("object: {name: bar}\nbuild: {seed: 1.5}\n")
    with pytest.raises(ValueError, match="build.yaml: build.seed: expected an integer, got 1.5"):
        load_yaml_config(BuildConfig, str(path))
    path.write_text("lift: {close_duration: slow}\n")
    with pytest.raises(ValueError, match="lift.close_duration: expected a number, got 'slow'"):
        load_yaml_config(ReportConfig, str(path))


# Item 16: the torch thread count.


def test_the_default_thread_count_takes_the_free_cores_split_over_the_processes(monkeypatch):
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    assert threads.default_threads(cores=16, load=0.2, processes=1) == 16
    assert threads.default_threads(cores=16, load=0.2, processes=4) == 4
    assert threads.default_threads(cores=8, load=3.4, processes=1) == 5
    assert threads.default_threads(cores=2, load=7.0, processes=1) == 1  # a busy machine
    assert threads.default_threads(cores=2, load=0.0, processes=4) == 1  # at least one
    monkeypatch.setenv("LOCAL_WORLD_SIZE", "2")
    assert threads.local_processes() == 2
    monkeypatch.setenv("OMP_NUM_THREADS", "3")  # the user's choice is kept
    assert threads.default_threads() == threads.TORCH_DEFAULT_THREADS


def test_a_run_records_its_thread_count_and_a_resume_keeps_it(franka, tmp_path, monkeypatch):
    chosen = threads.TORCH_DEFAULT_THREADS + 1  # neither torch's default nor one
    monkeypatch.setattr(threads, "default_threads", lambda **_: chosen)
    torch.set_num_threads(threads.TORCH_DEFAULT_THREADS)  # as in a fresh process
    first = train(franka, out=tmp_path / "r", config="tiny", steps=2, progress=False)
    assert torch.get_num_threads() == chosen
    record = torch.load(first.checkpoint, weights_only=True)
    assert record["threads"] == chosen and type(record["threads"]) is int
    torch.set_num_threads(threads.TORCH_DEFAULT_THREADS)
    resumed = train(franka, out=tmp_path / "r", steps=3, resume=True, progress=False)
    assert torch.load(resumed.checkpoint, weights_only=True)["threads"] == chosen
    given = train(franka, out=tmp_path / "r", steps=4, resume=True, threads=1, progress=False)
    assert torch.load(given.checkpoint, weights_only=True)["threads"] == 1
    assert torch.get_num_threads() == 1


def test_a_count_the_process_set_is_kept(franka, tmp_path, monkeypatch):
    monkeypatch.setattr(threads, "default_threads", lambda **_: threads.TORCH_DEFAULT_THREADS)
    torch.set_num_threads(threads.TORCH_DEFAULT_THREADS + 2)
    result = train(franka, out=tmp_path / "r", config="tiny", steps=1, progress=False)
    assert torch.load(result.checkpoint, weights_only=True)["threads"] == (
        threads.TORCH_DEFAULT_THREADS + 2
    )


def test_commands_without_threads_take_the_default(monkeypatch):
    chosen = threads.TORCH_DEFAULT_THREADS + 1
    monkeypatch.setattr(threads, "default_threads", lambda **_: chosen)
    torch.set_num_threads(threads.TORCH_DEFAULT_THREADS)  # as a command starts
    import_learning(argparse.Namespace(threads=None))
    assert torch.get_num_threads() == chosen
    import_learning(argparse.Namespace(threads=1))
    assert torch.get_num_threads() == 1
