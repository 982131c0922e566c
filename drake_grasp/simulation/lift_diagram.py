"""Builds the Drake diagram of the lift simulation: the object, two floating grippers, their mounts.

The object and the grippers enter the plant through the scene builders that the contact queries
use (``drake_grasp.scene.scene_builder``): the object is a free body with its mass properties and
its true mesh as a rigid hydroelastic geometry; the grippers' pads and palms are compliant
hydroelastic; every gripper geometry has the object's friction coefficient, so the harmonic mean
that Drake takes for a contact pair is exactly the object's mu, the mu of the stability analysis.
The query-only closing regions of ``GraspScene`` are not added.

Each gripper floats on a *mount*: six single-axis joints from the world to the gripper base
(prismatic along W's x, y, z, then revolute about G's x, y, z), each with an actuator under
SAP's implicit PD control, as the ``manipulation`` course floats its grippers. The joints'
frames are context parameters: the prismatic chain starts at a frame placed at p_WG and the
revolute chain at a frame rotated by R_WG, so the all-zero mount configuration is the grasp pose
X_WG of the episode. The mount's reference is then the same for every episode (zero, plus the
lift straight up in W, plus an optional shake), and the revolute joints only ever see small
angles, far from the gimbal lock of a roll-pitch-yaw chain.

The fingers are PD controlled with zero stiffness: they close at the finger joint's velocity
limit from the SDF, and a finger that is blocked pushes with its effort limit from the SDF, the
grip force (SAP clamps the PD output to the effort limit).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import (
    CollisionFilterDeclaration,
    GeometryId,
    GeometrySet,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Role,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    JointActuator,
    ModelInstanceIndex,
    PdControllerGains,
    PrismaticJoint,
    PrismaticJoint_,
    RevoluteJoint,
    RigidBody,
    SpatialInertia,
)
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from drake_grasp.grippers import FINGER_JOINT_NAMES, GripperSpec
from drake_grasp.scene.scene_builder import (
    ARM_NAMES,
    add_gripper,
    add_object,
    collision_geometry_ids_by_name,
)
from drake_grasp.simulation.lift_protocol import LiftConfig

# Mass (kg) and radius (m) of the five massless-in-spirit links of a mount chain; small against
# the gripper (0.7-0.9 kg) so that the mount adds little inertia, non-zero so that every body of
# the tree has mass.
MOUNT_LINK_MASS = 1.0e-3
MOUNT_LINK_RADIUS = 1.0e-2
MOUNT_AXES = ("x", "y", "z")
NUM_MOUNT_JOINTS = 6


@dataclass(frozen=True)
class ArmHandles:
    """One gripper of the lift diagram and its mount.

    Attributes:
        spec: the gripper.
        gripper_instance: the gripper's model instance (scope ``<arm>``).
        mount_instance: the model instance of its six mount joints (``<arm>_mount``).
        base: the gripper's base body (frame G).
        origin_frame: frame on W whose pose, a context parameter, is the translation p_WG.
        rotation_frame: frame on the last prismatic link whose pose is the rotation R_WG.
        finger_joints: (finger 1, finger 2) prismatic joints.
        pad_geometry_ids: (finger 1 pad, finger 2 pad) collision geometries.
        geometry_ids: all of the gripper's collision geometries.
    """

    spec: GripperSpec
    gripper_instance: ModelInstanceIndex
    mount_instance: ModelInstanceIndex
    base: RigidBody
    origin_frame: FixedOffsetFrame
    rotation_frame: FixedOffsetFrame
    finger_joints: tuple[PrismaticJoint, PrismaticJoint]
    pad_geometry_ids: tuple[GeometryId, GeometryId]
    geometry_ids: frozenset

    @property
    def closing_speed(self) -> float:
        """The finger joints' velocity limit from the SDF, m/s."""
        return float(self.finger_joints[0].velocity_upper_limits()[0])


@dataclass(frozen=True)
class LiftDiagram:
    """The built lift diagram and handles into it.

    Attributes:
        diagram: the finished Diagram.
        plant, scene_graph: its plant and SceneGraph.
        object_body: the object's free body (frame O = W at the zero pose).
        object_geometry_id: the object's collision geometry.
        arms: the (left, right) grippers.
        reference: the TrajectorySource giving both mounts' desired state.
        visualizer: the MeshcatVisualizer, when one was requested.
    """

    diagram: Diagram
    plant: MultibodyPlant
    scene_graph: object
    object_body: RigidBody
    object_geometry_id: GeometryId
    arms: tuple[ArmHandles, ArmHandles]
    reference: TrajectorySource
    visualizer: MeshcatVisualizer | None = None


