"""Loading objects from library names or mesh files, repairing meshes, and writing them out.

A mesh file is read with trimesh (geometry only: colours, textures and normals are dropped),
scaled, repaired where that is safe, and then checked; anything that cannot be made into a
watertight solid in metres is rejected with a ``MeshError`` naming the file and the problem.

Repairs applied, in order: merge duplicate vertices, drop degenerate and duplicate faces and
unreferenced vertices, fill small holes (``trimesh.repair.fill_holes``: holes of three or four
edges), make the winding consistent and the normals point outwards (which also inverts a mesh
with negative volume). What is rejected: a missing, empty, unreadable or unsupported file;
non-finite vertex coordinates; no faces; a mesh still not watertight after repair; zero
volume; a largest extent above ``MAX_EXTENT_M`` (millimetres or centimetres, not metres).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np
import trimesh

from drake_grasp.files import write_bytes_atomic

from .grasp_object import DEFAULT_FRICTION, GraspObject, MeshError, require_positive_finite
from .library import build_library_object

logger = logging.getLogger(__name__)

MESH_FILE_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb")
"""File types ``load_object`` reads and ``export_object`` writes (glb: a scene, concatenated)."""

DEFAULT_DENSITY_KG_PER_M3 = 400.0
"""Density given to a mesh file when neither mass= nor density= is passed, kg/m^3.

A mesh states no mass, and no single density fits all objects: solid plastic is ~1000 kg/m^3,
wood 400-700, while the closed meshes of hollow things (boxes, appliances, bins) count the empty
inside as material. 400 kg/m^3 is light softwood (pine, spruce): right to within a factor of
about two for solid wooden or plastic parts, and heavy for closed meshes of hollow objects.
It only has to give the right order of magnitude for the grip-force and lift checks; pass
mass= when the true mass is known.
"""

MAX_EXTENT_M = 5.0
"""Largest bounding-box extent a mesh may have after scaling, m.

The objects two arms can lift are at most about 2 m long; 5 m leaves room for long objects
while catching meshes in millimetres (any object over 5 mm reads as over 5 "m") and most in
centimetres (any object over 0.5 m).
"""

ZERO_VOLUME_FRACTION = 1e-9
"""A mesh whose volume is below this fraction of its largest extent cubed encloses nothing."""


def looks_like_mesh_path(name_or_path: str | os.PathLike) -> bool:
    """True if ``name_or_path`` names a file rather than a library object.

    A ``Path`` (any ``os.PathLike``) is a file; so is a string containing a path separator or a
    file extension (library names have neither).
    """
    if isinstance(name_or_path, os.PathLike):
        return True
    text = str(name_or_path)
    separators = {"/", os.sep} | ({os.altsep} if os.altsep else set())
    return any(separator in text for separator in separators) or Path(text).suffix != ""


def _read_vertices_and_faces(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and triangles (F, 3) of a supported mesh file, unprocessed.

    Raises:
        MeshError: If the file is missing, empty, of an unsupported type or unreadable.
    """
    label = f"'{path}'"
    suffix = path.suffix.lower()
    if suffix not in MESH_FILE_SUFFIXES:
        raise MeshError(
            f"mesh {label} has unsupported format '{path.suffix}'; "
            f"use one of {', '.join(MESH_FILE_SUFFIXES)}"
        )
    if not path.is_file():
        raise MeshError(f"mesh file {label} does not exist (or is not a file)")
    if path.stat().st_size == 0:
        raise MeshError(f"mesh {label} is empty (0 bytes)")
    try:
        loaded = trimesh.load(path, file_type=suffix[1:], force="mesh", process=False)
    except Exception as error:  # trimesh's readers raise many types on a malformed file
        raise MeshError(
            f"mesh {label} could not be read as {suffix} ({type(error).__name__}: {error}); "
            "the file is malformed or truncated"
        ) from error
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise MeshError(f"mesh {label} has no faces (only points, or unreadable as {suffix})")
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    faces = np.asarray(loaded.faces, dtype=np.int64)
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise MeshError(f"mesh {label} is malformed: its faces refer to missing vertices")
    return vertices, faces


def _check_finite(vertices: np.ndarray, label: str) -> None:
    """Raise if any vertex coordinate is NaN or infinite."""
    bad_vertex_count = int(np.count_nonzero(~np.all(np.isfinite(vertices), axis=1)))
    if bad_vertex_count:
        raise MeshError(
            f"mesh {label} has {bad_vertex_count} of {len(vertices)} vertices with non-finite "
            "coordinates (NaN or inf); fix or re-export the file"
        )


