"""Configurations of the learners: one dataclass per stage, presets, YAML loading.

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

import yaml

from drake_grasp.config_types import field_types, join_key, typed_value


@dataclass
class DataConfig:
    """What the learning data set serves.

    Attributes:
        num_points: object cloud size (the thesis: 1000).
        grasps_per_object: positives drawn per object and batch (with replacement).
        sdf_points_per_object: SDF training points drawn per object and batch.
        sdf_cache_points: SDF points computed once per object and cached beside the data set.
        sdf_near_fraction: share of cached points near the surface (the rest uniform in a box).
        sdf_near_std: m, std of the Gaussian offsets of the near-surface points.
        sdf_box_margin: m, margin of the uniform box around the object's bounds.
        gripper: the gripper whose grasps are learned; "" takes the first file's left gripper.
        augment: "z" (rotation about z through the cloud mean), "so3" or "none".
        held_out_seeds: object seeds never used for training (held-out instances).
        held_out_categories: library categories never used for training.
    """

    num_points: int = 1000
    grasps_per_object: int = 200
    sdf_points_per_object: int = 1000
    sdf_cache_points: int = 20000
    sdf_near_fraction: float = 0.7
    sdf_near_std: float = 0.02
    sdf_box_margin: float = 0.1
    gripper: str = ""
    augment: str = "z"
    held_out_seeds: list[int] = field(default_factory=lambda: [100, 101])
    held_out_categories: list[str] = field(default_factory=lambda: ["chair", "ladder"])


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
    dropout: float = 0.2
    energy_width: int = 512


@dataclass
class DiffusionConfig:
    """Noise schedule shared by training and sampling (one owner, so they cannot disagree).

    Attributes:
        sigma: s of std(t) = sqrt((s^(2t) - 1) / (2 ln s)).
        t_min: smallest training time.
        translation_scale: k, 1/m: the diffusion runs in [k p, w], so std(t) is in units of
            1/k m. The released code multiplies every length by 8; here only the diffusion's
            coordinates are scaled (the encoder and the SDF stay metric). With k = 8 the
            final phase's std(1e-3) is 4 mm, not 3 cm: the precision of a grasp on a 5 mm wall.
    """

    sigma: float = 0.5
    t_min: float = 1e-5
    translation_scale: float = 8.0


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


@dataclass
class TrainConfig:
    """The optimisation.

    Attributes:
        lr: Adam learning rate. objects_per_batch: objects per step (each with
            ``data.grasps_per_object`` grasps).
        denoise_weight, sdf_weight: loss = denoise_weight L1(dE/dx, z/std) + sdf_weight SDF L1.
        sdf_clip: (min, max) m, both prediction and target are clipped (released: (-10, 0.6) in
            x8 units).
        checkpoint_minutes: wall-clock minutes between checkpoints.
        checkpoint_steps: also checkpoint every this many steps (0: off).
        grad_clip: max gradient norm (0: off).
    """

    lr: float = 5e-4
    objects_per_batch: int = 4
    denoise_weight: float = 0.1
    sdf_weight: float = 1.0
    sdf_clip: tuple[float, float] = (-1.25, 0.075)
    checkpoint_minutes: float = 5.0
    checkpoint_steps: int = 0
    grad_clip: float = 0.0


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
    return CGDFConfig(
        preset="small",
        data=DataConfig(num_points=1000, grasps_per_object=32, sdf_points_per_object=500),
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
        ),
        sampler=SamplerConfig(steps=40, inner_steps=2, fit_steps=20),
        train=TrainConfig(lr=5e-4, objects_per_batch=2, checkpoint_minutes=3.0),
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
LEARNER_NAMES = {"cgdf": "CGDF", "se3dif": "SE(3)-DiF"}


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


def named_preset(presets: dict, name: str, *, kind: str = "config"):
    """A fresh config from ``presets`` (name -> builder), every learner's preset lookup.

    Raises:
        ValueError: a name that is not a preset (naming ``kind`` and the choices).
    """
    if name not in presets:
        raise ValueError(f"unknown {kind} preset {name!r}; choose from {', '.join(presets)}")
    return presets[name]()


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


def update_dataclass(instance, values: dict, where: str):
    """``instance`` with the fields of ``values`` replaced (nested dataclasses recursively).

    Every value is type-checked against its field's annotation first
    (``drake_grasp.config_types.typed_value``: an integral float for an integer, a number for a
    float, ...), so a mistyped value is refused with its dotted key, never converted wrongly.

    Args:
        instance: the config (a dataclass) the values override.
        values: field name -> value, nested mappings for nested dataclasses.
        where: the source, for messages (a file name, "overrides"; a nested call adds
            ": section.field").

    Raises:
        ValueError: an unknown field, or a value of another type (naming the source, the dotted
            key, the expected type and the value).
    """
    if not isinstance(values, dict):
        raise ValueError(f"{where}: expected a mapping, got {values!r}")
    types = field_types(type(instance))
    changes = {}
    for key, value in values.items():
        at = join_key(where, key)
        if key not in types:
            raise ValueError(
                f"{at}: unknown field {key!r} of {type(instance).__name__}; expected one of "
                f"{', '.join(sorted(types))}"
            )
        current = getattr(instance, key)
        if dataclasses.is_dataclass(current):
            if not isinstance(value, dict):
                raise ValueError(f"{at}: expected a mapping, got {value!r}")
            changes[key] = update_dataclass(current, value, at)
        else:
            changes[key] = typed_value(value, types[key], at)
    return dataclasses.replace(instance, **changes)


def config_from_mapping(values: dict, preset_config, *, where: str):
    """A config from a mapping: ``preset`` picks the base (``tiny`` if absent) through
    ``preset_config(name)``, the other keys override its fields (``update_dataclass``)."""
    values = dict(values)
    base = preset_config(str(values.pop("preset", "tiny")))
    return update_dataclass(base, values, where)


def load_preset_or_yaml(name_or_path, *, config_type: type, presets, preset_config, from_dict):
    """The rules of every learner's ``load_config``, in one place.

    Args:
        name_or_path: None (the ``small`` preset), a config of ``config_type`` (returned as
            is), a preset name, or a YAML file (``preset:`` and overrides, ``from_dict``).
        config_type: the learner's config dataclass. presets: its preset names.
        preset_config: name -> a fresh preset. from_dict: (mapping, where=) -> a config.

    Raises:
        ValueError: a config of another type, an unknown preset or field, a file that is not
            YAML or not a mapping (naming it and the choices).
        FileNotFoundError: a path that does not exist.
    """
    if name_or_path is None:
        return preset_config("small")
    if isinstance(name_or_path, config_type):
        return name_or_path
    if dataclasses.is_dataclass(name_or_path):
        raise ValueError(
            f"a {type(name_or_path).__name__} is not a {config_type.__name__}; pass one, a "
            f"preset ({', '.join(presets)}) or a YAML file"
        )
    text = str(name_or_path)
    if text in presets:
        return preset_config(text)
    path = Path(text)
    if path.suffix.lower() not in (".yaml", ".yml"):
        raise ValueError(f"--config {text!r}: expected one of {', '.join(presets)} or a .yaml file")
    if not path.is_file():
        raise FileNotFoundError(f"config file {text!r} does not exist")
    try:
        values = yaml.safe_load(path.read_text()) or {}
    except (yaml.YAMLError, UnicodeDecodeError) as error:
        detail = " ".join(str(error).split())
        raise ValueError(f"config file {text!r} is not YAML: {detail}") from None
    if not isinstance(values, dict):
        raise ValueError(f"config file {text!r}: expected a mapping at the top level")
    return from_dict(values, where=text)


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