def build_lift_diagram(
    obj,
    grippers: tuple[GripperSpec, GripperSpec],
    config: LiftConfig,
    *,
    meshcat: Meshcat | None = None,
) -> LiftDiagram:
    """Builds the lift simulation's diagram for one object and a (left, right) gripper pair.

    Args:
        obj: the object (``GraspObject``): mesh in W, mass, com, inertia, friction.
        grippers: the (left, right) gripper specs.
        config: the lift protocol (plant settings, gains, reference trajectory).
        meshcat: if given, a MeshcatVisualizer of the illustration geometry is added.

    Returns:
        The finished diagram with handles; build it once and reuse it for many episodes.
    """
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(config.plant, builder)
    object_body, object_geometry_id = add_object(plant, obj)
    arms = []
    for spec, arm in zip(grippers, ARM_NAMES, strict=True):
        instance = add_gripper(plant, scene_graph, spec, arm, friction=float(obj.friction))
        origin_frame, rotation_frame, mount_instance = _add_mount(plant, instance.base, arm, config)
        geometry_ids = collision_geometry_ids_by_name(plant, scene_graph, instance.model_instance)
        pads = [geometry_ids[pad.name] for pad in spec.finger_pads]
        # The gripper's own geometries never touch each other in a grasp (fingers stop at q = 0).
        scene_graph.collision_filter_manager().Apply(
            CollisionFilterDeclaration().ExcludeWithin(GeometrySet(list(geometry_ids.values())))
        )
        finger_joints = tuple(
            plant.GetJointByName(name, instance.model_instance) for name in FINGER_JOINT_NAMES
        )
        arms.append(
            ArmHandles(
                spec=spec,
                gripper_instance=instance.model_instance,
                mount_instance=mount_instance,
                base=instance.base,
                origin_frame=origin_frame,
                rotation_frame=rotation_frame,
                finger_joints=finger_joints,
                pad_geometry_ids=(pads[0], pads[1]),
                geometry_ids=frozenset(geometry_ids.values()),
            )
        )
    for arm in arms:
        _set_finger_gains(plant, arm, config)
    plant.Finalize()

    reference = builder.AddSystem(
        TrajectorySource(
            mount_reference_trajectory(config),
            output_derivative_order=1,
            zero_derivatives_beyond_limits=True,
        )
    )
    reference.set_name("mount_reference")
    for arm in arms:
        builder.Connect(
            reference.get_output_port(), plant.get_desired_state_input_port(arm.mount_instance)
        )
    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration)
        )
    diagram = builder.Build()
    return LiftDiagram(
        diagram=diagram,
        plant=plant,
        scene_graph=scene_graph,
        object_body=object_body,
        object_geometry_id=object_geometry_id,
        arms=(arms[0], arms[1]),
        reference=reference,
        visualizer=visualizer,
    )


