"""Contact results of grasp poses, and the contact patch of a closing finger.

How the fingers' contacts are found: each gripper carries a query-only box, its *closing region*,
spanning the space between the inner faces of its open pads over the pads' common width and
length. Drake's hydroelastic query between this compliant box and the object's rigid true mesh
says whether the object's surface enters the region (no convex hull is involved). The surface
inside is then cut out of the object's own triangles exactly, by the region's six planes
(:class:`ObjectSurface`): Drake's contact surface lies on those triangles too but leaves out
strips where the compliant box's pressure field runs along the face (3 % of a pad-sized face on
a box, measured), which would bias a centroid. Closing along x_G, finger 1 (at +x) first touches
the surface at its largest x_G and finger 2 at its smallest; the closing width is the distance
between these two extremes along x_G.

A flat pad touches a *patch*, not a point: the whole footprint of a face parallel to it, a strip
along its edge on a tilted face, a band around the line of first touch on a cylinder. Any single
point of such a patch is arbitrary and invents a moment arm (a wedge with faces 10 degrees off
vertical, gripped symmetrically by two hands, put 51.8 % of the weight on one hand when each
contact was an extreme vertex of Drake's surface). So each finger's contact is its patch's
resultant:

* the *patch* of a finger is the part of the surface inside the closing region that faces the
  finger (outward normal with a positive component towards it) and lies within ``contact_band``
  of its first-touch extreme along x_G, cut exactly at that depth (areas are the mesh's own);
* the *contact point* is the point of the patch nearest to the patch's area-weighted centroid:
  the centroid itself on a flat patch (a face, a strip), the surface point over it on a curved
  one, and a point of the nearer piece where the patch is in several pieces (a flat pad touching
  a concave wall at two places), so that a contact always lies on the object's surface;
* the *inward normal* is minus the patch's area-weighted mean outward normal, normalised (the
  face normal on a face; the mean over the faces the pad presses at an edge or a corner).

Why ``contact_band`` is 0.1 mm (``SceneConfig.contact_band``): it is the order of how far a pad
sinks into a flat face under its grip force (the gripper models' compliant pads, modulus 1e7 Pa,
pressure rising over half the pad's thickness, compress 0.06 mm over a pad-sized face at 70 N
and at 100 N), so the patch is the surface that the pressed pad touches. A face within 0.1 mm of
parallel over the pad's 21-22 mm width (0.27 deg) counts as flat and gives the footprint's
centroid; a face tilted by theta gives a strip 0.1 mm / tan(theta) wide along the pad's edge
(0.57 mm at 10 deg), centred along the edge. The band is far above rounding (a pose perturbed in
its last bits moves a contact by about as much, where a single extreme vertex can jump across a
face) and far below the pads' size.

The point contact has no torsional friction about its normal, which a real pad has; a
soft-finger model would add a torque bound per contact in the force-closure test.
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
    """The object's own triangles in W, cut to what lies between a gripper's pads.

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

    def inside_box(self, X_WG: np.ndarray, low_G: np.ndarray, high_G: np.ndarray) -> np.ndarray:
        """The surface inside the box [low_G, high_G] of frame G, cut exactly at its faces.

        Args:
            X_WG: (4, 4) pose of G in W.
            low_G, high_G: (3,) opposite corners of the box in G, metres.

        Returns:
            (T, 3, 3) triangles in G (metres), wound so that their right-hand normal points out
            of the object.
        """
        corners_G = np.stack(
            np.meshgrid(*zip(low_G, high_G, strict=True), indexing="ij"), -1
        ).reshape(-1, 3)
        corners_W = corners_G @ X_WG[:3, :3].T + X_WG[:3, 3]
        near = np.all(
            (self._low_W <= corners_W.max(axis=0)) & (self._high_W >= corners_W.min(axis=0)),
            axis=1,
        )
        triangles_G = (self.triangles_W[near] - X_WG[:3, 3]) @ X_WG[:3, :3]
        below, above = triangles_G < low_G, triangles_G > high_G
        # Triangles wholly beyond one of the box's planes are dropped and those wholly inside
        # kept, before the cuts: only the ones crossing the box's faces are cut.
        beyond = (below.all(axis=1) | above.all(axis=1)).any(axis=1)
        inside = ~(below | above).any(axis=(1, 2))
        crossing_G = triangles_G[~beyond & ~inside]
        for axis in range(3):
            for sign, bound in ((1.0, low_G[axis]), (-1.0, high_G[axis])):
                crossing_G = _keep_positive_side(crossing_G, sign * (crossing_G[..., axis] - bound))
        return np.concatenate([triangles_G[inside], crossing_G])


