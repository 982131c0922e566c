"""DAGDiff's guided sampler: annealed Langevin over pairs, then collision refinement (ch. 5).

A pair is diffused in the 12-d coordinates x = [k p_left, w_left, k p_right, w_right]
(``learning.diffusion.se3``; one noise level for both grasps). Every step moves x by

    delta = -step g + noise eps,   g = w_E dE/dx - w_FC dlogit(p_fc)/dx + w_C dC/dx + w_S dS/dx

(translations added, rotations composed on the left, as CGDF's ``langevin_update``), where
C = sum over the pair's two grasps of max(0, -logit(p_free)): a grasp moves while the collision
head calls it colliding and stays where the head calls it clear. The released code's
-logit(p_free) pushed every grasp, clear ones too (``sampler.collision_term`` "logit", what
checkpoints written before the field sample with; ``DAGDiff.potential``). The FC head reads
each pair at min(phase, 1e-3), the noise level it was trained at (``FC_MAX_T``). S is the two
open grippers' overlap (``learning.dagdiff.arm_separation``, zero for arms apart), with w_S =
``sampler.separation_step`` k^2 / step at every update: each update moves overlapping arms that
far apart (m) along their shortest way out, whatever its step (not released: 0). The schedule
is the released code's (``paper``: T = 200 annealing steps of 1 inner step, T_fit = 25, then
S = 100 refinement steps), not the thesis text's 250 steps with the last 50 for collision:

* annealing step i of T: phase = (T - i) / T + 1e-3, c = base_step std(phase)^2 / std(1e-3)^2,
  step = c / 2, noise = sqrt(c) / 2, w_E = 1, w_FC = phase^2 (times ``sampler.fc_scale``),
  w_C = 0;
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

import numpy as np
import torch

from learning.dagdiff.arm_separation import ArmSeparation
from learning.dagdiff.config import DAGDiffSamplerConfig
from learning.diffusion.langevin import (
    energy_gradient,
    frozen_parameters,
    initial_poses,
    run_langevin,
)
from learning.diffusion.schedule import (
    FINAL_PHASE,
    DiffusionConfig,
    LangevinStep,
    annealing,
    noise_std,
)
from learning.diffusion.se3 import nearest_rotation


def guidance_schedule(
    sampler: DAGDiffSamplerConfig,
    diffusion: DiffusionConfig,
    *,
    fc_guidance: bool = True,
    collision_guidance: bool = True,
) -> list[LangevinStep]:
    """Every update of one sampling run, in order (module docstring): the released annealing
    schedule (``learning.diffusion.schedule.annealing``) with w_FC = phase^2, then the
    refinement steps. Under the "noise" parametrisation the energy is the network's divided by
    std(phase) (``learning.diffusion.schedule.scaled_energy``): w_E carries the 1 / std."""

    def energy_scale(phase: float) -> float:
        if diffusion.parametrisation == "score":
            return 1.0
        return 1.0 / float(noise_std(torch.tensor(phase, dtype=torch.float64), diffusion.sigma))

    steps = [
        dataclasses.replace(
            step,
            fc_weight=sampler.fc_scale * step.phase**2 if fc_guidance else 0.0,
            energy_weight=step.energy_weight * energy_scale(step.phase),
        )
        for step in annealing(sampler, diffusion)
    ]
    S = sampler.refine_steps
    for s in range(S):
        ramp = (s / S) ** 2
        collision = sampler.refine_scale * (1 - ramp) if collision_guidance else 0.0
        steps.append(
            LangevinStep(
                "refine",
                FINAL_PHASE,
                1.0,
                0.0,
                sampler.refine_scale * ramp * energy_scale(FINAL_PHASE),
                0.0,
                collision,
            )
        )
    # The separation's gradient is a unit vector in p, 1/k in x = k p: w_S k^-2 step = the
    # distance moved.
    k2 = diffusion.translation_scale**2
    return [
        dataclasses.replace(step, separation_weight=sampler.separation_step * k2 / step.step)
        if sampler.separation_step and step.step
        else step
        for step in steps
    ]


def guided_gradient(
    model,
    context,
    X: torch.Tensor,
    step: LangevinStep,
    translation_scale: float,
    collision_term: str = "hinge",
    separation: ArmSeparation | None = None,
    precision: str = "float32",
):
    """g (M, 2, 6) of (M, 2, 4, 4) pairs at one step, in the coordinates [k p, w] per arm
    (``collision_term``, ``precision``: ``DAGDiffSamplerConfig``'s; ``separation``: the arms'
    boxes, read where the step has a separation weight).

    With ``precision`` "bfloat16" the model's potential runs under ``torch.autocast``: its
    networks' matrix products in bfloat16, its geometry (the query points, the pair features)
    in float32 (``DAGDiff.grasp_descriptor``), the gradient returned in X's dtype. On the
    development CPU (AVX-512 BF16) the shipped DAGDiff's sampling takes about half the time, and
    on the fit gate's objects its checked and raw pairs are as good as float32's
    (``benchmarks/RESULTS.md``, 2026-12-25).
    """
    t = torch.full((len(X),), step.phase, dtype=X.dtype, device=X.device)
    reduced = precision == "bfloat16"

    def potential(pairs: torch.Tensor, times: torch.Tensor) -> torch.Tensor:
        with torch.autocast(pairs.device.type, dtype=torch.bfloat16, enabled=reduced):
            value = model.potential(
                context,
                pairs[None],
                times[None],
                energy_weight=step.energy_weight,
                fc_weight=step.fc_weight,
                collision_weight=step.collision_weight,
                collision_term=collision_term,
            )[0].to(pairs.dtype)
        if separation is not None and step.separation_weight:
            value = value + step.separation_weight * separation.potential(pairs)
        return value

    _, grad = energy_gradient(potential, X, t, translation_scale)
    return grad


def sample_pairs(
    model,
    cloud: np.ndarray,
    n: int,
    *,
    config,
    seed: int,
    fc_guidance: bool = True,
    collision_guidance: bool = True,
    grippers=None,
) -> tuple[np.ndarray, np.ndarray]:
    """n pairs on a cloud by the guided schedule.

    Args:
        model: a ``DAGDiff`` in eval mode. cloud: (P, 3) in W, m. config: its ``DAGDiffConfig``.
        seed: of the initial pairs and the noise.
        fc_guidance, collision_guidance: use the FC head's / the collision head's gradient.
        grippers: (left, right) ``GripperSpec`` whose boxes the separation keeps apart; needed
            where ``config.sampler.separation_step`` is not 0.

    Returns:
        (X_WG (n, 2, 4, 4) float64 with exact rotations, energy (n,) at the final phase).

    Raises:
        ValueError: a separation step without the grippers.
    """
    if config.sampler.separation_step and grippers is None:
        raise ValueError(
            "sampler.separation_step keeps the two grippers apart: pass their GripperSpec"
        )
    separation = ArmSeparation(grippers) if config.sampler.separation_step else None
    device = next(model.parameters()).device
    dtype = next(model.parameters()).dtype
    cloud_t = torch.as_tensor(np.asarray(cloud), dtype=dtype, device=device)[None]
    with torch.no_grad():
        context = model.encode(cloud_t)
    generator = torch.Generator().manual_seed(int(seed))
    X = initial_poses((n, 2), context.centre[0], config.sampler.translation_std, generator)
    k = config.diffusion.translation_scale
    schedule = guidance_schedule(
        config.sampler,
        config.diffusion,
        fc_guidance=fc_guidance,
        collision_guidance=collision_guidance,
    )

    def gradient(X: torch.Tensor, step: LangevinStep) -> torch.Tensor:
        return guided_gradient(
            model,
            context,
            X,
            step,
            k,
            config.sampler.collision_term,
            separation,
            config.sampler.precision,
        )

    with frozen_parameters(model):
        X = run_langevin(
            X,
            schedule,
            gradient,
            translation_scale=k,
            generator=generator,
            rotation_update=config.sampler.rotation_update,
        )
    with torch.no_grad():
        t = torch.full((1, n), FINAL_PHASE, dtype=dtype, device=device)
        energy = model.energy(context, X[None], t)[0]
    X = X.cpu().double()
    # Float32 steps drift off SO(3) by ~1e-7 per step: the written rotations are exact.
    X[..., :3, :3] = nearest_rotation(X[..., :3, :3])
    return X.numpy(), energy.cpu().double().numpy()
