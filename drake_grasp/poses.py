"""Rigid-transform arrays (4x4 homogeneous poses): validation of inputs, and grasp centres."""

from __future__ import annotations

import numpy as np

# Tolerance on |R^T R - I| and |det R - 1| for a pose to count as rigid; loose enough for poses
# stored as float32 in published data sets, tight enough to reject a scaled or sheared matrix.
ROTATION_TOLERANCE = 1.0e-4


def validate_poses(X: np.ndarray, name: str, *, trailing_shape: tuple[int, ...]) -> np.ndarray:
    """Checks an array of poses and returns it as float64 with a leading batch axis.

    Args:
        X: poses of shape ``(..., *trailing_shape)``; a single item of shape ``trailing_shape``
            gets a batch axis of length 1. The last two axes are 4x4 homogeneous transforms.
        name: the argument's name, for error messages.
        trailing_shape: the shape of one item, ending in (4, 4).

    Returns:
        A (N, *trailing_shape) float64 array whose rotations are re-orthonormalised.

    Raises:
        ValueError: naming ``name``: wrong shape, non-finite entries, a bottom row other than
            [0, 0, 0, 1], or a rotation block that is not a proper rotation.
    """
    X = np.asarray(X, dtype=float)
    if X.shape == trailing_shape:
        X = X[None]
    if X.ndim != len(trailing_shape) + 1 or X.shape[1:] != trailing_shape:
        raise ValueError(
            f"{name} must have shape (N, {', '.join(map(str, trailing_shape))}), got {X.shape}"
        )
    flat = X.reshape(-1, 4, 4)
    bad = ~np.isfinite(flat).all(axis=(1, 2))
    if bad.any():
        raise ValueError(f"{name} has non-finite entries (first at pose {int(np.argmax(bad))})")
    bottom_ok = np.allclose(flat[:, 3], [0.0, 0.0, 0.0, 1.0], atol=ROTATION_TOLERANCE)
    if not bottom_ok:
        raise ValueError(f"{name}: the bottom row of every pose must be [0, 0, 0, 1]")
    R = flat[:, :3, :3]
    orthonormality = np.abs(R.transpose(0, 2, 1) @ R - np.eye(3)).max(axis=(1, 2))
    determinant = np.linalg.det(R)
    bad = (orthonormality > ROTATION_TOLERANCE) | (np.abs(determinant - 1.0) > ROTATION_TOLERANCE)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"{name}: pose {i} is not a rigid transform (|R^T R - I| = {orthonormality[i]:.2e}, "
            f"det R = {determinant[i]:.6f}); check units and that the rotation is proper"
        )
    U, _, Vt = np.linalg.svd(R)
    flat = flat.copy()
    flat[:, :3, :3] = U @ Vt
    return flat.reshape(X.shape)


def grasp_centers(X_WG: np.ndarray, tcp_offset: float | np.ndarray) -> np.ndarray:
    """Fingertip centres p_WT = p_WG + tcp_offset z_WG of gripper poses, metres.

    The grasp centre T of a parallel-jaw gripper lies on its approach axis +z_G, ``tcp_offset``
    from G's origin (``GripperSpec.tcp_offset``): DG16M's grasp distance, the pair distance and
    the target grasp rate all measure between these points.

    Args:
        X_WG: (..., 4, 4) poses of the gripper frame G in W, e.g. (M, 4, 4) single grasps or
            (N, 2, 4, 4) dual-arm pairs.
        tcp_offset: fingertip depth along +z_G, metres: a float, or an array broadcasting
            against X_WG's leading axes, e.g. (2,) [left, right] for pairs.

    Returns:
        (..., 3) points p_WT in W, metres.
    """
    X_WG = np.asarray(X_WG, dtype=float)
    offset = np.asarray(tcp_offset, dtype=float)[..., None]
    return X_WG[..., :3, 3] + offset * X_WG[..., :3, 2]
