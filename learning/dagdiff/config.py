"""DAGDiff's configuration: sizes, losses, the guided sampler's schedule, ablations, stages.

Presets ``tiny`` (tests), ``small`` (a 2-core CPU, minutes) and ``paper`` (the released sizes
and schedule, docs/design.md's "Reference parameters"); a YAML file overrides any field of a
preset through ``learning.training.configs.update_dataclass``, e.g. the "without the FC head"
ablation::

    preset: small
    fc_head: false

Training runs in stages, each its own run folder and checkpoint:

* ``stage: backbone``: encoder, feature net, pair energy head and SDF (and the force-closure head
  jointly, unless ``fc_head`` is false or ``fc_stage`` is "after");
* ``stage: fc``: the force-closure head alone on the frozen backbone named by ``backbone`` (the
  "FC head trained afterwards" ablation, ``fc_stage: after``);
* ``stage: collision``: the collision head alone on the frozen ``backbone`` (released: trained
  after the backbone converges).

A head stage's checkpoint holds the whole model (the backbone's weights and its own head), so the
last stage's checkpoint is the one to generate with. The ``small`` preset trains the FC head
afterwards (the recipe that passes the fit gate, docs/design.md)::

    drake-grasp train dagdiff --data D --config small --out runs/backbone
    drake-grasp train dagdiff --data D --config small --stage fc \
        --backbone runs/backbone/checkpoint.pt --out runs/dagdiff
    drake-grasp generate dagdiff --ckpt runs/dagdiff/checkpoint.pt --object bar --n 64 --out g.h5

(``--stage collision --backbone runs/dagdiff/checkpoint.pt`` adds the collision head on top; on
the fit gate it changed nothing.)

The "without collision head" ablation samples the same checkpoint with
``--no-collision-guidance``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from learning.cgdf.config import ModelConfig
from learning.cgdf.config import preset_config as cgdf_preset
from learning.data.config import DataConfig
from learning.diffusion.schedule import DiffusionConfig
from learning.training.configs import (
    TrainConfig,
    config_functions,
)

STAGES = ("backbone", "fc", "collision")
FC_STAGES = ("joint", "after")
COLLISION_TERMS = ("hinge", "logit")
PAIR_ENERGIES = ("joint", "sum")


@dataclass
class DAGDiffModelConfig(ModelConfig):
    """CGDF's sizes (``learning.cgdf.config.ModelConfig``) plus DAGDiff's heads.

    Attributes:
        head_widths: hidden widths of the pair energy, force-closure and collision heads (each
            bias-free Linear + LayerNorm + ELU; released: 512, 256, 128, 64). The pair heads
            read 2 Q feature_out inputs (420 released), the collision head Q feature_out (210).
        pair_energy: "joint" (released): one MLP over both grasps' descriptors; "sum": each
            grasp's energy by one single-grasp head (Q feature_out inputs, shared by the arms,
            as CGDF's) plus the joint MLP's, E = e(left) + e(right) + h(left, right).
    """

    head_widths: tuple[int, ...] = (512, 256, 128, 64)
    pair_energy: str = "joint"

    def __post_init__(self) -> None:
        if self.pair_energy not in PAIR_ENERGIES:
            raise ValueError(
                f"model.pair_energy is {self.pair_energy!r}; choose from {', '.join(PAIR_ENERGIES)}"
            )


SAMPLER_PRECISIONS = ("float32", "bfloat16")
"""The sampler's network arithmetic (``DAGDiffSamplerConfig.precision``)."""


