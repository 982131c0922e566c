"""The stability classifiers at ``tiny`` size: training accuracy, label sources, the frozen
backbone, ranking, and ``drake-grasp train pointnetgpd --labels da2`` end to end.

One small data set (the library bar, dimension seeds 0 and 1, built with ``--labels da2`` so the
file stores DA2's labels beside ours: about 3 s) serves every test. References are read from
the files with h5py (labels), from the shipped CGDF checkpoint with torch.load (the backbone),
or are hand-made (a separable labelling, a stub model's scores).
"""

from __future__ import annotations

import dataclasses

import h5py
import numpy as np
import pytest
import torch

import learning.classifiers.spec as classifier_training
from drake_grasp.cli import main
from drake_grasp.evaluation import evaluate_file
from drake_grasp.stability.da2 import DA2_QUALITY
from learning.classifiers.config import config_from_dict, load_config, preset_config
from learning.classifiers.spec import (
    CGDF_CLASSIFIER_SPEC,
    POINTNETGPD_SPEC,
    draw_step,
    make_dataset,
    step_losses,
)
from learning.generation.ranking import rank_file, top_k
from learning.training.checkpoints import read_checkpoint
from learning.training.loop import load_checkpoint, train

torch.set_num_threads(1)
BACKBONE = "learning/checkpoints/cgdf_small.pt"
# Every object trains (the tiny set has no held-out seed); no rotation, so poses stay
# comparable with the file's.
OVERRIDES = {"data": {"held_out_seeds": [], "augment": "none"}}


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    out = tmp_path_factory.mktemp("classifier_data")
    argv = ["build", "--objects", "bar", "--object-seeds", "0", "1", "--singles", "40"]
    argv += ["--max-passing", "20", "--out", str(out), "--workers", "1", "--no-progress"]
    assert main([*argv, "--labels", "da2"]) == 0
    return out


def file_labels(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pairs X_WG, our labels, DA2 labels) read straight from a data set file."""
    with h5py.File(path) as f:
        pairs = f["grasps/grasps"][()]
        ours = np.zeros(len(pairs), bool)
        ours[f["grasps/fc_passing_indices"][()]] = True
        da2 = f[f"grasps/qualities/{DA2_QUALITY}"][()].astype(bool)
    return pairs, ours, da2


def tiny(**changes):
    values = {"preset": "tiny", **OVERRIDES, **changes}
    return config_from_dict(values)


def accuracy_on_all_pairs(model, obj, labels, num_points: int) -> float:
    return float(np.mean(predictions_on_all_pairs(model, obj, num_points) == labels))


def predictions_on_all_pairs(model, obj, num_points: int) -> np.ndarray:
    """The model's label (logit > 0) of every pair of the object, on a seeded cloud."""
    rng = np.random.default_rng(7)
    cloud = obj.surface[rng.choice(len(obj.surface), num_points, replace=False)]
    centre = cloud.mean(0)
    pairs = obj.pairs.copy()
    pairs[..., :3, 3] -= centre
    with torch.no_grad():
        logits = model(
            torch.as_tensor(cloud - centre, dtype=torch.float32)[None],
            torch.as_tensor(pairs, dtype=torch.float32)[None],
        )[0].numpy()
    return logits > 0


# DA2's label asks only that the pair's unit normals and their moments nearly cancel, which the
# resultant normals of pressed patches do on almost every antipodal pinch: on bar_s0 it passes
# all 192 pairs, on bar_s1 197 of 220. So the tests that need both classes of both sources read
# bar_s1.
BOTH_CLASSES = "bar_s1.h5"


def test_the_tiny_data_set_disagrees_between_label_sources(data):
    _, ours, da2 = file_labels(data / BOTH_CLASSES)
    # Both sources have both classes, and they disagree on many pairs: a model trained on one
    # cannot be mistaken for one trained on the other.
    assert ours.any() and (~ours).any() and da2.any() and (~da2).any()
    assert (ours != da2).sum() > 50


def test_pointnetgpd_reaches_high_training_accuracy(data, tmp_path):
    result = train(
        data,
        out=tmp_path / "gpd",
        learner="pointnetgpd",
        config="tiny",
        overrides=OVERRIDES,
        steps=1000,
        progress=False,
    )
    model, config, record = load_checkpoint(result.checkpoint, learner="pointnetgpd")
    assert record["loss_names"] == ["BCE", "accuracy"] and config.labels == "ours"
    dataset = make_dataset(data, config, split="all")
    for obj in dataset.objects:
        _, ours, _ = file_labels(obj.path)
        # About 1 pair in 10 passes, so accuracy alone would credit a model that says "fails"
        # everywhere: each class must be recognised. (Measured on this data set: 500 steps
        # give 0.84-0.95 of the failing pairs, 1000 steps 0.98-0.99, 2000 steps all.)
        predicted = predictions_on_all_pairs(model, obj, config.data.num_points)
        assert predicted[ours].mean() >= 0.9 and (~predicted[~ours]).mean() >= 0.9, obj.name


