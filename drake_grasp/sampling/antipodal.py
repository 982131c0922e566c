"""Antipodal grasp candidates from ray casts on the object's true mesh.

A candidate starts from a surface point p with inward normal n. A ray from p along n finds where it
leaves the object, q; if |q - p| is below the gripper's opening, the closing axis x_G runs from q
to p and the fingertip centre sits at the midpoint, with the approach axis z_G at several angles
about x_G (DG16M samples four). These are candidates only: which of them close on the object
without collisions is decided by the Drake scene (``GraspScene.single_contacts``).
"""

from __future__ import annotations

import numpy as np
import trimesh

from drake_grasp.grippers import GripperSpec

# Rays start this far inside the surface (m) so that they do not hit their own face.
RAY_START_OFFSET = 1.0e-6


def antipodal_candidate_poses(
    mesh: trimesh.Trimesh,
    gripper: GripperSpec,
    *,
    num_surface_points: int,
    num_approach_angles: int = 4,
    seed: int = 0,
) -> np.ndarray:
    """Samples antipodal gripper poses on a watertight mesh.

    Args:
        mesh: the object's mesh, metres, in W.
        gripper: the gripper whose opening bounds the grasp width and whose fingertip depth
            places the gripper frame.
        num_surface_points: surface points drawn (area-weighted).
        num_approach_angles: approach directions per grasp axis, evenly spaced about it.
        seed: random seed.

    Returns:
        (M, 4, 4) poses X_WG of the gripper frame, M <= num_surface_points * num_approach_angles.
    """
    rng = np.random.default_rng(seed)
    p_WP, face_index = trimesh.sample.sample_surface(mesh, num_surface_points, seed=rng)
    n_WP = -mesh.face_normals[face_index]
    origins = p_WP + RAY_START_OFFSET * n_WP
    locations, ray_index, _ = mesh.ray.intersects_location(origins, n_WP, multiple_hits=False)
    p_WQ = np.full_like(p_WP, np.nan)
    p_WQ[ray_index] = locations
    widths = np.linalg.norm(p_WQ - p_WP, axis=1)
    keep = np.isfinite(widths) & (widths > 1e-4) & (widths < gripper.max_width)
    p_WP, p_WQ = p_WP[keep], p_WQ[keep]
    x_W = (p_WP - p_WQ) / np.linalg.norm(p_WP - p_WQ, axis=1, keepdims=True)
    center_W = 0.5 * (p_WP + p_WQ)
    u_W, v_W = _perpendicular_basis(x_W)
    angle_offsets = rng.uniform(0.0, 2.0 * np.pi, size=len(x_W))
    poses = []
    for k in range(num_approach_angles):
        theta = (angle_offsets + 2.0 * np.pi * k / num_approach_angles)[:, None]
        z_W = np.cos(theta) * u_W + np.sin(theta) * v_W
        y_W = np.cross(z_W, x_W)
        X_WG = np.tile(np.eye(4), (len(x_W), 1, 1))
        X_WG[:, :3, 0], X_WG[:, :3, 1], X_WG[:, :3, 2] = x_W, y_W, z_W
        X_WG[:, :3, 3] = center_W - gripper.tcp_offset * z_W
        poses.append(X_WG)
    return np.concatenate(poses) if poses else np.zeros((0, 4, 4))


def _perpendicular_basis(x_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing each row of x_W to a right-handed orthonormal frame."""
    helper = np.where(np.abs(x_W[:, [2]]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    u_W = np.cross(helper, x_W)
    u_W /= np.linalg.norm(u_W, axis=1, keepdims=True)
    return u_W, np.cross(x_W, u_W)
