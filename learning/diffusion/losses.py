"""CGDF's training losses: denoising score matching in [t, w] (thesis eq. 3.8) and SDF L1.

Denoising: a data grasp x = [p, w] is perturbed to x~ = x + std(t) z with z ~ N(0, I); the
perturbed density's score is -(x~ - x) / std^2 = -z / std, so an energy E = -log p must have
dE/dx~ = z / std. The loss is the L1 distance between the model's dE/dx~ (through exp, so the
loss differentiates the model twice) and z / std. A sign error shows up as a loss that does
not vanish on the exact quadratic energy (tests/test_learning_diffusion.py).
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from learning.diffusion.schedule import noise_std
from learning.diffusion.se3 import coordinates_to_poses, poses_to_coordinates

EnergyFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def perturb(
    x: torch.Tensor, *, sigma: float, t_min: float, generator: torch.Generator | None = None
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Noisy coordinates of (..., D) data coordinates x.

    Returns:
        (x_noisy, t, std, z): x_noisy = x + std[..., None] z; t, std: (...,); z: (..., D).
    """
    t = t_min + (1 - t_min) * torch.rand(x.shape[:-1], generator=generator, dtype=x.dtype)
    std = noise_std(t, sigma)
    z = torch.randn(x.shape, generator=generator, dtype=x.dtype)
    t, std, z = t.to(x.device), std.to(x.device), z.to(x.device)
    return x + std[..., None] * z, t, std, z


def denoising_loss(
    energy_fn: EnergyFn,
    X_WG: torch.Tensor,
    *,
    sigma: float,
    t_min: float,
    generator: torch.Generator | None = None,
    t: torch.Tensor | None = None,
    z: torch.Tensor | None = None,
    translation_scale: float = 1.0,
) -> torch.Tensor:
    """Mean L1(dE/dx~, z / std) over the grasps and the 6 coordinates.

    Args:
        energy_fn: (..., 4, 4) poses, (...,) times -> (...,) energies.
        X_WG: (..., 4, 4) data grasps.
        sigma, t_min: the noise schedule (``DiffusionConfig``).
        generator: of t and z, where they are not given.
        t: (...,) times in (0, 1] and z: (..., 6) standard normal noise, drawn by the caller.
        translation_scale: k of the coordinates [k p, w] (``DiffusionConfig``).
    """
    x = poses_to_coordinates(X_WG, translation_scale).detach()
    if t is None or z is None:
        x_noisy, t, std, z = perturb(x, sigma=sigma, t_min=t_min, generator=generator)
    else:
        t, z = t.to(x), z.to(x)
        std = noise_std(t, sigma)
        x_noisy = x + std[..., None] * z
    x_noisy = x_noisy.detach().requires_grad_(True)
    energy = energy_fn(coordinates_to_poses(x_noisy, translation_scale), t)
    (grad,) = torch.autograd.grad(energy.sum(), x_noisy, create_graph=True)
    return (grad - z / std[..., None]).abs().mean()


def sdf_loss(
    predicted: torch.Tensor, target: torch.Tensor, clip: tuple[float, float]
) -> torch.Tensor:
    """Mean L1 of the clipped predicted and true signed distances (m)."""
    low, high = clip
    return (predicted.clamp(low, high) - target.clamp(low, high)).abs().mean()
