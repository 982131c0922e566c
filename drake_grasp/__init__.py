"""drake-grasp: physically stable dual-arm grasping on Drake.

The public API (docs/design.md)::

    import drake_grasp as dg
    obj = dg.load_object("bucket", seed=0)
    grip = dg.load_gripper("panda_hand")
    scene = dg.GraspScene(obj, grippers=(grip, grip))
    c = scene.contacts(X_WG)            # X_WG: (N, 2, 4, 4)
    fc = dg.force_closure(c.points, c.normals, obj, preset="dg16m")
    sim = dg.simulate_lift(scene, X_WG) # sim.success, sim.displacement, sim.reason
"""

from drake_grasp.grippers import GripperSpec, available_grippers, load_gripper
from drake_grasp.objects import GraspObject, MeshError, load_object
from drake_grasp.scene import Contacts, GraspScene, SceneConfig
from drake_grasp.simulation import LiftConfig, LiftResult, simulate_lift
from drake_grasp.stability import (
    PRESETS,
    ForceClosureResult,
    StabilityPreset,
    ferrari_canny,
    force_closure,
    grasp_matrix,
    grasp_matrix_rank,
    grasp_quality_volume,
    min_singular_value,
    robust_margin,
)

__version__ = "0.1.0"

__all__ = [
    "PRESETS",
    "Contacts",
    "ForceClosureResult",
    "GraspObject",
    "GraspScene",
    "GripperSpec",
    "LiftConfig",
    "LiftResult",
    "MeshError",
    "SceneConfig",
    "StabilityPreset",
    "available_grippers",
    "ferrari_canny",
    "force_closure",
    "grasp_matrix",
    "grasp_matrix_rank",
    "grasp_quality_volume",
    "load_gripper",
    "load_object",
    "min_singular_value",
    "robust_margin",
    "simulate_lift",
]
