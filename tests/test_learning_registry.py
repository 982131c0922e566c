"""The learner registry (the one list of names) and the config checks made where configs load.

No data set: the specs, the presets and the shipped checkpoints only (seconds).
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import pytest

from drake_grasp.cli import main
from learning.dagdiff.config import config_from_dict as dagdiff_config
from learning.dagdiff.config import preset_config as dagdiff_preset
from learning.dagdiff.spec import build_model as build_dagdiff_model
from learning.registry import (
    KINDS,
    LEARNERS,
    learner_names,
    learner_spec,
    learners_of_kind,
    shipped_checkpoint,
)
from learning.training.loop import load_checkpoint
from learning.vcgs.config import load_config as vcgs_config


def test_every_spec_is_found_by_its_own_name_and_says_what_it_is():
    assert learner_names() == (
        "cgdf",
        "se3dif",
        "vcgs",
        "dagdiff",
        "pointnetgpd",
        "cgdf-classifier",
    )
    for name, spec in LEARNERS.items():
        assert spec.name == name and spec.kind in KINDS
        config = spec.load_config("tiny")
        assert "objects x" in spec.describe_batch(config)
        # A generator ships a small checkpoint of its own file; a classifier generates nothing.
        assert (spec.generate is None) == (spec.kind == "classifier")
        assert (spec.shipped_checkpoint is None) == (spec.kind == "classifier")
    assert learners_of_kind("classifier") == ("pointnetgpd", "cgdf-classifier")
    with pytest.raises(ValueError, match="unknown learner 'x'; choose from cgdf, se3dif"):
        learner_spec("x")


@pytest.mark.parametrize("learner", ["cgdf", "se3dif", "vcgs", "dagdiff"])
def test_each_shipped_checkpoint_is_its_learners_and_loads(learner):
    path = shipped_checkpoint(learner)
    assert path.name == f"{learner}_small.pt"
    _, config, record = load_checkpoint(path, learner=learner)
    assert record["learner"] == learner and config.preset == "small"


def test_naming_the_learners_imports_no_torch():
    code = "import sys, learning.registry as r; r.learner_names(); print('torch' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.strip() == "False", done.stderr


def test_a_classifier_does_not_generate(tmp_path, capsys):
    argv = ["generate", "pointnetgpd", "--object", "bar", "--n", "2", "--out", str(tmp_path / "g")]
    assert main([*argv, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "pointnetgpd does not generate grasps" in err and "cgdf, se3dif, vcgs, dagdiff" in err


def test_a_config_flag_of_another_learner_is_refused(tmp_path, capsys):
    argv = ["train", "cgdf", "--data", str(tmp_path), "--out", str(tmp_path / "run")]
    assert main([*argv, "--stage", "fc"]) == 2
    assert "--stage applies to dagdiff, not cgdf" in capsys.readouterr().err


def test_dagdiff_configs_are_checked_where_they_load_generation_included():
    # A checkpoint's stored config goes through config_from_dict when it loads to generate.
    with pytest.raises(ValueError, match="stage 'bogus'"):
        dagdiff_config({"preset": "tiny", "stage": "bogus"})
    with pytest.raises(ValueError, match="--backbone"):
        dagdiff_config({"preset": "tiny", "stage": "collision"})
    assert dagdiff_config({"preset": "tiny", "stage": "collision", "backbone": "b.pt"}).stage


def test_vcgs_keep_fraction_is_checked_when_the_config_loads(tmp_path):
    path = tmp_path / "v.yaml"
    path.write_text("preset: tiny\nsampler: {keep_fraction: 0.0}\n")
    with pytest.raises(ValueError, match="sampler.keep_fraction = 0.0 must be in"):
        vcgs_config(str(path))
    for field, value, message in (
        ("refine_steps", -1, "sampler.refine_steps = -1; 0 or more"),
        ("refine_translation", 0.0, "sampler.refine_translation = 0.0 must be > 0"),
        ("refine_rotation", -0.1, "sampler.refine_rotation = -0.1 must be > 0"),
    ):
        path.write_text(f"preset: tiny\nsampler: {{{field}: {value}}}\n")
        with pytest.raises(ValueError, match=message):
            vcgs_config(str(path))


def test_a_head_stage_keeps_its_frozen_backbone_in_eval_mode():
    record = {"grippers": ["panda_hand", "panda_hand"]}
    head = dataclasses.replace(dagdiff_preset("tiny"), stage="collision", backbone="b.pt")
    frozen = build_dagdiff_model(head, record).train()
    assert not frozen.encoder.training and not frozen.features.training
    assert frozen.collision_head.training
    backbone = build_dagdiff_model(dagdiff_preset("tiny"), record).train()
    assert backbone.encoder.training and backbone.features.training
