"""VCGS's hooks of the training loop: the region draw, the model, the losses (``VCGS_SPEC``).

VCGS learns the same single-arm positives as CGDF (``learning.data.objects.ObjectDataset``: the
learned gripper's poses in each file's force-closure pairs). A draw of an object:

* ``data.num_points`` points of the object's surface pool;
* with probability ``train.unconstrained_fraction`` the all-ones mask and targets from all
  positives; otherwise a region: the ``sampler.part_points`` cloud points nearest a seed
  (``learning.generation.regions.TargetRegion``, CGDF's part), the seed a random cloud point, or,
  where no positive is on that region, the centre of a random positive; the mask marks the region
  and the targets are the positives on it (centre within the TG threshold, 6 cm, of a region point:
  ``learning.generation.regions.on_region``, the rule the evaluator scores with);
* ``data.grasps_per_object`` targets drawn with replacement, as many evaluator negatives
  (targets perturbed by ``train.negative_*_std``; in constrained draws half of them positives
  off the region where there are any), and the VAE's reparametrisation noise;
* everything moved so the cloud mean is the origin and rotated by ``data.augment``.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial.transform import Rotation

import drake_grasp
from drake_grasp.evaluation.metrics import TG_THRESHOLD_M
from drake_grasp.poses import grasp_centers
from learning.cgdf.spec import describe_batch
from learning.data.objects import ObjectDataset
from learning.data.transforms import draw_frame, slot_batch
from learning.generation.regions import TargetRegion, on_region, region_mask
from learning.registry import CHECKPOINTS, LearnerSpec
from learning.vcgs.config import VCGSConfig, config_from_dict, load_config
from learning.vcgs.generate import generate
from learning.vcgs.model import VCGS, gripper_control_points, vcgs_losses


class VCGSDataset(ObjectDataset):
    """``ObjectDataset`` with the gripper's fingertip depth and each object's grasp centres.

    Args: as ``ObjectDataset``'s, with the whole ``VCGSConfig`` (its ``data`` is served).
    """

    def __init__(self, data, config: VCGSConfig, **kwargs):
        super().__init__(data, config.data, **kwargs)
        self.tcp_offset = float(drake_grasp.load_gripper(self.gripper).tcp_offset)
        self.centres = [grasp_centers(o.grasps, self.tcp_offset) for o in self.objects]


def perturbed(X: np.ndarray, rng: np.random.Generator, config: VCGSConfig) -> np.ndarray:
    """(G, 4, 4) poses moved by N(0, std^2) per axis and turned by N(0, std^2) rad about a
    uniform axis (left-multiplied, about the world axes through the gripper origin)."""
    out = X.copy()
    G = len(X)
    out[:, :3, 3] += rng.normal(0.0, config.train.negative_translation_std, (G, 3))
    axis = rng.normal(size=(G, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = rng.normal(0.0, config.train.negative_rotation_std, (G, 1))
    out[:, :3, :3] = Rotation.from_rotvec(axis * angle).as_matrix() @ X[:, :3, :3]
    return out


def draw_object(
    dataset: VCGSDataset, config: VCGSConfig, index: int, rng: np.random.Generator
) -> dict[str, torch.Tensor]:
    """One object's training example (float32, metres, cloud mean at the origin).

    Returns:
        cloud (P, 3), mask (P,), grasps (G, 4, 4) X_OG targets on the region, negatives
        (G, 4, 4), eps (G, latent), constrained () 1.0 where a region was drawn.
    """
    obj, data = dataset.objects[index], config.data
    centres, count = dataset.centres[index], data.grasps_per_object
    cloud = obj.surface[rng.choice(len(obj.surface), data.num_points, replace=False)]
    on = np.ones(len(obj.grasps), bool)
    mask = np.ones(len(cloud))
    constrained = rng.random() >= config.train.unconstrained_fraction
    if constrained:
        for seed in (cloud[rng.integers(len(cloud))], centres[rng.integers(len(centres))]):
            part = TargetRegion(centre=seed).part(cloud, config.sampler.part_points)
            on = on_region(obj.grasps, part, dataset.tcp_offset, TG_THRESHOLD_M)
            if on.any():
                break
        mask = region_mask(cloud, part)
    targets = obj.grasps[np.flatnonzero(on)[rng.integers(0, on.sum(), count)]]
    negatives = perturbed(targets, rng, config)
    off = np.flatnonzero(~on)
    if constrained and len(off):
        half = count // 2
        negatives[:half] = obj.grasps[off[rng.integers(0, len(off), half)]]
    frame = draw_frame(cloud, data.augment, rng)
    eps = rng.standard_normal((count, config.model.latent_dim))
    return {
        "cloud": torch.as_tensor(frame.points(cloud), dtype=torch.float32),
        "mask": torch.as_tensor(mask, dtype=torch.float32),
        "grasps": torch.as_tensor(frame.poses(targets), dtype=torch.float32),
        "negatives": torch.as_tensor(frame.poses(negatives), dtype=torch.float32),
        "eps": torch.as_tensor(eps, dtype=torch.float32),
        "constrained": torch.tensor(float(constrained)),
    }


def draw_step(dataset: VCGSDataset, config: VCGSConfig, seed: int, step: int, slots) -> dict:
    """The batch of some object slots of a step; slot j of step k draws from (seed, k, j)."""
    return slot_batch(
        len(dataset), seed, step, slots, lambda i, rng: draw_object(dataset, config, i, rng)
    )


def step_losses(model: VCGS, batch: dict, config: VCGSConfig):
    """(total, reconstruction, KL, evaluator) losses of one batch (``draw_step``)."""
    return vcgs_losses(
        model,
        batch,
        kl_weight=config.train.kl_weight,
        evaluator_weight=config.train.evaluator_weight,
    )


def build_model(config: VCGSConfig, record: dict) -> VCGS:
    """A fresh VCGS for the record's gripper (its control points from the gripper's boxes)."""
    gripper = drake_grasp.load_gripper(record["gripper"])
    return VCGS(config.model, gripper_control_points(gripper))


VCGS_SPEC = LearnerSpec(
    name="vcgs",
    display_name="VCGS",
    kind="single-arm",
    loss_names=("total", "reconstruction", "KL", "evaluator"),
    load_config=load_config,
    config_from_dict=config_from_dict,
    make_dataset=lambda data, config, **kw: VCGSDataset(data, config, **kw),
    dataset_record=lambda dataset: {"gripper": dataset.gripper},
    build_model=build_model,
    draw_step=draw_step,
    step_losses=step_losses,
    describe_batch=describe_batch,
    generate=generate,
    shipped_checkpoint=CHECKPOINTS / "vcgs_small.pt",
)
