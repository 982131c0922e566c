"""Support for tests and benchmarks of drake-grasp: synthetic dual-arm contact sets.

Public and documented so that the test suite, the benchmarks and a contributor's own checks
share one source of contact sets; nothing in the pipeline depends on it. See
:mod:`drake_grasp.testing.contact_sets`.
"""

from drake_grasp.testing.contact_sets import (
    NotEnoughGraspsError,
    SyntheticObject,
    library_like_objects,
    sample_antipodal_grasps,
    sample_antipodal_pairs,
    sample_library_pairs,
    validation_objects,
)

__all__ = [
    "NotEnoughGraspsError",
    "SyntheticObject",
    "library_like_objects",
    "sample_antipodal_grasps",
    "sample_antipodal_pairs",
    "sample_library_pairs",
    "validation_objects",
]