def test_cgdf_classifier_learns_a_separable_labelling_on_a_frozen_backbone(data):
    # Hand-made labels: a pair passes when its left gripper is on the +x half of the bar
    # (the bar's long axis is x in W); the descriptor depends on each query point's position.
    config = tiny(backbone=BACKBONE, train={"lr": 3e-3, "pairs_per_object": 16})
    dataset = make_dataset(data, config, split="all")
    for obj in dataset.objects:
        obj.labels = obj.pairs[:, 0, 0, 3] > obj.surface[:, 0].mean()
        assert obj.labels.any() and (~obj.labels).any()
    spec = CGDF_CLASSIFIER_SPEC
    torch.manual_seed(0)
    model = spec.build_model(config, spec.dataset_record(dataset))
    spec.prepare_model(model, config)
    shipped = read_checkpoint(BACKBONE)["model"]
    optimiser = torch.optim.Adam(spec.trainable_parameters(model, config), lr=config.train.lr)
    model.train()
    assert not model.backbone.training  # its dropout stays off
    # At a constant rate the accuracy on bar_s0 swings between 0.88 and 0.97 from one 50 steps
    # to the next (batches of 16 pairs); decayed linearly to a tenth over 600 steps, bar_s0 /
    # bar_s1 read 0.96 / 1.00 at 500 and 550 steps and 0.93 / 0.99 at 600 (the pairs of this
    # data set with the tilt label's kept pairs, measured 2026-12-24).
    steps = 600
    schedule = torch.optim.lr_scheduler.LinearLR(optimiser, 1.0, 0.1, steps)
    for step in range(steps):
        batch = draw_step(dataset, config, 0, step, np.arange(2))
        loss = step_losses(model, batch, config)[0]
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        schedule.step()
    model.eval()
    for obj in dataset.objects:
        assert accuracy_on_all_pairs(model, obj, obj.labels, config.data.num_points) >= 0.9
    for name, value in model.backbone.state_dict().items():
        torch.testing.assert_close(value, shipped[name], rtol=0, atol=0, msg=name)


def test_cgdf_classifier_run_keeps_the_backbone_and_trains_the_head(data, tmp_path):
    result = train(
        data,
        out=tmp_path / "cc",
        learner="cgdf-classifier",
        config="tiny",
        overrides={**OVERRIDES, "backbone": BACKBONE, "labels": "da2"},
        steps=20,
        progress=False,
    )
    record = read_checkpoint(result.checkpoint)
    shipped = read_checkpoint(BACKBONE)["model"]
    backbone = {k[len("backbone.") :]: v for k, v in record["model"].items() if "backbone." in k}
    assert set(backbone) == set(shipped)
    for name, value in backbone.items():
        torch.testing.assert_close(value, shipped[name], rtol=0, atol=0, msg=name)
    # The optimiser holds only the head's parameters, and they moved.
    head = [k for k in record["model"] if k.startswith("head.")]
    assert len(record["optimizer"]["param_groups"][0]["params"]) == len(head)
    torch.manual_seed(0)
    fresh = CGDF_CLASSIFIER_SPEC.build_model(load_config("tiny"), {"grippers": ["panda_hand"] * 2})
    moved = [
        not torch.equal(record["model"][k], fresh.state_dict()[k]) for k in head if "weight" in k
    ]
    assert all(moved)


@pytest.mark.parametrize("labels", ["ours", "da2"])
def test_the_batch_target_is_the_chosen_label_source(data, labels):
    config = tiny(labels=labels)
    dataset = make_dataset(data, config, split="all")
    pairs, ours, da2 = file_labels(data / BOTH_CLASSES)
    reference = {"ours": ours, "da2": da2}[labels]
    other = {"ours": da2, "da2": ours}[labels]
    targets, others = [], []
    for step in range(40):
        batch = draw_step(dataset, config, step, 0, np.arange(2))
        for b in range(2):
            for X_OG, target in zip(
                batch["pairs"][b].numpy(), batch["target"][b].numpy(), strict=True
            ):
                found = matching_pair(pairs, X_OG)
                if found is None:  # a pair of bar_s0
                    continue
                targets.append(target == reference[found])
                others.append(target == other[found])
    assert len(targets) > 100 and all(targets)
    assert not all(others)


def matching_pair(pairs_W: np.ndarray, X_OG: np.ndarray) -> int | None:
    """The index of the file pair with the same relative pose of its grippers (frame-free)."""
    relative = np.linalg.inv(pairs_W[:, 0]) @ pairs_W[:, 1]
    wanted = np.linalg.inv(X_OG[0]) @ X_OG[1]
    error = np.abs(relative - wanted).max((1, 2))
    best = int(np.argmin(error))
    return best if error[best] < 1e-4 else None


