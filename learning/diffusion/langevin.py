"""Sampling grasps from an energy: annealed Langevin dynamics, part guidance, filters, pairs.

Langevin (thesis eq. 3.9, the released schedule): start with rotations uniform on SO(3) and
translations N(centre, (0.25 m)^2); for annealing step i of T, phase = (T - i) / T + 1e-3 and
step c = base std(phase)^2 / std(1e-3)^2; k inner steps each move the coordinates by
delta = -c/2 dE/dx + 0.5 sqrt(c) eps, translations added and rotations composed on the left
(R <- exp(delta_w) R); then T_fit noise-free steps at c = fit_step_size.

Part guidance (eqs. 3.13-3.14): the same model under two contexts, the whole cloud and the
target part; each grasp follows the gradient of the larger of its two energies, so a grasp that
is stable but off the part is pulled by the part's energy and one on the part but unstable by the
whole object's. Dual-arm pairs (thesis Table 5.1's CGDF row): regions seeded by farthest-point
sampling on the cloud, grasps assigned to their nearest region, pairs drawn from the farthest
regions first, lowest energy first, none whose grippers intersect.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from learning.configs import DiffusionConfig, SamplerConfig
from learning.se3 import (
    coordinates_to_poses,
    noise_std,
    poses_to_coordinates,
    random_rotations,
    so3_exp,
)

EnergyFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
FINAL_PHASE = 1e-3


def step_size(phase: float, sampler: SamplerConfig, diffusion: DiffusionConfig) -> float:
    """Langevin step c at a phase: base_step std(phase)^2 / std(1e-3)^2."""
    std = noise_std(torch.tensor([phase, FINAL_PHASE], dtype=torch.float64), diffusion.sigma)
    return float(sampler.base_step * (std[0] / std[1]) ** 2)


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
    sampler: SamplerConfig,
    diffusion: DiffusionConfig,
    centre: torch.Tensor,
    generator: torch.Generator,
) -> tuple[torch.Tensor, torch.Tensor]:
    """n grasps from annealed Langevin dynamics on ``energy_fn``.

    Args:
        energy_fn: (M, 4, 4) poses, (M,) times -> (M,) energies.
        n: number of samples. centre: (3,) the initial translations' mean (the cloud mean), m.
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


