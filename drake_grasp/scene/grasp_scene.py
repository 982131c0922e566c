"""The Drake grasp scene: one object and two parallel-jaw grippers, built once, queried many times.

``GraspScene`` holds one MultibodyPlant and SceneGraph with the object (a free body with its mass
properties, a rigid hydroelastic collision geometry on its true mesh) and two floating grippers
(compliant hydroelastic boxes, fingers open). Every query only moves the grippers in the one
context and asks the SceneGraph's QueryObject, so no diagram is rebuilt per grasp.

Why the answers are exact on non-convex objects: Drake's point-contact and pairwise-distance
queries treat a Mesh as its convex hull, so this module never uses them with the object. All
gripper-object questions go through the hydroelastic contact surface between a compliant gripper
box and the object's rigid mesh, which Drake computes on the mesh's own triangles, and through
``ComputeSignedDistanceToPoint``, which Drake evaluates on the true (watertight) mesh. A box
intersects the object if and only if the object's surface crosses the box, or the box lies wholly
inside the object; the first is the contact surface, the second a signed distance at the box
centre.

One definition of "the contacts of a pose": ``contacts`` (pairs) and ``single_contacts`` (one
gripper, the other parked) both validate their poses once and run the same query, so a single
grasp's contacts stored by the sampler are, bit for bit, the contacts that a later
``contacts(X_WG)`` of any pair containing it returns (each arm's closing region sees only the
object). Where Drake says the object's surface enters a closing region, the contacts are cut out
of the object's own triangles (:func:`drake_grasp.scene.contacts.closing_contact_patches`: each
finger's contact patch, the surface its compliant pad presses under the grip force, its centre
of pressure and resultant normal).
"""

# No `from __future__ import annotations`: Drake's yaml_load_typed reads SceneConfig's field
# types at run time (a build's config embeds it).

from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    Box,
    CollisionFilterDeclaration,
    GeometryId,
    GeometrySet,
    HydroelasticContactRepresentation,
    ProximityProperties,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.framework import DiagramBuilder

from drake_grasp.grippers import GripperSpec, load_gripper
from drake_grasp.objects import GraspObject
from drake_grasp.poses import grasp_centers, validate_poses
from drake_grasp.scene.contacts import (
    ContactPatch,
    Contacts,
    ObjectSurface,
    PadPress,
    closing_contact_patches,
)
from drake_grasp.scene.patch_moments import patch_moments
from drake_grasp.scene.scene_builder import (
    ARM_NAMES,
    GripperInstance,
    add_gripper,
    add_object,
    collision_geometry_ids_by_name,
)
from drake_grasp.stability.object_tilt import FingerTilt, ObjectTilt, tolerated_rotation

CLOSING_REGION_NAME = "closing_region"
# A gripper that takes no part in a single-arm query is parked this far from the origin (m).
PARKING_DISTANCE = 1.0e3
# ``GraspScene.centred`` moves a gripper at most this many times, each on the contacts the last
# move left, and stops for a pose that moved by at most ``CENTRING_STILL`` (m).
CENTRING_MOVES = 3
CENTRING_STILL = 1e-6


def default_plant_config() -> MultibodyPlantConfig:
    """The plant configuration shared by queries and simulation (SAP for drake:mimic)."""
    return MultibodyPlantConfig(
        time_step=1.0e-3,
        discrete_contact_approximation="sap",
        contact_model="hydroelastic_with_fallback",
    )


@dataclass
class SceneConfig:
    """Parameters of a grasp scene.

    Attributes:
        plant: Drake's plant configuration.
        contact_band: None (default): each finger's contact patch is the surface its pad
            presses, the depth below the first touch at which the compliant pad (its
            hydroelastic modulus and box in the SDF) pushes back with the grip force, weighted
            by pressure (:mod:`drake_grasp.scene.contacts`). A number (m): a fixed depth
            instead, with area weights (0.1 mm was the model before issue 23), for comparisons.
        approach_sweep: when positive, every gripper collision box (not the closing region) is
            replaced by the box it sweeps when the gripper moves this far (m) back along -z_G,
            so that ``palm_collision`` and ``finger_collision`` answer "does the gripper hit the
            object anywhere on its last ``approach_sweep`` metres of approach?" in one query
            (DG16M's approach check, exactly, for the continuum of back-off distances). Contacts
            (the closing region) are unchanged. 0 (default): the boxes as in the SDF.
    """

    plant: MultibodyPlantConfig = field(default_factory=default_plant_config)
    contact_band: float | None = None
    approach_sweep: float = 0.0