def test_train_pointnetgpd_with_da2_labels_from_the_command_line(data, tmp_path, monkeypatch):
    seen = []

    def recording(model, batch, config):
        seen.append({k: batch[k].clone() for k in ("pairs", "target")})
        return step_losses(model, batch, config)

    monkeypatch.setattr(
        classifier_training,
        "POINTNETGPD_SPEC",
        dataclasses.replace(POINTNETGPD_SPEC, step_losses=recording),
    )
    config = tmp_path / "tiny.yaml"
    config.write_text("preset: tiny\ndata: {held_out_seeds: [], augment: none}\n")
    out = tmp_path / "run"
    argv = ["train", "pointnetgpd", "--data", str(data), "--out", str(out), "--labels", "da2"]
    assert main([*argv, "--config", str(config), "--steps", "5", "--no-progress"]) == 0
    _, stored, record = load_checkpoint(out / "checkpoint.pt", learner="pointnetgpd")
    assert stored.labels == "da2" and record["step"] == 5 and len(seen) == 5
    files = {name: file_labels(data / name) for name in ("bar_s0.h5", "bar_s1.h5")}
    compared = disagree = 0
    for batch in seen:
        for X_OG, target in zip(
            batch["pairs"].reshape(-1, 2, 4, 4).numpy(),
            batch["target"].reshape(-1).numpy(),
            strict=True,
        ):
            for pairs, ours, da2 in files.values():
                found = matching_pair(pairs, X_OG)
                if found is not None:
                    assert bool(target) == da2[found]
                    compared += 1
                    disagree += bool(target) != ours[found]
                    break
    assert compared == 5 * 2 * 8 and disagree > 0
    assert (
        main(["train", "pointnetgpd", "--data", str(data), "--out", str(out), "--labels", "x"]) == 2
    )


class XScore(torch.nn.Module):
    """A stub classifier: the logit of a pair is its left gripper's x (m, cloud frame)."""

    def forward(self, cloud, pairs):
        return pairs[..., 0, 0, 3]


def test_top_k_is_the_k_highest_scores_ties_by_index():
    scores = np.array([0.2, 0.9, 0.5, 0.9, 0.1, 0.5, 0.7])
    assert top_k(scores, 4).tolist() == [1, 3, 6, 2]
    assert top_k(scores, 0).tolist() == [] and top_k(scores, 20).tolist() == [1, 3, 6, 2, 5, 0, 4]
    rng = np.random.default_rng(0)
    many = rng.integers(0, 5, 200).astype(float)
    chosen = top_k(many, 30)
    # Exactly the 30 largest: nothing left out beats the smallest kept one.
    assert many[chosen].min() >= np.delete(many, chosen).max()
    with pytest.raises(ValueError, match="non-negative"):
        top_k(scores, -1)


def test_rank_file_writes_the_top_k_pairs_that_evaluate_scores(data, tmp_path):
    config = tiny()
    dataset = make_dataset(data, config, split="all")
    obj = dataset.objects[0]
    out = rank_file(XScore(), config, obj, tmp_path / obj.path.name, k=5, seed=0)
    pairs, _, _ = file_labels(obj.path)
    expected = np.argsort(-pairs[:, 0, 0, 3], kind="stable")[:5]
    with h5py.File(out) as f:
        written = f["grasps/grasps"][()]
    np.testing.assert_allclose(written, pairs[expected])
    row = evaluate_file(out, metrics=("fce",))
    assert row.pairs_in_file == 5 and row.rates["fce"].total == 5
    assert row.name == obj.name


def test_config_errors_name_the_fix():
    with pytest.raises(ValueError, match="labels='x'"):
        config_from_dict({"preset": "tiny", "labels": "x"})
    with pytest.raises(ValueError, match="region_points"):
        config_from_dict({"preset": "tiny", "pointnet": {"region_points": 10_000}})
    assert preset_config("paper").pointnet.sa1.centres == 512
    assert preset_config("paper").train.lr == 1e-4
    with pytest.raises(FileNotFoundError, match="--backbone"):
        classifier_training.resolve_backbone("missing.pt")


def test_a_subset_of_candidates_is_ranked_by_its_own_scores(data, tmp_path):
    from learning.generation.ranking import candidate_subset, write_ranked

    config = tiny()
    obj = make_dataset(data, config, split="all").objects[0]
    index = candidate_subset(len(obj.pairs), 30, seed=0, name=obj.name)
    assert len(index) == 30 and len(set(index.tolist())) == 30
    assert np.array_equal(index, candidate_subset(len(obj.pairs), 30, seed=0, name=obj.name))
    assert np.array_equal(candidate_subset(5, None, seed=0, name="x"), np.arange(5))
    scores = np.linspace(0.0, 1.0, 30)  # the last scored candidate is the best
    out = write_ranked(obj, scores, tmp_path / "sub.h5", k=2, meta={}, index=index)
    pairs, _, _ = file_labels(obj.path)
    with h5py.File(out) as f:
        np.testing.assert_allclose(f["grasps/grasps"][()], pairs[index[[29, 28]]])


def test_a_resumed_classifier_run_repeats_the_uninterrupted_losses(data, tmp_path):
    kwargs = {"learner": "pointnetgpd", "config": "tiny", "overrides": OVERRIDES}
    whole = train(data, out=tmp_path / "whole", steps=8, progress=False, **kwargs)
    train(data, out=tmp_path / "half", steps=4, progress=False, **kwargs)
    resumed = train(data, out=tmp_path / "half", steps=8, resume=True, progress=False, **kwargs)
    np.testing.assert_array_equal(resumed.losses, whole.losses)
