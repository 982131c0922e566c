"""Dual-arm pairs from single-arm grasps: DG16M's pairing, gripper-gripper collision, baselines."""

from drake_grasp.pairing.gripper_collision import grippers_collide, obb_overlap
from drake_grasp.pairing.pairs import (
    PAIR_DISTANCE,
    PairingConfig,
    Pairs,
    all_combinations,
    candidate_pairs,
    farthest_pairs,
    pair_distances,
    random_pairs,
)

__all__ = [
    "PAIR_DISTANCE",
    "PairingConfig",
    "Pairs",
    "all_combinations",
    "candidate_pairs",
    "farthest_pairs",
    "grippers_collide",
    "obb_overlap",
    "pair_distances",
    "random_pairs",
]
