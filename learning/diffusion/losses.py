"""CGDF's training losses: denoising score matching in [t, w] (thesis eq. 3.8) and SDF L1.

Denoising: a data grasp x = [p, w] is perturbed to x~ = x + std(t) z with z ~ N(0, I); the
perturbed density's score is -(x~ - x) / std^2 = -z / std, so an energy E = -log p must have
dE/dx~ = z / std. The loss is the L1 distance between the model's dE/dx~ (through exp, so the
loss differentiates the model twice) and z / std. A sign error shows up as a loss that does
not vanish on the exact quadratic energy (tests/test_learning_diffusion.py).

With the "noise" parametrisation (``DiffusionConfig.parametrisation``) the energy is the
network's E~ divided by std, so std dE/dx~ = dE~/dx~ and the loss is L1(dE~/dx~, z): the same
minimiser, weighted by std, so every t asks the network for an output of unit scale.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from learning.diffusion.schedule import noise_std
from learning.diffusion.se3 import coordinates_to_poses, poses_to_coordinates

EnergyFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def diffusion_noise(
    rng: np.random.Generator, shape: tuple[int, ...], coordinates: tuple[int, ...], t_min: float
) -> dict[str, torch.Tensor]:
    """A training draw's diffusion times and noise, the one draw of every diffusion learner.

    Returns:
        t: (*shape) float32 times U(t_min, 1), then z: (*shape, *coordinates) float32 standard
        normal noise (CGDF: coordinates (6,) per grasp; DAGDiff: (2, 6) per pair).
    """
    t = t_min + (1 - t_min) * rng.random(shape)
    z = rng.standard_normal((*shape, *coordinates))
    return {
        "t": torch.as_tensor(t, dtype=torch.float32),
        "z": torch.as_tensor(z, dtype=torch.float32),
    }


def denoising_loss(
    energy_fn: EnergyFn,
    X_WG: torch.Tensor,
    *,
    sigma: float,
    t: torch.Tensor,
    z: torch.Tensor,
    translation_scale: float = 1.0,
    parametrisation: str = "score",
) -> torch.Tensor:
    """Mean L1(dE/dx~, z / std) over the grasps and the 6 coordinates ("noise": L1(dE~/dx~, z)).

    Args:
        energy_fn: (..., 4, 4) poses, (...,) times -> (...,) the network's energies E~.
        X_WG: (..., 4, 4) data grasps.
        sigma: the noise schedule's s (``DiffusionConfig``).
        t: (...,) times in (0, 1] and z: (..., 6) standard normal noise (``diffusion_noise``).
        translation_scale: k of the coordinates [k p, w] (``DiffusionConfig``).
        parametrisation: "score" or "noise" (``DiffusionConfig.parametrisation``).
    """
    x = poses_to_coordinates(X_WG, translation_scale).detach()
    t, z = t.to(x), z.to(x)
    std = noise_std(t, sigma)
    x_noisy = x + std[..., None] * z
    x_noisy = x_noisy.detach().requires_grad_(True)
    energy = energy_fn(coordinates_to_poses(x_noisy, translation_scale), t)
    (grad,) = torch.autograd.grad(energy.sum(), x_noisy, create_graph=True)
    if parametrisation == "noise":
        return (grad - z).abs().mean()
    return (grad - z / std[..., None]).abs().mean()


def sdf_loss(
    predicted: torch.Tensor, target: torch.Tensor, clip: tuple[float, float]
) -> torch.Tensor:
    """Mean L1 of the clipped predicted and true signed distances (m)."""
    low, high = clip
    return (predicted.clamp(low, high) - target.clamp(low, high)).abs().mean()
