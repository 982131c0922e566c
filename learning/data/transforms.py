"""How a training draw moves an object: centred on its cloud mean, then rotated (augmentation).

Every learner's draw (``learning.data.objects``, ``learning.data.pairs``, VCGS's region draw,
DAGDiff's collision draw) moves the cloud and the poses by the same rigid map, p -> R (p - c)
with c the cloud mean and R the augmentation (``augmentation_rotation``): the model sees the
cloud mean at the origin.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch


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


@dataclass(frozen=True)
class DrawFrame:
    """The rigid map of one draw, p -> R (p - c): c the drawn cloud's mean, R the augmentation.

    Attributes:
        centre: (3,) c, m in W. R: (3, 3) the augmentation rotation.
    """

    centre: np.ndarray
    R: np.ndarray

    def points(self, p_W: np.ndarray) -> np.ndarray:
        """(..., 3) points moved into the draw's frame."""
        return (p_W - self.centre) @ self.R.T

    def poses(self, X_WG: np.ndarray) -> np.ndarray:
        """(..., 4, 4) poses moved into the draw's frame (a copy)."""
        return moved_poses(X_WG, self.centre, self.R)


def draw_frame(cloud_W: np.ndarray, augment: str, rng: np.random.Generator) -> DrawFrame:
    """The frame of a draw whose cloud is ``cloud_W``: centred on its mean, then rotated by
    ``augmentation_rotation(augment, rng)`` (the draw's next random numbers)."""
    return DrawFrame(cloud_W.mean(0), augmentation_rotation(augment, rng))


def slot_batch(count: int, seed: int, step: int, slots, draw: Callable) -> dict[str, torch.Tensor]:
    """The batch of some object slots of a step, every learner's ``draw_step``.

    Slot j of step k draws from its own generator ``np.random.default_rng([seed, k, j])``,
    whichever process computes it: first the object (one of ``count``), then
    ``draw(object index, rng)``, a dict of tensors; the slots' tensors are stacked.
    """
    items = []
    for j in slots:
        rng = np.random.default_rng([seed, step, int(j)])
        items.append(draw(int(rng.integers(count)), rng))
    return {key: torch.stack([item[key] for item in items]) for key in items[0]}
