"""Torch learners trained on drake-grasp's labels: SE(3) and SE(3)xSE(3) diffusion, CGDF, DAGDiff.

Their samples go back through ``drake_grasp``'s evaluator. The learners arrive with their own
issue; this package is part of the distribution from the start so that the layout of DESIGN.md
holds.
"""
