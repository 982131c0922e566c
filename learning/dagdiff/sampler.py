"""DAGDiff's guided sampler: annealed Langevin over pairs, then collision refinement (ch. 5).

A pair is diffused in the 12-d coordinates x = [k p_left, w_left, k p_right, w_right]
(``learning.diffusion.se3``; one noise level for both grasps). Every step moves x by

    delta = -step g + noise eps,   g = w_E dE/dx - w_FC dlogit(p_fc)/dx - w_C dlogit(p_free)/dx

(translations added, rotations composed on the left, as CGDF's ``langevin_update``), where
logit(p_free) of a pair is the sum of its two grasps' collision-head logits. The schedule is the
released code's (``paper``: T = 200 annealing steps of 1 inner step, T_fit = 25, then S = 100
refinement steps), not the thesis text's 250 steps with the last 50 for collision:

* annealing step i of T: phase = (T - i) / T + 1e-3, c = base_step std(phase)^2 / std(1e-3)^2,
  step = c / 2, noise = sqrt(c) / 2, w_E = 1, w_FC = phase^2, w_C = 0;
* T_fit noise-free steps at the final phase: step = fit_step_size / 2, w_E = 1, w_FC = 1e-6;
* refinement step s of S, noise-free at the final phase: step = 1, w_E = scale (s/S)^2,
  w_C = scale (1 - (s/S)^2) (scale 5e-3), w_FC = 0: collision guidance takes over from the
  energy, then hands back to it.

Without the FC head w_FC is 0 throughout; without the collision head w_C is (the refinement
stage then only has its energy ramp). The generator seeds the initial poses (rotations uniform on
SO(3), translations N(cloud mean, translation_std^2)) and all noise: a seed gives the same pairs.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch

from learning.dagdiff.config import DAGDiffSamplerConfig
from learning.diffusion.langevin import energy_gradient, langevin_update
from learning.diffusion.schedule import FINAL_PHASE, DiffusionConfig, step_size
from learning.diffusion.se3 import nearest_rotation, random_rotations


@dataclass(frozen=True)
class GuidanceStep:
    """One update of the guided sampler (module docstring's delta and g).

    Attributes:
        stage: "anneal", "fit" or "refine". phase: diffusion time the heads are evaluated at.
        step: multiplier of -g. noise: std of the added N(0, I) noise (0: noise-free).
        energy_weight, fc_weight, collision_weight: w_E, w_FC, w_C.
    """

    stage: str
    phase: float
    step: float
    noise: float
    energy_weight: float
    fc_weight: float
    collision_weight: float


def guidance_schedule(
    sampler: DAGDiffSamplerConfig,
    diffusion: DiffusionConfig,
    *,
    fc_guidance: bool = True,
    collision_guidance: bool = True,
) -> list[GuidanceStep]:
    """Every update of one sampling run, in order (module docstring)."""
    steps = []
    T = sampler.steps
    for i in range(T):
        phase = (T - i) / T + FINAL_PHASE
        c = step_size(phase, sampler, diffusion)
        fc = phase**2 if fc_guidance else 0.0
        for _ in range(sampler.inner_steps):
            steps.append(GuidanceStep("anneal", phase, c / 2, c**0.5 / 2, 1.0, fc, 0.0))
    fc = FINAL_PHASE**2 if fc_guidance else 0.0
    for _ in range(sampler.fit_steps):
        steps.append(GuidanceStep("fit", FINAL_PHASE, sampler.fit_step_size / 2, 0.0, 1.0, fc, 0.0))
    S = sampler.refine_steps
    for s in range(S):
        ramp = (s / S) ** 2
        collision = sampler.refine_scale * (1 - ramp) if collision_guidance else 0.0
        steps.append(
            GuidanceStep(
                "refine", FINAL_PHASE, 1.0, 0.0, sampler.refine_scale * ramp, 0.0, collision
            )
        )
    return steps


def guided_gradient(model, context, X: torch.Tensor, step: GuidanceStep, translation_scale: float):
    """g (M, 2, 6) of (M, 2, 4, 4) pairs at one step, in the coordinates [k p, w] per arm."""
    t = torch.full((len(X),), step.phase, dtype=X.dtype, device=X.device)

    def potential(pairs: torch.Tensor, times: torch.Tensor) -> torch.Tensor:
        return model.potential(
            context,
            pairs[None],
            times[None],
            energy_weight=step.energy_weight,
            fc_weight=step.fc_weight,
            collision_weight=step.collision_weight,
        )[0]

    _, grad = energy_gradient(potential, X, t, translation_scale)
    return grad


def guided_step(
    model,
    context,
    X: torch.Tensor,
    step: GuidanceStep,
    *,
    translation_scale: float,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """(M, 2, 4, 4) pairs after one update ``step`` (noise from ``generator`` where noisy)."""
    if not (step.energy_weight or step.fc_weight or step.collision_weight or step.noise):
        return X
    delta = -step.step * guided_gradient(model, context, X, step, translation_scale)
    if step.noise:
        eps = torch.randn(delta.shape, generator=generator, dtype=delta.dtype)
        delta = delta + step.noise * eps.to(delta.device)
    moved = langevin_update(X.reshape(-1, 4, 4), delta.reshape(-1, 6), translation_scale)
    return moved.reshape(X.shape)


def initial_pairs(
    n: int, centre: torch.Tensor, translation_std: float, generator: torch.Generator
) -> torch.Tensor:
    """(n, 2, 4, 4) pairs: rotations uniform on SO(3), translations N(centre, std^2) (m)."""
    dtype = centre.dtype
    X = torch.zeros(n, 2, 4, 4, dtype=dtype)
    X[..., :3, :3] = random_rotations(2 * n, generator=generator, dtype=dtype).reshape(n, 2, 3, 3)
    X[..., :3, 3] = centre.cpu() + translation_std * torch.randn(
        n, 2, 3, generator=generator, dtype=dtype
    )
    X[..., 3, 3] = 1
    return X.to(centre.device)


def sample_pairs(
    model,
    cloud: np.ndarray,
    n: int,
    *,
    config,
    seed: int,
    fc_guidance: bool = True,
    collision_guidance: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """n pairs on a cloud by the guided schedule.

    Args:
        model: a ``DAGDiff`` in eval mode. cloud: (P, 3) in W, m. config: its ``DAGDiffConfig``.
        seed: of the initial pairs and the noise.
        fc_guidance, collision_guidance: use the FC head's / the collision head's gradient.

    Returns:
        (X_WG (n, 2, 4, 4) float64 with exact rotations, energy (n,) at the final phase).
    """
    device = next(model.parameters()).device
    dtype = next(model.parameters()).dtype
    cloud_t = torch.as_tensor(np.asarray(cloud), dtype=dtype, device=device)[None]
    with torch.no_grad():
        context = model.encode(cloud_t)
    generator = torch.Generator().manual_seed(int(seed))
    X = initial_pairs(n, context.centre[0], config.sampler.translation_std, generator)
    k = config.diffusion.translation_scale
    schedule = guidance_schedule(
        config.sampler,
        config.diffusion,
        fc_guidance=fc_guidance,
        collision_guidance=collision_guidance,
    )
    for step in schedule:
        X = guided_step(model, context, X, step, translation_scale=k, generator=generator).detach()
    with torch.no_grad():
        t = torch.full((1, n), FINAL_PHASE, dtype=dtype, device=device)
        energy = model.energy(context, X[None], t)[0]
    X = X.cpu().double()
    # Float32 steps drift off SO(3) by ~1e-7 per step: the written rotations are exact.
    X[..., :3, :3] = nearest_rotation(X[..., :3, :3])
    return X.numpy(), energy.cpu().double().numpy()


def without_noise(step: GuidanceStep, **weights) -> GuidanceStep:
    """``step`` made noise-free with some weights replaced (e.g. ``energy_weight=0``)."""
    return dataclasses.replace(step, noise=0.0, **weights)
