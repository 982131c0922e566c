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

from typing import TYPE_CHECKING

from drake_grasp.lazy_exports import lazy_exports

__version__ = "0.1.0"

# Imported on first use (drake_grasp.lazy_exports): a lift worker that re-imports a script
# starting with `import drake_grasp as dg` then loads only what the lift needs.
_EXPORTS = {
    "GripperSpec": "drake_grasp.grippers",
    "available_grippers": "drake_grasp.grippers",
    "load_gripper": "drake_grasp.grippers",
    "GraspObject": "drake_grasp.objects",
    "MeshError": "drake_grasp.objects",
    "load_object": "drake_grasp.objects",
    "Contacts": "drake_grasp.scene",
    "GraspScene": "drake_grasp.scene",
    "SceneConfig": "drake_grasp.scene",
    "LiftConfig": "drake_grasp.simulation",
    "LiftResult": "drake_grasp.simulation",
    "simulate_lift": "drake_grasp.simulation",
    **{
        name: "drake_grasp.stability"
        for name in (
            "PRESETS",
            "ForceClosureResult",
            "StabilityPreset",
            "ferrari_canny",
            "force_closure",
            "grasp_matrix",
            "grasp_matrix_rank",
            "grasp_quality_volume",
            "min_singular_value",
            "robust_margin",
        )
    },
}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

if TYPE_CHECKING:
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
