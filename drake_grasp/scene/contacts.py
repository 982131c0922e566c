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
resultant, and the patch is the one the simulated pad presses (:class:`PadPress`):

* the pad is the lift simulation's compliant hydroelastic box pressed against the rigid object
  with the finger's grip force F along the closing axis. Drake's pressure field of a compliant
  box is p = E d / H at depth d below its nearest face (E the pad's hydroelastic modulus, H the
  box's smallest half size; a hydroelastic margin shifts the zero level outwards by the margin
  and leaves p = E d / H below the box's own face), so the pad's inner face sinks to the depth
  delta below the finger's first-touch extreme along x_G at which the push along x_G balances
  F: (E / H) sum over the surface facing the finger of the integral of d n_x dA = F, with
  d = delta - (depth below the extreme) (:func:`pressed_depth`, exact on the mesh's triangles:
  the depth is linear on each triangle);
* the *patch* of a finger is the surface inside the closing region that faces the finger
  (outward normal with a positive component towards it) and lies within delta of its
  first-touch extreme, cut exactly at that depth (areas are the mesh's own);
* the *contact point* is the point of the patch nearest to the patch's centre of pressure (the
  pressure-weighted centroid, integrated exactly per triangle): the centre itself on a flat
  patch, the surface point over it on a curved one, and a point of the nearer piece where the
  patch is in several pieces (a flat pad touching a concave wall at two places), so that a
  contact always lies on the object's surface;
* the *inward normal* is minus the direction of the patch's resultant pressure force
  (the pressure-weighted mean outward normal): the face normal on a face, the mean over the
  faces the pad presses at an edge or a corner, weighted as the pad presses them.

Why the pressed depth and not a fixed band: a fixed depth is right only for one geometry. A
pad-sized face parallel to the pad sinks about 0.06 mm under 70 N, but the kept contacts are
mostly on tilted faces and edges, where the same force sinks the pad about a millimetre and
presses a strip of about a hundred square millimetres (a 10 degree face under a 21 mm Franka
pad: delta = sqrt(2 F tan(theta) H / (E b)) = 1.0 mm, a strip 5.9 mm wide). The old 0.1 mm band
put the contact on the first-touch edge, millimetres from where the simulated pad presses;
benchmarks/RESULTS.md has the measurement against the simulation's own contact surfaces.

What the model leaves out, and why: faces perpendicular to the closing axis inside the pad
(they take no push along it; their sideways push is second order, delta^2 against delta A);
the lower pressure within d of the pad's side faces, where Drake's field follows the nearest
face (strips delta wide along the patch's ends, a few per cent of its area); and the object's
motion while the fingers close (a free object is pushed along x_G, which leaves the first-touch
extremes where they are). The point contact has no torsional friction about its normal, which a
real pad has; a soft-finger model would add a torque bound per contact in the force-closure test.

``SceneConfig.contact_band`` set to a number replaces the pressed depth by that fixed band with
area weights (the model before issue 23), for comparisons.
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
# The pressed depth is solved to this relative error in the pad's push (Newton's method from
# above converges monotonically: the push is convex in the depth).
PRESS_FORCE_RTOL = 1.0e-6
PRESS_MAX_ITERATIONS = 60


@dataclass(frozen=True)
class PadPress:
    """How one finger's compliant pad presses the object, as the lift simulation models it.

    Attributes:
        grip_force: F, the finger's push along the closing axis (its joint's effort limit), N.
        modulus: E, the pad's hydroelastic modulus, Pa.
        half_thickness: H, the smallest half size of the pad's box (Drake's compliant-box
            pressure field rises as E d / H with the depth d below the nearest face), m.
    """

    grip_force: float
    modulus: float
    half_thickness: float

    @property
    def stiffness(self) -> float:
        """E / H, the pressure per metre of penetration, Pa/m."""
        return self.modulus / self.half_thickness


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
        p_WC: (3,) the contact point in W (the patch point nearest to its centre of pressure),
            metres.
        n_WC: (3,) the unit inward normal in W (along the patch's resultant pressure force; minus
            the area-weighted mean outward normal under a fixed band).
        p_WPcm: (3,) the patch's area-weighted centroid in W (off the surface where the patch is
            curved or in pieces), metres.
        area: the patch's area, m^2 (0 where the surface in reach is a sliver).
        p_WCp: (3,) the patch's centre of pressure in W (its pressure-weighted centroid; the
            area-weighted one under a fixed band), metres.
        depth: how far the patch reaches below the finger's first touch along x_G (the pressed
            depth delta, or the fixed band), metres.
        triangles_G: (T, 3, 3) the patch's triangles in the gripper frame G, metres (None for
            a sliver), for what the resultant leaves out: the moments a pressed patch can
            transmit (:mod:`drake_grasp.scene.patch_moments`); ``triangles_W`` gives them in W.
        X_WG: (4, 4) the pose of G in W that `triangles_G` are expressed in.
        penetration: (T, 3) the pad's penetration at each vertex of `triangles_G`, metres
            (the pressure over E / H, linear on each triangle); None under a fixed band.
    """

    p_WC: np.ndarray
    n_WC: np.ndarray
    p_WPcm: np.ndarray
    area: float
    p_WCp: np.ndarray | None = None
    depth: float = 0.0
    triangles_G: np.ndarray | None = None
    X_WG: np.ndarray | None = None
    penetration: np.ndarray | None = None

    @property
    def triangles_W(self) -> np.ndarray | None:
        """(T, 3, 3) the patch's triangles in W, metres (None for a sliver). Computed when
        asked: the build's queries read only the resultant."""
        if self.triangles_G is None:
            return None
        return self.triangles_G @ self.X_WG[:3, :3].T + self.X_WG[:3, 3]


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
    press: tuple[PadPress, PadPress] | None = None,
    contact_band: float | None = None,
) -> tuple[tuple[ContactPatch, ContactPatch], float] | None:
    """Finds the contact patches of a gripper's two fingers closing on the object.

    Args:
        surface: the object's triangles.
        X_WG: (4, 4) pose of the gripper frame G in W.
        region_center_G, region_size: the closing region's centre in G and its edge lengths
            (the space between the open pads), metres.
        press: how the pads of finger 1 (+x_G) and finger 2 (-x_G) press: each patch reaches
            the pressed depth of its pad and is weighted by its pressure.
        contact_band: instead of ``press``, a fixed depth (m) below each finger's first-touch
            extreme along x_G that its patch reaches, with area weights.

    Returns:
        The patches of finger 1 (+x_G) and finger 2 (-x_G), and the closing width (the distance
        between the two first-touch extremes along x_G), metres; None where no surface of
        positive area lies between the pads.

    Raises:
        ValueError: neither or both of ``press`` and ``contact_band`` are given.
    """
    if (press is None) == (contact_band is None):
        raise ValueError("pass exactly one of press= (the pads' physics) and contact_band= (m)")
    center_G, size = np.asarray(region_center_G, float), np.asarray(region_size, float)
    between_G = surface.inside_box(X_WG, center_G - 0.5 * size, center_G + 0.5 * size)
    if not len(between_G):
        return None
    x_G = between_G[..., 0]
    area_vectors_G = _area_vectors(between_G)
    norms = np.linalg.norm(area_vectors_G, axis=1)
    patches = []
    for finger, sign in enumerate((1.0, -1.0)):
        height = sign * x_G  # along the direction from the closing region's centre to the finger
        # A face turned away from the finger lies behind the material the pad presses, and a
        # side parallel to the closing axis (up to rounding) takes no push: neither is touched.
        facing = sign * area_vectors_G[:, 0] > MIN_FACING_COSINE * norms
        top = height.max()
        if press is None:
            depth = float(contact_band)
            patch_G = _keep_positive_side(between_G[facing], height[facing] - (top - depth))
            patch = _patch_resultant(patch_G, X_WG, None, depth)
        else:
            depth = pressed_depth(between_G[facing], sign, top, press[finger])
            patch_G = _keep_positive_side(between_G[facing], height[facing] - (top - depth))
            penetration = sign * patch_G[..., 0] - (top - depth)
            patch = _patch_resultant(patch_G, X_WG, np.maximum(penetration, 0.0), depth)
        if patch is None:
            # No facing area within reach (a sliver seen edge-on): the first-touch point itself.
            first_G = between_G.reshape(-1, 3)[np.argmax(height.reshape(-1))]
            p_WC = X_WG[:3, :3] @ first_G + X_WG[:3, 3]
            patch = ContactPatch(
                p_WC=p_WC, n_WC=-sign * X_WG[:3, 0], p_WPcm=p_WC, area=0.0, p_WCp=p_WC
            )
        patches.append(patch)
    return (patches[0], patches[1]), float(x_G.max() - x_G.min())


