"""A cheap, one-sided collision prefilter: rejects only grasps that certainly collide.

Each gripper collision box, swept along -z_G by the approach length, is packed with spheres of
radius r (half its smallest edge) whose centres lie on a grid inside the box. A point sampled on
the object's surface within r of a sphere centre lies inside the box, so the surface crosses the
box and the gripper collides with the object on its approach: the Drake scene would say so too.
The test therefore never rejects a grasp that the exact scene query would accept; it only saves
exact queries on candidates that are hopeless. Grasps that pass still go through the scene.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from drake_grasp.grippers import GripperSpec


def swept_box_sphere_centers(gripper: GripperSpec, sweep: float) -> tuple[np.ndarray, np.ndarray]:
    """Centres p_GS and radii of spheres inside the gripper boxes swept ``sweep`` along -z_G.

    Args:
        gripper: the gripper (boxes at the open configuration, in G).
        sweep: approach length, metres.

    Returns:
        (S, 3) centres in G (metres) and (S,) radii (metres).
    """
    centers, radii = [], []
    for box in gripper.boxes_open:
        size = np.asarray(box.size, float) + [0.0, 0.0, sweep]
        r = 0.5 * size.min()
        axes = []
        for edge in size:
            half = 0.5 * edge - r
            count = max(1, int(np.ceil(2.0 * half / r)) + 1) if half > 1e-12 else 1
            axes.append(np.linspace(-half, half, count) if count > 1 else np.zeros(1))
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        p_BoB_G = box.X_GB[:3, 3] - [0.0, 0.0, 0.5 * sweep]
        centers.append(grid @ box.X_GB[:3, :3].T + p_BoB_G)
        radii.append(np.full(len(grid), r))
    return np.concatenate(centers), np.concatenate(radii)


class SurfaceCollisionPrefilter:
    """Certain-collision test of swept gripper boxes against dense surface samples.

    Args:
        mesh: the object's mesh in W, metres.
        gripper: the gripper.
        sweep: approach length along -z_G, metres.
        num_surface_points: surface samples in the KD-tree.
        seed: random seed of the samples.
    """

    def __init__(
        self,
        mesh: trimesh.Trimesh,
        gripper: GripperSpec,
        *,
        sweep: float,
        num_surface_points: int = 20000,
        seed: int = 0,
    ):
        points, _ = trimesh.sample.sample_surface(
            mesh, num_surface_points, seed=np.random.default_rng(seed)
        )
        self._tree = cKDTree(points)
        self._p_GS, self._radii = swept_box_sphere_centers(gripper, sweep)

    def certainly_collides(self, X_WG: np.ndarray) -> np.ndarray:
        """(M,) True where a surface sample lies inside a swept box of the gripper at X_WG."""
        p_WS = np.einsum("mij,sj->msi", X_WG[:, :3, :3], self._p_GS) + X_WG[:, None, :3, 3]
        distance, _ = self._tree.query(
            p_WS.reshape(-1, 3), k=1, distance_upper_bound=float(self._radii.max())
        )
        return (distance.reshape(len(X_WG), -1) < self._radii).any(axis=1)
