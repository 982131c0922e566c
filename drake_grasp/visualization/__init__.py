"""Pictures of objects and grasps."""

from drake_grasp.visualization.grasp_pictures import render_grasp_pairs

__all__ = ["render_grasp_pairs"]
