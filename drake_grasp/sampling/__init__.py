"""Single-arm grasps on an object's surface: antipodal candidates, prefilter, pruning, sampler."""

from drake_grasp.sampling.antipodal import (
    AntipodalCandidates,
    antipodal_candidate_poses,
    antipodal_candidates,
)
from drake_grasp.sampling.pruning import grasp_centers, grasp_distance, prune_near_duplicates
from drake_grasp.sampling.single_arm import SamplingConfig, SingleGrasps, sample_single_grasps

__all__ = [
    "AntipodalCandidates",
    "SamplingConfig",
    "SingleGrasps",
    "antipodal_candidate_poses",
    "antipodal_candidates",
    "grasp_centers",
    "grasp_distance",
    "prune_near_duplicates",
    "sample_single_grasps",
]
