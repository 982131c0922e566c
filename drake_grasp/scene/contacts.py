"""Contact results of grasp poses, and the contact patch of a closing finger.

How the fingers' contacts are found: each gripper carries a query-only box, its *closing region*,
spanning the space between the inner faces of its open pads over the pads' common width and
length. Drake's hydroelastic query between this compliant box and the object's rigid true mesh
returns the part of the object's surface inside the region as polygons that lie exactly on the
mesh's triangles (no convex hull is involved). Closing the fingers along the closing axis x_G,
finger 1 (at +x) first touches the surface at its largest x_G and finger 2 at its smallest; the
closing width is the distance between these two extremes along x_G.

A flat pad touches a *patch*, not a point: the whole footprint of a face parallel to it, a strip
along its edge on a tilted face, a band around the line of first touch on a cylinder. Any single
point of such a patch is arbitrary and invents a moment arm (on a symmetric wedge gripped by two
hands, the first-touch vertex of each hand lies wherever the mesh happens to have one, and one
hand carried 52-54 % of the weight). So each finger's contact is its patch's resultant:

* the *patch* of a finger is the part of the surface inside the closing region that faces the
  finger (outward normal with a positive component towards it) and lies within ``contact_band``
  of the first-touch extreme along x_G, cut exactly at that depth (area-weighted, on the mesh's
  own triangles);
* the *contact point* is the point of the patch nearest to the patch's area-weighted centroid:
  the centroid itself on a flat patch (a face, a strip), the surface point over it on a curved
  one, and a point of the nearer piece where the patch is in several pieces (a flat pad touching
  a concave wall at two places), so that a contact always lies on the object's surface;
* the *inward normal* is minus the patch's area-weighted mean outward normal, normalised (the
  face normal on a face; the mean over the faces the pad presses at an edge or a corner).

Why ``contact_band`` is 0.1 mm (``SceneConfig.contact_band``): it is the order of how far a pad
sinks into a flat face under its grip force (the gripper models' compliant pads, modulus 1e7 Pa
over a pad-sized face, compress 0.06 mm at 70-100 N), so the patch is the surface that the
pressed pad touches. A face within 0.1 mm of parallel over the pad's 21-22 mm width (0.27 deg)
counts as flat and gives the footprint's centroid; a face tilted by theta gives a strip
0.1 mm / tan(theta) wide at the pad's edge (0.57 mm at 10 deg), whose centre lies midway along
the edge. The band is far above rounding (a pose perturbed by 1e-16 moves a contact by about as
much, not by millimetres as a single extreme vertex can) and far below the pads' size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

# A face counts as facing a finger when the cosine between its outward normal and the direction
# to the finger exceeds this: sides parallel to the closing axis (cosine 0 up to rounding, such
# as a box's end face next to the face the pad covers) are left out.
MIN_FACING_COSINE = 1.0e-6
# A patch whose area-weighted outward normals cancel to below this fraction of its area has no
# mean normal (a sliver seen edge-on): the first-touch point and the closing direction stand in.
MIN_NORMAL_FRACTION = 1.0e-9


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
            first-touch extremes), metres; NaN where not found.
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

    def __repr__(self) -> str:
        # Counts, not the (N, 4, 3) arrays the dataclass default would print.
        return (
            f"Contacts({len(self)} pairs: {int(self.found.all(axis=1).sum())} closing on the "
            f"object, {int(self.graspable.sum())} graspable)"
        )


@dataclass(frozen=True)
class ContactPatch:
    """The part of the object's surface that one closing finger's pad touches.

    Attributes:
        p_WC: (3,) the contact point in W (the patch point nearest to its centroid), metres.
        n_WC: (3,) the unit inward normal in W (minus the area-weighted mean outward normal).
        p_WPcm: (3,) the patch's area-weighted centroid in W (off the surface where the patch is
            curved or in pieces), metres.
        area: the patch's area, m^2 (0 where the surface in reach is a sliver).
    """

    p_WC: np.ndarray
    n_WC: np.ndarray
    p_WPcm: np.ndarray
    area: float


class ObjectSurface:
    """The object's own triangles in W, for cutting out the patches that the pads touch.

    Args:
        mesh: the object's watertight mesh in W, metres (its winding gives outward normals; a
            mesh of negative volume is turned inside out).
    """

    def __init__(self, mesh: trimesh.Trimesh):
        triangles_W = np.asarray(mesh.triangles, dtype=float)
        if mesh.volume < 0.0:
            triangles_W = triangles_W[:, [0, 2, 1]]
        self.triangles_W = triangles_W
        self._low_W = triangles_W.min(axis=1)
        self._high_W = triangles_W.max(axis=1)

    def patch(
        self,
        X_WG: np.ndarray,
        *,
        finger_sign: float,
        extreme: float,
        region_low_G: np.ndarray,
        region_high_G: np.ndarray,
        contact_band: float,
    ) -> ContactPatch | None:
        """The patch of the finger on the ``finger_sign`` side of x_G (+1: finger 1, -1: finger 2).

        Args:
            X_WG: (4, 4) pose of the gripper frame G in W.
            finger_sign: +1 for finger 1 (at +x_G), -1 for finger 2.
            extreme: x_G (m) of the finger's first touch.
            region_low_G, region_high_G: (3,) corners of the closing region in G, metres.
            contact_band: depth of the patch along x_G below the extreme, metres.

        Returns:
            The patch, or None where no facing surface of positive area lies within reach.
        """
        low_G, high_G = np.array(region_low_G, float), np.array(region_high_G, float)
        if finger_sign > 0.0:
            low_G[0] = max(low_G[0], extreme - contact_band)
        else:
            high_G[0] = min(high_G[0], extreme + contact_band)
        corners_G = np.stack(
            np.meshgrid(*zip(low_G, high_G, strict=True), indexing="ij"), -1
        ).reshape(-1, 3)
        corners_W = corners_G @ X_WG[:3, :3].T + X_WG[:3, 3]
        near = np.all(
            (self._low_W <= corners_W.max(axis=0)) & (self._high_W >= corners_W.min(axis=0)),
            axis=1,
        )
        u_W = finger_sign * X_WG[:3, 0]
        candidates = self.triangles_W[near]
        area_vectors_W = _area_vectors(candidates)
        # A face turned away from the finger lies behind the material the pad presses, and a
        # side parallel to the closing axis (up to rounding) takes no push: neither is touched.
        facing = area_vectors_W @ u_W > MIN_FACING_COSINE * np.linalg.norm(area_vectors_W, axis=1)
        patch_W = candidates[facing]
        for axis in range(3):
            axis_W = X_WG[:3, axis]
            for normal_W, bound in ((axis_W, low_G[axis]), (-axis_W, high_G[axis])):
                distance = (patch_W - X_WG[:3, 3]) @ normal_W - bound * (normal_W @ axis_W)
                patch_W = _keep_positive_side(patch_W, distance)
                if not len(patch_W):
                    return None
        return _patch_resultant(patch_W)


def closing_contact_patches(
    surface: ObjectSurface,
    vertices_W: np.ndarray,
    X_WG: np.ndarray,
    *,
    region_center_G: np.ndarray,
    region_size: np.ndarray,
    contact_band: float,
) -> tuple[tuple[ContactPatch, ContactPatch], float]:
    """Finds the contact patches of a gripper's two fingers closing on the object.

    Args:
        surface: the object's triangles.
        vertices_W: (V, 3) vertices, in W (metres), of Drake's contact surface between the
            closing region and the object: their extremes along x_G are the first touches.
        X_WG: (4, 4) pose of the gripper frame G in W.
        region_center_G, region_size: the closing region's centre in G and edge lengths, metres.
        contact_band: depth along x_G below each finger's first-touch extreme that its patch
            reaches, metres.

    Returns:
        The patches of finger 1 (+x_G) and finger 2 (-x_G), and the closing width (the distance
        between the two extremes along x_G), metres.
    """
    x_G = (vertices_W - X_WG[:3, 3]) @ X_WG[:3, 0]
    low_G = np.asarray(region_center_G, float) - 0.5 * np.asarray(region_size, float)
    high_G = low_G + np.asarray(region_size, float)
    patches = []
    for sign, first in ((1.0, int(np.argmax(x_G))), (-1.0, int(np.argmin(x_G)))):
        patch = surface.patch(
            X_WG,
            finger_sign=sign,
            extreme=float(x_G[first]),
            region_low_G=low_G,
            region_high_G=high_G,
            contact_band=contact_band,
        )
        if patch is None:
            # No facing area within reach (a sliver seen edge-on): the first-touch point itself.
            patch = ContactPatch(
                p_WC=vertices_W[first], n_WC=-sign * X_WG[:3, 0], p_WPcm=vertices_W[first], area=0.0
            )
        patches.append(patch)
    return (patches[0], patches[1]), float(x_G.max() - x_G.min())


def _keep_positive_side(triangles: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """The parts of triangles (T, 3, 3) where the signed distance to a plane is >= 0.

    Args:
        triangles: (T, 3, 3) triangles.
        distance: (T, 3) the signed distance of each vertex to the plane.

    Returns:
        (T', 3, 3) triangles with the winding of the triangles they came from. (trimesh's
        ``slice_faces_plane`` does the same at a fixed cost of about 0.5 ms a call, measured,
        which made the six cuts of a patch cost more than Drake's contact query.)
    """
    inside = distance >= 0.0
    if inside.all():
        return triangles
    count = inside.sum(axis=1)
    parts = [triangles[count == 3]]
    for kept, odd_is_inside in ((1, True), (2, False)):
        rows = np.flatnonzero(count == kept)
        if not rows.size:
            continue
        # Roll each triangle so that its odd vertex (the one on its own side) comes first.
        first = np.argmax(inside[rows] == odd_is_inside, axis=1)
        order = (first[:, None] + np.arange(3)) % 3
        t = triangles[rows[:, None], order]
        d = distance[rows[:, None], order]
        # Where edges 0-1 and 0-2 cross the plane.
        p01 = t[:, 0] + (d[:, 0] / (d[:, 0] - d[:, 1]))[:, None] * (t[:, 1] - t[:, 0])
        p02 = t[:, 0] + (d[:, 0] / (d[:, 0] - d[:, 2]))[:, None] * (t[:, 2] - t[:, 0])
        if odd_is_inside:
            parts.append(np.stack([t[:, 0], p01, p02], axis=1))
        else:
            parts.append(np.stack([p01, t[:, 1], t[:, 2]], axis=1))
            parts.append(np.stack([p01, t[:, 2], p02], axis=1))
    return np.concatenate(parts)


def _area_vectors(triangles_W: np.ndarray) -> np.ndarray:
    """(T, 3) half the cross products of triangles' edges: area times the outward unit normal."""
    return 0.5 * np.cross(
        triangles_W[:, 1] - triangles_W[:, 0], triangles_W[:, 2] - triangles_W[:, 0]
    )


def _patch_resultant(patch_W: np.ndarray) -> ContactPatch | None:
    """Contact point, normal and centroid of a patch given as (T, 3, 3) outward-wound triangles."""
    area_vectors_W = _area_vectors(patch_W)
    areas = np.linalg.norm(area_vectors_W, axis=1)
    area = float(areas.sum())
    outward_W = area_vectors_W.sum(axis=0)
    norm = float(np.linalg.norm(outward_W))
    if area <= 0.0 or norm <= MIN_NORMAL_FRACTION * area:
        return None
    p_WPcm = (areas[:, None] * patch_W.mean(axis=1)).sum(axis=0) / area
    closest_W = trimesh.triangles.closest_point(
        patch_W, np.broadcast_to(p_WPcm, (len(patch_W), 3)).copy()
    )
    p_WC = closest_W[np.argmin(np.linalg.norm(closest_W - p_WPcm, axis=1))]
    return ContactPatch(p_WC=p_WC, n_WC=-outward_W / norm, p_WPcm=p_WPcm, area=area)
