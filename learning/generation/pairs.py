"""Dual-arm pairs of a single-arm learner's grasps (thesis Table 5.1's CGDF row).

Regions seeded by farthest-point sampling on the cloud, grasps assigned to their nearest region,
pairs drawn from the farthest regions first, lowest energy first, none whose grippers intersect;
or, with one target region per arm, left grasps from one and right from the other.
"""

from __future__ import annotations

import numpy as np

from learning.generation.objects import farthest_point_sampling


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
