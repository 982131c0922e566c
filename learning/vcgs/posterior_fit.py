"""What VCGS's latent holds: its training grasps encoded and decoded back (issue 25's fit gate).

The fit gate scores VCGS's prior samples (z ~ N(0, I)). When they fail, two parts can be at
fault: the VAE itself (an encoder-decoder that cannot give back its own training grasps), or the
prior (grasps that decode well from their posterior, but z ~ N(0, I) lands where no training
grasp's posterior is). ``posterior_fit`` tells them apart: it encodes an object's training
grasps, decodes the posterior means, and judges those with the same exact scene query as the
gate (closing on the object, open gripper clear of it), beside the translation error of the
reconstruction and the KL divergence of each latent dimension (nats; a dimension near 0 is
unused, a large one is a code the prior rarely reaches).

Frames as in training: the cloud and the grasps are moved so that the cloud mean is the origin
(``learning.vcgs.spec``), no augmentation rotation; the mask is all ones. Units: m, nats.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

import drake_grasp
from learning.data.objects import ObjectDataset
from learning.diffusion.se3 import nearest_rotation
from learning.training.loop import load_checkpoint


@dataclass
class PosteriorFit:
    """One object's training grasps through VCGS's encoder and decoder.

    Attributes:
        object: the gate object's name. grasps: training grasps encoded.
        reconstructed_clear: their posterior-mean decodes that close on the object with the
            open gripper clear of it. median_translation_error: m, between a decode and its grasp.
        kl_per_dimension: nats, mean KL(q(z | grasp) || N(0, 1)) of each latent dimension.
    """

    object: str
    grasps: int
    reconstructed_clear: int
    median_translation_error: float
    kl_per_dimension: list[float]


def posterior_fit(
    ckpt: str | os.PathLike,
    objects: Sequence,
    *,
    grasps: int = 64,
    seed: int = 0,
) -> list[PosteriorFit]:
    """Encodes and decodes ``grasps`` training grasps of each gate object (module docstring).

    Args:
        ckpt: a VCGS checkpoint. objects: ``learning.fit_gate.GateObject``s (their data set
            files hold the positives and the surface pool). grasps: drawn per object without
            replacement (all where fewer). seed: of the grasp and cloud draws.
    """
    model, config, state = load_checkpoint(ckpt, learner="vcgs")
    model.eval()
    gripper = drake_grasp.load_gripper(state["gripper"])
    rng = np.random.default_rng(seed)
    fits = []
    for obj in objects:
        data = ObjectDataset([obj.path], config.data, split="all").objects[0]
        cloud = data.surface[rng.choice(len(data.surface), config.data.num_points, replace=False)]
        chosen = rng.choice(len(data.grasps), min(grasps, len(data.grasps)), replace=False)
        centre = cloud.mean(0)
        X = data.grasps[chosen].copy()
        X[:, :3, 3] -= centre
        cloud_t = torch.as_tensor(cloud - centre, dtype=torch.float32)[None]
        mask = torch.ones(1, len(cloud))
        X_t = torch.as_tensor(X, dtype=torch.float32)[None]
        with torch.no_grad():
            mean, log_var = model.encode(cloud_t, mask, X_t)
            decoded = model.decode(cloud_t, mask, mean)[0].double()
        kl = -0.5 * (1 + log_var - mean**2 - log_var.exp())
        decoded[:, :3, :3] = nearest_rotation(decoded[:, :3, :3])
        decoded[:, :3, 3] += torch.as_tensor(centre)
        scene = drake_grasp.GraspScene(
            drake_grasp.load_object(obj.category, seed=obj.object_seed),
            grippers=(gripper, gripper),
        )
        contacts = scene.single_contacts(decoded.numpy(), arm=0)
        clear = contacts.found[:, 0] & ~contacts.object_collision[:, 0]
        error = np.linalg.norm(decoded[:, :3, 3].numpy() - data.grasps[chosen][:, :3, 3], axis=1)
        fits.append(
            PosteriorFit(
                obj.name,
                len(chosen),
                int(clear.sum()),
                float(np.median(error)),
                [float(v) for v in kl[0].mean(0)],
            )
        )
    return fits