def max_energy(first: EnergyFn, second: EnergyFn) -> EnergyFn:
    """e = max(E1, E2) per grasp (eq. 3.13); its gradient is that of the larger (eq. 3.14)."""

    def energy(X: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        return torch.maximum(first(X, t), second(X, t))

    return energy


def energy_filter(energy: np.ndarray, quantile: float) -> np.ndarray:
    """(M,) bool: energies at or below the ``quantile`` of ``energy`` (1.0 keeps all)."""
    energy = np.asarray(energy)
    if quantile >= 1.0 or len(energy) == 0:
        return np.ones(len(energy), bool)
    return energy <= np.quantile(energy, quantile)


@dataclass(frozen=True)
class TargetRegion:
    """A target region in W (m): points, a box (low, high), or a centre with a radius.

    A centre without a radius takes the ``SamplerConfig.part_points`` cloud points nearest to
    it (the released script's part: 100 nearest points of a seed point).
    """

    points: np.ndarray | None = None
    low: np.ndarray | None = None
    high: np.ndarray | None = None
    centre: np.ndarray | None = None
    radius: float | None = None

    def part(self, cloud: np.ndarray, part_points: int) -> np.ndarray:
        """(K, 3) the part's points: the given points, or the cloud's points in the region.

        Raises:
            ValueError: the region holds no cloud point (naming it).
        """
        cloud = np.asarray(cloud, float)
        if self.points is not None:
            part = np.asarray(self.points, float).reshape(-1, 3)
        elif self.low is not None:
            inside = np.all((cloud >= self.low) & (cloud <= self.high), axis=1)
            part = cloud[inside]
        elif self.radius is not None:
            part = cloud[np.linalg.norm(cloud - self.centre, axis=1) <= self.radius]
        else:
            order = np.argsort(np.linalg.norm(cloud - self.centre, axis=1), kind="stable")
            part = cloud[order[:part_points]]
        if len(part) == 0:
            raise ValueError(f"target region {self} holds no point of the object's cloud")
        return part


def parse_target_region(text: str) -> TargetRegion:
    """A region from the command line.

    Forms: "x,y,z" (the nearest part_points cloud points), "x,y,z,r" (a ball of radius r),
    "box:x0,y0,z0,x1,y1,z1" (an axis-aligned box), or a ``.npy``/text file of (K, 3) points; all
    in metres, in the object's frame W.

    Raises:
        ValueError: naming the text and the forms.
    """
    forms = "'x,y,z', 'x,y,z,r', 'box:x0,y0,z0,x1,y1,z1' or a file of (K, 3) points"
    if Path(text).is_file():
        from drake_grasp.evaluation import parse_target_region as parse_points

        return TargetRegion(points=parse_points(text))
    body = text[4:] if text.startswith("box:") else text
    try:
        values = np.array([float(v) for v in body.split(",")], float)
    except ValueError as error:
        raise ValueError(f"target region {text!r}: expected {forms}") from error
    if text.startswith("box:") and len(values) == 6:
        low, high = np.minimum(values[:3], values[3:]), np.maximum(values[:3], values[3:])
        return TargetRegion(low=low, high=high)
    if len(values) == 3:
        return TargetRegion(centre=values)
    if len(values) == 4 and values[3] > 0:
        return TargetRegion(centre=values[:3], radius=float(values[3]))
    raise ValueError(f"target region {text!r}: expected {forms}")


def farthest_point_sampling(points: np.ndarray, k: int) -> np.ndarray:
    """Indices (k,) of farthest-point samples, starting at the point farthest from the mean."""
    points = np.asarray(points, float)
    k = min(k, len(points))
    chosen = [int(np.argmax(np.linalg.norm(points - points.mean(0), axis=1)))]
    distance = np.linalg.norm(points - points[chosen[0]], axis=1)
    for _ in range(k - 1):
        chosen.append(int(np.argmax(distance)))
        distance = np.minimum(distance, np.linalg.norm(points - points[chosen[-1]], axis=1))
    return np.array(chosen, np.int64)


def farthest_region_pairs(
    X_WG: np.ndarray,
    energy: np.ndarray,
    cloud: np.ndarray,
    grippers: tuple,
    count: int,
    *,
    regions: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Dual-arm pairs of single grasps by the farthest-region heuristic.

    Args:
        X_WG: (M, 4, 4) single grasps in W (m). energy: (M,) their energies.
        cloud: (P, 3) object points in W. grippers: (left, right) ``GripperSpec``.
        count: pairs wanted. regions: farthest-point regions on the cloud.

    Returns:
        (pairs (N, 2, 4, 4), pair energy (N,) the sum), N <= count: region pairs are visited
        from the farthest apart, and in each the grasp combinations by their summed energy,
        skipping those whose grippers collide; each single grasp is used once.
    """
    from drake_grasp.poses import grasp_centers

    seeds = cloud[farthest_point_sampling(cloud, regions)]
    tcp = 0.5 * (grippers[0].tcp_offset + grippers[1].tcp_offset)
    centres = grasp_centers(X_WG, tcp)
    label = np.argmin(np.linalg.norm(centres[:, None] - seeds[None], axis=-1), axis=1)
    a, b = np.triu_indices(len(seeds), 1)
    order = np.argsort(-np.linalg.norm(seeds[a] - seeds[b], axis=1), kind="stable")
    used = np.zeros(len(X_WG), bool)
    pairs: list[np.ndarray] = []
    for ra, rb in zip(a[order], b[order], strict=True):
        pairs += energy_ranked_pairs(
            X_WG, energy, label == ra, label == rb, grippers, count - len(pairs), used
        )
        if len(pairs) == count:
            break
    return _stacked(X_WG, energy, pairs)


def energy_ranked_pairs(
    X_WG: np.ndarray,
    energy: np.ndarray,
    left_mask: np.ndarray,
    right_mask: np.ndarray,
    grippers: tuple,
    count: int,
    used: np.ndarray,
) -> list[tuple[int, int]]:
    """Up to ``count`` (left, right) index pairs by summed energy, gripper-collision free.

    Left grasps come from ``left_mask``, right from ``right_mask``; each grasp is used once
    (``used`` (M,) bool is updated in place, so successive calls never reuse a grasp).
    """
    from drake_grasp.pairing import grippers_collide

    left = np.flatnonzero(left_mask & ~used)
    right = np.flatnonzero(right_mask & ~used)
    if count <= 0 or len(left) == 0 or len(right) == 0:
        return []
    i, j = np.meshgrid(left, right, indexing="ij")
    i, j = i.ravel(), j.ravel()
    keep = i != j
    i, j = i[keep], j[keep]
    rank = np.lexsort((j, i, energy[i] + energy[j]))
    i, j = i[rank], j[rank]
    collide = grippers_collide(X_WG[i], X_WG[j], grippers)
    chosen = []
    for ii, jj, hit in zip(i, j, collide, strict=True):
        if hit or used[ii] or used[jj]:
            continue
        used[ii] = used[jj] = True
        chosen.append((int(ii), int(jj)))
        if len(chosen) == count:
            break
    return chosen


def region_pairs(
    X_WG: np.ndarray,
    energy: np.ndarray,
    in_left_region: np.ndarray,
    grippers: tuple,
    count: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Pairs for one target region per arm: left grasps from one region, right from the other.

    Args:
        X_WG: (M, 4, 4) grasps sampled on the two regions. energy: (M,).
        in_left_region: (M,) bool, the grasps sampled for the left arm's region.
        grippers: (left, right) ``GripperSpec``. count: pairs wanted.

    Returns:
        As ``farthest_region_pairs``: (pairs (N, 2, 4, 4), summed energy (N,)), N <= count.
    """
    in_left_region = np.asarray(in_left_region, bool)
    used = np.zeros(len(X_WG), bool)
    pairs = energy_ranked_pairs(
        X_WG, energy, in_left_region, ~in_left_region, grippers, count, used
    )
    return _stacked(X_WG, energy, pairs)


def _stacked(X_WG, energy, pairs: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    if not pairs:
        return np.zeros((0, 2, 4, 4)), np.zeros(0)
    i, j = np.array(pairs).T
    return np.stack([X_WG[i], X_WG[j]], axis=1), energy[i] + energy[j]


def on_region(X_WG: np.ndarray, region: np.ndarray, tcp_offset: float, threshold: float):
    """(M,) bool: grasp centres within ``threshold`` (m) of a region point (the TG rule)."""
    from drake_grasp.poses import grasp_centers

    centres = grasp_centers(np.asarray(X_WG), tcp_offset)
    d = np.linalg.norm(centres[:, None] - np.asarray(region)[None], axis=-1).min(1)
    return d <= threshold