@dataclass(frozen=True)
class ClosingContact:
    """The two contacts of one gripper closing on the object, in W.

    Attributes:
        p_WC: (2, 3) contact points of finger 1 (+x) and finger 2 (-x), metres: the point of
            each finger's contact patch nearest to the patch's centre of pressure.
        n_WC: (2, 3) unit inward normals (along each patch's resultant pressure force).
        width: distance between the contacts along the closing axis, metres.
    """

    p_WC: np.ndarray
    n_WC: np.ndarray
    width: float


@dataclass(frozen=True)
class _ArmQuery:
    """What one query tells about one gripper."""

    closing: ClosingContact | None
    palm_collision: bool
    finger_collision: bool


class GraspScene:
    """An object and two grippers in one Drake diagram, for exact batched contact queries.

    Args:
        obj: the object (``drake_grasp.load_object``): mesh in W, mass, com, inertia, friction.
        grippers: the (left, right) grippers, as ``GripperSpec`` or names for ``load_gripper``.
            They may differ (a heterogeneous pair).
        config: scene parameters.

    Attributes:
        obj, grippers, config: as given (grippers as specs).
        diagram, plant, scene_graph: the built Drake systems.
        object_geometry_id: the object's collision geometry.
    """

    def __init__(
        self,
        obj: GraspObject,
        grippers=("panda_hand", "panda_hand"),
        *,
        config: SceneConfig | None = None,
    ):
        if len(grippers) != 2:
            raise ValueError(f"grippers must be a (left, right) pair, got {len(grippers)} items")
        self.obj = obj
        self.grippers: tuple[GripperSpec, GripperSpec] = tuple(
            g if isinstance(g, GripperSpec) else load_gripper(g) for g in grippers
        )
        self.config = config or SceneConfig()

        builder = DiagramBuilder()
        self.plant, self.scene_graph = AddMultibodyPlant(self.config.plant, builder)
        self.object_body, self.object_geometry_id = add_object(self.plant, obj)
        self._arms: list[GripperInstance] = [
            add_gripper(self.plant, self.scene_graph, spec, arm, friction=float(obj.friction))
            for spec, arm in zip(self.grippers, ARM_NAMES, strict=True)
        ]
        self._closing_region_ids = [self._add_closing_region(arm) for arm in self._arms]
        self._gripper_geometry_ids = [
            {
                name: geometry_id
                for name, geometry_id in collision_geometry_ids_by_name(
                    self.plant, self.scene_graph, arm.model_instance
                ).items()
                if name != CLOSING_REGION_NAME
            }
            for arm in self._arms
        ]
        if self.config.approach_sweep > 0.0:
            self._sweep_gripper_boxes(self.config.approach_sweep)
        self._filter_collisions()
        self.plant.Finalize()
        self.diagram = builder.Build()
        self._context = self.diagram.CreateDefaultContext()
        self._plant_context = self.plant.GetMyMutableContextFromRoot(self._context)
        self._scene_graph_context = self.scene_graph.GetMyContextFromRoot(self._context)
        self._open_fingers()
        self._geometry_roles = self._classify_geometries()
        self._object_bounds_W = np.asarray(obj.mesh.bounds, dtype=float)
        self._object_surface = ObjectSurface(obj.mesh)
        self._pad_names = [{b.name for b in spec.finger_pads} for spec in self.grippers]
        self._pad_presses = [self._pad_press(arm) for arm in range(2)]
        # Box centres in G, for the "wholly inside the object" half of the intersection test.
        self._box_centers_G = [
            {b.name: b.X_GB[:3, 3] for b in spec.boxes_open} for spec in self.grippers
        ]

    def __repr__(self) -> str:
        return (
            f"GraspScene(object={self.obj.name!r}, grippers=({self.grippers[0].name!r}, "
            f"{self.grippers[1].name!r}), approach_sweep={self.config.approach_sweep:g} m)"
        )

    def contacts(self, X_WG: np.ndarray) -> Contacts:
        """Contacts and collisions of dual-arm grasp poses, with the fingers open.

        Args:
            X_WG: (N, 2, 4, 4) or (2, 4, 4) poses of the left and right gripper frames G in W.

        Returns:
            One ``Contacts`` over the N pairs (N = 1 for a single (2, 4, 4) pair).

        Raises:
            ValueError: ``X_WG`` has the wrong shape, non-finite entries or a non-rigid pose.
        """
        return self._contacts_of_valid_poses(validate_poses(X_WG, "X_WG", trailing_shape=(2, 4, 4)))

    def _contacts_of_valid_poses(self, X_WG: np.ndarray) -> Contacts:
        """``contacts`` of (N, 2, 4, 4) poses already validated (validated once: re-projecting a
        rotation onto SO(3) changes it in the last bits, and a query must see the same pose
        whether it comes from ``contacts`` or ``single_contacts``)."""
        n = len(X_WG)
        results = Contacts(
            points=np.full((n, 4, 3), np.nan),
            normals=np.full((n, 4, 3), np.nan),
            widths=np.full((n, 2), np.nan),
            found=np.zeros((n, 2), bool),
            palm_collision=np.zeros((n, 2), bool),
            finger_collision=np.zeros((n, 2), bool),
            gripper_collision=np.zeros(n, bool),
        )
        for i in range(n):
            arm_queries, results.gripper_collision[i] = self._query(X_WG[i, 0], X_WG[i, 1])
            for arm, query in enumerate(arm_queries):
                _store(results, i, arm, query)
        return results

    def single_contacts(self, X_WG: np.ndarray, *, arm: int = 0) -> Contacts:
        """Contacts of one gripper alone (the other is parked far away).

        Args:
            X_WG: (M, 4, 4) or (4, 4) poses of gripper ``arm``'s frame G in W.
            arm: 0 for the left gripper, 1 for the right one.

        Returns:
            ``Contacts`` with the other arm's entries empty (not found, no collision) and
            ``gripper_collision`` all False. Arm ``arm``'s entries are identical (bit for bit)
            to those of ``contacts`` on any pair holding the same pose in that arm.
        """
        if arm not in (0, 1):
            raise ValueError(f"arm must be 0 (left) or 1 (right), got {arm!r}")
        X_WG = validate_poses(X_WG, "X_WG", trailing_shape=(4, 4))
        pairs = np.repeat(self._parked_poses()[None], len(X_WG), axis=0)
        pairs[:, arm] = X_WG
        return self._contacts_of_valid_poses(pairs)

    def centred(self, X_WG: np.ndarray) -> np.ndarray:
        """Dual-arm pairs with each gripper moved so that its two fingers touch together.

        Why: the fingers of a parallel jaw are coupled (the simulated grippers' mimic joint), so
        they close symmetrically about the pads' mid-plane. A gripper whose contacts lie off that
        plane touches with one finger first, and that finger must push the object by the offset
        before the other arrives: the contacts found at the pose, which the label and the check
        read, are not where the object ends up, and on thin walls and rims the other gripper's
        pads lose the object as it moves (the lift's ``empty_grasp``; benchmarks/RESULTS.md,
        "Centring"). Each gripper that closes on the object is translated along its closing
        axis x_G by the signed distance from the mid-plane to the midpoint of its two contacts;
        its rotation, and a gripper that does not close, are left as they are. Where a move
        brings other surface between the pads the contacts move with it, so the move is repeated
        on the contacts found there (``CENTRING_MOVES``; one move left 4 % of a learner's checked
        pairs 1-14 mm off centre, a second brought every one within 1 um). It can change what
        collides: query the result.

        Args:
            X_WG: (N, 2, 4, 4) or (2, 4, 4) poses of the left and right gripper frames G in W.

        Returns:
            (N, 2, 4, 4) the centred poses.
        """
        X_WG = validate_poses(X_WG, "X_WG", trailing_shape=(2, 4, 4))

        def move(X: np.ndarray) -> np.ndarray:
            contacts = self._contacts_of_valid_poses(X)
            moved = X.copy()
            for arm in (0, 1):
                moved[:, arm] = self._centred_gripper(X[:, arm], contacts, arm)
            return moved

        return _repeated_moves(move, X_WG)

    def centred_singles(self, X_WG: np.ndarray, *, arm: int = 0) -> np.ndarray:
        """``centred`` for single grasps (M, 4, 4) or (4, 4) of gripper ``arm``, the other parked
        (``single_contacts``); returns (M, 4, 4)."""
        X_WG = validate_poses(X_WG, "X_WG", trailing_shape=(4, 4))
        return _repeated_moves(
            lambda X: self._centred_gripper(X, self.single_contacts(X, arm=arm), arm), X_WG
        )

    def _centred_gripper(self, X_WG: np.ndarray, contacts: Contacts, arm: int) -> np.ndarray:
        """Poses X_WG (N, 4, 4) of gripper ``arm`` moved along x_G by ``mid_plane_offsets``
        where ``contacts`` found the object; the others as they are."""
        found = contacts.found[:, arm]
        points = contacts.points[found, 2 * arm : 2 * arm + 2]
        offset = mid_plane_offsets(self.grippers[arm], X_WG[found], points)
        centred = X_WG.copy()
        centred[found, :3, 3] += offset[:, None] * X_WG[found, :3, 0]
        return centred

    @property
    def pad_presses(self) -> list[tuple[PadPress, PadPress]]:
        """How each arm's finger 1 and finger 2 pads press (grip force, modulus, thickness)."""
        return list(self._pad_presses)

    def contact_patches(self, X_WG: np.ndarray) -> list[ContactPatch | None]:
        """The four fingers' contact patches of one pair, with what ``contacts`` reads of them.

        Args:
            X_WG: (2, 4, 4) poses of the left and right gripper frames G in W.

        Returns:
            [left finger 1, left finger 2, right finger 1, right finger 2]: each finger's patch
            (contact point, normal, area, centroids, depth), None where no surface of positive
            area lies between that gripper's pads. The points and normals are those of
            ``contacts(X_WG)`` wherever Drake's query finds the surface in the closing region.
        """
        X_WG = validate_poses(X_WG, "X_WG", trailing_shape=(2, 4, 4))[0]
        return [patch for arm in range(2) for patch in self._arm_patches(X_WG[arm], arm)]

    def _arm_patches(self, X_WG: np.ndarray, arm: int) -> list[ContactPatch | None]:
        """Gripper ``arm``'s finger 1 and finger 2 patches at the validated pose X_WG (4, 4)."""
        found = self._closing_patches(X_WG, arm)
        return [None, None] if found is None else list(found[0])

    def _closing_patches(self, X_WG: np.ndarray, arm: int):
        """``closing_contact_patches`` of gripper ``arm`` at X_WG (4, 4): its fingers' pressed
        patches (the band's, under ``contact_band``) and the width between them, or None."""
        spec = self.grippers[arm]
        return closing_contact_patches(
            self._object_surface,
            X_WG,
            region_center_G=spec.closing_region_center_G,
            region_size=spec.closing_region_size,
            press=None if self.config.contact_band is not None else self._pad_presses[arm],
            contact_band=self.config.contact_band,
        )

    def finger_tilt(self, X_WG: np.ndarray, *, arm: int = 0) -> FingerTilt:
        """What the object's tilt on the pads reads of one gripper's two patches, per pose.

        Args:
            X_WG: (M, 4, 4) or (4, 4) poses of gripper ``arm``'s frame G in W.
            arm: 0 for the left gripper, 1 for the right one.

        Returns:
            The patches' axes, tilt stiffness (the pad's E / H times the patch's second moment
            of area, N m / rad) and extents (:mod:`drake_grasp.stability.object_tilt`); all
            zero for a finger without a patch. A patch does not depend on the other gripper, so
            these are those of any pair holding the pose in that arm.
        """
        if arm not in (0, 1):
            raise ValueError(f"arm must be 0 (left) or 1 (right), got {arm!r}")
        X_WG = validate_poses(X_WG, "X_WG", trailing_shape=(4, 4))
        m = len(X_WG)
        out = FingerTilt(np.zeros((m, 2, 2, 3)), np.zeros((m, 2, 2)), np.zeros((m, 2, 2, 2)))
        stiffness = [press.stiffness for press in self._pad_presses[arm]]
        for i in range(m):
            for finger, patch in enumerate(self._arm_patches(X_WG[i], arm)):
                moments = patch_moments(patch)
                out.u_W[i, finger] = moments.u_W
                # The moment about u_j resists a turn about u_j: the second moment across it.
                out.stiffness[i, finger] = stiffness[finger] * moments.second_moment[::-1]
                out.extent[i, finger] = moments.extent
        return out

    def object_tilt(self, X_WG: np.ndarray) -> ObjectTilt:
        """The object's tilt on the pads of dual-arm pairs, for ``force_closure(..., tilt=)``.

        Args:
            X_WG: (N, 2, 4, 4) or (2, 4, 4) poses of the left and right gripper frames in W.

        Returns:
            Each pair's four patches and the rotation the lift tolerates, from the grasp
            centres and the object's centre of mass
            (:func:`drake_grasp.stability.object_tilt.tolerated_rotation`).
        """
        X_WG = validate_poses(X_WG, "X_WG", trailing_shape=(2, 4, 4))
        left = self.finger_tilt(X_WG[:, 0], arm=0)
        right = self.finger_tilt(X_WG[:, 1], arm=1)
        index = np.repeat(np.arange(len(X_WG))[:, None], 2, axis=1)
        return ObjectTilt.of_pairs(left, right, index, self.tolerated_rotation(X_WG))

    def tolerated_rotation(self, X_WG: np.ndarray) -> np.ndarray:
        """(N,) the rotation of the object on the pads the lift tolerates for pairs X_WG
        (N, 2, 4, 4), rad (:func:`drake_grasp.stability.object_tilt.tolerated_rotation`)."""
        offsets = np.array([g.tcp_offset for g in self.grippers])
        p_WT = grasp_centers(np.asarray(X_WG, float), offsets)
        return tolerated_rotation(p_WT, np.asarray(self.obj.com, float))

    def _query(self, X_WG_left: np.ndarray, X_WG_right: np.ndarray) -> tuple[list[_ArmQuery], bool]:
        poses = (X_WG_left, X_WG_right)
        for instance, X_WG in zip(self._arms, poses, strict=True):
            self.plant.SetFreeBodyPose(self._plant_context, instance.base, RigidTransform(X_WG))
        query_object = self.scene_graph.get_query_output_port().Eval(self._scene_graph_context)
        surfaces, point_pairs = query_object.ComputeContactSurfacesWithFallback(
            HydroelasticContactRepresentation.kTriangle
        )
        crossing = [set(), set()]  # names of each arm's boxes crossed by the object's surface
        closing_surfaces = [None, None]
        gripper_collision = False
        pairs = [(s.id_M(), s.id_N(), s) for s in surfaces]
        # A gripper geometry without hydroelastic properties falls back to point contact, where
        # Drake uses the object's convex hull: a conservative answer, never a missed collision.
        pairs += [(p.id_A, p.id_B, None) for p in point_pairs]
        for id_a, id_b, surface in pairs:
            role_a, role_b = self._geometry_roles.get(id_a), self._geometry_roles.get(id_b)
            if role_a is None and role_b is None:
                continue
            if role_a is not None and role_b is not None:
                gripper_collision = True
                continue
            arm, name = role_a if role_a is not None else role_b
            if name == CLOSING_REGION_NAME:
                closing_surfaces[arm] = surface
            else:
                crossing[arm].add(name)
        arm_queries = []
        for arm, X_WG in enumerate(poses):
            inside = {
                name
                for name, p_GBo in self._box_centers_G[arm].items()
                if name not in crossing[arm]
                and self._object_contains(query_object, X_WG[:3, :3] @ p_GBo + X_WG[:3, 3])
            }
            colliding = crossing[arm] | inside
            pad_names = self._pad_names[arm]
            closing = None
            if closing_surfaces[arm] is not None:
                closing = self._closing_contact(closing_surfaces[arm], X_WG, arm)
            arm_queries.append(
                _ArmQuery(
                    closing=closing,
                    palm_collision=bool(colliding - pad_names),
                    finger_collision=bool(colliding & pad_names),
                )
            )
        return arm_queries, gripper_collision

    def _object_contains(self, query_object, p_WQ: np.ndarray) -> bool:
        low, high = self._object_bounds_W
        if np.any(p_WQ < low) or np.any(p_WQ > high):
            return False
        for result in query_object.ComputeSignedDistanceToPoint(p_WQ, 0.0):
            if result.id_G == self.object_geometry_id and result.distance < 0.0:
                return True
        return False

    def _closing_contact(self, surface, X_WG: np.ndarray, arm: int) -> ClosingContact:
        found = self._closing_patches(X_WG, arm)
        if found is None:
            # Drake's surface touches the region but no area of the mesh lies inside it (a
            # face flush with the region's boundary): the first-touch vertices of Drake's
            # surface, pushed along the closing axis.
            vertices_W = np.array(surface.tri_mesh_W().vertices())
            x_G = (vertices_W - X_WG[:3, 3]) @ X_WG[:3, 0]
            first = [int(np.argmax(x_G)), int(np.argmin(x_G))]
            return ClosingContact(
                p_WC=vertices_W[first],
                n_WC=np.stack([-X_WG[:3, 0], X_WG[:3, 0]]),
                width=float(x_G.max() - x_G.min()),
            )
        patches, width = found
        return ClosingContact(
            p_WC=np.stack([patch.p_WC for patch in patches]),
            n_WC=np.stack([patch.n_WC for patch in patches]),
            width=width,
        )

    def _pad_press(self, arm: int) -> tuple[PadPress, PadPress]:
        """How the pads of arm ``arm``'s fingers 1 and 2 press: the grip force of the SDF's finger
        joints, the hydroelastic modulus the SDF gives each pad, and the pad box's smallest half
        size (the depth over which Drake's compliant-box pressure rises to E)."""
        spec, inspector = self.grippers[arm], self.scene_graph.model_inspector()
        presses = []
        for pad in spec.finger_pads:
            properties = inspector.GetProximityProperties(self._gripper_geometry_ids[arm][pad.name])
            if not properties.HasProperty("hydroelastic", "hydroelastic_modulus"):
                raise ValueError(
                    f"gripper {spec.name!r}: pad {pad.name!r} has no hydroelastic modulus in "
                    f"{spec.sdf_path}; the contact model needs compliant hydroelastic pads"
                )
            presses.append(
                PadPress(
                    grip_force=float(spec.grip_force),
                    modulus=float(properties.GetProperty("hydroelastic", "hydroelastic_modulus")),
                    half_thickness=0.5 * float(np.min(pad.size)),
                )
            )
        return presses[0], presses[1]

    def _parked_poses(self) -> np.ndarray:
        parked = np.repeat(np.eye(4)[None], 2, axis=0)
        parked[0, :3, 3] = [PARKING_DISTANCE, 0.0, 0.0]
        parked[1, :3, 3] = [-PARKING_DISTANCE, 0.0, 0.0]
        return parked

    def _add_closing_region(self, instance: GripperInstance) -> GeometryId:
        spec = instance.spec
        properties = ProximityProperties()
        # Only the region's shape matters: the query reads the surface inside it, not pressure.
        AddCompliantHydroelasticProperties(
            resolution_hint=float(spec.closing_region_size.min()),
            hydroelastic_modulus=1.0e6,
            properties=properties,
        )
        return self.plant.RegisterCollisionGeometry(
            instance.base,
            RigidTransform(spec.closing_region_center_G),
            Box(*spec.closing_region_size),
            CLOSING_REGION_NAME,
            properties,
        )

    def _sweep_gripper_boxes(self, sweep: float) -> None:
        """Replaces each gripper box by its sweep along -z_G (a box translated along an axis of
        its own frame sweeps a longer box); only boxes whose z axis is parallel to z_G."""
        source_id = self.plant.get_source_id()
        for spec, ids in zip(self.grippers, self._gripper_geometry_ids, strict=True):
            for box in spec.boxes_open:
                R_GB = box.X_GB[:3, :3]
                if not np.allclose(np.abs(R_GB[:, 2]), [0.0, 0.0, 1.0], atol=1e-9):
                    raise ValueError(
                        f"gripper {spec.name!r}: box {box.name!r} is not aligned with z_G; "
                        "approach_sweep needs boxes whose z axis is the approach axis"
                    )
                geometry_id = ids[box.name]
                # The box hangs on its own body F (the palm on the base, a pad on its finger):
                # shift it in F by half the sweep along -z_G, R_FG = R_FB R_GB^T.
                X_FB = self.scene_graph.model_inspector().GetPoseInFrame(geometry_id)
                R_FG = X_FB.rotation().matrix() @ R_GB.T
                p_FB = X_FB.translation() - 0.5 * sweep * R_FG[:, 2]
                size = np.asarray(box.size, float) + [0.0, 0.0, sweep]
                # ChangeShape keeps the geometry's id, name and proximity properties (its
                # compliant hydroelastic mesh is rebuilt) but not the collision filters declared
                # before it (measured), so it runs before _filter_collisions.
                self.scene_graph.ChangeShape(
                    source_id, geometry_id, Box(*size), RigidTransform(X_FB.rotation(), p_FB)
                )

    def _filter_collisions(self) -> None:
        manager = self.scene_graph.collision_filter_manager()
        arm_sets = []
        for gripper_ids, closing_id in zip(
            self._gripper_geometry_ids, self._closing_region_ids, strict=True
        ):
            ids = [*gripper_ids.values(), closing_id]
            arm_sets.append(GeometrySet(ids))
            manager.Apply(CollisionFilterDeclaration().ExcludeWithin(GeometrySet(ids)))
        for arm, closing_id in enumerate(self._closing_region_ids):
            manager.Apply(
                CollisionFilterDeclaration().ExcludeBetween(
                    GeometrySet([closing_id]), arm_sets[1 - arm]
                )
            )

    def _open_fingers(self) -> None:
        for instance in self._arms:
            for joint_name in ("finger_1_joint", "finger_2_joint"):
                joint = self.plant.GetJointByName(joint_name, instance.model_instance)
                joint.set_translation(self._plant_context, instance.spec.finger_travel)
        self.plant.SetFreeBodyPose(self._plant_context, self.object_body, RigidTransform())

    def _classify_geometries(self) -> dict[GeometryId, tuple[int, str]]:
        roles = {}
        for arm, (gripper_ids, closing_id) in enumerate(
            zip(self._gripper_geometry_ids, self._closing_region_ids, strict=True)
        ):
            for name, geometry_id in gripper_ids.items():
                roles[geometry_id] = (arm, name)
            roles[closing_id] = (arm, CLOSING_REGION_NAME)
        return roles


