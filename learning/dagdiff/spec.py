"""DAGDiff's hooks of the training loop: pair data, collision negatives, losses, stages (ch. 5).

Backbone stage: per object K pairs from ``learning.data.pairs``, passing and failing alike
(``train.fc_balance`` of them passing); the denoising loss reads the passing ones only (K of
them, drawn again with replacement; ``train.denoise_passing_only``, False: every pair, as
released), or, with ``train.denoise_pairs_per_object`` J > 0, J pairs of its own drawn from the
object's passing pairs in the same frame (the resampled half of K holds about 28 distinct
pairs of 64), noised in the 12-d pair coordinates with one time t per pair; total =
denoise_weight L1(dE/dx~, z/std) + sdf_weight SDF L1 + fc_weight BCE(FC head, the pair's
label). The FC head is a classifier of nearly clean pairs: it reads the draw's pairs noised
again at their own t_fc ~ U(t_min, ``FC_MAX_T``) (std <= 4 mm, 1.8 degrees), so its label is
the pair's own (the released head read the denoising draw's
pairs, 90 % of them >= 3.8 cm / 17 degrees from the pair whose label it was given, and learnt a
constant: issue 25).

Head stages train one head on the frozen backbone named by ``backbone`` (its encoder and
feature net in eval mode, no gradient through them):

* ``fc``: the FC BCE alone (the "FC head trained afterwards" ablation, or a new FC head on an
  older backbone);
* ``collision``: BCE of the collision head at the final phase on single grasps of each arm,
  half positives and half negatives: the data set's grasps that are clear, and copies of them
  turned by up to ``max_rotation`` (5 degrees) about their closing-region centre and moved by up
  to ``max_shift`` (4 cm along the closing axis, 2 cm sideways, 2 cm along the approach towards
  the object), each labelled clear or colliding by Drake's query (the released
  negatives were large rotations: ``CollisionNegativesConfig``). The labels come from
  ``drake_grasp.scene.GraspScene.single_contacts`` (each arm with its own gripper), once per
  object, cached beside the data set like ``learning.data.objects``'s SDF cache (atomic .npz
  keyed by the file's bytes and the settings).

Every draw of step k, slot j comes from ``np.random.default_rng([seed, k, j])``. One noise
schedule serves training and sampling (``DiffusionConfig.sigma`` = 0.5): the released DAGDiff
trains with 0.25 but samples with 0.5, a mismatch not copied here. The released MultiStepLR
decay is not applied (the loop's own ``train.lr_decay_steps`` half cosine is).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

import numpy as np
import torch
from torch.nn.functional import binary_cross_entropy_with_logits as bce

import drake_grasp
from drake_grasp.evaluation.cache_keys import file_digest
from drake_grasp.files import atomic_output
from learning.dagdiff.config import (
    CollisionNegativesConfig,
    DAGDiffConfig,
    check_config,
    config_from_dict,
    load_config,
)
from learning.dagdiff.generate import generate
from learning.dagdiff.model import FC_MAX_T, DAGDiff, build_dagdiff
from learning.data.objects import CACHE_FOLDER
from learning.data.pairs import PairDataset, PairObjectData, balanced_indices
from learning.data.transforms import draw_frame, slot_batch
from learning.diffusion.losses import denoising_loss, diffusion_noise, sdf_loss
from learning.diffusion.schedule import FINAL_PHASE, noise_std
from learning.diffusion.se3 import coordinates_to_poses, poses_to_coordinates
from learning.registry import CHECKPOINTS, LearnerSpec
from learning.training.checkpoints import find_checkpoint

COLLISION_CACHE_VERSION = 2
LOSS_NAMES = ("total", "denoising", "SDF", "FC BCE", "collision BCE")


@dataclass
class CollisionSamples:
    """One object's collision-head data (metres, in the file's frame W).

    Attributes:
        grasps: (C, 4, 4) X_WG. arms: (C,) 0 (left) or 1 (right): whose gripper.
        free: (C,) bool, True where Drake's scene finds the gripper clear of the object.
    """

    grasps: np.ndarray
    arms: np.ndarray
    free: np.ndarray


def perturbed_grasps(
    X_WG: np.ndarray,
    config: CollisionNegativesConfig,
    rng: np.random.Generator,
    centre_G: np.ndarray,
) -> np.ndarray:
    """(M, 4, 4) copies of X_WG turned by U(0, max_rotation) rad about a uniform axis through
    ``centre_G`` (3,) (m, in G: the gripper's closing-region centre) and moved by d in G,
    d = (U(-x, x), U(-y, y), U(0, z)) for ``max_shift`` (x, y, z) m: X_WG [R_GP, c - R_GP c + d]."""
    from scipy.spatial.transform import Rotation

    m = len(X_WG)
    axis = rng.standard_normal((m, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    R_GP = Rotation.from_rotvec(axis * rng.uniform(0, config.max_rotation, m)[:, None])
    x, y, z = config.max_shift
    d = rng.uniform([-x, -y, 0.0], [x, y, z], (m, 3))
    X_GP = np.tile(np.eye(4), (m, 1, 1))
    X_GP[:, :3, :3] = R_GP.as_matrix()
    X_GP[:, :3, 3] = centre_G - R_GP.apply(centre_G) + d
    return np.asarray(X_WG, float) @ X_GP


def _unique(X: np.ndarray) -> np.ndarray:
    _, first = np.unique(X.reshape(len(X), -1).round(12), axis=0, return_index=True)
    return X[np.sort(first)]


def compute_collision_samples(
    obj: PairObjectData, config: CollisionNegativesConfig, rng: np.random.Generator, scene=None
) -> CollisionSamples:
    """Positives and negatives of one object, labelled by Drake's collision query: the data
    set's grasps that are clear, and every perturbed copy (``perturbed_grasps``) as the query
    finds it.

    ``scene``: a ``GraspScene`` of the object and the pair's grippers (None: built here).
    """
    if scene is None:
        from drake_grasp.evaluation.sources import load_source
        from drake_grasp.scene import GraspScene

        scene = GraspScene(load_source(obj.path).obj, grippers=obj.gripper_names)
    grasps, arms, free = [], [], []
    for arm in (0, 1):
        base = _unique(obj.pairs[:, arm])
        centre = drake_grasp.load_gripper(obj.gripper_names[arm]).closing_region_center_G
        tried = perturbed_grasps(
            base[rng.integers(0, len(base), config.perturbations)], config, rng, centre
        )
        for X, is_data in ((base, True), (tried, False)):
            clear = ~scene.single_contacts(X, arm=arm).object_collision[:, arm]
            # A data set grasp that hits (none should) is left out, not made a negative.
            keep = clear if is_data else np.ones(len(X), bool)
            grasps.append(X[keep])
            arms.append(np.full(int(keep.sum()), arm, np.int64))
            free.append(clear[keep])
    return CollisionSamples(np.concatenate(grasps), np.concatenate(arms), np.concatenate(free))


def load_collision_samples(obj: PairObjectData, config: CollisionNegativesConfig):
    """``compute_collision_samples`` of an object, from its cache beside the data set or
    computed once and cached."""
    settings = {
        "version": COLLISION_CACHE_VERSION,
        "file": file_digest(obj.path),
        "grippers": list(obj.gripper_names),
        "negatives": [config.perturbations, list(config.max_shift), config.max_rotation],
    }
    key = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:16]
    cache = obj.path.parent / CACHE_FOLDER / f"{obj.path.stem}.collision.{key}.npz"
    if cache.is_file():
        stored = np.load(cache)
        return CollisionSamples(stored["grasps"], stored["arms"], stored["free"])
    samples = compute_collision_samples(obj, config, np.random.default_rng(int(key, 16)))
    with atomic_output(cache) as temporary:
        np.savez(temporary, grasps=samples.grasps, arms=samples.arms, free=samples.free)
    return samples


class DAGDiffDataset:
    """The pair data set, with each object's collision samples in the collision stage.

    Attributes:
        pairs: the ``PairDataset``. collision: per object ``CollisionSamples`` (or None).
        objects, hash, grippers: the pair data set's.
    """

    def __init__(self, pairs: PairDataset, collision: list[CollisionSamples] | None):
        self.pairs, self.collision = pairs, collision
        self.objects, self.hash, self.grippers = pairs.objects, pairs.hash, pairs.grippers

    def __len__(self) -> int:
        return len(self.pairs)


def make_dataset(data, config: DAGDiffConfig, *, split="train", seed=0, progress=False):
    """The ``DAGDiffDataset`` of a data set folder (collision samples only for that stage)."""
    check_config(config)
    pairs = PairDataset(
        data,
        config.data,
        split=split,
        seed=seed,
        progress=progress,
        pairs_per_object=config.train.pairs_per_object,
    )
    collision = None
    if config.stage == "collision":
        collision = [load_collision_samples(o, config.collision) for o in pairs.objects]
        empty = [o.name for o, c in zip(pairs.objects, collision, strict=True) if len(c.free) == 0]
        if empty:
            raise ValueError(f"no collision samples for {', '.join(empty)}; rebuild the data set")
    return DAGDiffDataset(pairs, collision)


def build_model(config: DAGDiffConfig, record: dict) -> DAGDiff:
    """A fresh DAGDiff for the record's (left, right) grippers; a head stage's backbone frozen
    (``DAGDiff.train`` keeps it in eval mode, ``trainable_parameters`` leaves it out)."""
    model = build_dagdiff(config, [drake_grasp.load_gripper(g) for g in record["grippers"]])
    model.backbone_frozen = config.stage != "backbone"
    return model


def draw_step(dataset: DAGDiffDataset, config: DAGDiffConfig, seed: int, step: int, slots):
    """The batch of some object slots of a step (module docstring)."""

    def draw(index: int, rng: np.random.Generator) -> dict:
        if config.stage == "collision":
            return _collision_item(dataset, index, config, rng)
        train = config.train
        item = dataset.pairs.draw(
            index,
            rng,
            pairs=train.pairs_per_object,
            balance=train.fc_balance,
            balance_on="labels" if config.labels == "ours" else "da2_labels",
            extra_pairs=train.denoise_pairs_per_object,
            extra_balance=1.0 if train.denoise_passing_only else None,
        )
        labels = item.pop("labels"), item.pop("da2_labels")
        item["fc_labels"] = labels[0] if config.labels == "ours" else labels[1]
        K = item["pairs"].shape[0]
        # The denoising loss's noise, one per pair it reads.
        J = train.denoise_pairs_per_object or K
        item |= diffusion_noise(rng, (J,), (2, 6), config.diffusion.t_min)
        # The FC head's own low noise (drawn last: the other draws are the released ones).
        fc = diffusion_noise(rng, (K,), (2, 6), 0.0)
        t_min = config.diffusion.t_min
        item |= {"fc_t": t_min + (FC_MAX_T - t_min) * fc["t"], "fc_z": fc["z"]}
        item["denoise_pairs"] = item["pairs"]
        passing = np.flatnonzero(item["fc_labels"].numpy() > 0.5)
        if train.denoise_pairs_per_object:
            # Its own draw, passing pairs where the object has any (``PairDataset.draw``).
            item["denoise_pairs"] = item.pop("extra_pairs")
        elif train.denoise_passing_only and len(passing):
            # A draw without a passing pair (an object whose file has none) keeps them all.
            item["denoise_pairs"] = item["pairs"][passing[rng.integers(0, len(passing), K)]]
        return item

    return slot_batch(len(dataset), seed, step, slots, draw)


def _collision_item(dataset: DAGDiffDataset, index: int, config: DAGDiffConfig, rng):
    """One object's collision example: the cloud and G grasps, half of each class."""
    obj, samples = dataset.objects[index], dataset.collision[index]
    cloud = obj.surface[rng.choice(len(obj.surface), config.data.num_points, replace=False)]
    chosen = balanced_indices(samples.free, config.collision.grasps_per_object, 0.5, rng)
    frame = draw_frame(cloud, config.data.augment, rng)
    return {
        "cloud": torch.as_tensor(frame.points(cloud), dtype=torch.float32),
        "grasps": torch.as_tensor(frame.poses(samples.grasps[chosen]), dtype=torch.float32),
        "arms": torch.as_tensor(samples.arms[chosen]),
        "free": torch.as_tensor(samples.free[chosen], dtype=torch.float32),
    }


def step_losses(model: DAGDiff, batch: dict, config: DAGDiffConfig):
    """(total, denoising, SDF, FC BCE, collision BCE) of one batch; 0 for the terms a stage
    does not train."""
    zero = torch.zeros((), device=batch["cloud"].device)
    k = config.diffusion.translation_scale
    weights = config.train
    if config.stage != "backbone":
        # The frozen backbone (``build_model``): no gradient through it.
        with torch.no_grad():
            context = model.encode(batch["cloud"])
            if config.stage == "collision":
                t = torch.full(batch["arms"].shape, FINAL_PHASE, device=zero.device)
                descriptor = model.grasp_descriptor(context, batch["grasps"], t, batch["arms"])
            else:
                inputs = _fc_inputs(model, context, batch, config)
        if config.stage == "collision":
            logit = model.collision_head(descriptor)[..., 0]
            collision = bce(logit, batch["free"])
            return weights.collision_weight * collision, zero, zero, zero, collision
        logit = model.fc_head(*inputs)[..., 0]
        fc = bce(logit, batch["fc_labels"])
        return weights.fc_weight * fc, zero, zero, fc, zero
    context = model.encode(batch["cloud"])

    def energy(X, t):
        # t: (B, K, 2), both arms at their pair's time.
        return model.energy(context, X, t[..., 0])

    t = batch["t"][..., None].expand(*batch["t"].shape, 2)
    denoise = denoising_loss(
        energy,
        batch["denoise_pairs"],
        sigma=config.diffusion.sigma,
        t=t,
        z=batch["z"],
        translation_scale=k,
        parametrisation=config.diffusion.parametrisation,
    )
    sdf = sdf_loss(model.sdf(context, batch["sdf_points"]), batch["sdf"], weights.sdf_clip)
    total = weights.denoise_weight * denoise + weights.sdf_weight * sdf
    fc = zero
    if config.trains_fc_jointly:
        logit = model.fc_head(*_fc_inputs(model, context, batch, config))[..., 0]
        fc = bce(logit, batch["fc_labels"])
        total = total + weights.fc_weight * fc
    return total, denoise, sdf, fc, zero


def _fc_inputs(model: DAGDiff, context, batch: dict, config: DAGDiffConfig):
    """What the FC head reads of a batch's pairs noised at their ``fc_t`` (``fc_inputs``)."""
    k = config.diffusion.translation_scale
    x = poses_to_coordinates(batch["pairs"], k)
    std = noise_std(batch["fc_t"], config.diffusion.sigma)[..., None, None]
    return model.fc_inputs(context, coordinates_to_poses(x + std * batch["fc_z"], k), batch["fc_t"])


def trainable_parameters(model: DAGDiff, config: DAGDiffConfig):
    """The stage's parameters: the backbone (and the FC head if joint), or one head."""
    if config.stage == "fc":
        return list(model.fc_head.parameters())
    if config.stage == "collision":
        return list(model.collision_head.parameters())
    heads = [model.fc_head] if config.trains_fc_jointly else []
    return list(model.backbone_parameters()) + [p for h in heads for p in h.parameters()]


def prepare_model(model: DAGDiff, config: DAGDiffConfig) -> None:
    """Marks the head this run trains; a head stage first loads its backbone checkpoint (all
    but its own head, which it trains from its initialisation).

    Raises:
        FileNotFoundError: no backbone file. ValueError: a backbone of another learner, other
            model sizes or other grippers (naming the fix).
    """
    if config.stage != "backbone":
        from learning.training.checkpoints import read_checkpoint
        from learning.training.loop import checkpoint_learner, stored_config

        path = find_checkpoint(config.backbone)
        if path is None:
            raise FileNotFoundError(f"--backbone {config.backbone!r} does not exist")
        state = read_checkpoint(path)
        if checkpoint_learner(state) != "dagdiff":
            raise ValueError(
                f"--backbone {str(path)!r} is a {checkpoint_learner(state)} checkpoint; give a "
                "drake-grasp train dagdiff run's checkpoint"
            )
        # Fields newer than the checkpoint take their defaults (``stored_config``).
        if stored_config(DAGDIFF_SPEC, state).model != config.model:
            raise ValueError(
                f"--backbone {str(path)!r} has other model sizes (preset "
                f"{state['config']['preset']!r}); train the head with the backbone's --config"
            )
        stored = state["model"]["query_points_arms"].to(model.query_points_arms)
        if not torch.equal(stored, model.query_points_arms):
            raise ValueError(
                f"--backbone {str(path)!r} was trained for grippers {state['grippers']}, "
                "not this data set's; use a data set of the same gripper pair"
            )
        # The stage's head starts from its initialisation, whatever the backbone's run left in it.
        head = "fc_head." if config.stage == "fc" else "collision_head."
        fresh = {k: v for k, v in model.state_dict().items() if k.startswith(head)}
        kept = {k: v for k, v in state["model"].items() if not k.startswith(head)}
        model.load_state_dict(kept | fresh)
    with torch.no_grad():
        if config.stage == "backbone":
            model.heads_trained[0] = config.trains_fc_jointly
        else:
            model.heads_trained[0 if config.stage == "fc" else 1] = True


def describe_batch(config: DAGDiffConfig) -> str:
    """What one step of the config's stage trains on."""
    if config.stage == "collision":
        grasps = config.collision.grasps_per_object
        return f"{config.train.objects_per_batch} objects x {grasps} grasps"
    return f"{config.train.objects_per_batch} objects x {config.train.pairs_per_object} pairs"


DAGDIFF_SPEC = LearnerSpec(
    name="dagdiff",
    display_name="DAGDiff",
    kind="dual-arm",
    loss_names=LOSS_NAMES,
    load_config=load_config,
    config_from_dict=config_from_dict,
    make_dataset=make_dataset,
    dataset_record=lambda dataset: {"grippers": list(dataset.grippers)},
    build_model=build_model,
    draw_step=draw_step,
    step_losses=step_losses,
    trainable_parameters=trainable_parameters,
    prepare_model=prepare_model,
    describe_batch=describe_batch,
    config_flags=("labels", "backbone", "stage"),
    generate=generate,
    shipped_checkpoint=CHECKPOINTS / "dagdiff_small.pt",
)
