"""Data set files: the atomic HDF5 writer, readers of ours/DG16M/DA2/ACRONYM, a sample loader."""

from drake_grasp.dataset.loader import GraspSampleLoader, TrainingSample
from drake_grasp.dataset.readers import (
    FORMATS,
    GraspDataset,
    detect_format,
    is_complete_file,
    read_grasp_file,
)
from drake_grasp.dataset.writer import PARTIAL_SUFFIX, ObjectRecord, write_object_file

__all__ = [
    "FORMATS",
    "PARTIAL_SUFFIX",
    "GraspDataset",
    "GraspSampleLoader",
    "ObjectRecord",
    "TrainingSample",
    "detect_format",
    "is_complete_file",
    "read_grasp_file",
    "write_object_file",
]