@dataclass
class DAGDiffSamplerConfig:
    """The guided annealed Langevin sampler (``learning.dagdiff.sampler``).

    Attributes:
        steps: T, annealing steps (released 200). inner_steps: Langevin steps per annealing
            step (released 1). base_step: c at phase 1e-3 (c = base_step std(phase)^2 /
            std(1e-3)^2). translation_std: m, std of the initial translations about the cloud
            mean.
        fit_steps: T_fit noise-free steps at the final phase (released 25). fit_step_size: c.
        refine_steps: S, noise-free refinement steps where collision guidance takes over
            (released 100). refine_scale: w_E = scale (s/S)^2, w_C = scale (1 - (s/S)^2).
        energy_quantile: pairs are kept at or below this quantile of their energy (1.0: all);
            ``ceil(raw_candidates n / quantile)`` chains are run for n pairs.
        raw_candidates: the raw path's survivors of the energy filter per pair written, of
            which the n best are written, ranked as the checked path ranks (the FC head's
            logit where it was trained, else energy). 1 (released): the filter keeps the n
            written. More gives the FC head pairs to choose from: the energy carries no
            force-closure information of its own (``analysis/dagdiff_checked_budget``).
        checked_quantile: the same for generation checked by Drake (None: ``energy_quantile``),
            whose first round runs ``START_FACTOR`` x ``ceil(n / checked_quantile)`` chains
            (``learning.generation.checked``). The check itself removes every pair that
            collides, which is what a stricter raw quantile is for (each halving doubles the
            chains); the checked path needs enough survivors for its FC head to rank.
        checked_chains: the first round of generation checked by Drake runs at least this
            many chains, whatever n (0, released: ``START_FACTOR`` x ``ceil(n /
            checked_quantile)`` alone): the pool its FC head ranks. The FC head does the
            selecting among pairs that pass, and the more it has per written pair the better
            the pairs (``analysis/dagdiff_checked_budget``).
        collision_term: the refinement's collision term per grasp (``DAGDiff.potential``):
            "hinge", w_C max(0, -logit p_free), moves only the grasps the head calls colliding;
            "logit", the released -w_C logit p_free, pushes every grasp. The default is the
            released "logit", so that a checkpoint stored without the field (written before
            it) samples as it did; the presets choose "hinge".
        rotation_update: "left" (released) or "chart", as CGDF's
            (``learning.diffusion.langevin.ROTATION_UPDATES``).
        separation_step: m, how far each update moves two overlapping grippers apart along
            their shortest way out (``learning.dagdiff.arm_separation``; 0: not at all, as
            released, where only the pair energy keeps the arms apart).
        select_clearance: m, or None (released: no such ranking): the energy filter ranks the
            pairs the model calls colliding after the others: its own SDF below this at a
            gripper's box surfaces, or the two grippers' boxes in each other
            (``learning.dagdiff.predicted_collisions``). It chooses among the chains, so it
            acts with an ``energy_quantile`` below 1.
        fc_scale: w_FC = fc_scale phase^2 during annealing (released 1). The released head
            output a constant, so its weight was never exercised; a trained head's gradient
            is that of a classifier of clean pairs at every phase (``FC_MAX_T``).
        precision: the arithmetic of the networks in each Langevin step's gradient
            (``SAMPLER_PRECISIONS``): "float32" (released), or "bfloat16", their matrix
            products under ``torch.autocast`` while the poses, the query points and the pair
            features stay float32 (``learning.dagdiff.sampler.guided_gradient``). The final
            energies, the demotion and the FC head's ranking are float32 either way (the
            demotion's SDF under bfloat16 moved by a median 0.2-1.0 mm and flipped 35 of 512
            decisions at 5 mm on the bar). The preset and the shipped file keep float32, in
            which their tables were measured; ``drake-grasp generate dagdiff --precision``
            chooses per run.
    """

    steps: int = 200
    inner_steps: int = 1
    base_step: float = 1e-3
    translation_std: float = 0.25
    fit_steps: int = 25
    fit_step_size: float = 3e-3
    refine_steps: int = 100
    refine_scale: float = 5e-3
    energy_quantile: float = 1.0
    raw_candidates: float = 1.0
    checked_quantile: float | None = None
    checked_chains: int = 0
    collision_term: str = "logit"
    rotation_update: str = "left"
    fc_scale: float = 1.0
    separation_step: float = 0.0
    select_clearance: float | None = None
    precision: str = "float32"

    def __post_init__(self) -> None:
        from learning.diffusion.langevin import ROTATION_UPDATES

        if self.precision not in SAMPLER_PRECISIONS:
            raise ValueError(
                f"sampler.precision is {self.precision!r}; choose from "
                f"{', '.join(SAMPLER_PRECISIONS)}"
            )

        if self.rotation_update not in ROTATION_UPDATES:
            raise ValueError(
                f"sampler.rotation_update is {self.rotation_update!r}; choose from "
                f"{', '.join(ROTATION_UPDATES)}"
            )
        for name in ("energy_quantile", "checked_quantile"):
            value = getattr(self, name)
            if value is not None and not 0.0 < value <= 1.0:
                raise ValueError(f"sampler.{name} is {value}; a quantile in (0, 1]")
        if not (isinstance(self.checked_chains, int) and self.checked_chains >= 0):
            raise ValueError(
                f"sampler.checked_chains is {self.checked_chains!r}; a whole number of chains, >= 0"
            )
        if not self.raw_candidates >= 1.0:
            raise ValueError(
                f"sampler.raw_candidates is {self.raw_candidates}; at least 1 survivor per pair"
            )

    @property
    def checked_energy_quantile(self) -> float:
        """The energy filter's quantile in generation checked by Drake."""
        return self.energy_quantile if self.checked_quantile is None else self.checked_quantile