def _check_metric_scale(mesh: trimesh.Trimesh, label: str, scale: float, scale_given: bool) -> None:
    """Raise if the mesh is too large to be in metres (after ``scale``)."""
    largest_extent = float(np.max(mesh.extents))
    if largest_extent <= MAX_EXTENT_M:
        return
    if scale_given:
        raise MeshError(
            f"mesh {label} is {largest_extent:.1f} m across after scale={scale:g}, more than "
            f"{MAX_EXTENT_M:g} m; if the file is in millimetres pass scale={scale * 1e-3:g}"
        )
    hint = "pass scale=0.001"
    if largest_extent * 0.01 <= MAX_EXTENT_M:
        hint += " (or scale=0.01 if it is in centimetres)"
    raise MeshError(f"mesh {label} is in millimetres (largest extent {largest_extent:.1f}); {hint}")


def repair_mesh(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, list[str]]:
    """Repair what can safely be repaired in a triangle mesh; the input is not modified.

    Args:
        mesh: Triangle mesh with finite vertices, m.

    Returns:
        (repaired mesh, list of the repairs made, e.g. ["merged 24 duplicate vertices"]).
    """
    repaired = mesh.copy()
    repairs = []
    vertex_count = len(repaired.vertices)
    repaired.merge_vertices(merge_tex=True, merge_norm=True)
    if len(repaired.vertices) < vertex_count:
        repairs.append(f"merged {vertex_count - len(repaired.vertices)} duplicate vertices")
    face_count = len(repaired.faces)
    repaired.update_faces(repaired.nondegenerate_faces())
    repaired.update_faces(repaired.unique_faces())
    repaired.remove_unreferenced_vertices()
    if len(repaired.faces) < face_count:
        repairs.append(f"removed {face_count - len(repaired.faces)} degenerate or duplicate faces")
    if not repaired.is_watertight:
        face_count = len(repaired.faces)
        trimesh.repair.fill_holes(repaired)
        if len(repaired.faces) > face_count:
            repairs.append(f"filled holes with {len(repaired.faces) - face_count} faces")
    faces_before = repaired.faces.copy()
    with np.errstate(invalid="ignore", divide="ignore"):  # trimesh divides by a zero volume
        trimesh.repair.fix_normals(repaired, multibody=True)
    flipped_count = int(np.count_nonzero(np.any(repaired.faces != faces_before, axis=1)))
    if flipped_count:
        repairs.append(f"re-oriented {flipped_count} faces")
    return repaired, repairs


def _open_edge_summary(mesh: trimesh.Trimesh) -> str:
    """How many edges bound a hole (used by one face) or are shared by more than two faces."""
    _, uses = np.unique(mesh.edges_sorted, axis=0, return_counts=True)
    return (
        f"{int(np.count_nonzero(uses == 1))} boundary edges, "
        f"{int(np.count_nonzero(uses > 2))} edges shared by more than two faces"
    )


def _check_solid(mesh: trimesh.Trimesh, label: str) -> None:
    """Raise unless the mesh is a closed, consistently oriented surface enclosing a volume."""
    if not mesh.is_watertight:
        raise MeshError(
            f"mesh {label} is not watertight after repair ({_open_edge_summary(mesh)}); "
            "close its holes or remesh it (e.g. with manifold3d)"
        )
    if not mesh.is_winding_consistent:
        raise MeshError(f"mesh {label} cannot be oriented consistently (non-orientable surface)")
    largest_extent = float(np.max(mesh.extents))
    with np.errstate(invalid="ignore", divide="ignore"):  # trimesh divides by a zero volume
        volume = float(mesh.volume)
    if not volume > ZERO_VOLUME_FRACTION * largest_extent**3:
        raise MeshError(
            f"mesh {label} has zero volume ({volume:.3g} m^3): it is flat or encloses nothing"
        )


def load_mesh_file(path: str | os.PathLike, *, scale: float | None = None) -> trimesh.Trimesh:
    """Read, scale, repair and check a mesh file.

    Args:
        path: An .obj, .stl, .ply, .off or .glb file (a glb scene is concatenated into one
            mesh with its node transforms applied).
        scale: Uniform scale about the file's origin (e.g. 0.001 for millimetres); None
            means 1 and is assumed to be metres.

    Returns:
        A watertight, outward-oriented mesh in metres, in the file's frame (taken as W).

    Raises:
        MeshError: If the file is missing, empty, unsupported or unreadable, has non-finite
            vertices or no faces, is too large to be in metres, is not watertight after repair
            or has zero volume. The message names the file.
    """
    path = Path(path)
    label = f"'{path}'"
    scale_factor = 1.0 if scale is None else require_positive_finite(scale, "scale")
    vertices, faces = _read_vertices_and_faces(path)
    _check_finite(vertices, label)
    mesh = trimesh.Trimesh(vertices=vertices * scale_factor, faces=faces, process=False)
    _check_metric_scale(mesh, label, scale_factor, scale_given=scale is not None)
    mesh, repairs = repair_mesh(mesh)
    if repairs:
        logger.info("repaired mesh %s: %s", label, "; ".join(repairs))
    _check_solid(mesh, label)
    return mesh