def pressed_depth(facing_G: np.ndarray, sign: float, top: float, press: PadPress) -> float:
    """The depth delta to which a finger's pad sinks below its first touch under its grip force.

    The pad's push along the closing axis at depth delta is
    P(delta) = (E / H) sum over the facing triangles of the integral of d n_x dA, with
    d = max(0, delta - (top - h)) the penetration at height h = sign x_G. On a triangle d is
    the positive part of a linear function, so each triangle's integral is closed-form in its
    vertex penetrations (:func:`_positive_part_integrals`), exact and without cutting it. P is
    zero at 0, increasing and convex (its slope, the projected area pressed, only grows), so
    Newton's method started above the root converges to it monotonically.

    Args:
        facing_G: (T, 3, 3) the triangles facing the finger, outward-wound, in G, metres.
        sign: +1 for finger 1 (at +x_G), -1 for finger 2.
        top: the first-touch height, max of sign x_G over the surface between the pads, m.
        press: the pad's grip force, modulus and half thickness.

    Returns:
        delta (m), at most the pad's half thickness H (where Drake's field peaks).
    """
    if not len(facing_G):
        return 0.0
    target = press.grip_force / press.stiffness  # the integral of d n_x dA that balances F, m^3
    # Vertex heights below the first touch (<= 0), sorted high to low per triangle, and each
    # triangle's area projected on the pad's plane.
    heights = -np.sort(top - sign * facing_G[..., 0], axis=1)
    projected = sign * _area_vectors(facing_G)[:, 0]

    def push(delta: float) -> tuple[float, float]:
        integral, fraction = _positive_part_integrals(heights + delta)
        return float(projected @ integral), float(projected @ fraction)

    # Start above the root: twice the depth at which the whole facing area, were it at the
    # first touch, would balance F; then four times deeper until the push exceeds F.
    total = float(projected.sum())
    delta = press.half_thickness if total <= 0.0 else min(press.half_thickness, 2 * target / total)
    value, slope = push(delta)
    while value < target and delta < press.half_thickness:
        delta = min(press.half_thickness, 4.0 * delta)
        value, slope = push(delta)
    for _ in range(PRESS_MAX_ITERATIONS):
        if value - target <= PRESS_FORCE_RTOL * target or slope <= 0.0:
            break
        delta -= (value - target) / slope
        value, slope = push(delta)
    return float(delta)