@dataclass
class CollisionNegativesConfig:
    """Collision-head training data: data set grasps and small perturbations of them, labelled
    by Drake.

    The released negatives (Rz U(+-pi/6), Ry U(+-pi), 0-2 cm along y_G) are mostly large
    rotations, far from the near-surface shifts that decide a refined grasp: the head trained on
    them moved collision-free data pairs by 19.5 mm and put 14 of 64 into collision (issue 25).

    Attributes:
        perturbations: perturbed copies tried per object and arm (computed once and cached
            beside the data set); each is a positive or a negative as Drake's query finds it.
        max_shift: m, (x, y, z) in G: each copy moves U(-x, x) along its closing axis x_G,
            U(-y, y) along y_G and U(0, z) along its approach z_G, towards the object. The
            defaults straddle the boundary of the data set's grasps: an open finger meets the
            object 2-4 cm along x_G, the palm within 2 cm along z_G (1 cm: 33 %, 2 cm: 56 % of
            the bucket's and the crate's grasps), 1 cm in a uniform direction only 6-10 %.
        max_rotation: rad, and turns by U(0, this) about a uniform axis through its closing-region
            centre (a few degrees: the fingertips move by millimetres).
        grasps_per_object: grasps per object and step, half positives and half negatives.
    """

    perturbations: int = 400
    max_shift: tuple[float, float, float] = (0.04, 0.02, 0.02)
    max_rotation: float = math.radians(5.0)
    grasps_per_object: int = 64


@dataclass
class DAGDiffTrainConfig(TrainConfig):
    """The optimisation (``TrainConfig``'s fields) and DAGDiff's loss weights.

    Attributes:
        pairs_per_object: pairs drawn per object and step (released 64), passing and failing.
        fc_balance: share of force-closure passing pairs in a draw (None: as in the file).
        denoise_passing_only: the pair energy's denoising loss trains on the draw's passing
            pairs only (resampled to ``pairs_per_object``), so its minima are force-closure
            pairs; the FC head still sees both classes. False: on every pair, as released (an
            energy that fits them reproduces the data's pass rate, about 50 %).
        denoise_pairs_per_object: 0: the denoising loss reads the FC draw's passing pairs
            resampled (with ``fc_balance`` 0.5, about 28 distinct pairs of 64); K > 0: K pairs
            drawn for it apart from the FC draw, from the object's passing pairs (every pair
            without ``denoise_passing_only``), in the same frame: up to K distinct pairs.
        fc_weight: weight of the force-closure BCE (released 1/5). collision_weight: of the
            collision BCE (1/5). denoise_weight (1/10) and sdf_weight (5) as ``TrainConfig``.
    """

    lr: float = 1e-4
    objects_per_batch: int = 8
    denoise_weight: float = 0.1
    sdf_weight: float = 5.0
    pairs_per_object: int = 64
    fc_balance: float | None = 0.5
    denoise_passing_only: bool = True
    denoise_pairs_per_object: int = 0
    fc_weight: float = 0.2
    collision_weight: float = 0.2


