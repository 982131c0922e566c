"""Annealed Langevin dynamics on an energy over grasp poses (thesis eq. 3.9, the released schedule).

Start with rotations uniform on SO(3) and translations N(centre, (0.25 m)^2); for annealing step
i of T, phase = (T - i) / T + 1e-3 and step c = base std(phase)^2 / std(1e-3)^2
(``learning.diffusion.schedule``); k inner steps each move the coordinates by
delta = -c/2 dE/dx + 0.5 sqrt(c) eps, translations added and rotations composed on the left
(R <- exp(delta_w) R); then T_fit noise-free steps at c = fit_step_size.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from learning.diffusion.schedule import FINAL_PHASE, DiffusionConfig, step_size
from learning.diffusion.se3 import (
    coordinates_to_poses,
    poses_to_coordinates,
    random_rotations,
    so3_exp,
)

EnergyFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def energy_gradient(
    energy_fn: EnergyFn, X: torch.Tensor, t: torch.Tensor, translation_scale: float = 1.0
):
    """(energies (M,), dE/dx (M, 6)) of poses X (M, 4, 4) in the coordinates x = [k p, w]."""
    x = poses_to_coordinates(X, translation_scale).detach().requires_grad_(True)
    with torch.enable_grad():
        energy = energy_fn(coordinates_to_poses(x, translation_scale), t)
        (grad,) = torch.autograd.grad(energy.sum(), x)
    return energy.detach(), grad


def langevin_update(
    X: torch.Tensor, delta: torch.Tensor, translation_scale: float = 1.0
) -> torch.Tensor:
    """Poses moved by (M, 6) steps [k dp, dw] in the coordinates [k p, w]: p + dp and
    exp(dw) R (rotation on the left)."""
    out = X.clone()
    out[:, :3, 3] = X[:, :3, 3] + delta[:, :3] / translation_scale
    out[:, :3, :3] = so3_exp(delta[:, 3:]) @ X[:, :3, :3]
    return out


def langevin(
    energy_fn: EnergyFn,
    n: int,
    *,
    sampler,
    diffusion: DiffusionConfig,
    centre: torch.Tensor,
    generator: torch.Generator,
) -> tuple[torch.Tensor, torch.Tensor]:
    """n grasps from annealed Langevin dynamics on ``energy_fn``.

    Args:
        energy_fn: (M, 4, 4) poses, (M,) times -> (M,) energies.
        n: number of samples. sampler: its schedule (``steps``, ``inner_steps``,
            ``base_step``, ``translation_std``, ``fit_steps``, ``fit_step_size``).
        centre: (3,) the initial translations' mean (the cloud mean), m.
        generator: CPU generator of the initial poses and the noise (same seed, same samples).

    Returns:
        (X (n, 4, 4), energy (n,) at the final phase); poses in the energy's frame.
    """
    dtype, device = centre.dtype, centre.device
    X = torch.zeros(n, 4, 4, dtype=dtype)
    X[:, :3, :3] = random_rotations(n, generator=generator, dtype=dtype)
    X[:, :3, 3] = centre.cpu() + sampler.translation_std * torch.randn(
        n, 3, generator=generator, dtype=dtype
    )
    X[:, 3, 3] = 1
    X = X.to(device)

    def noise() -> torch.Tensor:
        return torch.randn(n, 6, generator=generator, dtype=dtype).to(device)

    k = diffusion.translation_scale
    T = sampler.steps
    for i in range(T):
        phase = (T - i) / T + FINAL_PHASE
        c = step_size(phase, sampler, diffusion)
        t = torch.full((n,), phase, dtype=dtype, device=device)
        for _ in range(sampler.inner_steps):
            _, grad = energy_gradient(energy_fn, X, t, k)
            X = langevin_update(X, -0.5 * c * grad + 0.5 * c**0.5 * noise(), k)
    t = torch.full((n,), FINAL_PHASE, dtype=dtype, device=device)
    for _ in range(sampler.fit_steps):
        _, grad = energy_gradient(energy_fn, X, t, k)
        X = langevin_update(X, -0.5 * sampler.fit_step_size * grad, k)
    energy, _ = energy_gradient(energy_fn, X, t, k)
    return X.detach(), energy


def energy_filter(energy: np.ndarray, quantile: float) -> np.ndarray:
    """(M,) bool: energies at or below the ``quantile`` of ``energy`` (1.0 keeps all)."""
    energy = np.asarray(energy)
    if quantile >= 1.0 or len(energy) == 0:
        return np.ones(len(energy), bool)
    return energy <= np.quantile(energy, quantile)
