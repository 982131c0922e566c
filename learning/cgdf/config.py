"""CGDF's and SE(3)-DiF's configuration: model sizes, sampler, losses; the three presets.

``tiny`` is for the tests (seconds), ``small`` trains on a 2-core CPU in minutes, ``paper``
has the sizes of the released CGDF code (docs/design.md; a GPU). A YAML file overrides any
field of a preset: ``preset: small`` at its top picks the base (``tiny`` by default) and the
other keys are the dataclass fields, e.g.::

    preset: small
    train: {lr: 3.0e-4, objects_per_batch: 2}
    sampler: {steps: 40}

The defaults live here only; the command line passes what the user gave and nothing else.

Each learner has the three presets: ``se3dif`` (SE(3)-DiF, the "w/o conv features" ablation) is
CGDF's model with the global encoder (``model.encoder = "global"``: one VN-PointNet code per
cloud, no planes, no U-Net) and everything else of the CGDF preset of the same name.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path

from learning.data.config import DataConfig
from learning.diffusion.schedule import DiffusionConfig
from learning.training.configs import (
    TrainConfig,
    config_from_mapping,
    load_preset_or_yaml,
    named_preset,
)


@dataclass
class ModelConfig:
    """CGDF's sizes (docs/design.md's released values are the defaults, as in ``paper``).

    Attributes:
        encoder: "local" (VN-PointNet local pool + tri-plane U-Net, CGDF) or "global"
            (VN-PointNet with one global code, SE(3)-DiF style; the "w/o conv" ablation).
        c_dim: VN output channels (x3 after flattening the 3-vectors).
        hidden: VN hidden channels. blocks: VN ResNet blocks. knn: neighbours of the cross
            features.
        plane_resolution: cells per side of each of the xy/xz/yz planes.
        plane_half_extent: m, the planes cover +-this around the cloud mean (0.8 holds the
            library's 1.5 m objects; ``paper`` keeps the released 0.55).
        unet_depth, unet_filters: the shared 2-D U-Net.
        query_points: gripper query points per grasp.
        feature_layers, feature_width, feature_skip: the time-conditioned feature net (skip:
            the input is concatenated again before this layer).
        feature_out: outputs per query point (channel 0 the SDF).
        time_dim: size of the Fourier time embedding. time_scale: its frequency scale.
        time_input: what the embedding reads: "t" (released) or "log_std", the noise level's
            log mapped to [0, 1] (``learning.cgdf.model.TimeCoordinate``).
        query_frequencies: K, Fourier features of each query point's coordinates given to the
            feature net beside them (sin and cos of 2^k pi q / plane_half_extent, k < K, q about
            the cloud mean; NeRF's positional encoding); 0 (released): the coordinates alone.
            For the global encoder, whose one code per cloud leaves position to the feature
            net (``analysis/recipe_ablations/README.md``).
        code_frame: the global encoder's code and query points read in a frame the code
            itself defines (``learning.networks.encoders.CodeFrameEncoder``: rotation-invariant
            features); False (released): the code concatenated with q in W. Global encoder only;
            on the fit gate it made SE(3)-DiF worse (``analysis/recipe_ablations/README.md``).
        dropout: dropout of the feature net.
        energy_width: hidden width of the energy head.
    """

    encoder: str = "local"
    c_dim: int = 44
    hidden: int = 128
    blocks: int = 5
    knn: int = 20
    plane_resolution: int = 32
    plane_half_extent: float = 0.8
    unet_depth: int = 5
    unet_filters: int = 64
    query_points: int = 30
    feature_layers: int = 8
    feature_width: int = 512
    feature_skip: int = 4
    feature_out: int = 7
    time_dim: int = 32
    time_scale: float = 30.0
    time_input: str = "t"
    query_frequencies: int = 0
    code_frame: bool = False
    dropout: float = 0.2
    energy_width: int = 512

    def __post_init__(self) -> None:
        if self.query_frequencies < 0:
            raise ValueError(f"model.query_frequencies is {self.query_frequencies}; 0 or more")
        if self.code_frame and self.encoder != "global":
            raise ValueError(
                f"model.code_frame reads a global code in its own frame; model.encoder is "
                f"{self.encoder!r} (set it to 'global' or code_frame to false)"
            )


@dataclass
class SamplerConfig:
    """Annealed Langevin dynamics (thesis eq. 3.9) and the sample filters.

    Attributes:
        steps: T, annealing steps. inner_steps: k, Langevin steps per annealing step.
        fit_steps: T_fit, noise-free steps at the end. fit_step_size: their c.
        base_step: c at phase 1e-3 (c = base_step std(phase)^2 / std(1e-3)^2).
        translation_std: m, std of the initial translations about the cloud mean.
        energy_quantile: keep the grasps with energy below this quantile (1.0 keeps all).
        part_points: cloud points in a region given as one point (the released script: 100).
        regions: farthest-point-sampled regions of the dual-arm pairing.
        rotation_update: "left" (released, R <- exp(dw) R) or "chart" (w <- w + dw in the
            chart the loss perturbs; ``learning.diffusion.langevin.ROTATION_UPDATES``).
    """

    steps: int = 70
    inner_steps: int = 2
    fit_steps: int = 50
    fit_step_size: float = 3e-3
    base_step: float = 1e-3
    translation_std: float = 0.25
    energy_quantile: float = 1.0
    part_points: int = 100
    regions: int = 8
    rotation_update: str = "left"

    def __post_init__(self) -> None:
        from learning.diffusion.langevin import ROTATION_UPDATES

        if self.rotation_update not in ROTATION_UPDATES:
            raise ValueError(
                f"sampler.rotation_update is {self.rotation_update!r}; choose from "
                f"{', '.join(ROTATION_UPDATES)}"
            )


@dataclass
class CGDFConfig:
    """Everything that defines a CGDF run. ``preset`` names the base it was made from."""

    preset: str = "paper"
    data: DataConfig = field(default_factory=DataConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    diffusion: DiffusionConfig = field(default_factory=DiffusionConfig)
    sampler: SamplerConfig = field(default_factory=SamplerConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def to_dict(self) -> dict:
        """A JSON/YAML-serialisable copy."""
        return dataclasses.asdict(self)


def _paper() -> CGDFConfig:
    # The released sizes, their +-0.55 m plane window included (docs/design.md).
    return CGDFConfig(preset="paper", model=ModelConfig(plane_half_extent=0.55))


def _small() -> CGDFConfig:
    # The recipe that passes the fit gate (docs/design.md, "The CGDF recipe"): noise
    # prediction, log-std time input, 128 grasps per object, cosine decay + EMA, the chart
    # rotation update and the lowest-energy quarter (analysis/recipe_ablations).
    return CGDFConfig(
        preset="small",
        data=DataConfig(num_points=1000, grasps_per_object=128, sdf_points_per_object=500),
        diffusion=DiffusionConfig(parametrisation="noise"),
        model=ModelConfig(
            c_dim=16,
            hidden=32,
            blocks=3,
            knn=10,
            plane_resolution=32,
            unet_depth=3,
            unet_filters=16,
            feature_layers=4,
            feature_width=128,
            feature_skip=2,
            energy_width=128,
            dropout=0.1,
            time_input="log_std",
        ),
        sampler=SamplerConfig(
            steps=40, inner_steps=2, fit_steps=20, energy_quantile=0.25, rotation_update="chart"
        ),
        train=TrainConfig(
            lr=5e-4,
            objects_per_batch=2,
            checkpoint_minutes=3.0,
            lr_decay_steps=2400,
            ema_decay=0.999,
        ),
    )


def _tiny() -> CGDFConfig:
    return CGDFConfig(
        preset="tiny",
        data=DataConfig(
            num_points=128,
            grasps_per_object=8,
            sdf_points_per_object=64,
            sdf_cache_points=2000,
        ),
        model=ModelConfig(
            c_dim=4,
            hidden=8,
            blocks=2,
            knn=8,
            plane_resolution=8,
            unet_depth=2,
            unet_filters=8,
            query_points=30,
            feature_layers=2,
            feature_width=32,
            feature_skip=1,
            time_dim=8,
            energy_width=32,
            dropout=0.0,
        ),
        sampler=SamplerConfig(steps=6, inner_steps=1, fit_steps=3, part_points=32, regions=4),
        train=TrainConfig(lr=1e-3, objects_per_batch=2, checkpoint_minutes=1.0),
    )


PRESETS = {"tiny": _tiny, "small": _small, "paper": _paper}

# The learners that share CGDF's model, loss and sampler, and the encoder each one uses.
LEARNER_ENCODERS = {"cgdf": "local", "se3dif": "global"}


def check_learner(learner: str) -> str:
    """``learner`` if it is one of ``LEARNER_ENCODERS``' names.

    Raises:
        ValueError: another name (naming the choices).
    """
    if learner not in LEARNER_ENCODERS:
        raise ValueError(f"unknown learner {learner!r}; choose from {', '.join(LEARNER_ENCODERS)}")
    return learner


def preset_config(name: str, *, learner: str = "cgdf") -> CGDFConfig:
    """A fresh copy of a named preset ("tiny", "small", "paper") of a learner.

    ``learner`` "se3dif" gives the CGDF preset with ``model.encoder = "global"``.
    """
    config = named_preset(PRESETS, name)
    config.model.encoder = LEARNER_ENCODERS[check_learner(learner)]
    return config


def check_learner_config(config: CGDFConfig, learner: str, *, where: str = "config") -> CGDFConfig:
    """``config`` if its encoder is the learner's.

    Raises:
        ValueError: another encoder (naming the learner that uses it).
    """
    wanted = LEARNER_ENCODERS[check_learner(learner)]
    if config.model.encoder != wanted:
        others = [name for name, enc in LEARNER_ENCODERS.items() if enc == config.model.encoder]
        hint = f"; train {others[0]} instead" if others else ""
        raise ValueError(
            f"{where}: model.encoder is {config.model.encoder!r} but the {learner} learner uses "
            f"{wanted!r}{hint}"
        )
    return config


def config_from_dict(values: dict, *, where: str = "config", learner: str = "cgdf") -> CGDFConfig:
    """A config from a mapping: ``preset`` picks the learner's base, the rest override it."""
    return config_from_mapping(
        values, lambda name: preset_config(name, learner=learner), where=where
    )


def load_config(
    name_or_path: str | os.PathLike | CGDFConfig | None, *, learner: str = "cgdf"
) -> CGDFConfig:
    """A preset name, a YAML file, a config (returned as is) or None (``small``) of a learner.

    A preset or a YAML file's base is the learner's (``preset_config``); the result must use
    the learner's encoder.

    Raises:
        ValueError: an unknown preset, field or learner (naming it and the choices); an encoder
            that is not the learner's.
        FileNotFoundError: a path that does not exist.
    """
    where = Path(str(name_or_path)).name if isinstance(name_or_path, str | os.PathLike) else ""
    config = load_preset_or_yaml(
        name_or_path,
        config_type=CGDFConfig,
        presets=PRESETS,
        preset_config=lambda name: preset_config(name, learner=learner),
        from_dict=lambda values, where: config_from_dict(values, where=where, learner=learner),
    )
    return check_learner_config(config, learner, where=where or "config")
