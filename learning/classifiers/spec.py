"""The stability classifiers' hooks of the training loop: data draw, model, BCE (thesis 4.4).

Both classifiers train on the labelled pairs of a data set (``learning.data.pairs.PairDataset``:
every stored pair, passing and failing) with the label source the config names: ``labels:
ours`` (the file's force-closure SOCP label) or ``labels: da2`` (DA2's released rule on the same
pairs). Each step draws ``train.pairs_per_object`` pairs of ``train.objects_per_batch`` objects,
a share ``train.balance`` of them passing under that same source, and minimises the binary cross
entropy of the logits; the loss history also keeps the batch accuracy (threshold 0.5).

    drake-grasp train pointnetgpd --data DIR --out RUN --labels da2 --config small
    drake-grasp train cgdf-classifier --data DIR --out RUN --labels ours \\
        --backbone CGDF_RUN/checkpoint.pt

The CGDF-Classifier's backbone defaults to the shipped CGDF checkpoint (``DEFAULT_BACKBONE``),
trained on the library's objects: a run says at its start which backbone it reads and the data
set that backbone was trained on, and warns when that is not the data set it trains on. Dual-
PointNetGPD reads no backbone, and its record names none.
"""

from __future__ import annotations

import dataclasses
import sys
import warnings
from pathlib import Path

import numpy as np
import torch

import drake_grasp
from learning.classifiers.config import (
    DEFAULT_BACKBONE,
    LABEL_KEYS,
    ClassifierConfig,
    config_from_dict,
    load_config,
)
from learning.classifiers.model import CGDFClassifier, DualPointNetGPD
from learning.data.transforms import slot_batch
from learning.registry import LearnerSpec
from learning.training.checkpoints import find_checkpoint


def label_key(config: ClassifierConfig) -> str:
    """The batch field of the config's label source ("labels" or "da2_labels")."""
    return LABEL_KEYS[config.labels]


def make_dataset(data, config: ClassifierConfig, *, split="train", seed=0, progress=False):
    """The labelled pairs of a data set folder (``PairDataset``)."""
    from learning.data.pairs import PairDataset

    return PairDataset(data, config.data, split=split, seed=seed, progress=progress)


def load_cgdf_classifier_config(name_or_path) -> ClassifierConfig:
    """The CGDF-Classifier's ``load_config``: a config without a backbone reads the shipped one
    (``DEFAULT_BACKBONE``), named in the config so that the record says which it read."""
    config = load_config(name_or_path)
    return dataclasses.replace(config, backbone=cgdf_backbone(config))


def cgdf_backbone(config: ClassifierConfig) -> str:
    """The CGDF checkpoint a CGDF-Classifier config reads: its ``backbone``, or for ""
    ``DEFAULT_BACKBONE``."""
    return config.backbone or DEFAULT_BACKBONE


def load_pointnetgpd_config(name_or_path) -> ClassifierConfig:
    """Dual-PointNetGPD's ``load_config``: its config names no backbone.

    Raises:
        ValueError: a config that names one (Dual-PointNetGPD would not read it).
    """
    return no_backbone(load_config(name_or_path))


def pointnetgpd_config_from_dict(values: dict) -> ClassifierConfig:
    """A Dual-PointNetGPD record's config; records written before backbones defaulted to ""
    named the CGDF checkpoint they never read, which is dropped."""
    return dataclasses.replace(config_from_dict(values), backbone="")


def no_backbone(config: ClassifierConfig) -> ClassifierConfig:
    """``config`` if it names no backbone.

    Raises:
        ValueError: it names one (naming it and the learner that reads one).
    """
    if config.backbone:
        raise ValueError(
            f"backbone = {config.backbone!r}: Dual-PointNetGPD reads no backbone (it is the "
            "CGDF-Classifier's); remove it from the config"
        )
    return config


def make_cgdf_classifier_dataset(
    data, config: ClassifierConfig, *, split="train", seed=0, progress=False
):
    """``make_dataset`` of the CGDF-Classifier: says which backbone it reads and on what data
    set that was trained (with ``progress``), and warns when that is not ``data``'s.

    The warning goes to stderr with ``progress`` (the command line), else to ``warnings``.
    """
    state = _backbone_state(config)
    backbone, trained_on = cgdf_backbone(config), str(state.get("dataset_hash", ""))
    if progress:
        default = " (the default: the shipped CGDF checkpoint)" if _is_default(config) else ""
        print(
            f"cgdf-classifier: backbone {backbone}{default}, {state.get('step', '?')} steps on "
            f"data set {trained_on[:12] or 'unknown'}",
            file=sys.stderr,
        )
    dataset = make_dataset(data, config, split=split, seed=seed, progress=progress)
    if trained_on != dataset.hash:
        message = (
            f"the backbone {backbone} was trained on data set {trained_on[:12] or '?'}, "
            f"not on this one ({dataset.hash[:12]}, {data}); its descriptors were not fitted to "
            "these objects: train a CGDF run on them (drake-grasp train cgdf --data ...) and "
            "pass its checkpoint with --backbone"
        )
        if progress:
            print(f"warning: {message}", file=sys.stderr)
        else:
            warnings.warn(message, stacklevel=2)
    return dataset


def _is_default(config: ClassifierConfig) -> bool:
    return Path(cgdf_backbone(config)) == Path(DEFAULT_BACKBONE)


