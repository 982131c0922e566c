"""Configurations of the stability classifiers: Dual-PointNetGPD and CGDF-Classifier (thesis 4.4).

One dataclass serves both learners (``ClassifierConfig``): the data, the label source, the
training, and one model section per classifier (``pointnet`` for Dual-PointNetGPD, ``head`` for
the CGDF-Classifier; each learner reads its own). Presets ``tiny`` (tests, seconds), ``small``
(a 2-core CPU in minutes) and ``paper`` (docs/design.md's sizes: a GPU). A YAML file overrides
any field of a preset, as for every learner (``learning.training.configs.update_dataclass``)::

    preset: small
    labels: da2
    backbone: learning/checkpoints/cgdf_small.pt
    train: {lr: 3.0e-4, pairs_per_object: 32}

Command-line flags reach the same fields: ``--labels`` sets ``labels``, ``--backbone`` sets
``backbone``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from learning.data.config import DataConfig
from learning.training.configs import (
    TrainConfig,
    config_functions,
)

LABEL_SOURCES = ("ours", "da2")
# The PairDataset field each label source reads.
LABEL_KEYS = {"ours": "labels", "da2": "da2_labels"}
DEFAULT_BACKBONE = "learning/checkpoints/cgdf_small.pt"


@dataclass
class SetAbstractionConfig:
    """One PointNet++ set abstraction: ``centres`` farthest-point samples, each grouping the
    ``neighbours`` first points within ``radius`` (m, in the gripper frame G), a shared MLP of
    ``widths`` and a max over the group."""

    centres: int = 512
    radius: float = 0.2
    neighbours: int = 32
    widths: list[int] = field(default_factory=lambda: [64, 64, 128])


@dataclass
class PointNetGPDConfig:
    """Dual-PointNetGPD's sizes (docs/design.md's are the defaults, as in ``paper``).

    Attributes:
        region_points: object cloud points per gripper, those in (or nearest to) its closing
            region.
        gripper_points: points sampled on the gripper's open collision boxes.
        sa1, sa2: the two set abstractions. global_widths: the group-all MLP (last: the
            feature of one gripper).
        head_widths: hidden widths of the head on the two grippers' features (then 1 output).
        gripper_points_seed: of the gripper point draw (fixed: part of the model).
        coordinate_scale: 1/m, the points' unit inside the network (10: decimetres, so the
            first layers see values of order 1); radii stay in metres.
        pair_context: also give the head, per gripper, the cloud mean and the other gripper's
            origin in its frame G. Each gripper's view is local (its own frame, its own closing
            region), so without them the head cannot see how far apart the grippers are or
            where the object's centre lies: on a uniform bar every pair looks the same.
    """

    region_points: int = 1000
    gripper_points: int = 256
    sa1: SetAbstractionConfig = field(default_factory=SetAbstractionConfig)
    sa2: SetAbstractionConfig = field(
        default_factory=lambda: SetAbstractionConfig(128, 0.4, 64, [128, 128, 256])
    )
    global_widths: list[int] = field(default_factory=lambda: [256, 512, 1024])
    head_widths: list[int] = field(default_factory=lambda: [512, 512, 256, 256, 128])
    gripper_points_seed: int = 0
    coordinate_scale: float = 10.0
    pair_context: bool = True


@dataclass
class CGDFHeadConfig:
    """The CGDF-Classifier's head on the pair's CGDF descriptor (2 x 30 x 7 = 420 values).

    Attributes:
        widths: hidden widths (bias-free Linear, LayerNorm, ELU each; DAGDiff's FC head sizes).
        descriptor_time: the diffusion time the frozen backbone's descriptor is taken at.
    """

    widths: list[int] = field(default_factory=lambda: [512, 256, 128, 64])
    descriptor_time: float = 0.0


@dataclass
class ClassifierTrainConfig(TrainConfig):
    """``TrainConfig`` plus the pairs of each object in a batch and AdamW's weight decay.

    Attributes:
        pairs_per_object: labelled pairs drawn per object and step (batch = objects x pairs).
        weight_decay: of AdamW (Dual-PointNetGPD's optimiser; torch's default 0.01).
        balance: share of the drawn pairs that pass under the chosen label source (None:
            uniform over the file's pairs).
    """

    pairs_per_object: int = 16
    balance: float | None = 0.5
    weight_decay: float = 0.01


@dataclass
class ClassifierConfig:
    """Everything that defines a classifier run. ``preset`` names the base it was made from.

    Attributes:
        labels: "ours" (the file's force-closure SOCP label) or "da2" (DA2's released rule).
        backbone: the CGDF checkpoint the CGDF-Classifier reads descriptors from (a path,
            relative ones from the working directory or the repository root); "" for
            Dual-PointNetGPD, which reads none. The CGDF-Classifier's "" is
            ``DEFAULT_BACKBONE``, the shipped CGDF checkpoint (trained on the library's objects,
            not on your data: ``learning.classifiers.spec`` says so when a run starts).
    """

    preset: str = "paper"
    labels: str = "ours"
    backbone: str = ""
    data: DataConfig = field(default_factory=DataConfig)
    pointnet: PointNetGPDConfig = field(default_factory=PointNetGPDConfig)
    head: CGDFHeadConfig = field(default_factory=CGDFHeadConfig)
    train: ClassifierTrainConfig = field(
        default_factory=lambda: ClassifierTrainConfig(lr=1e-4, objects_per_batch=4)
    )

    def to_dict(self) -> dict:
        """A JSON/YAML-serialisable copy."""
        return dataclasses.asdict(self)


def _paper() -> ClassifierConfig:
    # docs/design.md: AdamW 1e-4, BCE, batch 64 (4 objects x 16 pairs).
    return ClassifierConfig(preset="paper")


def _small() -> ClassifierConfig:
    return ClassifierConfig(
        preset="small",
        data=DataConfig(num_points=1000, sdf_points_per_object=16),
        pointnet=PointNetGPDConfig(
            region_points=128,
            gripper_points=128,
            sa1=SetAbstractionConfig(64, 0.02, 16, [32, 32, 64]),
            sa2=SetAbstractionConfig(16, 0.04, 16, [64, 64, 128]),
            global_widths=[128, 256, 512],
            head_widths=[256, 256, 128, 128, 64],
        ),
        train=ClassifierTrainConfig(
            lr=5e-4, objects_per_batch=4, pairs_per_object=16, checkpoint_minutes=3.0
        ),
    )


def _tiny() -> ClassifierConfig:
    return ClassifierConfig(
        preset="tiny",
        data=DataConfig(
            num_points=128, grasps_per_object=8, sdf_points_per_object=16, sdf_cache_points=2000
        ),
        pointnet=PointNetGPDConfig(
            region_points=48,
            gripper_points=32,
            sa1=SetAbstractionConfig(16, 0.03, 8, [16, 16]),
            sa2=SetAbstractionConfig(8, 0.06, 8, [16, 32]),
            global_widths=[32, 64],
            head_widths=[64, 32],
        ),
        head=CGDFHeadConfig(widths=[64, 32]),
        train=ClassifierTrainConfig(
            lr=3e-3, objects_per_batch=2, pairs_per_object=8, checkpoint_minutes=1.0
        ),
    )


PRESETS = {"tiny": _tiny, "small": _small, "paper": _paper}


def check_classifier_config(config: ClassifierConfig, *, where: str = "config") -> ClassifierConfig:
    """``config`` if its values are usable.

    Raises:
        ValueError: an unknown label source, a region larger than the cloud, or more set
            abstraction centres than points (naming the field and the fix).
    """
    if config.labels not in LABEL_SOURCES:
        raise ValueError(
            f"{where}: labels={config.labels!r}; choose one of {', '.join(LABEL_SOURCES)}"
        )
    net = config.pointnet
    if net.region_points > config.data.num_points:
        raise ValueError(
            f"{where}: pointnet.region_points = {net.region_points} exceeds data.num_points = "
            f"{config.data.num_points}; lower it or draw a larger cloud"
        )
    if net.sa2.centres > net.sa1.centres or net.sa1.centres > net.region_points + (
        net.gripper_points
    ):
        raise ValueError(
            f"{where}: pointnet set abstraction centres ({net.sa1.centres}, {net.sa2.centres}) "
            "must decrease and not exceed region_points + gripper_points"
        )
    balance = config.train.balance
    if balance is not None and not 0.0 <= balance <= 1.0:
        raise ValueError(f"{where}: train.balance = {balance} must be in [0, 1] or null")
    return config


# The learner's preset_config, config_from_dict and load_config, each config checked.
preset_config, config_from_dict, load_config = config_functions(
    ClassifierConfig, PRESETS, check=check_classifier_config
)