@dataclass
class DAGDiffConfig:
    """Everything that defines a DAGDiff run. ``preset`` names the base it was made from.

    Attributes:
        data: what the pair data set serves (``learning.data.config.DataConfig``).
        labels: "ours" (the file's force-closure labels) or "da2" (DA2's rule) for the FC head.
        stage: "backbone", "fc" or "collision" (module docstring). backbone: the checkpoint a
            head stage starts from (and freezes).
        fc_head: use a force-closure head at all (False: the "without FC head" ablation).
        fc_stage: "joint" (trained with the backbone) or "after" (its own stage).
        collision_head: use collision refinement when sampling (False: "without collision").
    """

    preset: str = "paper"
    data: DataConfig = field(default_factory=DataConfig)
    model: DAGDiffModelConfig = field(default_factory=DAGDiffModelConfig)
    diffusion: DiffusionConfig = field(default_factory=DiffusionConfig)
    sampler: DAGDiffSamplerConfig = field(default_factory=DAGDiffSamplerConfig)
    collision: CollisionNegativesConfig = field(default_factory=CollisionNegativesConfig)
    train: DAGDiffTrainConfig = field(default_factory=DAGDiffTrainConfig)
    labels: str = "ours"
    stage: str = "backbone"
    backbone: str = ""
    fc_head: bool = True
    fc_stage: str = "joint"
    collision_head: bool = True

    def to_dict(self) -> dict:
        """A JSON/YAML-serialisable copy."""
        return dataclasses.asdict(self)

    @property
    def trains_fc_jointly(self) -> bool:
        """Whether the backbone stage trains the force-closure head."""
        return self.fc_head and self.fc_stage == "joint"


def _cgdf_sizes(preset: str, **heads) -> DAGDiffModelConfig:
    """CGDF's encoder and feature-net sizes of a preset (``learning.cgdf.config``) with
    DAGDiff's heads; CGDF's single-grasp energy head (``energy_width``) is not DAGDiff's."""
    sizes = dataclasses.asdict(cgdf_preset(preset).model)
    sizes.pop("time_input")  # a recipe choice, not a size: DAGDiff's own default
    return DAGDiffModelConfig(**sizes | {"energy_width": ModelConfig.energy_width}, **heads)


def _paper() -> DAGDiffConfig:
    return DAGDiffConfig(
        preset="paper",
        model=_cgdf_sizes("paper"),
        sampler=DAGDiffSamplerConfig(collision_term="hinge"),
    )


def _small() -> DAGDiffConfig:
    # The recipe that passes the fit gate (docs/design.md, "DAGDiff: where the recipe departs";
    # analysis/recipe_ablations, row dagdiff_fc_after): CGDF's noise prediction, log-std time
    # input, chart update, lowest-energy quarter, cosine decay and EMA; the summed pair energy
    # denoising 64 passing pairs of their own draw; the FC head in its own stage; the pairs the
    # model calls colliding (its SDF within 5 mm of a gripper, the grippers in each other)
    # ranked last; the raw path's lowest-energy eighth of twice the chains ranked by the FC
    # head (analysis/dagdiff_checked_budget, the raw table: on the gate objects FCE / GSR
    # 46.1 / 34.4 -> 59.4 / 40.2 %, pair GCR 4.3 % both); the checked path's FC head ranking
    # the survivors of at least 1,024 chains whatever n (the same page: at n = 20 on the gate
    # objects GSR 71.2 % from generate's rounds of 320 chains, 83.8 % from 1,024).
    return DAGDiffConfig(
        preset="small",
        data=DataConfig(num_points=1000, sdf_points_per_object=500),
        model=_cgdf_sizes(
            "small", head_widths=(128, 64, 32), pair_energy="sum", time_input="log_std"
        ),
        diffusion=DiffusionConfig(parametrisation="noise"),
        # The released 200 + 25 + 100 steps scaled by 0.3 (64 pairs in seconds on a CPU).
        sampler=DAGDiffSamplerConfig(
            steps=60,
            fit_steps=8,
            refine_steps=30,
            collision_term="hinge",
            energy_quantile=0.125,
            raw_candidates=2.0,
            checked_quantile=0.25,
            checked_chains=1024,
            rotation_update="chart",
            select_clearance=0.005,
        ),
        collision=CollisionNegativesConfig(perturbations=150, grasps_per_object=32),
        train=DAGDiffTrainConfig(
            lr=5e-4,
            objects_per_batch=2,
            pairs_per_object=64,
            denoise_pairs_per_object=64,
            checkpoint_minutes=3.0,
            lr_decay_steps=2600,
            ema_decay=0.999,
        ),
        fc_stage="after",
    )


