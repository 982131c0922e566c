"""VCGS's sampler: z ~ N(0, I) decoded on a cloud and mask, the evaluator's best kept.

The cloud is centred on its mean for the model (as in training) and the grasps are moved back,
so the poses returned are X_WG of the object where it is.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch

from learning.diffusion.se3 import nearest_rotation
from learning.generation.chunks import DEFAULT_CHUNK, chunk_sizes
from learning.generation.regions import region_mask
from learning.vcgs.model import VCGS


def sample(
    model: VCGS,
    cloud: torch.Tensor,
    mask: torch.Tensor,
    n: int,
    *,
    generator: torch.Generator,
    chunk: int = 256,
) -> tuple[torch.Tensor, torch.Tensor]:
    """n grasps decoded from z ~ N(0, I) on one cloud, with their evaluator logits.

    Args:
        cloud: (P, 3) in the cloud's frame (mean at the origin), m. mask: (P,) 0/1.
        generator: CPU generator of z (same seed, same samples).
        chunk: grasps decoded at once (bounds the (chunk, P, width) activations).

    Returns:
        (X (n, 4, 4), logits (n,)), on the model's device.
    """
    z = torch.randn(n, model.config.latent_dim, generator=generator).to(cloud)
    X_parts, logit_parts = [], []
    with torch.no_grad():
        for start in range(0, n, chunk):
            z_chunk = z[start : start + chunk][None]
            X = model.decode(cloud[None], mask[None], z_chunk)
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
) -> tuple[np.ndarray, np.ndarray, int]:
    """n grasps on a cloud, on a part where given, the evaluator's best of those decoded.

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
        X, logits = sample(model, cloud_t, mask_t, size, generator=generator, chunk=chunk)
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
