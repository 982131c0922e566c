"""The one training loop with a learner of the test's own, and the dual-arm pair data set.

The toy learner fits y = 3 x with two linear layers of which only one is trained, so the test
can check what the loop does independently of any grasp model: the frozen part stays put, a
resumed run continues the uninterrupted loss curve, the checkpoint names the learner and loads
back through its spec.
"""

from __future__ import annotations

import dataclasses
import os
import signal
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from drake_grasp.cli import main
from drake_grasp.dataset import read_grasp_file
from drake_grasp.stability.da2 import DA2_QUALITY
from learning.data.config import DataConfig
from learning.data.pairs import PairDataset, balanced_indices, da2_labels_of
from learning.data.transforms import moved_poses
from learning.registry import SPEC_PATHS, LearnerSpec, learner_spec
from learning.training.checkpoints import read_checkpoint
from learning.training.configs import TrainConfig, update_dataclass
from learning.training.loop import TrainingInterrupted, load_checkpoint, train

torch.set_num_threads(1)


@dataclass
class ToyConfig:
    preset: str = "tiny"
    frozen_init: float = 0.5
    backbone: str = ""
    train: TrainConfig = field(default_factory=lambda: TrainConfig(lr=0.2, checkpoint_steps=5))

    def to_dict(self) -> dict:
        import dataclasses

        return dataclasses.asdict(self)


class ToyDataset:
    hash = "toy"
    objects = [type("Obj", (), {"path": Path("toy.h5")})()]


class ToyModel(torch.nn.Module):
    def __init__(self, frozen_init: float):
        super().__init__()
        self.frozen = torch.nn.Linear(1, 1, bias=False)
        self.trained = torch.nn.Linear(1, 1, bias=False)
        torch.nn.init.constant_(self.frozen.weight, frozen_init)

    def forward(self, x):
        return self.trained(self.frozen(x))


def _toy_config(config):
    if isinstance(config, ToyConfig):
        return config
    return ToyConfig()


def _toy_draw(dataset, config, seed, step, slots):
    rng = np.random.default_rng([seed, step, int(slots[0])])
    x = torch.as_tensor(rng.normal(size=(16, 1)), dtype=torch.float32)
    return {"x": x, "y": 3 * x}


def _toy_losses(model, batch, config):
    loss = ((model(batch["x"]) - batch["y"]) ** 2).mean()
    return loss, loss.detach() * 0 + model.trained.weight.detach()[0, 0]


TOY_SPEC = LearnerSpec(
    name="toy",
    display_name="Toy",
    kind="single-arm",
    loss_names=("total", "weight"),
    load_config=_toy_config,
    config_from_dict=lambda values: update_dataclass(ToyConfig(), values, "toy"),
    make_dataset=lambda data, config, **kw: ToyDataset(),
    dataset_record=lambda dataset: {"toy_field": 7},
    build_model=lambda config, record: ToyModel(config.frozen_init),
    draw_step=_toy_draw,
    step_losses=_toy_losses,
    describe_batch=lambda config: "one toy batch",
    trainable_parameters=lambda model, config: model.trained.parameters(),
)


@pytest.fixture
def toy(monkeypatch):
    monkeypatch.setitem(SPEC_PATHS, "toy", f"{__name__}:TOY_SPEC")
    return "toy"


def test_the_loop_trains_only_the_spec_parameters_and_resumes_exactly(toy, tmp_path):
    full = train("unused", out=tmp_path / "full", learner=toy, steps=120, progress=False)
    # frozen 0.5: the trained weight must reach 3 / 0.5 = 6 for the loss to vanish.
    assert full.losses[-1, 0] < 1e-3 * full.losses[0, 0]
    model, config, record = load_checkpoint(full.checkpoint, learner=toy)
    assert model.frozen.weight.item() == 0.5
    assert model.trained.weight.item() == pytest.approx(6.0, rel=1e-2)
    assert record["loss_names"] == ["total", "weight"] and record["toy_field"] == 7
    assert record["learner"] == "toy" and isinstance(config, ToyConfig)

    train("unused", out=tmp_path / "part", learner=toy, steps=15, progress=False)
    resumed = train(
        "unused", out=tmp_path / "part", learner=toy, steps=120, resume=True, progress=False
    )
    np.testing.assert_array_equal(resumed.losses, full.losses)