def _tiny() -> DAGDiffConfig:
    return DAGDiffConfig(
        preset="tiny",
        data=DataConfig(num_points=128, sdf_points_per_object=64, sdf_cache_points=2000),
        model=_cgdf_sizes("tiny", head_widths=(32, 16)),
        sampler=DAGDiffSamplerConfig(steps=4, fit_steps=2, refine_steps=3, collision_term="hinge"),
        collision=CollisionNegativesConfig(perturbations=12, grasps_per_object=8),
        train=DAGDiffTrainConfig(
            lr=1e-3, objects_per_batch=2, pairs_per_object=8, checkpoint_minutes=1.0
        ),
    )


PRESETS = {"tiny": _tiny, "small": _small, "paper": _paper}


def check_config(config: DAGDiffConfig, *, where: str = "config") -> DAGDiffConfig:
    """``config`` if its choices are consistent.

    Raises:
        ValueError: an unknown stage, fc_stage or labels; a head stage without a backbone; an
            FC stage for a run without an FC head trained afterwards (each naming the fix).
    """
    if config.stage not in STAGES:
        raise ValueError(f"{where}: stage {config.stage!r}; choose from {', '.join(STAGES)}")
    if config.fc_stage not in FC_STAGES:
        raise ValueError(
            f"{where}: fc_stage {config.fc_stage!r}; choose from {', '.join(FC_STAGES)}"
        )
    if config.sampler.collision_term not in COLLISION_TERMS:
        raise ValueError(
            f"{where}: sampler.collision_term {config.sampler.collision_term!r}; choose from "
            f"{', '.join(COLLISION_TERMS)}"
        )
    if config.labels not in ("ours", "da2"):
        raise ValueError(f"{where}: labels {config.labels!r}; choose 'ours' or 'da2'")
    if config.stage != "backbone" and not config.backbone:
        raise ValueError(
            f"{where}: stage {config.stage!r} trains a head on a frozen backbone; name its "
            "checkpoint with --backbone CKPT (config field backbone)"
        )
    if config.stage == "fc" and not (config.fc_head and config.fc_stage == "after"):
        raise ValueError(
            f"{where}: stage 'fc' trains the FC head afterwards; set fc_head: true and "
            "fc_stage: after"
        )
    return config


# The learner's preset_config, config_from_dict and load_config, each config checked.
preset_config, _config_from_dict, load_config = config_functions(
    DAGDiffConfig, PRESETS, kind="DAGDiff", check=check_config
)

# Fields that older checkpoints' configs hold and this code no longer has (the released
# collision negatives' ranges, replaced by max_shift and max_rotation).
RETIRED_FIELDS = {"collision": ("max_rotation_z", "max_rotation_y", "max_shift_y")}


def config_from_dict(values: dict, *, where: str = "config") -> DAGDiffConfig:
    """A config from a mapping (``config_functions``'s), a checkpoint's stored config included:
    the ``RETIRED_FIELDS`` of an older one are dropped (a YAML file through ``load_config``
    still refuses them as unknown). Fields newer than a checkpoint take their dataclass
    defaults, the released values (``learning.training.loop.stored_config``)."""
    values = dict(values)
    for section, names in RETIRED_FIELDS.items():
        if isinstance(values.get(section), dict):
            values[section] = {k: v for k, v in values[section].items() if k not in names}
    return _config_from_dict(values, where=where)
