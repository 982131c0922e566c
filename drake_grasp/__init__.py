"""drake-grasp: physically stable dual-arm grasping on Drake.

The public API (DESIGN.md)::

    import drake_grasp as dg
    obj = dg.load_object("bucket", seed=0)
    grip = dg.load_gripper("panda_hand")
    scene = dg.GraspScene(obj, grippers=(grip, grip))
    c = scene.contacts(X_WG)            # X_WG: (N, 2, 4, 4)
"""

from drake_grasp.grippers import GripperSpec, available_grippers, load_gripper
from drake_grasp.objects import GraspObject, MeshError, load_object
from drake_grasp.scene import Contacts, GraspScene, SceneConfig

__version__ = "0.1.0"

__all__ = [
    "Contacts",
    "GraspObject",
    "GraspScene",
    "GripperSpec",
    "MeshError",
    "SceneConfig",
    "available_grippers",
    "load_gripper",
    "load_object",
]
