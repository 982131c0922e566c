"""Contact results of grasp poses, and the closing-contact rule applied to Drake contact surfaces.

How the fingers' contacts are found: each gripper carries a query-only box, its *closing region*,
spanning the space between the inner faces of its open pads over the pads' common width and
length. Drake's hydroelastic query between this compliant box and the object's rigid true mesh
returns the part of the object's surface inside the region as polygons that lie exactly on the
mesh's triangles (no convex hull is involved). Closing the fingers along the closing axis x_G,
finger 1 (at +x) first touches the surface point of largest x_G and finger 2 the point of smallest
x_G. The contact point is the mean of the polygon vertices within ``contact_band`` of that extreme
(on a face it lies on the face) unless that mean is off the surface (a patch in several pieces,
as where a flat pad touches a concave wall twice): then the patch vertex nearest to the mean. The
closing width is
the difference of the two extremes along x_G. The inward normal is minus the gradient of the
object's signed distance, evaluated just outside the contact on the finger's side: the face normal
on a face, the direction towards the finger at an edge or a vertex.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Contacts:
    """Contact query results for N dual-arm grasp poses.

    Contacts are ordered [left finger 1, left finger 2, right finger 1, right finger 2], finger 1
    being the finger at +x of its gripper frame G.

    Attributes:
        points: (N, 4, 3) contact points p_WC in W, metres; NaN where not found.
        normals: (N, 4, 3) unit inward normals n_WC (pointing into the object) in W; NaN where
            not found.
        widths: (N, 2) closing width of each gripper (distance along its x_G between its two
            contacts), metres; NaN where not found.
        found: (N, 2) whether the object lies between each gripper's open fingers.
        palm_collision: (N, 2) whether each gripper's palm intersects the object.
        finger_collision: (N, 2) whether each gripper's open fingers intersect the object.
        gripper_collision: (N,) whether the two grippers intersect each other.
    """

    points: np.ndarray
    normals: np.ndarray
    widths: np.ndarray
    found: np.ndarray
    palm_collision: np.ndarray
    finger_collision: np.ndarray
    gripper_collision: np.ndarray

    @property
    def object_collision(self) -> np.ndarray:
        """(N, 2) whether any part of each open gripper intersects the object."""
        return self.palm_collision | self.finger_collision

    @property
    def graspable(self) -> np.ndarray:
        """(N,) both grippers close on the object and nothing collides."""
        return self.found.all(axis=1) & ~self.object_collision.any(axis=1) & ~self.gripper_collision

    def __len__(self) -> int:
        return len(self.gripper_collision)


def closing_contact_points(
    vertices_W: np.ndarray, X_WG: np.ndarray, *, contact_band: float
) -> tuple[np.ndarray, np.ndarray, float]:
    """Applies the closing rule to the object's surface inside a gripper's closing region.

    Args:
        vertices_W: (V, 3) vertices, in W (metres), of the contact-surface polygons between the
            closing region and the object; they lie on the object's mesh.
        X_WG: (4, 4) pose of the gripper frame G in W.
        contact_band: vertices within this distance of the extreme along x_G form the contact
            patch, metres.

    Returns:
        (2, 3) patch centres of finger 1 (largest x_G) and finger 2 (smallest x_G) in W; (2, 3)
        the patch vertex nearest to each centre (on the surface even where the patch is not
        connected, e.g. a flat pad touching a concave wall at two places); and the closing
        width (the extremes' distance along x_G), metres.
    """
    x_G = (vertices_W - X_WG[:3, 3]) @ X_WG[:3, 0]
    centres, nearest = [], []
    for extreme in (x_G.max(), x_G.min()):
        patch = vertices_W[np.abs(x_G - extreme) <= contact_band]
        centre = patch.mean(axis=0)
        centres.append(centre)
        nearest.append(patch[np.argmin(np.linalg.norm(patch - centre, axis=1))])
    return np.stack(centres), np.stack(nearest), float(x_G.max() - x_G.min())