def load_object_from_file(
    path: str | os.PathLike,
    *,
    mass: float | None = None,
    friction: float | None = None,
    scale: float | None = None,
    density: float | None = None,
) -> GraspObject:
    """A ``GraspObject`` from a mesh file; see ``load_object`` for the arguments.

    Without mass= or density=, the mass is volume * ``DEFAULT_DENSITY_KG_PER_M3``.
    """
    path = Path(path)
    if mass is not None and density is not None:
        raise MeshError(f"mesh '{path}': pass mass= or density=, not both")
    mass = None if mass is None else require_positive_finite(mass, "mass")
    density = (
        DEFAULT_DENSITY_KG_PER_M3
        if density is None
        else require_positive_finite(density, "density")
    )
    friction = (
        DEFAULT_FRICTION if friction is None else require_positive_finite(friction, "friction")
    )
    mesh = load_mesh_file(path, scale=scale)
    return GraspObject.from_mesh(
        mesh,
        name=path.stem,
        mass=density * float(mesh.volume) if mass is None else mass,
        friction=friction,
        category="custom",
        source=str(path),
        scale=1.0 if scale is None else float(scale),
        seed=None,
    )


def load_object(
    name_or_path: str | os.PathLike,
    seed: int | None = 0,
    *,
    mass: float | None = None,
    friction: float | None = None,
    scale: float | None = None,
    density: float | None = None,
) -> GraspObject:
    """Load an object: build a library object by name, or read a mesh file.

    Args:
        name_or_path: A library name (see ``library_names()``) or a mesh file path (a
            ``Path``, or a string with a path separator or a file extension); files may be
            .obj, .stl, .ply, .off or .glb.
        seed: Seed of a library object's dimensions and mass (None: the nominal object).
            Ignored for files.
        mass: Total mass, kg. Overrides the library's drawn mass or the density-based mass.
        friction: Coulomb friction coefficient mu (default 0.4).
        scale: Uniform scale about W's origin (e.g. 0.001 for a file in millimetres). A
            library object's drawn mass is multiplied by scale**3.
        density: Uniform density, kg/m^3, giving mass = density * volume. A file without mass=
            or density= gets ``DEFAULT_DENSITY_KG_PER_M3`` (400 kg/m^3; see there why).

    Returns:
        The object: mesh in W (where the file or library puts it, not re-centred), mass,
        centre of mass and central inertia of the uniform-density solid, friction.

    Raises:
        MeshError: If the library name is unknown (the valid names are listed), the file cannot
            be used (the message names it and the problem), or mass, friction, scale or
            density is not a positive finite number (the message names the argument).
    """
    if looks_like_mesh_path(name_or_path):
        return load_object_from_file(
            name_or_path, mass=mass, friction=friction, scale=scale, density=density
        )
    return build_library_object(
        str(name_or_path), seed, mass=mass, friction=friction, scale=scale, density=density
    )


def export_object(obj: GraspObject | trimesh.Trimesh, path: str | os.PathLike) -> Path:
    """Write an object's mesh (in W, m) to a mesh file, atomically.

    The file is written atomically (``drake_grasp.files``): readers never see a half-written
    file. Missing folders are created.
    The formats round coordinates (stl, ply and glb store float32, about 30 nm at 0.5 m; obj and
    off 8 decimals), so a reloaded object is equal to that precision, not bit-identical: its
    ``mesh_hash`` differs.

    Args:
        obj: The object (or a bare mesh) to write.
        path: Destination; its extension picks the format: .obj, .stl, .ply, .off or .glb.

    Returns:
        The path written.

    Raises:
        MeshError: If the extension is not a supported format.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MESH_FILE_SUFFIXES:
        raise MeshError(
            f"cannot export to '{path}': unsupported format '{path.suffix}'; "
            f"use one of {', '.join(MESH_FILE_SUFFIXES)}"
        )
    mesh = obj.mesh if isinstance(obj, GraspObject) else obj
    data = mesh.export(file_type=suffix[1:])
    payload = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    write_bytes_atomic(path, payload)
    return path
