"""Dual-arm pairs from single-arm grasps (DG16M, thesis 4.3.2.2) and Table 4.3's baselines.

DG16M pairs every two of the 500 singles (n choose 2), drops pairs whose grasps are closer than
0.1 under its grasp distance (:func:`drake_grasp.sampling.pruning.grasp_distance`) and pairs
whose grippers intersect. With heterogeneous grippers the left grasp comes from the left
gripper's singles and the right one from the right gripper's: all left x right combinations.

Baselines of thesis Table 4.3, drawn from the same singles and the same collision-free
candidates: random pairs, and farthest pairs (largest distance between the fingertip centres, as
CGDF pairs grasps from the two farthest regions).
"""

# No `from __future__ import annotations`: Drake's yaml_load_typed reads PairingConfig's field
# types at run time (a build's config embeds it).

from dataclasses import dataclass

import numpy as np

from drake_grasp.grippers import GripperSpec
from drake_grasp.pairing.gripper_collision import grippers_collide
from drake_grasp.sampling.pruning import ANGLE_WEIGHT, grasp_centers, grasp_distance

# DG16M's minimum grasp distance between the two grasps of a pair, metres.
PAIR_DISTANCE = 0.1


@dataclass
class PairingConfig:
    """Parameters of pairing.

    Attributes:
        min_distance: pairs with DG16M grasp distance at most this are dropped, metres.
        angle_weight: the distance's weight of a right angle between approach axes, metres.
        chunk_size: pairs per vectorised chunk.
    """

    min_distance: float = PAIR_DISTANCE
    angle_weight: float = ANGLE_WEIGHT
    chunk_size: int = 65536


@dataclass(frozen=True)
class Pairs:
    """Index pairs into the left and right singles.

    Attributes:
        index: (K, 2) int64 [left single, right single].
        num_combinations: pairs before any filter (n choose 2, or n_left x n_right).
        num_too_close: dropped by the distance threshold.
        num_gripper_collision: dropped because the grippers intersect.
    """

    index: np.ndarray
    num_combinations: int = 0
    num_too_close: int = 0
    num_gripper_collision: int = 0

    def __len__(self) -> int:
        return len(self.index)


def all_combinations(num_left: int, num_right: int, *, same_set: bool) -> np.ndarray:
    """(K, 2) index pairs: i < j when ``same_set`` (n choose 2), else every left x right."""
    if same_set:
        i, j = np.triu_indices(num_left, k=1)
    else:
        i, j = np.meshgrid(np.arange(num_left), np.arange(num_right), indexing="ij")
    return np.stack([i.ravel(), j.ravel()], axis=1).astype(np.int64)


def pair_distances(
    X_WG_left: np.ndarray,
    X_WG_right: np.ndarray,
    index: np.ndarray,
    grippers: tuple[GripperSpec, GripperSpec],
    *,
    angle_weight: float = ANGLE_WEIGHT,
) -> np.ndarray:
    """(K,) DG16M grasp distance between the two grasps of each pair, metres."""
    c_l = grasp_centers(X_WG_left, grippers[0].tcp_offset)
    c_r = grasp_centers(X_WG_right, grippers[1].tcp_offset)
    i, j = index[:, 0], index[:, 1]
    return grasp_distance(
        c_l[i], X_WG_left[i, :3, 2], c_r[j], X_WG_right[j, :3, 2], angle_weight=angle_weight
    )


def candidate_pairs(
    X_WG_left: np.ndarray,
    X_WG_right: np.ndarray,
    grippers: tuple[GripperSpec, GripperSpec],
    *,
    same_set: bool,
    config: PairingConfig | None = None,
) -> Pairs:
    """DG16M's candidate pairs: all combinations, minus close pairs, minus colliding grippers.

    Args:
        X_WG_left: (L, 4, 4) left singles in W.
        X_WG_right: (R, 4, 4) right singles in W (the same array as the left when same_set).
        grippers: the (left, right) grippers.
        same_set: the left and right singles are the same set (homogeneous grippers).
        config: pairing parameters.

    Returns:
        The kept pairs, in lexicographic order of (left, right).
    """
    config = config or PairingConfig()
    combos = all_combinations(len(X_WG_left), len(X_WG_right), same_set=same_set)
    kept, too_close, colliding = [], 0, 0
    for s in range(0, len(combos), config.chunk_size):
        chunk = combos[s : s + config.chunk_size]
        far = (
            pair_distances(X_WG_left, X_WG_right, chunk, grippers, angle_weight=config.angle_weight)
            > config.min_distance
        )
        too_close += int((~far).sum())
        chunk = chunk[far]
        collide = grippers_collide(X_WG_left[chunk[:, 0]], X_WG_right[chunk[:, 1]], grippers)
        colliding += int(collide.sum())
        kept.append(chunk[~collide])
    index = np.concatenate(kept) if kept else np.zeros((0, 2), np.int64)
    return Pairs(index, len(combos), too_close, colliding)


def random_pairs(
    num_left: int, num_right: int, count: int, *, same_set: bool, seed: int
) -> np.ndarray:
    """(count, 2) random index pairs (distinct grasps when ``same_set``), seeded."""
    rng = np.random.default_rng(seed)
    i = rng.integers(0, num_left, count)
    j = rng.integers(0, num_right - 1 if same_set else num_right, count)
    if same_set:
        j = j + (j >= i)
    return np.stack([i, j], axis=1).astype(np.int64)


def farthest_pairs(
    X_WG_left: np.ndarray,
    X_WG_right: np.ndarray,
    grippers: tuple[GripperSpec, GripperSpec],
    count: int,
    *,
    same_set: bool,
) -> np.ndarray:
    """(count, 2) the pairs whose fingertip centres are farthest apart (ties by index)."""
    combos = all_combinations(len(X_WG_left), len(X_WG_right), same_set=same_set)
    c_l = grasp_centers(X_WG_left, grippers[0].tcp_offset)
    c_r = grasp_centers(X_WG_right, grippers[1].tcp_offset)
    d = np.linalg.norm(c_l[combos[:, 0]] - c_r[combos[:, 1]], axis=1)
    order = np.lexsort((np.arange(len(d)), -d))[:count]
    return combos[order]
