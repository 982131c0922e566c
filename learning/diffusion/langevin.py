"""Annealed Langevin dynamics on an energy over grasp poses: the one sampling loop.

The loop (``run_langevin``) walks a schedule of ``LangevinStep`` (``learning.diffusion.
schedule``: the released annealing schedule, and DAGDiff's guided one built on it), as
diffusers' pipeline walks its scheduler's timesteps: each step moves the coordinates x =
[k p, w] of every pose by delta = -step g + noise eps, with g the gradient the caller's
``gradient(X, step)`` returns (CGDF: dE/dx; DAGDiff: its guided potential's), translations
added and rotations either composed on the left (R <- exp(delta_w) R, "left", released) or
moved in the chart the loss perturbs (w <- w + delta_w with w = log R, "chart";
``ROTATION_UPDATES``). Chains start with rotations
uniform on SO(3) and translations N(centre, translation_std^2) (``initial_poses``); one
generator seeds them and all the noise, so a seed gives the same samples.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np
import torch

from learning.diffusion.schedule import (
    FINAL_PHASE,
    DiffusionConfig,
    LangevinStep,
    annealing,
    scaled_energy,
)
from learning.diffusion.se3 import (
    coordinates_to_poses,
    poses_to_coordinates,
    random_rotations,
    so3_exp,
)

EnergyFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
GradientFn = Callable[[torch.Tensor, LangevinStep], torch.Tensor]
"""(poses (..., 4, 4), step) -> (..., 6) the gradient the step descends, in [k p, w]."""


def energy_gradient(
    energy_fn: EnergyFn, X: torch.Tensor, t: torch.Tensor, translation_scale: float = 1.0
):
    """(energies (M,), dE/dx (M, 6)) of poses X (M, 4, 4) in the coordinates x = [k p, w]."""
    x = poses_to_coordinates(X, translation_scale).detach().requires_grad_(True)
    with torch.enable_grad():
        energy = energy_fn(coordinates_to_poses(x, translation_scale), t)
        (grad,) = torch.autograd.grad(energy.sum(), x)
    return energy.detach(), grad


@contextmanager
def frozen_parameters(model: torch.nn.Module) -> Iterator[torch.nn.Module]:
    """The model with its parameters out of autograd while it samples, as they were after.

    The chains differentiate the energy in the poses only; with the parameters still requiring
    gradients autograd records every weight's path as well (DAGDiff: about 6 % of a sampling run,
    the same samples bit for bit).
    """
    parameters = list(model.parameters())
    flags = [p.requires_grad for p in parameters]
    try:
        for p in parameters:
            p.requires_grad_(False)
        yield model
    finally:
        for p, flag in zip(parameters, flags, strict=True):
            p.requires_grad_(flag)


ROTATION_UPDATES = ("left", "chart")
"""How a step moves a rotation. The denoising loss perturbs the axis-angle chart additively
(x~ = x + std z with x = [k p, log R]) and differentiates the energy there, so its score is a
gradient in that chart; "chart" moves w = log R by the step, the update that score describes.
"left" (the released code) composes exp(dw) R, which moves the chart by J_l(w)^-1 dw, with
J_l the left Jacobian of SO(3): for the rotation angles of most grasps (1-3 rad) that turns
and shrinks both the drift and the noise, and the chains do not sample the trained density
(the shipped CGDF: 28.1 % closing-and-clear singles on its training objects with "left", 38.7 %
with "chart", same weights)."""


def langevin_update(
    X: torch.Tensor, delta: torch.Tensor, translation_scale: float = 1.0, rotation: str = "left"
) -> torch.Tensor:
    """Poses moved by (M, 6) steps [k dp, dw] in the coordinates [k p, w]: p + dp and
    exp(dw) R ("left") or exp(log R + dw) ("chart", ``ROTATION_UPDATES``)."""
    if rotation == "chart":
        x = poses_to_coordinates(X, translation_scale)
        return coordinates_to_poses(x + delta, translation_scale)
    if rotation != "left":
        raise ValueError(f"rotation update {rotation!r}; choose from {', '.join(ROTATION_UPDATES)}")
    out = X.clone()
    out[:, :3, 3] = X[:, :3, 3] + delta[:, :3] / translation_scale
    out[:, :3, :3] = so3_exp(delta[:, 3:]) @ X[:, :3, :3]
    return out


def initial_poses(
    shape: tuple[int, ...], centre: torch.Tensor, translation_std: float, generator
) -> torch.Tensor:
    """(*shape, 4, 4) poses: rotations uniform on SO(3), translations N(centre, std^2) (m).

    Drawn on the CPU from ``generator`` (rotations first), in ``centre``'s dtype, then moved to
    its device.
    """
    dtype = centre.dtype
    X = torch.zeros(*shape, 4, 4, dtype=dtype)
    rotations = random_rotations(math.prod(shape), generator=generator, dtype=dtype)
    X[..., :3, :3] = rotations.reshape(*shape, 3, 3)
    X[..., :3, 3] = centre.cpu() + translation_std * torch.randn(
        *shape, 3, generator=generator, dtype=dtype
    )
    X[..., 3, 3] = 1
    return X.to(centre.device)


def run_langevin(
    X: torch.Tensor,
    schedule: list[LangevinStep],
    gradient: GradientFn,
    *,
    translation_scale: float,
    generator: torch.Generator,
    rotation_update: str = "left",
) -> torch.Tensor:
    """The poses X (..., 4, 4) after every step of ``schedule`` (module docstring).

    A step with no weight and no noise is skipped; noise is drawn from ``generator`` on the
    CPU, only for noisy steps. ``rotation_update``: one of ``ROTATION_UPDATES``.
    """
    shape = X.shape
    for step in schedule:
        weights = (step.energy_weight, step.fc_weight, step.collision_weight)
        if not (any(weights) or step.separation_weight or step.noise):
            continue
        delta = -step.step * gradient(X, step)
        if step.noise:
            eps = torch.randn(delta.shape, generator=generator, dtype=delta.dtype)
            delta = delta + step.noise * eps.to(delta.device)
        moved = langevin_update(
            X.reshape(-1, 4, 4), delta.reshape(-1, 6), translation_scale, rotation_update
        )
        X = moved.reshape(shape).detach()
    return X


def langevin(
    energy_fn: EnergyFn,
    n: int,
    *,
    sampler,
    diffusion: DiffusionConfig,
    centre: torch.Tensor,
    generator: torch.Generator,
) -> tuple[torch.Tensor, torch.Tensor]:
    """n grasps from annealed Langevin dynamics on ``energy_fn`` (the released schedule).

    Args:
        energy_fn: (M, 4, 4) poses, (M,) times -> (M,) the network's energies (read through
            ``scaled_energy``: the sampler walks the energy the loss trained).
        n: number of samples. sampler: its schedule (``steps``, ``inner_steps``,
            ``base_step``, ``translation_std``, ``fit_steps``, ``fit_step_size``) and its
            ``rotation_update``.
        centre: (3,) the initial translations' mean (the cloud mean), m.
        generator: CPU generator of the initial poses and the noise (same seed, same samples).

    Returns:
        (X (n, 4, 4), energy (n,) at the final phase); poses in the energy's frame.
    """
    k = diffusion.translation_scale

    def energy(X: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        return scaled_energy(energy_fn(X, t), t, diffusion)

    def gradient(X: torch.Tensor, step: LangevinStep) -> torch.Tensor:
        t = torch.full((n,), step.phase, dtype=X.dtype, device=X.device)
        return energy_gradient(energy, X, t, k)[1]

    X = initial_poses((n,), centre, sampler.translation_std, generator)
    X = run_langevin(
        X,
        annealing(sampler, diffusion),
        gradient,
        translation_scale=k,
        generator=generator,
        rotation_update=sampler.rotation_update,
    )
    t = torch.full((n,), FINAL_PHASE, dtype=X.dtype, device=X.device)
    final_energy, _ = energy_gradient(energy, X, t, k)
    return X, final_energy


def energy_filter(
    energy: np.ndarray,
    quantile: float,
    demoted: np.ndarray | Callable[[np.ndarray], np.ndarray] | None = None,
    *,
    block: int = 128,
) -> np.ndarray:
    """(M,) bool: energies at or below the ``quantile`` of ``energy`` (1.0 keeps all).

    ``demoted``: (M,) bool, samples ranked after every other whatever their energy (the pairs
    DAGDiff's model calls colliding): as many are kept, the lowest-energy first of the others,
    then of the demoted (a quantile of 1.0 keeps all, demoted too). Or a function of sample
    indices giving their (len,) bool: asked ``block`` samples at a time in energy order, only
    until enough undemoted ones are found (the same samples kept as with the whole array; the
    learnt SDF behind DAGDiff's demotion costs about a tenth of the sampling).
    """
    energy = np.asarray(energy)
    if quantile >= 1.0 or len(energy) == 0:
        return np.ones(len(energy), bool)
    below = energy <= np.quantile(energy, quantile)
    if demoted is None:
        return below
    count, keep = int(below.sum()), np.zeros(len(energy), bool)
    if not callable(demoted):
        keep[np.lexsort((energy, np.asarray(demoted, bool)))[:count]] = True
        return keep
    order = np.argsort(energy, kind="stable")
    clear, ranked_last = [], []
    for start in range(0, len(order), block):
        index = order[start : start + block]
        is_demoted = np.asarray(demoted(index), bool)
        clear.extend(index[~is_demoted])
        ranked_last.extend(index[is_demoted])
        if len(clear) >= count:
            break
    keep[(clear + ranked_last)[:count]] = True
    return keep