def _store(results: Contacts, i: int, arm: int, query: _ArmQuery) -> None:
    results.palm_collision[i, arm] = query.palm_collision
    results.finger_collision[i, arm] = query.finger_collision
    if query.closing is not None:
        results.found[i, arm] = True
        results.points[i, 2 * arm : 2 * arm + 2] = query.closing.p_WC
        results.normals[i, 2 * arm : 2 * arm + 2] = query.closing.n_WC
        results.widths[i, arm] = query.closing.width


def _repeated_moves(move, X_WG: np.ndarray) -> np.ndarray:
    """X_WG (N, ...) after up to ``CENTRING_MOVES`` calls of ``move`` (poses -> moved poses),
    each on the poses the last one moved by more than ``CENTRING_STILL``."""
    X_WG = X_WG.copy()
    moving = np.arange(len(X_WG))
    for _ in range(CENTRING_MOVES):
        if not len(moving):
            break
        moved = move(X_WG[moving])
        shift = np.abs(moved - X_WG[moving]).reshape(len(moving), -1).max(1)
        X_WG[moving] = moved
        moving = moving[shift > CENTRING_STILL]
    return X_WG


def mid_plane_offsets(gripper: GripperSpec, X_WG: np.ndarray, p_WC: np.ndarray) -> np.ndarray:
    """(N,) m: how far the midpoint of each grasp's two contacts lies from the gripper's pads'
    mid-plane, along its closing axis x_G (positive towards finger 1).

    Args:
        gripper: the gripper (its closing region's centre in G gives the mid-plane, x_G = 0 for
            a symmetric one).
        X_WG: (N, 4, 4) poses of its frame G in W. p_WC: (N, 2, 3) its two contacts in W, m.
    """
    p_WM = 0.5 * (p_WC[:, 0] + p_WC[:, 1])
    along_x = np.einsum("ni,ni->n", p_WM - X_WG[:, :3, 3], X_WG[:, :3, 0])
    return along_x - gripper.closing_region_center_G[0]
