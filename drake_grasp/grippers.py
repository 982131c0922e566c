"""Parallel-jaw gripper specifications, read from the SDFormat models in ``models/sdf/``.

The SDF file is the one source of truth for a gripper (docs/design.md): its geometry, finger joint
limits and effort limits. This module parses the file with Drake and derives the few numbers the
rest of the toolkit needs (opening, grip force, fingertip depth, the collision boxes at the open
configuration and the closing region between the open pads). No gripper constant is written in
Python.

A gripper model must follow these conventions (the two shipped models do):

- link ``base`` carries the gripper frame G: origin at the base, +z the approach direction, +x the
  closing axis;
- prismatic joints ``finger_1_joint`` (finger at +x) and ``finger_2_joint`` (finger at -x) from
  ``base``, upper limit = travel of one finger, effort limit = grip force in N;
- collision geometries are boxes; the finger pads' names contain ``pad``;
- a frame ``tcp`` attached to ``base`` at the fingertip centre, on the +z axis.

A user adds a gripper by adding an SDF file that follows these conventions, either to
``models/sdf/`` or to a folder listed in the ``DRAKE_GRASP_MODEL_PATH`` environment variable
(``os.pathsep``-separated), and loads it by its file stem; or passes the file's path.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.geometry import Box, SceneGraph
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import PrismaticJoint

MODELS_DIRECTORY = Path(__file__).resolve().parents[1] / "models" / "sdf"
MODEL_PATH_ENVIRONMENT_VARIABLE = "DRAKE_GRASP_MODEL_PATH"
FINGER_JOINT_NAMES = ("finger_1_joint", "finger_2_joint")


@dataclass(frozen=True)
class GripperBox:
    """One collision box of a gripper at its open configuration.

    Attributes:
        name: geometry name in the SDF file (without the model scope).
        X_GB: (4, 4) pose of the box frame B (box centre) in the gripper frame G, metres.
        size: (3,) full edge lengths along B's x, y, z, metres.
        is_finger_pad: whether the geometry is a finger pad (its name contains ``pad``).
    """

    name: str
    X_GB: np.ndarray
    size: np.ndarray
    is_finger_pad: bool

    def corners_G(self) -> np.ndarray:
        """Returns the (8, 3) box corners in G, metres."""
        signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing="ij")).reshape(3, -1).T
        p_BC = 0.5 * signs * self.size
        return p_BC @ self.X_GB[:3, :3].T + self.X_GB[:3, 3]


@dataclass(frozen=True)
class GripperSpec:
    """What the toolkit needs to know of a parallel-jaw gripper, all derived from its SDF.

    Attributes:
        name: model name (the SDF file stem for shipped models).
        sdf_path: absolute path of the SDF file.
        max_width: distance between the inner pad faces when fully open, metres.
        grip_force: squeeze force between the jaws (the finger joints' effort limit), N.
        tcp_offset: depth of the fingertip centre along +z of G, metres.
        finger_travel: upper limit of each finger joint, metres.
        boxes_open: collision boxes at the fully open configuration, in G.
        closing_region_center_G: (3,) centre of the box swept by the pads' inner faces
            as the fingers close from fully open, in G, metres.
        closing_region_size: (3,) edge lengths of that box, metres (x spans ``max_width``).
    """

    name: str
    sdf_path: Path
    max_width: float
    grip_force: float
    tcp_offset: float
    finger_travel: float
    boxes_open: tuple[GripperBox, ...]
    closing_region_center_G: np.ndarray
    closing_region_size: np.ndarray

    def __repr__(self) -> str:
        # Short: the dataclass default would print every collision box and array.
        return (
            f"GripperSpec({self.name!r}, max_width={self.max_width:.4g} m, "
            f"grip_force={self.grip_force:.4g} N, tcp_offset={self.tcp_offset:.4g} m)"
        )

    @property
    def finger_pads(self) -> tuple[GripperBox, GripperBox]:
        """The two finger pad boxes at the open configuration, (finger 1 at +x, finger 2 at -x)."""
        pads = sorted((b for b in self.boxes_open if b.is_finger_pad), key=lambda b: -b.X_GB[0, 3])
        return pads[0], pads[-1]


def model_search_directories() -> list[Path]:
    """Returns the folders searched for gripper SDF files, in order."""
    extra = os.environ.get(MODEL_PATH_ENVIRONMENT_VARIABLE, "")
    return [Path(p) for p in extra.split(os.pathsep) if p] + [MODELS_DIRECTORY]


def available_grippers() -> list[str]:
    """Returns the names of the grippers that ``load_gripper`` finds by name."""
    names = {p.stem for d in model_search_directories() if d.is_dir() for p in d.glob("*.sdf")}
    return sorted(names)


def resolve_gripper_path(name_or_path: str | os.PathLike) -> Path:
    """Finds the SDF file of a gripper given by name or by path.

    Raises:
        FileNotFoundError: naming the gripper and the known names.
    """
    candidate = Path(name_or_path)
    if candidate.suffix == ".sdf":
        if not candidate.is_file():
            raise FileNotFoundError(f"gripper model file '{candidate}' does not exist")
        return candidate.resolve()
    for directory in model_search_directories():
        path = directory / f"{name_or_path}.sdf"
        if path.is_file():
            return path.resolve()
    raise FileNotFoundError(
        f"unknown gripper '{name_or_path}'; known grippers: {', '.join(available_grippers())} "
        f"(or pass the path of an .sdf file)"
    )


def load_gripper(name_or_path: str | os.PathLike) -> GripperSpec:
    """Reads a gripper's specification from its SDFormat model.

    Args:
        name_or_path: a gripper name (``"panda_hand"``, ``"robotiq_2f85"``, or the stem of an
            SDF file in a folder of ``DRAKE_GRASP_MODEL_PATH``), or the path of an ``.sdf`` file.

    Returns:
        The gripper's specification, in its gripper frame G.

    Raises:
        FileNotFoundError: the gripper is unknown or its file is missing.
        ValueError: the model does not follow the conventions of this module (the message names
            the file and what is missing).
    """
    sdf_path = resolve_gripper_path(name_or_path)
    plant = MultibodyPlant(time_step=0.0)
    scene_graph = SceneGraph()
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    try:
        (model_instance,) = Parser(plant, scene_graph).AddModels(str(sdf_path))
    except Exception as error:  # Drake raises RuntimeError/ValueError with its own parse message.
        raise ValueError(f"gripper model '{sdf_path}' could not be parsed: {error}") from error
    plant.Finalize()

    def require(condition: bool, problem: str) -> None:
        if not condition:
            raise ValueError(f"gripper model '{sdf_path}': {problem}")

    require(plant.HasBodyNamed("base", model_instance), "no link named 'base' (frame G)")
    require(plant.HasFrameNamed("tcp", model_instance), "no frame named 'tcp'")
    for joint_name in FINGER_JOINT_NAMES:
        require(plant.HasJointNamed(joint_name, model_instance), f"no joint named '{joint_name}'")
    joints = [plant.GetJointByName(n, model_instance) for n in FINGER_JOINT_NAMES]
    require(all(isinstance(j, PrismaticJoint) for j in joints), "finger joints must be prismatic")
    travels = [float(j.position_upper_limits()[0]) for j in joints]
    require(all(np.isfinite(t) and t > 0 for t in travels), "finger joints need an upper limit")
    require(abs(travels[0] - travels[1]) < 1e-9, "the two finger joints must travel equally")
    effort_by_joint = {
        plant.get_joint_actuator(i).joint().name(): plant.get_joint_actuator(i).effort_limit()
        for i in plant.GetJointActuatorIndices(model_instance)
    }
    efforts = [float(effort_by_joint.get(n, 0.0)) for n in FINGER_JOINT_NAMES]
    require(all(np.isfinite(e) and e > 0 for e in efforts), "finger joints need an effort limit")

    base = plant.GetBodyByName("base", model_instance)
    X_BaseTcp = plant.GetFrameByName("tcp", model_instance).CalcPoseInBodyFrame(
        plant.CreateDefaultContext()
    )
    p_GTcp = X_BaseTcp.translation()
    require(np.allclose(p_GTcp[:2], 0.0, atol=1e-9), "frame 'tcp' must lie on the +z axis of G")

    context = plant.CreateDefaultContext()
    for joint, travel in zip(joints, travels, strict=True):
        joint.set_translation(context, travel)
    boxes = _collision_boxes_in_gripper_frame(plant, scene_graph, context, base, sdf_path)
    pads = [b for b in boxes if b.is_finger_pad]
    require(len(pads) == 2, f"expected 2 collision geometries named '*pad*', found {len(pads)}")
    center, size = _closing_region(pads)
    max_width = float(size[0])
    require(
        abs(max_width - 2 * travels[0]) < 1e-6,
        f"pads' inner faces are {max_width:.4f} m apart when open but the joints travel "
        f"2 x {travels[0]:.4f} m: place the pads so that they meet at x = 0 when q = 0",
    )
    return GripperSpec(
        name=plant.GetModelInstanceName(model_instance),
        sdf_path=sdf_path,
        max_width=max_width,
        grip_force=min(efforts),
        tcp_offset=float(p_GTcp[2]),
        finger_travel=travels[0],
        boxes_open=tuple(boxes),
        closing_region_center_G=center,
        closing_region_size=size,
    )


def _collision_boxes_in_gripper_frame(plant, scene_graph, context, base, sdf_path) -> list:
    inspector = scene_graph.model_inspector()
    boxes = []
    for body_index in plant.GetBodyIndices(base.model_instance()):
        body = plant.get_body(body_index)
        X_GBody = plant.CalcRelativeTransform(context, base.body_frame(), body.body_frame())
        for geometry_id in plant.GetCollisionGeometriesForBody(body):
            shape = inspector.GetShape(geometry_id)
            name = inspector.GetName(geometry_id).split("::")[-1]
            if not isinstance(shape, Box):
                raise ValueError(
                    f"gripper model '{sdf_path}': collision geometry '{name}' is a "
                    f"{type(shape).__name__}; only boxes are supported"
                )
            X_GB = X_GBody @ inspector.GetPoseInFrame(geometry_id)
            boxes.append(
                GripperBox(
                    name=name,
                    X_GB=X_GB.GetAsMatrix4(),
                    size=np.array([shape.width(), shape.depth(), shape.height()]),
                    is_finger_pad="pad" in name,
                )
            )
    return boxes


def _closing_region(pads: list[GripperBox]) -> tuple[np.ndarray, np.ndarray]:
    """The box between the inner faces of the two open pads, over their common y-z extent."""
    lows = [b.corners_G().min(axis=0) for b in pads]
    highs = [b.corners_G().max(axis=0) for b in pads]
    by_x = np.argsort([b.X_GB[0, 3] for b in pads])
    inner_negative_x = highs[by_x[0]][0]
    inner_positive_x = lows[by_x[1]][0]
    low = np.maximum(lows[0], lows[1])
    high = np.minimum(highs[0], highs[1])
    low[0], high[0] = inner_negative_x, inner_positive_x
    return 0.5 * (low + high), high - low
