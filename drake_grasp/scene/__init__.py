"""The Drake grasp scene and its exact contact queries."""

from typing import TYPE_CHECKING

from drake_grasp.lazy_exports import lazy_exports

# Imported on first use: the lift simulation builds its bodies with scene.scene_builder, and a
# lift worker should not import the contact queries' trimesh and scipy for that.
__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "Contacts": "drake_grasp.scene.contacts",
        "GraspScene": "drake_grasp.scene.grasp_scene",
        "SceneConfig": "drake_grasp.scene.grasp_scene",
    },
)

if TYPE_CHECKING:
    from drake_grasp.scene.contacts import Contacts
    from drake_grasp.scene.grasp_scene import GraspScene, SceneConfig

__all__ = ["Contacts", "GraspScene", "SceneConfig"]
