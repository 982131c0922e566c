"""Antipodal grasp candidates from ray casts on the object's true mesh (DG16M, thesis 4.3.2.1).

A candidate starts from a surface point p with inward normal n_p. Its grasp axis d is drawn
uniformly inside the cone of half-angle alpha/2 about n_p, where alpha = atan(mu) is the friction
cone's half-angle (the thesis' threshold gamma = tan(alpha/2)). A ray from p along d (into the
object) finds where it leaves the object, q, on the true surface; the pair is kept if |q - p| is
below the gripper's opening and the axis also lies inside the friction cone at q (the angle
between -d and the inward normal n_q is at most alpha). The closing axis x_G runs from q to p, the
fingertip centre sits at the midpoint, and the approach axis z_G takes several angles about x_G
(DG16M samples four, evenly spaced from a random offset).

Why rays go one way only: with inward normals, the only contact opposite p that a parallel jaw can
squeeze against is where the inward ray leaves the solid; the outward ray of DG16M's "both ways"
is needed only when the normal's orientation is unknown.

These are candidates only: which of them close on the object without collisions is decided by
the Drake scene (:mod:`drake_grasp.sampling.single_arm`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from drake_grasp.grippers import GripperSpec

# Rays start this far inside the surface (m) so that they do not hit their own face.
RAY_START_OFFSET = 1.0e-6
# Shortest grasp width accepted (m): below it the two contacts are the same point.
MIN_WIDTH = 1.0e-4


@dataclass(frozen=True)
class AntipodalCandidates:
    """Antipodal candidate poses and the ray-cast contacts they were built from.

    Attributes:
        X_WG: (M, 4, 4) poses of the gripper frame G in W.
        p_WC: (M, 2, 3) ray-cast contacts [finger 1 at +x_G (p), finger 2 at -x_G (q)], metres.
        n_WC: (M, 2, 3) their inward unit face normals.
        widths: (M,) distance between the two contacts, metres.
    """

    X_WG: np.ndarray
    p_WC: np.ndarray
    n_WC: np.ndarray
    widths: np.ndarray

    def __len__(self) -> int:
        return len(self.X_WG)

    def take(self, index: np.ndarray) -> AntipodalCandidates:
        """The candidates at ``index`` (an integer or boolean index array)."""
        return AntipodalCandidates(
            self.X_WG[index], self.p_WC[index], self.n_WC[index], self.widths[index]
        )


def sample_cone_directions(
    axis_W: np.ndarray, half_angle: float, rng: np.random.Generator
) -> np.ndarray:
    """Unit directions drawn uniformly (by solid angle) inside cones about each row of axis_W.

    Args:
        axis_W: (N, 3) unit cone axes.
        half_angle: cone half-angle, radians.
        rng: random generator.

    Returns:
        (N, 3) unit directions, each within ``half_angle`` of its axis.
    """
    n = len(axis_W)
    cos_theta = 1.0 - rng.uniform(0.0, 1.0, n) * (1.0 - np.cos(half_angle))
    sin_theta = np.sqrt(np.clip(1.0 - cos_theta**2, 0.0, None))
    phi = rng.uniform(0.0, 2.0 * np.pi, n)
    u_W, v_W = _perpendicular_basis(axis_W)
    return (
        cos_theta[:, None] * axis_W
        + (sin_theta * np.cos(phi))[:, None] * u_W
        + (sin_theta * np.sin(phi))[:, None] * v_W
    )


def antipodal_candidates(
    mesh: trimesh.Trimesh,
    gripper: GripperSpec,
    *,
    num_surface_points: int,
    num_approach_angles: int = 4,
    mu: float | None = 0.4,
    seed: int = 0,
) -> AntipodalCandidates:
    """Samples antipodal candidates with grasp axes inside the friction cone.

    Args:
        mesh: the object's watertight mesh, metres, in W.
        gripper: the gripper whose opening bounds the width and whose fingertip depth places G.
        num_surface_points: surface points drawn (area-weighted), each giving at most one axis.
        num_approach_angles: approach directions per grasp axis, evenly spaced about it.
        mu: friction coefficient of the cone (DG16M: 0.4); None: the axis is the inward normal
            itself and the second contact is not checked (the first sampler of this package).
        seed: random seed.

    Returns:
        The candidates, at most ``num_surface_points * num_approach_angles``, ordered by
        approach angle first, then by surface point.
    """
    rng = np.random.default_rng(seed)
    p_WP, face_index = trimesh.sample.sample_surface(mesh, num_surface_points, seed=rng)
    n_WP = -mesh.face_normals[face_index]
    if mu is None:
        alpha, d_W = np.pi, n_WP
    else:
        alpha = float(np.arctan(mu))
        d_W = sample_cone_directions(n_WP, 0.5 * alpha, rng)
    origins = p_WP + RAY_START_OFFSET * d_W
    locations, ray_index, hit_face = mesh.ray.intersects_location(origins, d_W, multiple_hits=False)
    p_WQ = np.full_like(p_WP, np.nan)
    n_WQ = np.full_like(p_WP, np.nan)
    p_WQ[ray_index] = locations
    n_WQ[ray_index] = -mesh.face_normals[hit_face]
    widths = np.linalg.norm(p_WQ - p_WP, axis=1)
    with np.errstate(invalid="ignore"):
        in_cone_q = np.einsum("ij,ij->i", -d_W, n_WQ) >= np.cos(alpha)
    if mu is None:
        in_cone_q = np.ones(len(d_W), dtype=bool)
    keep = np.isfinite(widths) & (widths > MIN_WIDTH) & (widths < gripper.max_width) & in_cone_q
    p_WP, p_WQ, n_WP, n_WQ, widths = p_WP[keep], p_WQ[keep], n_WP[keep], n_WQ[keep], widths[keep]
    x_W = (p_WP - p_WQ) / widths[:, None]
    center_W = 0.5 * (p_WP + p_WQ)
    u_W, v_W = _perpendicular_basis(x_W)
    angle_offsets = rng.uniform(0.0, 2.0 * np.pi, size=len(x_W))
    poses = []
    for k in range(num_approach_angles):
        theta = (angle_offsets + 2.0 * np.pi * k / num_approach_angles)[:, None]
        z_W = np.cos(theta) * u_W + np.sin(theta) * v_W
        X_WG = np.tile(np.eye(4), (len(x_W), 1, 1))
        X_WG[:, :3, 0], X_WG[:, :3, 1], X_WG[:, :3, 2] = x_W, np.cross(z_W, x_W), z_W
        X_WG[:, :3, 3] = center_W - gripper.tcp_offset * z_W
        poses.append(X_WG)
    k = num_approach_angles
    return AntipodalCandidates(
        X_WG=np.concatenate(poses) if poses else np.zeros((0, 4, 4)),
        p_WC=np.tile(np.stack([p_WP, p_WQ], axis=1), (k, 1, 1)),
        n_WC=np.tile(np.stack([n_WP, n_WQ], axis=1), (k, 1, 1)),
        widths=np.tile(widths, k),
    )


def antipodal_candidate_poses(
    mesh: trimesh.Trimesh,
    gripper: GripperSpec,
    *,
    num_surface_points: int,
    num_approach_angles: int = 4,
    mu: float | None = None,
    seed: int = 0,
) -> np.ndarray:
    """The (M, 4, 4) poses X_WG of :func:`antipodal_candidates` (same arguments).

    Its default ``mu=None`` keeps the first sampler's poses (axis along the inward normal), which
    the contact and simulation benchmarks were measured on; pass ``mu=0.4`` for DG16M's cone.
    """
    return antipodal_candidates(
        mesh,
        gripper,
        num_surface_points=num_surface_points,
        num_approach_angles=num_approach_angles,
        mu=mu,
        seed=seed,
    ).X_WG


def _perpendicular_basis(x_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing each row of x_W to a right-handed orthonormal frame."""
    helper = np.where(np.abs(x_W[:, [2]]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    u_W = np.cross(helper, x_W)
    u_W /= np.linalg.norm(u_W, axis=1, keepdims=True)
    return u_W, np.cross(x_W, u_W)
