"""Gripper-gripper collision of dual-arm pairs: exact oriented-box overlap, vectorised.

The two open grippers of a pair collide when any collision box of one overlaps any box of the
other. Two oriented boxes are disjoint if and only if one of 15 axes separates them (the 3 face
normals of each box and the 9 cross products of their edges: the separating-axis theorem), so
the test is exact for boxes, and it is what ``GraspScene.contacts`` answers as
``gripper_collision`` without the object (tested against it).
"""

from __future__ import annotations

import numpy as np

from drake_grasp.grippers import GripperSpec

# Cross products of nearly parallel edges are skipped below this norm (they are covered by the
# face axes).
_PARALLEL_EPS = 1.0e-9


def _boxes_in_world(X_WG: np.ndarray, gripper: GripperSpec) -> tuple[np.ndarray, np.ndarray]:
    """Box centres p_WB (K, B, 3), axes R_WB (K, B, 3, 3) of a gripper's boxes at X_WG (K, 4, 4)."""
    X_GB = np.stack([b.X_GB for b in gripper.boxes_open])
    R_WB = np.einsum("kij,bjl->kbil", X_WG[:, :3, :3], X_GB[:, :3, :3])
    p_WB = np.einsum("kij,bj->kbi", X_WG[:, :3, :3], X_GB[:, :3, 3]) + X_WG[:, None, :3, 3]
    return p_WB, R_WB


def obb_overlap(
    p_a: np.ndarray,
    R_a: np.ndarray,
    h_a: np.ndarray,
    p_b: np.ndarray,
    R_b: np.ndarray,
    h_b: np.ndarray,
) -> np.ndarray:
    """Whether oriented boxes overlap (touching counts as overlapping), broadcasting.

    Args:
        p_a, p_b: (..., 3) box centres in W.
        R_a, R_b: (..., 3, 3) box axes (columns) in W.
        h_a, h_b: (..., 3) half edge lengths.

    Returns:
        (...) bool.
    """
    t = p_b - p_a
    axes = [R_a[..., :, i] for i in range(3)] + [R_b[..., :, i] for i in range(3)]
    for i in range(3):
        for j in range(3):
            axes.append(np.cross(R_a[..., :, i], R_b[..., :, j]))
    overlap = np.ones(np.broadcast_shapes(t.shape[:-1], h_b.shape[:-1]), dtype=bool)
    for axis in axes:
        norm = np.linalg.norm(axis, axis=-1)
        valid = norm > _PARALLEL_EPS
        ra = np.sum(h_a * np.abs(np.einsum("...ji,...j->...i", R_a, axis)), axis=-1)
        rb = np.sum(h_b * np.abs(np.einsum("...ji,...j->...i", R_b, axis)), axis=-1)
        separated = np.abs(np.sum(t * axis, axis=-1)) > ra + rb
        overlap &= ~(separated & valid)
    return overlap


def grippers_collide(
    X_WG_left: np.ndarray,
    X_WG_right: np.ndarray,
    grippers: tuple[GripperSpec, GripperSpec],
    *,
    chunk_size: int = 8192,
) -> np.ndarray:
    """Whether the left and right open grippers of each pair intersect each other.

    Args:
        X_WG_left, X_WG_right: (K, 4, 4) poses of the left and right gripper frames in W.
        grippers: the (left, right) grippers.
        chunk_size: pairs per vectorised chunk (memory is about 20 kB per pair).

    Returns:
        (K,) bool.
    """
    left, right = grippers
    (c_l, r_l), (c_r, r_r) = _bounding_sphere(left), _bounding_sphere(right)
    p_l = np.einsum("kij,j->ki", X_WG_left[:, :3, :3], c_l) + X_WG_left[:, :3, 3]
    p_r = np.einsum("kij,j->ki", X_WG_right[:, :3, :3], c_r) + X_WG_right[:, :3, 3]
    # Grippers whose bounding spheres are apart cannot touch; only the rest get the box test.
    near = np.flatnonzero(np.linalg.norm(p_l - p_r, axis=1) <= r_l + r_r)
    out = np.zeros(len(X_WG_left), dtype=bool)
    out[near] = _boxes_collide(X_WG_left[near], X_WG_right[near], grippers, chunk_size)
    return out


def _bounding_sphere(gripper: GripperSpec) -> tuple[np.ndarray, float]:
    """Centre p_GO (3,) and radius (m) of a sphere holding all of the gripper's boxes."""
    corners = np.concatenate([b.corners_G() for b in gripper.boxes_open])
    center = 0.5 * (corners.min(axis=0) + corners.max(axis=0))
    return center, float(np.linalg.norm(corners - center, axis=1).max())


def _boxes_collide(
    X_WG_left: np.ndarray,
    X_WG_right: np.ndarray,
    grippers: tuple[GripperSpec, GripperSpec],
    chunk_size: int,
) -> np.ndarray:
    left, right = grippers
    h_l = np.stack([0.5 * np.asarray(b.size, float) for b in left.boxes_open])
    h_r = np.stack([0.5 * np.asarray(b.size, float) for b in right.boxes_open])
    out = np.zeros(len(X_WG_left), dtype=bool)
    for s in range(0, len(X_WG_left), chunk_size):
        p_l, R_l = _boxes_in_world(X_WG_left[s : s + chunk_size], left)
        p_r, R_r = _boxes_in_world(X_WG_right[s : s + chunk_size], right)
        # (K, Bl, Br) box pairs.
        overlap = obb_overlap(
            p_l[:, :, None],
            R_l[:, :, None],
            h_l[None, :, None],
            p_r[:, None, :],
            R_r[:, None, :],
            h_r[None, None, :],
        )
        out[s : s + chunk_size] = overlap.any(axis=(1, 2))
    return out
