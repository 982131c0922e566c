"""Adds the object and the grippers of a grasp scene to a MultibodyPlant.

These builders are shared by every diagram that holds an object and two grippers (the contact
query scene, the lift simulation): one place decides how the object's mass properties, its true
mesh and the friction of every contact pair enter Drake.

The object enters as an :class:`ObjectBody`, the plain value of what its Drake body is built
from (the mesh as OBJ text, the mass properties, the friction). It is what lift tasks carry to
worker processes, so that a worker builds its diagram without importing trimesh.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from pydrake.common import MemoryFile
from pydrake.geometry import (
    AddRigidHydroelasticProperties,
    GeometryId,
    InMemoryMesh,
    Mesh,
    ProximityProperties,
    Role,
    RoleAssign,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import (
    ModelInstanceIndex,
    RigidBody,
    RotationalInertia,
    SpatialInertia,
)

from drake_grasp.grippers import GripperSpec

if TYPE_CHECKING:
    from drake_grasp.objects import GraspObject

ARM_NAMES = ("left", "right")


@dataclass(frozen=True)
class ObjectBody:
    """What the object's Drake body is built from: a picklable value without trimesh.

    Attributes:
        name: the object's name (model instance and body names derive from it).
        mesh_obj: the true triangle mesh in W (m) as Wavefront OBJ text, exactly as trimesh
            exports the object's mesh.
        mesh_hash: the object's ``mesh_hash`` (identifies the geometry for diagram caches).
        mass: kg.
        com: (3,) p_WBcm, centre of mass in W, m.
        inertia: (3, 3) I_BBcm_W, rotational inertia about the centre of mass in W, kg m^2.
        friction: Coulomb coefficient mu of the surface.
    """

    name: str
    mesh_obj: str
    mesh_hash: str
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    friction: float

    @staticmethod
    def of(obj: GraspObject | ObjectBody) -> ObjectBody:
        """The body of a ``GraspObject`` (an ``ObjectBody`` is returned as it is)."""
        if isinstance(obj, ObjectBody):
            return obj
        return ObjectBody(
            name=str(obj.name),
            mesh_obj=obj.mesh.export(
                file_type="obj", include_normals=False, include_color=False, include_texture=False
            ),
            mesh_hash=str(obj.mesh_hash),
            mass=float(obj.mass),
            com=np.asarray(obj.com, dtype=float),
            inertia=np.asarray(obj.inertia, dtype=float),
            friction=float(obj.friction),
        )


@dataclass(frozen=True)
class GripperInstance:
    """One gripper added to a plant.

    Attributes:
        spec: the gripper's specification.
        model_instance: its model instance in the plant (scoped name ``<arm>::<model>``).
        base: the body whose frame is the gripper frame G.
    """

    spec: GripperSpec
    model_instance: ModelInstanceIndex
    base: RigidBody


def collision_geometry_ids_by_name(
    plant: MultibodyPlant, scene_graph: SceneGraph, model_instance: ModelInstanceIndex
) -> dict[str, GeometryId]:
    """Returns a model instance's proximity geometries keyed by their unscoped names.

    The ids are copied out of SceneGraph's inspector: the ids that
    ``MultibodyPlant.GetCollisionGeometriesForBody`` returns refer into a vector that later
    registrations on the same body reallocate.
    """
    inspector = scene_graph.model_inspector()
    ids = {}
    for body_index in plant.GetBodyIndices(model_instance):
        frame_id = plant.GetBodyFrameIdOrThrow(body_index)
        for geometry_id in inspector.GetGeometries(frame_id, Role.kProximity):
            ids[inspector.GetName(geometry_id).split("::")[-1]] = geometry_id
    return ids


def add_object(
    plant: MultibodyPlant, obj: GraspObject | ObjectBody, *, name: str = "object"
) -> tuple[RigidBody, GeometryId]:
    """Adds the object as a free body whose frame coincides with W at the zero pose.

    The body carries the object's mass, centre of mass and central inertia (all given in W, so in
    the body frame at the zero pose) and one collision geometry: the true, possibly non-convex
    mesh as a rigid hydroelastic shape, with the object's Coulomb friction.

    Args:
        plant: a plant that is not finalized, registered with a SceneGraph.
        obj: a ``GraspObject`` (mesh in W, mass kg, com m, inertia kg m^2 about the com,
            friction), or its ``ObjectBody``.
        name: model instance and body name.

    Returns:
        The object's body and its collision geometry id.
    """
    obj = ObjectBody.of(obj)
    model_instance = plant.AddModelInstance(name)
    inertia = np.asarray(obj.inertia, dtype=float)
    I_BBcm_B = RotationalInertia(
        inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]
    )
    M_BBo_B = SpatialInertia.MakeFromCentralInertia(
        float(obj.mass), np.asarray(obj.com, dtype=float), I_BBcm_B
    )
    body = plant.AddRigidBody(name, model_instance, M_BBo_B)
    shape = Mesh(InMemoryMesh(mesh_file=MemoryFile(obj.mesh_obj, ".obj", f"{name}.obj")))
    properties = ProximityProperties()
    # The resolution hint is unused for a rigid mesh (its triangles are used as they are).
    AddRigidHydroelasticProperties(0.01, properties)
    properties.AddProperty(
        "material", "coulomb_friction", CoulombFriction(float(obj.friction), float(obj.friction))
    )
    geometry_id = plant.RegisterCollisionGeometry(
        body, RigidTransform(), shape, f"{name}_collision", properties
    )
    plant.RegisterVisualGeometry(
        body, RigidTransform(), shape, f"{name}_visual", [0.8, 0.6, 0.3, 1.0]
    )
    return body, geometry_id


def add_gripper(
    plant: MultibodyPlant,
    scene_graph: SceneGraph,
    spec: GripperSpec,
    arm: str,
    *,
    friction: float,
) -> GripperInstance:
    """Parses a gripper's SDF into the plant under the scope ``arm`` (``left`` or ``right``).

    Every collision geometry of the gripper gets Coulomb friction ``friction``. Drake combines the
    coefficients of a contact pair by their harmonic mean, so giving the gripper the object's
    coefficient makes the pair's coefficient exactly the object's mu, the mu of the stability
    analysis.

    Args:
        plant: a plant that is not finalized, registered with ``scene_graph``.
        scene_graph: the plant's SceneGraph.
        spec: the gripper to add.
        arm: scope name of the model instance.
        friction: Coulomb friction coefficient for all gripper geometries.
    """
    (model_instance,) = Parser(plant, arm).AddModels(str(spec.sdf_path))
    base = plant.GetBodyByName("base", model_instance)
    inspector = scene_graph.model_inspector()
    source_id = plant.get_source_id()
    for geometry_id in collision_geometry_ids_by_name(plant, scene_graph, model_instance).values():
        properties = ProximityProperties(inspector.GetProximityProperties(geometry_id))
        properties.UpdateProperty(
            "material", "coulomb_friction", CoulombFriction(friction, friction)
        )
        scene_graph.AssignRole(source_id, geometry_id, properties, RoleAssign.kReplace)
    return GripperInstance(spec, model_instance, base)