def mount_reference_trajectory(
    config: LiftConfig, shake_axis_W: np.ndarray | None = None
) -> PiecewisePolynomial:
    """The mount joints' reference: still, the lift, the hold (and disturbances), the shake.

    The six rows are the mount joints (x, y, z translations in W, m; rotations about G's axes,
    rad). Segments are cubic Hermite with the exact velocity at the knots, so the lift is a
    smooth step with zero velocity at both ends.

    Args:
        config: the protocol.
        shake_axis_W: (3,) unit axis of the shake, required when ``config.shake`` is set.
    """
    ramp, accel = config.lift_ramp_duration, config.lift_acceleration
    speed, ramp_height = accel * ramp, 0.5 * accel * ramp**2
    t0, t3 = config.lift_start, config.hold_start
    # Trapezoidal speed: constant acceleration, cruise, constant deceleration. Cubic Hermite
    # segments with the exact position and speed at the knots reproduce it exactly.
    times = [0.0, t0, t0 + ramp, t3 - ramp, t3, t3 + config.hold_duration]
    heights = [
        0.0,
        0.0,
        ramp_height,
        config.lift_height - ramp_height,
        config.lift_height,
        config.lift_height,
    ]
    speeds = [0.0, 0.0, speed, speed, 0.0, 0.0]
    if t3 - ramp <= t0 + ramp + 1e-12:  # triangular profile: no cruise
        del times[3], heights[3], speeds[3]
    q = [np.zeros(NUM_MOUNT_JOINTS) for _ in times]
    v = [np.zeros(NUM_MOUNT_JOINTS) for _ in times]
    for qi, vi, height, rate in zip(q, v, heights, speeds, strict=True):
        qi[2], vi[2] = height, rate
    if config.shake_start > times[-1] + 1e-12:  # still while the disturbances act
        times.append(config.shake_start)
        q.append(q[-1].copy())
        v.append(np.zeros(NUM_MOUNT_JOINTS))
    hold_end = times[-1]
    if config.shake is not None:
        shake = config.shake
        axis = np.asarray(shake_axis_W, dtype=float)
        knots_per_cycle = 16
        count = max(int(np.ceil(shake.duration * shake.frequency * knots_per_cycle)), 2)
        omega = 2.0 * np.pi * shake.frequency
        for t in np.linspace(0.0, shake.duration, count + 1)[1:]:
            envelope = 1.0 if t < shake.duration else 0.0
            qi, vi = np.zeros(NUM_MOUNT_JOINTS), np.zeros(NUM_MOUNT_JOINTS)
            qi[:3] = axis * shake.amplitude * np.sin(omega * t) * envelope
            vi[:3] = axis * shake.amplitude * omega * np.cos(omega * t) * envelope
            qi[2] += config.lift_height
            times.append(hold_end + t)
            q.append(qi)
            v.append(vi)
    # One more knot so that the trajectory is constant after the episode.
    times.append(times[-1] + 1.0)
    q.append(q[-1].copy())
    v.append(np.zeros(NUM_MOUNT_JOINTS))
    return PiecewisePolynomial.CubicHermite(np.array(times), np.array(q).T, np.array(v).T)


def _add_mount(
    plant: MultibodyPlant, base: RigidBody, arm: str, config: LiftConfig
) -> tuple[FixedOffsetFrame, FixedOffsetFrame, ModelInstanceIndex]:
    mount_instance = plant.AddModelInstance(f"{arm}_mount")
    link_inertia = SpatialInertia.SolidSphereWithMass(MOUNT_LINK_MASS, MOUNT_LINK_RADIUS)
    links = [
        plant.AddRigidBody(f"{arm}_mount_link_{k}", mount_instance, link_inertia)
        for k in range(NUM_MOUNT_JOINTS)
    ]
    origin_frame = plant.AddFrame(
        FixedOffsetFrame(f"{arm}_mount_origin", plant.world_frame(), RigidTransform())
    )
    rotation_frame = plant.AddFrame(
        FixedOffsetFrame(f"{arm}_mount_rotation", links[2].body_frame(), RigidTransform())
    )
    gains = config.gains
    parents = [
        origin_frame,
        links[0].body_frame(),
        links[1].body_frame(),
        rotation_frame,
        links[3].body_frame(),
        links[4].body_frame(),
    ]
    for k, parent in enumerate(parents):
        axis = np.eye(3)[k % 3]
        name = f"{arm}_mount_{'prismatic' if k < 3 else 'revolute'}_{MOUNT_AXES[k % 3]}"
        if k < 3:
            joint = PrismaticJoint(name, parent, links[k].body_frame(), axis)
            pd = PdControllerGains(p=gains.translation_stiffness, d=gains.translation_damping)
        else:
            joint = RevoluteJoint(name, parent, links[k].body_frame(), axis)
            pd = PdControllerGains(p=gains.rotation_stiffness, d=gains.rotation_damping)
        joint = plant.AddJoint(joint)
        actuator: JointActuator = plant.AddJointActuator(f"{name}_actuator", joint)
        actuator.set_controller_gains(pd)
    plant.WeldFrames(links[-1].body_frame(), base.body_frame(), RigidTransform())
    return origin_frame, rotation_frame, mount_instance


def _set_finger_gains(plant: MultibodyPlant, arm: ArmHandles, config: LiftConfig) -> None:
    for joint in arm.finger_joints:
        actuator = _actuator_of(plant, joint)
        damping = config.closing_force_margin * actuator.effort_limit() / arm.closing_speed
        actuator.set_controller_gains(PdControllerGains(p=0.0, d=damping))


def _actuator_of(plant: MultibodyPlant, joint: PrismaticJoint_) -> JointActuator:
    # Drake's SDF parser names a joint's actuator after the joint.
    if not plant.HasJointActuatorNamed(joint.name(), joint.model_instance()):
        raise ValueError(f"finger joint '{joint.name()}' has no actuator in its SDF model")
    return plant.GetJointActuatorByName(joint.name(), joint.model_instance())
