"""How deep two open grippers of a pair overlap: the arms' relation the sampler need not learn.

A pair's two grippers must not intersect each other (GCR counts it; the scene's exact query is
``GraspScene.contacts``' ``gripper_collision``). That depends on the two poses and the grippers'
collision boxes alone, not on the object, so the sampler can keep the arms apart exactly
instead of asking the pair energy to learn it: on the fit gate a backbone whose singles were
86 % clear still had 17 % of its pairs colliding only gripper against gripper
(``analysis/dagdiff_pair_collisions.py``).

The overlap of two boxes is the separating-axis test's: over the 15 candidate axes L (each box's
three face normals and the nine cross products of their edges),

    overlap(L) = sum_i a_i |A_i . L| + sum_j b_j |B_j . L| - |(c_B - c_A) . L|,

with half sizes a, b, axes A, B and centres c in W; the boxes intersect iff every overlap(L) is
positive, and the smallest one is how far they must move apart along that L. Its gradient with
respect to the boxes' centres is that axis, so a hinge on it moves only overlapping arms, and
along the shortest way out.
"""

from __future__ import annotations

import numpy as np
import torch

# Edge pairs closer to parallel than this give no separating axis of their own (a face axis
# covers the case); their cross product's direction is noise.
PARALLEL_EDGES = 1e-6
# Arms are pushed until they are this far apart (m): the sampler's float32 poses and the last
# noise-free steps then do not leave them touching.
SEPARATION_MARGIN = 0.002


def box_overlap(
    X_WA: torch.Tensor, half_A: torch.Tensor, X_WB: torch.Tensor, half_B: torch.Tensor
) -> torch.Tensor:
    """(...) signed overlap of boxes A and B, m: positive where they intersect (how far they
    must move apart), negative where a separating axis has them that far apart.

    Args:
        X_WA, X_WB: (..., 4, 4) poses of the box frames (centred, axes along the edges) in W.
        half_A, half_B: (..., 3) half edge lengths, m (broadcast against the poses).
    """
    X_WA, X_WB = torch.broadcast_tensors(X_WA, X_WB)
    R_A, R_B = X_WA[..., :3, :3], X_WB[..., :3, :3]
    d = X_WB[..., :3, 3] - X_WA[..., :3, 3]
    A, B = R_A.transpose(-1, -2), R_B.transpose(-1, -2)  # rows: each box's axes in W
    cross = torch.cross(A[..., :, None, :], B[..., None, :, :], dim=-1).flatten(-3, -2)
    length = torch.linalg.vector_norm(cross, dim=-1, keepdim=True)
    parallel = length[..., 0] < PARALLEL_EDGES
    L = torch.cat([A, B, cross / length.clamp(min=PARALLEL_EDGES)], dim=-2)  # (..., 15, 3)
    reach_A = ((L @ R_A).abs() * half_A[..., None, :]).sum(-1)
    reach_B = ((L @ R_B).abs() * half_B[..., None, :]).sum(-1)
    overlap = reach_A + reach_B - (L @ d[..., :, None])[..., 0].abs()
    never = torch.zeros_like(parallel[..., :6])
    # A degenerate axis separates nothing: it must not be the minimum.
    overlap = torch.where(torch.cat([never, parallel], -1), torch.inf, overlap)
    return overlap.min(-1).values


class ArmSeparation:
    """The two grippers' open collision boxes (``GripperSpec.boxes_open``), as the scene's
    query tests them against each other.

    Args:
        grippers: (left, right) ``GripperSpec``.
    """

    def __init__(self, grippers) -> None:
        def boxes(gripper):
            X_GB = np.stack([b.X_GB for b in gripper.boxes_open])
            half = np.stack([np.asarray(b.size) / 2 for b in gripper.boxes_open])
            return torch.as_tensor(X_GB), torch.as_tensor(half)

        (self.X_GB_left, self.half_left), (self.X_GB_right, self.half_right) = (
            boxes(g) for g in grippers
        )

    def overlaps(self, X_WG: torch.Tensor) -> torch.Tensor:
        """(..., Bl, Br) overlap (``box_overlap``) of every left box with every right box of
        (..., 2, 4, 4) pairs, m."""
        like = dict(dtype=X_WG.dtype, device=X_WG.device)
        X_GB_l, X_GB_r = self.X_GB_left.to(**like), self.X_GB_right.to(**like)
        X_WL = X_WG[..., 0, None, :, :] @ X_GB_l  # (..., Bl, 4, 4)
        X_WR = X_WG[..., 1, None, :, :] @ X_GB_r
        return box_overlap(
            X_WL[..., :, None, :, :],
            self.half_left.to(**like)[:, None, :],
            X_WR[..., None, :, :, :],
            self.half_right.to(**like)[None, :, :],
        )

    def colliding(self, X_WG: torch.Tensor) -> torch.Tensor:
        """(...) whether the two grippers of (..., 2, 4, 4) pairs intersect."""
        return (self.overlaps(X_WG) > 0).flatten(-2).any(-1)

    def potential(self, X_WG: torch.Tensor) -> torch.Tensor:
        """(...) sum over box pairs of max(0, overlap + ``SEPARATION_MARGIN``), m: zero for arms
        at least the margin apart, so it moves no clear pair."""
        return torch.relu(self.overlaps(X_WG) + SEPARATION_MARGIN).flatten(-2).sum(-1)
