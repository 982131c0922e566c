"""VCGS's sampler: z ~ N(0, I) decoded on a cloud and mask, refined up the evaluator's
logit where asked, the evaluator's best kept.

The cloud is centred on its mean for the model (as in training) and the grasps are moved back,
so the poses returned are X_WG of the object where it is.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from learning.diffusion.se3 import nearest_rotation, so3_exp
from learning.generation.chunks import DEFAULT_CHUNK, chunk_sizes
from learning.generation.regions import region_mask
from learning.vcgs.model import VCGS


@dataclass(frozen=True)
class Refinement:
    """6-DOF GraspNet's gradient refinement (``VCGSSamplerConfig.refine_*``): steps, and a
    step's largest translation (m) and rotation (rad)."""

    steps: int = 0
    translation: float = 0.005
    rotation: float = 0.05

    @classmethod
    def of(cls, sampler) -> Refinement:
        """The refinement a ``VCGSSamplerConfig`` asks for."""
        return cls(sampler.refine_steps, sampler.refine_translation, sampler.refine_rotation)


def refined(model: VCGS, cloud, mask, X: torch.Tensor, refinement: Refinement) -> torch.Tensor:
    """(1, G, 4, 4) grasps X moved ``refinement.steps`` times up the gradient of their evaluator
    logits (high: a good grasp on the masked region), one grasp's logit its own.

    Each step differentiates the logit in a translation dp (m) and a rotation dw (rad, composed
    on the left, exp(dw) R) at zero and moves each grasp by the gradient, scaled down where its
    translation part is longer than the step's cap or its rotation part than its: 6-DOF
    GraspNet's refinement, whose step is the gradient capped at 1 cm. The logit's gradient is
    tens to thousands per metre, so a step is mostly its cap; the caps fall linearly from
    ``refinement.translation`` and ``refinement.rotation`` at the first step to 1 / steps of
    them at the last, so that a grasp settles instead of stepping about the evaluator's
    maximum by a whole cap (the path is at most (steps + 1) / 2 caps long). The evaluator was
    trained against positives moved by a few cm (``VCGSTrainConfig.negative_*_std``), so its
    gradient points back towards them from there.
    """
    X = X.detach().clone()
    for step in range(refinement.steps):
        cap = (refinement.steps - step) / refinement.steps
        dp = torch.zeros(X.shape[:-2] + (3,), dtype=X.dtype, device=X.device, requires_grad=True)
        dw = torch.zeros_like(dp, requires_grad=True)
        with torch.enable_grad():
            moved = X.clone()
            moved[..., :3, :3] = so3_exp(dw) @ X[..., :3, :3]
            moved[..., :3, 3] = X[..., :3, 3] + dp
            grad_p, grad_w = torch.autograd.grad(model.score(cloud, mask, moved).sum(), (dp, dw))
        scale_p = (cap * refinement.translation / grad_p.norm(dim=-1, keepdim=True)).clamp(max=1)
        scale_w = (cap * refinement.rotation / grad_w.norm(dim=-1, keepdim=True)).clamp(max=1)
        X[..., :3, :3] = so3_exp(torch.nan_to_num(scale_w * grad_w)) @ X[..., :3, :3]
        X[..., :3, 3] = X[..., :3, 3] + torch.nan_to_num(scale_p * grad_p)
    return X


def sample(
    model: VCGS,
    cloud: torch.Tensor,
    mask: torch.Tensor,
    n: int,
    *,
    generator: torch.Generator,
    chunk: int = 256,
    refinement: Refinement = Refinement(),
) -> tuple[torch.Tensor, torch.Tensor]:
    """n grasps decoded from z ~ N(0, I) on one cloud (then ``refined``), with their evaluator
    logits.

    Args:
        cloud: (P, 3) in the cloud's frame (mean at the origin), m. mask: (P,) 0/1.
        generator: CPU generator of z (same seed, same samples).
        chunk: grasps decoded at once (bounds the (chunk, P, width) activations).
        refinement: the gradient refinement (default: none).

    Returns:
        (X (n, 4, 4), logits (n,)), on the model's device.
    """
    z = torch.randn(n, model.config.latent_dim, generator=generator).to(cloud)
    X_parts, logit_parts = [], []
    with torch.no_grad():
        for start in range(0, n, chunk):
            z_chunk = z[start : start + chunk][None]
            X = model.decode(cloud[None], mask[None], z_chunk)
            if refinement.steps:
                X = refined(model, cloud[None], mask[None], X, refinement)
            X_parts.append(X[0])
            logit_parts.append(model.score(cloud[None], mask[None], X)[0])
    if not X_parts:
        return torch.zeros(0, 4, 4), torch.zeros(0)
    return torch.cat(X_parts), torch.cat(logit_parts)


def sample_count(n: int, keep_fraction: float) -> int:
    """Grasps to decode so that ``keep_fraction`` of them is n (at least n)."""
    if not 0 < keep_fraction <= 1:
        raise ValueError(f"sampler.keep_fraction must be in (0, 1], got {keep_fraction}")
    return max(n, math.ceil(n / keep_fraction - 1e-9))


def sample_vcgs(
    model: VCGS,
    cloud: np.ndarray,
    n: int,
    *,
    keep_fraction: float,
    seed: int,
    part: np.ndarray | None = None,
    chunk: int = DEFAULT_CHUNK,
    progress: Callable[[int], None] | None = None,
    refinement: Refinement = Refinement(),
) -> tuple[np.ndarray, np.ndarray, int]:
    """n grasps on a cloud, on a part where given, the evaluator's best of those decoded
    (and ``refined`` where ``refinement`` has steps).

    Args:
        model: a VCGS in eval mode. cloud: (P, 3) in W, m. keep_fraction: the evaluator keeps
            this share of ceil(n / keep_fraction) decoded grasps. seed: of z (one stream
            through the chunks).
        part: (K, 3) target region in W (None: the all-ones mask).
        chunk: grasps decoded at once. progress: called with each chunk's size when done.

    Returns:
        (X_WG (n, 4, 4) float64 with exact rotations, energy (n,) the negated logits, the
        number decoded), best first.
    """
    device = next(model.parameters()).device
    cloud = np.asarray(cloud, float)
    mask = np.ones(len(cloud)) if part is None else region_mask(cloud, np.asarray(part, float))
    centre = cloud.mean(0)
    cloud_t = torch.as_tensor(cloud - centre, dtype=torch.float32, device=device)
    mask_t = torch.as_tensor(mask, dtype=torch.float32, device=device)
    count = sample_count(n, keep_fraction)
    generator = torch.Generator().manual_seed(int(seed))
    X_chunks, logit_chunks = (
        [torch.zeros(0, 4, 4, dtype=torch.float64)],
        [torch.zeros(0, dtype=torch.float64)],
    )
    for size in chunk_sizes(count, chunk):
        X, logits = sample(
            model, cloud_t, mask_t, size, generator=generator, chunk=chunk, refinement=refinement
        )
        X_chunks.append(X.cpu().double())
        logit_chunks.append(logits.cpu().double())
        if progress is not None:
            progress(size)
    X, logits = torch.cat(X_chunks), torch.cat(logit_chunks)
    order = torch.argsort(-logits, stable=True)[:n]
    X, logits = X[order], logits[order]
    X[:, :3, :3] = nearest_rotation(X[:, :3, :3])
    X[:, :3, 3] += torch.as_tensor(centre)
    return X.numpy(), -logits.numpy(), count
