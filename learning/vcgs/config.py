"""VCGS's configuration: data, model sizes, sampler, training; ``tiny``/``small``/``paper``.

``tiny`` is for the tests (seconds), ``small`` trains on a CPU in minutes, ``paper`` has the
sizes of the VCGS paper (Lundell et al., IROS 2023: latent size 4, 6-DOF GraspNet's widths, KL
weight 0.01; a GPU). A YAML file overrides any field of a preset exactly as for CGDF
(``learning.training.configs.update_dataclass``): ``preset: small`` at its top picks the base
(``tiny``
by default) and the other keys are the fields, e.g.::

    preset: small
    train: {lr: 3.0e-4, kl_weight: 0.05}
    sampler: {keep_fraction: 0.5}
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from learning.data.config import DataConfig
from learning.training.configs import (
    config_functions,
)


@dataclass
class VCGSModelConfig:
    """The sizes of VCGS's three PointNets (VAE encoder, decoder, evaluator).

    Attributes:
        point_widths: widths of the shared per-point MLP (input: the point, its mask bit and
            the grasp or the latent code) before the max pool.
        head_width: hidden width of the MLP after the pool.
        latent_dim: size of z (the paper: 4; 6-DOF GraspNet: 2).
        input_scale: 1/m, lengths enter the networks times this (and the decoded translation
            offset leaves divided by it), so that a 10 cm object spans about one unit.
        canonical_frame: the three networks read the cloud and the grasps turned about z into
            the cloud's own frame (``learning.vcgs.model.canonical_rotation``), so that the
            training's rotations about z are not theirs to learn; False (released): as given.
    """

    point_widths: tuple[int, ...] = (64, 128, 256)
    head_width: int = 256
    latent_dim: int = 4
    input_scale: float = 10.0
    canonical_frame: bool = False


@dataclass
class VCGSSamplerConfig:
    """Sampling and the training draw's regions.

    Attributes:
        part_points: cloud points of a region given as one point, and of a training region
            (the ``part_points`` nearest cloud points of a seed point, as CGDF's part).
        regions: farthest-point-sampled regions of the dual-arm pairing (as CGDF).
        keep_fraction: the evaluator keeps this share of the samples, the best scored (VCGS
            samples, scores and keeps the best; 1.0 keeps all). ``n`` grasps are delivered:
            ceil(n / keep_fraction) are sampled.
        refine_steps: steps of 6-DOF GraspNet's refinement of each decoded grasp up its
            evaluator logit's gradient before the evaluator ranks them
            (``learning.vcgs.sampler.refined``); 0 (released here): none.
        refine_translation, refine_rotation: a step's largest move of a grasp, m and rad (the
            gradient step capped at these, as 6-DOF GraspNet caps its step at 1 cm).
    """

    part_points: int = 100
    regions: int = 8
    keep_fraction: float = 0.5
    refine_steps: int = 0
    refine_translation: float = 0.005
    refine_rotation: float = 0.05


@dataclass
class VCGSTrainConfig:
    """The optimisation (``lr`` ... ``grad_clip`` as ``learning.training.configs.TrainConfig``).

    Attributes:
        lr: Adam learning rate. objects_per_batch: objects per step (each with
            ``data.grasps_per_object`` target grasps).
        checkpoint_minutes, checkpoint_steps, grad_clip, lr_decay_steps, lr_final_fraction,
            ema_decay: as CGDF's (``TrainConfig``).
        kl_weight: loss = control-point L1 + kl_weight KL + evaluator_weight BCE.
        evaluator_weight: of the evaluator's binary cross-entropy (its own parameters: the
            weight only scales its learning rate).
        unconstrained_fraction: share of draws with the all-ones mask (no constraint).
        negative_translation_std: m, std of the translation perturbation of a negative.
        negative_rotation_std: rad, std of the rotation angle of a negative's perturbation.
    """

    lr: float = 1e-3
    objects_per_batch: int = 4
    checkpoint_minutes: float = 5.0
    checkpoint_steps: int = 0
    grad_clip: float = 0.0
    lr_decay_steps: int = 0
    lr_final_fraction: float = 0.1
    ema_decay: float = 0.0
    kl_weight: float = 0.01
    evaluator_weight: float = 1.0
    unconstrained_fraction: float = 0.3
    negative_translation_std: float = 0.03
    negative_rotation_std: float = 0.5


@dataclass
class VCGSConfig:
    """Everything that defines a VCGS run. ``preset`` names the base it was made from."""

    preset: str = "paper"
    data: DataConfig = field(default_factory=DataConfig)
    model: VCGSModelConfig = field(default_factory=VCGSModelConfig)
    sampler: VCGSSamplerConfig = field(default_factory=VCGSSamplerConfig)
    train: VCGSTrainConfig = field(default_factory=VCGSTrainConfig)

    def to_dict(self) -> dict:
        """A JSON/YAML-serialisable copy."""
        return dataclasses.asdict(self)


def _paper() -> VCGSConfig:
    # 6-DOF GraspNet / VCGS: 64 grasps per object and batch; PointNet++ there, PointNet here.
    return VCGSConfig(preset="paper", data=DataConfig(grasps_per_object=64))


def _small() -> VCGSConfig:
    return VCGSConfig(
        preset="small",
        # CGDF small's cloud and cache sizes: the same cached surface pool (VCGS uses no SDF).
        # 16 targets (and 16 negatives) per object and a last per-point layer of 64: the
        # rate measured in benchmarks/RESULTS.md ("VCGS design choices").
        data=DataConfig(num_points=1000, grasps_per_object=16),
        # The fit gate's recipe (analysis/recipe_ablations, ``vcgs_canonical_frame_refined_80_
        # eighth``; docs/design.md, "VCGS on the fit gate"): the cloud's own frame about z, 80
        # refinement steps up the evaluator's logit, and its best eighth kept.
        model=VCGSModelConfig(
            point_widths=(32, 64, 64), head_width=128, latent_dim=4, canonical_frame=True
        ),
        sampler=VCGSSamplerConfig(keep_fraction=0.125, refine_steps=80),
        # KL weight below the paper's 0.01: with a few hundred positives per object and minutes
        # of training the paper's weight collapses the posterior (z unused, the decoder's
        # samples one mean grasp per region); see the tiny preset.
        train=VCGSTrainConfig(
            lr=2e-3, objects_per_batch=2, checkpoint_minutes=3.0, kl_weight=0.003
        ),
    )


def _tiny() -> VCGSConfig:
    return VCGSConfig(
        preset="tiny",
        # CGDF tiny's cloud and cache sizes, so the tests share its cache.
        data=DataConfig(num_points=128, grasps_per_object=8, sdf_cache_points=2000),
        model=VCGSModelConfig(point_widths=(32, 64), head_width=64, latent_dim=4),
        sampler=VCGSSamplerConfig(part_points=24, regions=4),
        # KL weight 0.001: the paper's 0.01 collapses the posterior on the tests' data set
        # (benchmarks/RESULTS.md, "VCGS design choices").
        train=VCGSTrainConfig(
            lr=2e-3, objects_per_batch=2, checkpoint_minutes=1.0, kl_weight=0.001
        ),
    )


PRESETS = {"tiny": _tiny, "small": _small, "paper": _paper}


def check_config(config: VCGSConfig, *, where: str = "config") -> VCGSConfig:
    """``config`` if its values are usable.

    Raises:
        ValueError: ``sampler.keep_fraction`` outside (0, 1], ``sampler.refine_steps`` not a
            whole number >= 0, a refinement step's cap not positive (naming the field).
    """
    sampler = config.sampler
    if not 0 < sampler.keep_fraction <= 1:
        raise ValueError(
            f"{where}: sampler.keep_fraction = {sampler.keep_fraction} must be in (0, 1]"
        )
    if not (isinstance(sampler.refine_steps, int) and sampler.refine_steps >= 0):
        raise ValueError(f"{where}: sampler.refine_steps = {sampler.refine_steps!r}; 0 or more")
    for name in ("refine_translation", "refine_rotation"):
        if not getattr(sampler, name) > 0:
            raise ValueError(f"{where}: sampler.{name} = {getattr(sampler, name)} must be > 0")
    return config


# The learner's preset_config, config_from_dict and load_config, each config checked.
preset_config, config_from_dict, load_config = config_functions(
    VCGSConfig, PRESETS, kind="VCGS config", check=check_config
)
