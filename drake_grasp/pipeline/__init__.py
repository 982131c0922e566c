"""The data set pipeline: jobs, one object's build, labelling, and the pool / Ray runner."""

from drake_grasp.pipeline.build_object import ObjectResult, build_object
from drake_grasp.pipeline.jobs import BuildConfig, ObjectJob, library_jobs, mesh_jobs
from drake_grasp.pipeline.labelling import (
    ALL_METRICS,
    RESIDUAL_MODES,
    LabelConfig,
    LabelledPairs,
    grip_capacity,
    label_pairs,
)
from drake_grasp.pipeline.runner import is_finished, remove_partial_files, run_jobs

__all__ = [
    "ALL_METRICS",
    "RESIDUAL_MODES",
    "BuildConfig",
    "LabelConfig",
    "LabelledPairs",
    "ObjectJob",
    "ObjectResult",
    "build_object",
    "grip_capacity",
    "is_finished",
    "label_pairs",
    "library_jobs",
    "mesh_jobs",
    "remove_partial_files",
    "run_jobs",
]