def test_overrides_reach_the_config_and_a_resume_must_match_them(toy, tmp_path):
    run = train(
        "unused",
        out=tmp_path / "run",
        learner=toy,
        overrides={"frozen_init": 1.5},
        steps=3,
        progress=False,
    )
    model, config, _ = load_checkpoint(run.checkpoint)
    assert config.frozen_init == 1.5 and model.frozen.weight.item() == 1.5
    with pytest.raises(ValueError, match="same --config"):
        train(
            "unused",
            out=tmp_path / "run",
            learner=toy,
            overrides={"frozen_init": 2.0},
            steps=5,
            resume=True,
            progress=False,
        )
    with pytest.raises(ValueError, match="unknown field 'nope'"):
        train("unused", out=tmp_path / "x", learner=toy, overrides={"nope": 1}, progress=False)


def test_a_run_on_a_backbone_records_how_the_backbone_was_trained(toy, tmp_path):
    import hashlib

    first = train("unused", out=tmp_path / "first", learner=toy, steps=7, progress=False)
    second = train(
        "unused",
        out=tmp_path / "second",
        learner=toy,
        overrides={"backbone": str(first.checkpoint)},
        steps=3,
        progress=False,
    )
    lineage = read_checkpoint(second.checkpoint)["backbone_record"]
    assert lineage["step"] == 7 and lineage["learner"] == "toy"
    assert lineage["sha256"] == hashlib.sha256(first.checkpoint.read_bytes()).hexdigest()
    assert lineage["final_losses"] == pytest.approx(first.losses.mean(0).tolist())
    assert lineage["backbone_record"] is None
    assert read_checkpoint(first.checkpoint)["backbone_record"] is None


def test_load_checkpoint_refuses_another_learner(toy, tmp_path):
    run = train("unused", out=tmp_path / "run", learner=toy, steps=2, progress=False)
    with pytest.raises(ValueError, match="is a toy checkpoint, not cgdf"):
        load_checkpoint(run.checkpoint, learner="cgdf")
    with pytest.raises(ValueError, match="unknown learner 'nope'"):
        learner_spec("nope")


@pytest.fixture(scope="module")
def pair_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("pair_data")
    argv = ["build", "--objects", "bar", "--object-seeds", "0", "100", "--singles", "40"]
    argv += ["--max-passing", "20", "--labels", "da2", "--out", str(out), "--workers", "1"]
    assert main([*argv, "--no-progress"]) == 0
    return out


def test_da2_labels_computed_on_the_contacts_equal_the_stored_ones(pair_data, tmp_path):
    from drake_grasp.evaluation.sources import load_source

    path = sorted(pair_data.glob("*.h5"))[0]
    stored = read_grasp_file(path).qualities[DA2_QUALITY] > 0
    copy = tmp_path / path.name
    copy.write_bytes(path.read_bytes())
    with h5py.File(copy, "a") as f:
        del f[f"grasps/qualities/{DA2_QUALITY}"]
    source = load_source(copy)
    assert DA2_QUALITY not in source.data.qualities
    np.testing.assert_array_equal(da2_labels_of(source.data, source.obj), stored)


