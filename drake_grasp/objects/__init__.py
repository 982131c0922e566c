"""Objects to grasp: the ``GraspObject`` data type, mesh-file loading and the parametric library.

Typical use::

    from drake_grasp.objects import load_object
    bucket = load_object("bucket", seed=3)             # library object, dimensions from the seed
    chair = load_object("meshes/chair.obj", mass=5.0)  # a mesh file in metres
"""

from .grasp_object import DEFAULT_FRICTION, GraspObject, MeshError, compute_mass_properties
from .library import (
    LIBRARY_ENTRIES,
    LibraryEntry,
    build_library_object,
    describe_library,
    library_entry,
    library_names,
)
from .mesh_loading import (
    DEFAULT_DENSITY_KG_PER_M3,
    MAX_EXTENT_M,
    MESH_FILE_SUFFIXES,
    export_object,
    load_mesh_file,
    load_object,
    repair_mesh,
)

__all__ = [
    "DEFAULT_DENSITY_KG_PER_M3",
    "DEFAULT_FRICTION",
    "LIBRARY_ENTRIES",
    "MAX_EXTENT_M",
    "MESH_FILE_SUFFIXES",
    "GraspObject",
    "LibraryEntry",
    "MeshError",
    "build_library_object",
    "compute_mass_properties",
    "describe_library",
    "export_object",
    "library_entry",
    "library_names",
    "load_mesh_file",
    "load_object",
    "repair_mesh",
]
