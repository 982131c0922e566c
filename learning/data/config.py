"""What the learning data sets serve: cloud, grasp and SDF sizes, augmentation, held-out split."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class DataConfig:
    """What the learning data set serves.

    Attributes:
        num_points: object cloud size (the thesis: 1000).
        grasps_per_object: positives drawn per object and batch (with replacement).
        sdf_points_per_object: SDF training points drawn per object and batch.
        sdf_cache_points: SDF points computed once per object and cached beside the data set.
        sdf_near_fraction: share of cached points near the surface (the rest uniform in a box).
        sdf_near_std: m, std of the Gaussian offsets of the near-surface points.
        sdf_box_margin: m, margin of the uniform box around the object's bounds.
        gripper: the gripper whose grasps are learned; "" takes the first file's left gripper.
        augment: "z" (rotation about z through the cloud mean), "so3" or "none".
        held_out_seeds: object seeds never used for training (held-out instances).
        held_out_categories: library categories never used for training.
    """

    num_points: int = 1000
    grasps_per_object: int = 200
    sdf_points_per_object: int = 1000
    sdf_cache_points: int = 20000
    sdf_near_fraction: float = 0.7
    sdf_near_std: float = 0.02
    sdf_box_margin: float = 0.1
    gripper: str = ""
    augment: str = "z"
    held_out_seeds: list[int] = field(default_factory=lambda: [100, 101])
    held_out_categories: list[str] = field(default_factory=lambda: ["chair", "ladder"])