def test_pair_dataset_serves_both_label_sources_on_the_stored_pairs(pair_data):
    config = DataConfig(num_points=128, sdf_cache_points=500, sdf_points_per_object=32)
    train_split = PairDataset(pair_data, config, split="train")
    held_out = PairDataset(pair_data, config, split="held_out")
    assert [o.name for o in train_split.objects] == ["bar_s0"]
    assert [o.name for o in held_out.objects] == ["bar_s100"]
    obj = train_split.objects[0]
    data = read_grasp_file(obj.path)
    np.testing.assert_array_equal(obj.pairs, data.X_WG)
    np.testing.assert_array_equal(obj.labels, data.labels)
    np.testing.assert_array_equal(obj.da2_labels, data.qualities[DA2_QUALITY] > 0)
    np.testing.assert_array_equal(obj.label_array("da2"), obj.da2_labels)
    item = train_split.draw(0, np.random.default_rng(3), pairs=40, balance=0.25, singles=5)
    assert item["pairs"].shape == (40, 2, 4, 4) and item["singles"].shape == (5, 4, 4)
    assert item["labels"].sum() == 10  # a quarter from the passing pairs
    assert torch.allclose(item["cloud"].mean(0), torch.zeros(3), atol=1e-5)


def test_balanced_indices_and_moved_poses_by_hand():
    labels = np.array([True, False, False, False])
    rng = np.random.default_rng(0)
    picked = balanced_indices(labels, 10, 0.5, rng)
    assert (picked == 0).sum() == 5 and set(picked[5:]) <= {1, 2, 3}
    assert (balanced_indices(np.zeros(4, bool), 6, 0.5, rng) < 4).all()
    X = np.eye(4)[None].repeat(2, 0)
    X[1, :3, 3] = [1.0, 0.0, 0.0]
    Rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    moved = moved_poses(X, np.array([1.0, 0.0, 0.0]), Rz)
    # The second pose sat on the centre: it lands on the origin; the first at (-1, 0, 0)
    # rotated by +90 deg about z, i.e. (0, -1, 0), and its frame turned with it.
    np.testing.assert_allclose(moved[1, :3, 3], 0.0, atol=1e-12)
    np.testing.assert_allclose(moved[0, :3, 3], [0.0, -1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(moved[0, :3, :3], Rz)


def _interrupting_losses(model, batch, config):
    """The toy's losses, with Ctrl-C in the middle of the step ``INTERRUPT_AT`` (0-based)."""
    if _interrupting_losses.calls == INTERRUPT_AT:
        os.kill(os.getpid(), signal.SIGINT)
    _interrupting_losses.calls += 1
    return _toy_losses(model, batch, config)


INTERRUPT_AT = 7
INTERRUPTING_SPEC = dataclasses.replace(TOY_SPEC, step_losses=_interrupting_losses)


def test_sigint_inside_a_step_saves_that_whole_step_and_the_run_resumes_exactly(
    toy, monkeypatch, tmp_path
):
    # Python's own handler, as at a terminal: a shell that starts pytest in the background
    # hands it SIGINT ignored, where the loop rightly leaves SIGINT alone.
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        _sigint_inside_a_step(toy, monkeypatch, tmp_path)
    finally:
        signal.signal(signal.SIGINT, inherited)


def _sigint_inside_a_step(toy, monkeypatch, tmp_path) -> None:
    full = train("unused", out=tmp_path / "full", learner=toy, steps=20, progress=False)
    _interrupting_losses.calls = 0
    monkeypatch.setitem(SPEC_PATHS, "toy", f"{__name__}:INTERRUPTING_SPEC")
    with pytest.raises(TrainingInterrupted) as stopped:
        train("unused", out=tmp_path / "part", learner=toy, steps=20, progress=False)
    # The step in progress ends: its optimiser step and its losses are both in the record.
    assert stopped.value.step == INTERRUPT_AT + 1 and stopped.value.total == 20
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    record = read_checkpoint(tmp_path / "part" / "checkpoint.pt")
    assert record["step"] == INTERRUPT_AT + 1 == len(record["losses"])
    assert record["final"] is False
    monkeypatch.setitem(SPEC_PATHS, "toy", f"{__name__}:TOY_SPEC")
    resumed = train(
        "unused", out=tmp_path / "part", learner=toy, steps=20, resume=True, progress=False
    )
    np.testing.assert_array_equal(resumed.losses, full.losses)


def test_learning_rate_decay_and_weight_average_resume_exactly_and_average_by_hand(
    toy, tmp_path, monkeypatch
):
    decayed = TrainConfig(lr=0.2, checkpoint_steps=5, lr_decay_steps=30, ema_decay=0.9)
    monkeypatch.setattr(ToyConfig, "__init__", _with_train(decayed))
    full = train("unused", out=tmp_path / "full", learner=toy, steps=60, progress=False)
    record = read_checkpoint(full.checkpoint)
    # The rate followed the half cosine to lr_final_fraction and stayed there.
    assert record["optimizer"]["param_groups"][0]["lr"] == pytest.approx(0.2 * 0.1)
    # The average by hand: the weight after step k is the one the loss of step k + 1 read,
    # the first update copies it.
    after = list(full.losses[1:, 1]) + [float(record["model"]["trained.weight"])]
    average = after[0]
    for weight in after[1:]:
        average = 0.9 * average + 0.1 * weight
    assert record["ema_updates"] == 60
    assert float(record["ema_parameters"]["trained.weight"]) == pytest.approx(average, rel=1e-5)
    model, _, _ = load_checkpoint(full.checkpoint, learner=toy)
    assert model.trained.weight.item() == pytest.approx(average, rel=1e-5)
    assert model.trained.weight.item() != pytest.approx(after[-1], rel=1e-3)

    train("unused", out=tmp_path / "part", learner=toy, steps=15, progress=False)
    resumed = train(
        "unused", out=tmp_path / "part", learner=toy, steps=60, resume=True, progress=False
    )
    np.testing.assert_array_equal(resumed.losses, full.losses)
    again = read_checkpoint(resumed.checkpoint)
    assert torch.equal(
        again["ema_parameters"]["trained.weight"], record["ema_parameters"]["trained.weight"]
    )


def _with_train(train_config: TrainConfig):
    original = ToyConfig.__init__

    def init(self, *args, **kwargs):
        original(self, *args, **kwargs)
        self.train = dataclasses.replace(train_config)

    return init


def test_learning_rate_factor_is_a_half_cosine_then_flat():
    from learning.training.configs import learning_rate_factor

    config = TrainConfig(lr_decay_steps=100, lr_final_fraction=0.2)
    assert learning_rate_factor(config, 0) == 1.0
    assert learning_rate_factor(config, 50) == pytest.approx(0.6)
    assert learning_rate_factor(config, 100) == pytest.approx(0.2)
    assert learning_rate_factor(config, 1000) == pytest.approx(0.2)
    assert learning_rate_factor(TrainConfig(), 10**6) == 1.0


def test_a_checkpoint_older_than_a_field_reads_its_released_default_not_the_preset(tmp_path):
    # The CGDF shipped until issue 25's item 4 (a fixture now) was written before the recipe's
    # fields; small carries the recipe
    # now, so filling the missing fields from the preset would sample it with another
    # parametrisation, time input and rotation update than it was trained with.
    from learning.cgdf.config import load_config

    record = read_checkpoint(
        Path(__file__).resolve().parent / "fixtures" / "cgdf_small_2026_12_16.pt"
    )
    assert "parametrisation" not in record["config"]["diffusion"]
    assert record["config"]["preset"] == "small"
    _, config, _ = load_checkpoint(
        Path(__file__).resolve().parent / "fixtures" / "cgdf_small_2026_12_16.pt"
    )
    released = (
        config.diffusion.parametrisation,
        config.model.time_input,
        config.sampler.rotation_update,
    )
    assert released == ("score", "t", "left")
    assert (config.train.ema_decay, config.train.lr_decay_steps) == (0.0, 0)
    # What was stored is kept; the preset of today is the recipe.
    assert config.data.grasps_per_object == record["config"]["data"]["grasps_per_object"] == 32
    recipe = load_config("small")
    assert (recipe.diffusion.parametrisation, recipe.sampler.rotation_update) == ("noise", "chart")