def _positive_part_integrals(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Over each triangle, the mean of max(0, f) and the fraction where f > 0, for f linear.

    Args:
        f: (T, 3) f at each triangle's vertices, sorted f1 >= f2 >= f3.

    Returns:
        ((T,) integral of max(0, f) dA / A, (T,) area fraction where f > 0). Where only vertex 1
        is positive the positive part is the corner triangle at it, of area fraction
        f1^2 / ((f1 - f2)(f1 - f3)) and mean f1 / 3; where only vertex 3 is not, the negative
        corner at vertex 3 (fraction f3^2 / ((f1 - f3)(f2 - f3)), mean f3 / 3) is taken off
        the whole triangle's mean (f1 + f2 + f3) / 3. Its derivative in a common shift of f is
        the fraction.
    """
    f1, f2, f3 = f[:, 0], f[:, 1], f[:, 2]
    integral, fraction = np.zeros(len(f)), np.zeros(len(f))
    whole = f3 >= 0.0
    integral[whole], fraction[whole] = f[whole].mean(axis=1), 1.0
    one = (f1 > 0.0) & (f2 <= 0.0)
    corner = f1[one] ** 2 / ((f1[one] - f2[one]) * (f1[one] - f3[one]))
    integral[one], fraction[one] = corner * f1[one] / 3.0, corner
    two = (f2 > 0.0) & (f3 < 0.0)
    cut = f3[two] ** 2 / ((f1[two] - f3[two]) * (f2[two] - f3[two]))
    integral[two] = f[two].mean(axis=1) - cut * f3[two] / 3.0
    fraction[two] = 1.0 - cut
    return integral, fraction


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


def _patch_resultant(
    patch_G: np.ndarray, X_WG: np.ndarray, penetration: np.ndarray | None, depth: float
) -> ContactPatch | None:
    """The contact of a patch given as (T, 3, 3) outward-wound triangles in G, in W.

    Args:
        patch_G: the patch's triangles.
        X_WG: (4, 4) pose of G in W.
        penetration: (T, 3) the pad's penetration at each vertex (pressure weights, linear on
            each triangle), or None for area weights (a fixed band).
        depth: the patch's reach below the first touch, m (recorded).
    """
    area_vectors_G = _area_vectors(patch_G)
    areas = np.linalg.norm(area_vectors_G, axis=1)
    area = float(areas.sum())
    if area <= 0.0:
        return None
    p_GPcm = (areas[:, None] * patch_G.mean(axis=1)).sum(axis=0) / area
    if penetration is None:
        outward_G, p_GCp, weight = area_vectors_G.sum(axis=0), p_GPcm, area
    else:
        # Integrals of a linear d over a triangle: int d dA = A mean(d), and
        # int d p dA = A / 12 (sum_i d_i p_i + sum_i d_i sum_i p_i) for the position p.
        mean_d = penetration.mean(axis=1)
        weight = float(areas @ mean_d)
        if weight <= 0.0:
            return None
        outward_G = (mean_d[:, None] * area_vectors_G).sum(axis=0)
        first = np.einsum("ti,tij->tj", penetration, patch_G)
        second = penetration.sum(axis=1)[:, None] * patch_G.sum(axis=1)
        p_GCp = (areas[:, None] * (first + second)).sum(axis=0) / (12.0 * weight)
    norm = float(np.linalg.norm(outward_G))
    if norm <= MIN_NORMAL_FRACTION * weight:
        return None
    p_GC = _closest_point(patch_G, area_vectors_G, areas, p_GCp)
    R_WG, p_WG = X_WG[:3, :3], X_WG[:3, 3]
    return ContactPatch(
        p_WC=R_WG @ p_GC + p_WG,
        n_WC=-R_WG @ outward_G / norm,
        p_WPcm=R_WG @ p_GPcm + p_WG,
        area=area,
        p_WCp=R_WG @ p_GCp + p_WG,
        depth=float(depth),
        triangles_G=patch_G,
        X_WG=X_WG,
        penetration=penetration,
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