def dataset_record(dataset) -> dict:
    """The checkpoint fields the model is rebuilt from: the (left, right) grippers."""
    return {"grippers": list(dataset.grippers)}


def draw_step(dataset, config: ClassifierConfig, seed: int, step: int, slots) -> dict:
    """The batch of some object slots of a step: clouds, pairs, both label sources, and
    ``target``, the chosen source's labels as floats (what the loss reads).

    Slot j of step k draws from its own generator (seed, k, j), whichever process computes it.
    """
    key = label_key(config)

    def draw(index: int, rng: np.random.Generator) -> dict:
        item = dataset.draw(
            index,
            rng,
            pairs=config.train.pairs_per_object,
            balance=config.train.balance,
            balance_on=key,
        )
        batch_item = {k: item[k] for k in ("cloud", "pairs", "labels", "da2_labels")}
        batch_item["target"] = torch.as_tensor(item[key]).float()
        return batch_item

    return slot_batch(len(dataset), seed, step, slots, draw)


def step_losses(model, batch: dict, config: ClassifierConfig):
    """(BCE, accuracy) of one batch: the loss on the logits and the share classified right."""
    logits = model(batch["cloud"], batch["pairs"])
    target = batch["target"]
    bce = torch.nn.functional.binary_cross_entropy_with_logits(logits, target)
    accuracy = ((logits.detach() > 0).float() == target).float().mean()
    return bce, accuracy


def resolve_backbone(path: str) -> Path:
    """The backbone checkpoint file (``learning.training.checkpoints.find_checkpoint``).

    Raises:
        FileNotFoundError: none (naming the path and the option that sets it).
    """
    found = find_checkpoint(path)
    if found is not None:
        return found
    raise FileNotFoundError(
        f"backbone checkpoint {path!r} does not exist; name a CGDF checkpoint with --backbone "
        "(or the config field backbone), e.g. learning/checkpoints/cgdf_small.pt"
    )


def _backbone_state(config: ClassifierConfig) -> dict:
    from learning.training.checkpoints import read_checkpoint

    state = read_checkpoint(resolve_backbone(cgdf_backbone(config)))
    if state.get("learner", "cgdf") != "cgdf":
        raise ValueError(
            f"backbone {cgdf_backbone(config)!r} is a {state['learner']} checkpoint; the "
            "CGDF-Classifier reads a CGDF one (drake-grasp train cgdf)"
        )
    return state


def build_pointnetgpd(config: ClassifierConfig, record: dict) -> DualPointNetGPD:
    """A fresh Dual-PointNetGPD for the record's grippers."""
    no_backbone(config)
    grippers = [drake_grasp.load_gripper(name) for name in record["grippers"]]
    return DualPointNetGPD(config.pointnet, grippers)


def build_cgdf_classifier(config: ClassifierConfig, record: dict) -> CGDFClassifier:
    """A fresh CGDF-Classifier: the backbone's architecture from its checkpoint (weights:
    ``prepare_cgdf_classifier`` on a fresh run, the classifier's own state when loading)."""
    from learning.cgdf.config import config_from_dict as cgdf_config
    from learning.cgdf.spec import build_model

    state = _backbone_state(config)
    backbone = build_model(cgdf_config(state["config"]), state["gripper"])
    return CGDFClassifier(config.head, backbone)


def prepare_cgdf_classifier(model: CGDFClassifier, config: ClassifierConfig) -> None:
    """Loads the backbone's trained weights (a fresh run)."""
    model.backbone.load_state_dict(_backbone_state(config)["model"])


def head_parameters(model: CGDFClassifier, config: ClassifierConfig):
    """The CGDF-Classifier's trainable parameters: the head's (the backbone is frozen)."""
    return model.head.parameters()


def adamw(parameters, config: ClassifierConfig) -> torch.optim.Optimizer:
    """AdamW at the config's rate and weight decay (Dual-PointNetGPD's released optimiser)."""
    return torch.optim.AdamW(parameters, lr=config.train.lr, weight_decay=config.train.weight_decay)


def describe_batch(config: ClassifierConfig) -> str:
    """What one step trains on: objects x labelled pairs."""
    return f"{config.train.objects_per_batch} objects x {config.train.pairs_per_object} pairs"


def _spec(name: str, display_name: str, build_model, **hooks) -> LearnerSpec:
    return LearnerSpec(
        name=name,
        display_name=display_name,
        kind="classifier",
        loss_names=("BCE", "accuracy"),
        dataset_record=dataset_record,
        build_model=build_model,
        draw_step=draw_step,
        step_losses=step_losses,
        make_optimiser=adamw,
        describe_batch=describe_batch,
        **hooks,
    )


POINTNETGPD_SPEC = _spec(
    "pointnetgpd",
    "Dual-PointNetGPD",
    build_pointnetgpd,
    load_config=load_pointnetgpd_config,
    config_from_dict=pointnetgpd_config_from_dict,
    make_dataset=make_dataset,
    config_flags=("labels",),
)
CGDF_CLASSIFIER_SPEC = _spec(
    "cgdf-classifier",
    "CGDF-Classifier",
    build_cgdf_classifier,
    load_config=load_cgdf_classifier_config,
    config_from_dict=config_from_dict,
    make_dataset=make_cgdf_classifier_dataset,
    trainable_parameters=head_parameters,
    prepare_model=prepare_cgdf_classifier,
    config_flags=("labels", "backbone"),
)