def closing_contact_patches(
    surface: ObjectSurface,
    X_WG: np.ndarray,
    *,
    region_center_G: np.ndarray,
    region_size: np.ndarray,
    contact_band: float,
) -> tuple[tuple[ContactPatch, ContactPatch], float] | None:
    """Finds the contact patches of a gripper's two fingers closing on the object.

    Args:
        surface: the object's triangles.
        X_WG: (4, 4) pose of the gripper frame G in W.
        region_center_G, region_size: the closing region's centre in G and its edge lengths
            (the space between the open pads), metres.
        contact_band: depth along x_G below each finger's first-touch extreme that its patch
            reaches, metres.

    Returns:
        The patches of finger 1 (+x_G) and finger 2 (-x_G), and the closing width (the distance
        between the two first-touch extremes along x_G), metres; None where no surface of
        positive area lies between the pads.
    """
    center_G, size = np.asarray(region_center_G, float), np.asarray(region_size, float)
    between_G = surface.inside_box(X_WG, center_G - 0.5 * size, center_G + 0.5 * size)
    if not len(between_G):
        return None
    x_G = between_G[..., 0]
    area_vectors_G = _area_vectors(between_G)
    norms = np.linalg.norm(area_vectors_G, axis=1)
    patches = []
    for sign in (1.0, -1.0):
        height = sign * x_G  # along the direction from the closing region's centre to the finger
        # A face turned away from the finger lies behind the material the pad presses, and a
        # side parallel to the closing axis (up to rounding) takes no push: neither is touched.
        facing = sign * area_vectors_G[:, 0] > MIN_FACING_COSINE * norms
        patch_G = _keep_positive_side(
            between_G[facing], height[facing] - (height.max() - contact_band)
        )
        patch = _patch_resultant(patch_G, X_WG)
        if patch is None:
            # No facing area within reach (a sliver seen edge-on): the first-touch point itself.
            first_G = between_G.reshape(-1, 3)[np.argmax(height.reshape(-1))]
            p_WC = X_WG[:3, :3] @ first_G + X_WG[:3, 3]
            patch = ContactPatch(p_WC=p_WC, n_WC=-sign * X_WG[:3, 0], p_WPcm=p_WC, area=0.0)
        patches.append(patch)
    return (patches[0], patches[1]), float(x_G.max() - x_G.min())


def _keep_positive_side(triangles: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """The parts of triangles where the signed distance to a plane is >= 0.

    Args:
        triangles: (T, 3, 3) triangles.
        distance: (T, 3) the signed distance of each vertex to the plane.

    Returns:
        (T', 3, 3) triangles with the winding of the triangles they came from. (trimesh's
        ``slice_faces_plane`` does the same at a fixed cost of about 0.5 ms a call, measured,
        which made the cuts of a query cost more than Drake's contact query itself.)
    """
    inside = distance >= 0.0
    if inside.all() or not len(triangles):
        return triangles
    count = inside.sum(axis=1)
    parts = [triangles[count == 3]]
    for kept, odd_is_inside in ((1, True), (2, False)):
        rows = np.flatnonzero(count == kept)
        if not rows.size:
            continue
        # Roll each triangle so that its odd vertex (the one alone on its side) comes first.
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


def _area_vectors(triangles: np.ndarray) -> np.ndarray:
    """(T, 3) half the cross products of triangles' edges: area times the outward unit normal."""
    return 0.5 * _cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])


def _patch_resultant(patch_G: np.ndarray, X_WG: np.ndarray) -> ContactPatch | None:
    """The contact of a patch given as (T, 3, 3) outward-wound triangles in G, in W."""
    area_vectors_G = _area_vectors(patch_G)
    areas = np.linalg.norm(area_vectors_G, axis=1)
    area = float(areas.sum())
    outward_G = area_vectors_G.sum(axis=0)
    norm = float(np.linalg.norm(outward_G))
    if area <= 0.0 or norm <= MIN_NORMAL_FRACTION * area:
        return None
    p_GPcm = (areas[:, None] * patch_G.mean(axis=1)).sum(axis=0) / area
    p_GC = _closest_point(patch_G, area_vectors_G, areas, p_GPcm)
    R_WG, p_WG = X_WG[:3, :3], X_WG[:3, 3]
    return ContactPatch(
        p_WC=R_WG @ p_GC + p_WG,
        n_WC=-R_WG @ outward_G / norm,
        p_WPcm=R_WG @ p_GPcm + p_WG,
        area=area,
    )


def _closest_point(
    triangles: np.ndarray, area_vectors: np.ndarray, areas: np.ndarray, p: np.ndarray
) -> np.ndarray:
    """The point of the triangles (T, 3, 3) nearest to p (3,).

    The usual case is answered by projecting p onto each triangle's plane: where a projection
    falls inside its triangle, it is that triangle's nearest point, and the plane distance is
    a lower bound for every other triangle; if the best such projection beats every lower
    bound it is the answer. Otherwise trimesh's exact (and slower) closest-point search.
    """
    ok = areas > 0.0
    unit = np.zeros_like(area_vectors)
    unit[ok] = area_vectors[ok] / areas[ok, None]
    height = np.einsum("ij,ij->i", p - triangles[:, 0], unit)
    q = p - height[:, None] * unit
    # Barycentric signs: q is inside when every sub-triangle with an edge is wound like the face.
    inside = ok.copy()
    for a, b in ((0, 1), (1, 2), (2, 0)):
        edge = _cross(triangles[:, b] - triangles[:, a], q - triangles[:, a])
        inside &= np.einsum("ij,ij->i", edge, unit) >= 0.0
    distance = np.abs(height)
    if inside.any():
        best = np.flatnonzero(inside)[np.argmin(distance[inside])]
        if (~inside).sum() == 0 or distance[best] <= distance[~inside].min():
            return q[best]
    closest = trimesh.triangles.closest_point(
        triangles, np.broadcast_to(p, triangles.shape[:1] + (3,)).copy()
    )
    return closest[np.argmin(np.linalg.norm(closest - p, axis=1))]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of (T, 3) arrays (np.cross costs several times more on the small
    arrays of one patch, through its axis handling)."""
    return np.stack(
        [
            a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
            a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
        ],
        axis=1,
    )
