"""CGDF's sampler: annealed Langevin on the model's energy, with part guidance (eqs. 3.13-3.14).

Part guidance: the same model under two contexts, the whole cloud and the target part; each
grasp follows the gradient of the larger of its two energies, so a grasp that is stable but off
the part is pulled by the part's energy and one on the part but unstable by the whole object's.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from learning.diffusion.langevin import EnergyFn, frozen_parameters, langevin
from learning.diffusion.se3 import nearest_rotation
from learning.generation.chunks import DEFAULT_CHUNK, chunk_sizes


def max_energy(first: EnergyFn, second: EnergyFn) -> EnergyFn:
    """e = max(E1, E2) per grasp (eq. 3.13); its gradient is that of the larger (eq. 3.14)."""

    def energy(X: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        return torch.maximum(first(X, t), second(X, t))

    return energy


def sample_grasps(
    model,
    cloud: np.ndarray,
    n: int,
    *,
    config,
    seed: int,
    part: np.ndarray | None = None,
    chunk: int = DEFAULT_CHUNK,
    progress: Callable[[int], None] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """n grasps (X_WG (n, 4, 4), energy (n,)) on a cloud, part-guided where ``part`` is given.

    Args:
        model: a CGDF in eval mode. cloud: (P, 3) in W, m. config: its ``CGDFConfig``.
        seed: of the initial poses and the Langevin noise (one stream through the chunks: n up
            to ``chunk`` gives the grasps of one batch of n).
        part: (K, 3) target part in W (eqs. 3.13-3.14: each grasp follows the larger energy).
        chunk: chains run at once (memory is one chunk's). progress: called with each
            chunk's size when it is done.
    """
    device = next(model.parameters()).device
    cloud_t = torch.as_tensor(np.asarray(cloud), dtype=torch.float32, device=device)[None]
    with torch.no_grad():
        whole = model.encode(cloud_t)
        part_context = None
        if part is not None:
            part_t = torch.as_tensor(np.asarray(part), dtype=torch.float32, device=device)[None]
            part_context = model.encode(part_t)

    def energy_in(context):
        def energy(X, t):
            return model.energy(context, X[None], t[None])[0]

        return energy

    energy_fn = energy_in(whole)
    centre = whole.centre[0]
    if part_context is not None:
        energy_fn = max_energy(energy_fn, energy_in(part_context))
        centre = part_context.centre[0]  # start the chains about the part
    generator = torch.Generator().manual_seed(int(seed))
    X_chunks, energy_chunks = (
        [torch.zeros(0, 4, 4, dtype=torch.float64)],
        [torch.zeros(0, dtype=torch.float64)],
    )
    for size in chunk_sizes(n, chunk):
        with frozen_parameters(model):
            X, energy = langevin(
                energy_fn,
                size,
                sampler=config.sampler,
                diffusion=config.diffusion,
                centre=centre,
                generator=generator,
            )
        X_chunks.append(X.cpu().double())
        energy_chunks.append(energy.detach().cpu().double())
        if progress is not None:
            progress(size)
    X = torch.cat(X_chunks)
    # Poses leave in float64 with exact rotations: float32 steps drift by ~1e-7 per step.
    X[:, :3, :3] = nearest_rotation(X[:, :3, :3])
    return X.numpy(), torch.cat(energy_chunks).double().numpy()
