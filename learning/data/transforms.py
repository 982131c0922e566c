"""How a training draw moves an object: centred on its cloud mean, then rotated (augmentation).

Every learner's draw (``learning.data.objects``, ``learning.data.pairs``, VCGS's region draw,
DAGDiff's collision draw) moves the cloud and the poses by the same rigid map, p -> R (p - c)
with c the cloud mean and R the augmentation (``augmentation_rotation``): the model sees the
cloud mean at the origin.
"""

from __future__ import annotations

import numpy as np


def augmentation_rotation(kind: str, rng: np.random.Generator) -> np.ndarray:
    """(3, 3): identity ("none"), about z by U(0, 2 pi) ("z"), or uniform on SO(3) ("so3")."""
    if kind == "none":
        return np.eye(3)
    if kind == "z":
        a = rng.uniform(0, 2 * np.pi)
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    if kind == "so3":
        from scipy.spatial.transform import Rotation

        return Rotation.random(random_state=int(rng.integers(2**32))).as_matrix()
    raise ValueError(f"data.augment must be 'z', 'so3' or 'none', got {kind!r}")


def moved_poses(X_WG: np.ndarray, centre: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Poses (..., 4, 4) in W moved by the draw: X_OG = [R | -R c] X_WG (c the cloud mean)."""
    X = np.array(X_WG, float, copy=True)
    X[..., :3, 3] -= centre
    X[..., :3, :] = R @ X[..., :3, :]
    return X
