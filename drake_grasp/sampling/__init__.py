"""Single-arm grasp candidates on an object's surface."""

from drake_grasp.sampling.antipodal import antipodal_candidate_poses

__all__ = ["antipodal_candidate_poses"]
