"""CGDF's and SE(3)-DiF's hooks of the training loop: model, batch draw, losses (thesis 3.4).

SE(3)-DiF is CGDF's model with the global encoder (``learning.cgdf.config``): the two learners share
every hook here and differ only in the encoder their configs name.
"""

from __future__ import annotations

from functools import partial

import numpy as np

import drake_grasp
from learning.cgdf.config import CGDFConfig, config_from_dict, load_config
from learning.cgdf.generate import generate
from learning.cgdf.model import CGDF, gripper_query_points
from learning.data.objects import ObjectDataset
from learning.data.transforms import slot_batch
from learning.diffusion.losses import denoising_loss, diffusion_noise, sdf_loss
from learning.registry import CHECKPOINTS, LearnerSpec


def build_model(config: CGDFConfig, gripper_name: str) -> CGDF:
    """A fresh CGDF for a gripper (its query points from the gripper's SDF geometry)."""
    gripper = drake_grasp.load_gripper(gripper_name)
    return CGDF(
        config.model,
        gripper_query_points(gripper, config.model.query_points),
        config.diffusion,
    )


def draw_step(dataset: ObjectDataset, config: CGDFConfig, seed: int, step: int, slots) -> dict:
    """The batch of some object slots of a step: data, diffusion times t and noise z.

    Slot j of step k draws from its own generator (seed, k, j), whichever process computes it.
    """

    def draw(index: int, rng: np.random.Generator) -> dict:
        item = dataset.draw(index, rng)
        G = item["grasps"].shape[0]
        return item | diffusion_noise(rng, (G,), (6,), config.diffusion.t_min)

    return slot_batch(len(dataset), seed, step, slots, draw)


def step_losses(model, batch: dict, config: CGDFConfig):
    """(total, denoising, sdf) losses of one batch (``draw_step``)."""
    context = model.encode(batch["cloud"])

    def energy(X, t):
        return model.energy(context, X, t)

    denoise = denoising_loss(
        energy,
        batch["grasps"],
        sigma=config.diffusion.sigma,
        t=batch["t"],
        z=batch["z"],
        translation_scale=config.diffusion.translation_scale,
        parametrisation=config.diffusion.parametrisation,
    )
    sdf = sdf_loss(model.sdf(context, batch["sdf_points"]), batch["sdf"], config.train.sdf_clip)
    total = config.train.denoise_weight * denoise + config.train.sdf_weight * sdf
    return total, denoise, sdf


def describe_batch(config) -> str:
    """What one step of a single-arm learner trains on (CGDF, SE(3)-DiF, VCGS)."""
    return f"{config.train.objects_per_batch} objects x {config.data.grasps_per_object} grasps"


def _spec(learner: str, display_name: str) -> LearnerSpec:
    return LearnerSpec(
        name=learner,
        display_name=display_name,
        kind="single-arm",
        loss_names=("total", "denoising", "SDF"),
        load_config=lambda config: load_config(config, learner=learner),
        config_from_dict=lambda values: config_from_dict(values, learner=learner),
        make_dataset=lambda data, config, **kw: ObjectDataset(data, config.data, **kw),
        dataset_record=lambda dataset: {"gripper": dataset.gripper},
        build_model=lambda config, record: build_model(config, record["gripper"]),
        draw_step=draw_step,
        step_losses=step_losses,
        describe_batch=describe_batch,
        generate=partial(generate, learner=learner),
        shipped_checkpoint=CHECKPOINTS / f"{learner}_small.pt",
    )


CGDF_SPEC = _spec("cgdf", "CGDF")
SE3DIF_SPEC = _spec("se3dif", "SE(3)-DiF")
