"""The Drake grasp scene and its exact contact queries."""

from drake_grasp.scene.contacts import Contacts
from drake_grasp.scene.grasp_scene import GraspScene, SceneConfig

__all__ = ["Contacts", "GraspScene", "SceneConfig"]
