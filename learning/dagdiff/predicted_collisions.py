"""Which sampled pairs the learner itself calls colliding: its own SDF against the grippers' boxes,
and the two grippers' boxes against each other.

DAGDiff's backbone learns the object's signed distance beside its energy (the SDF loss,
``learning.dagdiff.spec``); the open grippers' collision boxes are known. A grasp whose box
surfaces reach where the learnt SDF is negative is one the model places in the object. On the fit
gate's stool that test, with no Drake in it, found 32 of the 42 colliding singles of 128 and called
no clear one colliding (the collision head, trained on perturbed data grasps, called every one of
them clear). Selection by energy (``sampler.select_clearance``) ranks such pairs after the
others: the sampler's own output, not a Drake check. The learnt SDF reads 2-15 mm at the
grippers that graze the object by 0-8 mm, so the selection can ask for a clearance.
"""

from __future__ import annotations

import numpy as np
import torch

from learning.dagdiff.arm_separation import ArmSeparation

# The surface grid's spacing, m: a 5 mm wall crossing a palm slipped between points 41 mm apart
# (6 per edge); 8 mm puts about 1,000 points on a Panda hand's three boxes.
POINT_SPACING = 0.008
PAIRS_PER_PASS = 64  # pairs whose points go through the feature net at once (memory)
# ``predicted_colliding`` first reads every COARSE_STRIDE-th surface point: a pair near the object
# at one of them is near it on the whole grid, so only the others need the whole grid.
COARSE_STRIDE = 8


def box_surface_points(gripper, spacing: float = POINT_SPACING) -> np.ndarray:
    """(S, 3) points on the surfaces of a gripper's open collision boxes, at most ``spacing``
    apart along each edge (corners included), in its G, m."""
    points = []
    for box in gripper.boxes_open:
        size = np.asarray(box.size)
        axes = [np.linspace(-0.5, 0.5, int(np.ceil(s / spacing)) + 1) for s in size]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        surface = grid[(np.abs(grid) == 0.5).any(1)] * size
        points.append(surface @ box.X_GB[:3, :3].T + box.X_GB[:3, 3])
    return np.concatenate(points)


def encoded_cloud(model, cloud: np.ndarray):
    """``model.encode`` of a (P, 3) cloud in W, m, in the model's dtype and device, no grad."""
    parameter = next(model.parameters())
    with torch.no_grad():
        return model.encode(
            torch.as_tensor(np.asarray(cloud), dtype=parameter.dtype, device=parameter.device)[None]
        )


def predicted_clearance(
    model, cloud: np.ndarray, X_WG: np.ndarray, grippers, *, context=None, stride: int = 1
) -> np.ndarray:
    """(N, 2) the least signed distance (m, negative inside) the model's SDF predicts over
    ``box_surface_points`` of each gripper of (N, 2, 4, 4) pairs.

    Args:
        model: a ``DAGDiff`` in eval mode. cloud: (P, 3) the cloud it samples on, in W, m.
        X_WG: pairs in W, m. grippers: (left, right) ``GripperSpec``.
        context: ``model.encode`` of the cloud, where the caller asks for several batches of
            pairs on it (None: encoded here).
        stride: read every ``stride``-th of the surface points only (1: all of them).
    """
    X_WG = np.asarray(X_WG, dtype=float)
    if len(X_WG) == 0:
        return np.zeros((0, 2))
    parameter = next(model.parameters())
    like = dict(dtype=parameter.dtype, device=parameter.device)
    points = [torch.as_tensor(box_surface_points(g)[::stride], **like) for g in grippers]
    least = []
    context = encoded_cloud(model, cloud) if context is None else context
    with torch.no_grad():
        for start in range(0, len(X_WG), PAIRS_PER_PASS):
            X = torch.as_tensor(X_WG[start : start + PAIRS_PER_PASS], **like)
            arms = []
            for arm in (0, 1):
                p_W = (X[:, arm, None, :3, :3] @ points[arm][:, :, None])[..., 0]
                p_W = p_W + X[:, arm, None, :3, 3]
                sdf = model.sdf(context, p_W.reshape(1, -1, 3))[0].reshape(len(X), -1)
                arms.append(sdf.min(1).values)
            least.append(torch.stack(arms, 1).double().cpu().numpy())
    return np.concatenate(least)


def predicted_colliding(
    model, cloud: np.ndarray, X_WG: np.ndarray, grippers, clearance: float = 0.0, *, context=None
) -> np.ndarray:
    """(N,) whether the model's SDF puts either gripper of (N, 2, 4, 4) pairs into the object
    or within ``clearance`` (m) of it (``predicted_clearance``), or the two grippers' boxes
    intersect (``ArmSeparation``). ``context``: as ``predicted_clearance``'s.

    The same answer as reading every surface point of every pair, for less: overlapping pairs
    are not read, and a pair already near the object at the coarse pass (every
    ``COARSE_STRIDE``-th point) is not read again. On the fit gate's four objects (1,024 chains
    each, two draws) the coarse pass finds 69-98 % of the pairs the SDF demotes, and the
    demotion takes 0.37-0.55x the time of reading every point of every pair, the same pairs
    demoted (``benchmarks/RESULTS.md``, 2026-12-25).
    """
    X_WG = np.asarray(X_WG, dtype=float)
    if len(X_WG) == 0:
        return np.zeros(0, bool)
    colliding = ArmSeparation(grippers).colliding(torch.as_tensor(X_WG)).numpy()
    context = encoded_cloud(model, cloud) if context is None else context
    for stride in (COARSE_STRIDE, 1):
        unread = np.flatnonzero(~colliding)
        least = predicted_clearance(
            model, cloud, X_WG[unread], grippers, context=context, stride=stride
        )
        colliding[unread[least.min(1) < clearance]] = True
    return colliding
