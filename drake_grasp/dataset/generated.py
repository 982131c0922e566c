"""Generated grasps: the file a learner (or any method) writes, read and scored like a data set.

Layout (one HDF5 file per object; root attributes ``format = "drake_grasp_generated"``,
``format_version``)::

    object/file       library name (e.g. "bucket") or mesh path
    object/seed       library dimension seed (-1 for a mesh)
    object/scale      mesh scale applied when loading (1 for a library object)
    object/category   library category, "mesh", or "" (a bare point cloud)
    gripper/names     (left, right)
    singles/transforms  (M, 4, 4) X_WG single-arm grasps     (optional)
    singles/energy      (M,)                                  (optional)
    grasps/grasps       (N, 2, 4, 4) X_WG dual-arm pairs       (optional)
    grasps/energy       (N,)                                  (optional)
    target_regions/0, target_regions/1   (K_i, 3) p_WR the target region(s) sampled on, m (optional)
    meta/config       JSON: generator, checkpoint hash, seed, sampler settings, and "object"
                      {"source", "object_seed", "name", "scale", "mesh_sha256"}

At least one of singles/transforms and grasps/grasps is present. There are no contacts and no
labels: ``drake-grasp evaluate`` recomputes everything from the poses and the object, and TG
from ``target_regions`` when no region is given to it.

``object.mesh_sha256`` identifies the mesh the grasps were generated on: the sha256 of the
object's mesh as loaded (``mesh_sha256``: vertices in metres in W after scale and repair, and
faces), not of the file's bytes, so that a library object (no file) is covered, the scale is
part of it, and a re-export of the same geometry still matches. The evaluator compares it with
the mesh it loads. Older files and other writers' files have none: nothing is checked.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from drake_grasp.files import atomic_output

GENERATED_FORMAT = "drake_grasp_generated"
GENERATED_FORMAT_VERSION = 1


@dataclass
class GeneratedGrasps:
    """The contents of a generated-grasps file.

    Attributes:
        object_file: library name or mesh path ("" when only a point cloud was given).
        object_seed: library dimension seed (-1 for a mesh or a cloud).
        scale: mesh scale (-). category: library category, "mesh" or "".
        gripper_names: (left, right) gripper models.
        singles: (M, 4, 4) X_WG or None. singles_energy: (M,) or None.
        pairs: (N, 2, 4, 4) X_WG or None. pairs_energy: (N,) or None.
        config: JSON-serialisable generator settings (generator, checkpoint hash, seed, sampler).
        target_regions: the (K_i, 3) target regions in W (m) the grasps were sampled on: none,
            one, or two (one per arm).
    """

    object_file: str
    gripper_names: tuple[str, str]
    object_seed: int = -1
    scale: float = 1.0
    category: str = ""
    singles: np.ndarray | None = None
    singles_energy: np.ndarray | None = None
    pairs: np.ndarray | None = None
    pairs_energy: np.ndarray | None = None
    config: dict = field(default_factory=dict)
    target_regions: list[np.ndarray] = field(default_factory=list)


def mesh_sha256(mesh) -> str:
    """The sha256 (hex) of a mesh as loaded: its vertices (float64, m, W) then faces (int64).

    Args:
        mesh: a ``trimesh.Trimesh`` (a ``GraspObject``'s ``mesh``).
    """
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(mesh.vertices, dtype="<f8").tobytes())
    digest.update(np.ascontiguousarray(mesh.faces, dtype="<i8").tobytes())
    return digest.hexdigest()


def read_target_regions(path: str | os.PathLike) -> list[np.ndarray]:
    """The (K_i, 3) target regions (W, m) a generated-grasps file stores; [] where none."""
    with h5py.File(path, "r") as f:
        if "target_regions" not in f:
            return []
        group = f["target_regions"]
        return [np.asarray(group[name][()], float) for name in sorted(group, key=int)]


def _check(name: str, array, shape_tail: tuple[int, ...]) -> np.ndarray:
    array = np.asarray(array, float)
    if array.ndim != 1 + len(shape_tail) or array.shape[1:] != shape_tail:
        raise ValueError(f"{name} has shape {array.shape}, expected (K, {shape_tail})")
    return array


def write_generated_file(path: str | os.PathLike, grasps: GeneratedGrasps) -> Path:
    """Writes ``grasps`` to ``path`` (``.h5``) atomically; returns the path.

    Raises:
        ValueError: neither singles nor pairs, more than two target regions, or arrays of the
            wrong shape (naming them).
    """
    if grasps.singles is None and grasps.pairs is None:
        raise ValueError("a generated-grasps file needs singles (M, 4, 4) or pairs (N, 2, 4, 4)")
    if len(grasps.target_regions) > 2:
        raise ValueError(f"{len(grasps.target_regions)} target regions: one or two (one per arm)")
    config = dict(grasps.config)
    config.setdefault(
        "object",
        {
            "source": grasps.object_file,
            "object_seed": int(grasps.object_seed),
            "name": Path(grasps.object_file).stem if grasps.object_file else "",
        },
    )
    path = Path(path)
    string = h5py.string_dtype()
    with atomic_output(path) as temporary, h5py.File(temporary, "w") as f:
        f.attrs["format"] = GENERATED_FORMAT
        f.attrs["format_version"] = GENERATED_FORMAT_VERSION
        f.create_dataset("object/file", data=grasps.object_file, dtype=string)
        f.create_dataset("object/seed", data=int(grasps.object_seed))
        f.create_dataset("object/scale", data=float(grasps.scale))
        f.create_dataset("object/category", data=grasps.category, dtype=string)
        f.create_dataset(
            "gripper/names", data=np.array(grasps.gripper_names, dtype=object), dtype=string
        )
        for group, poses, energy, tail in (
            ("singles/transforms", grasps.singles, grasps.singles_energy, (4, 4)),
            ("grasps/grasps", grasps.pairs, grasps.pairs_energy, (2, 4, 4)),
        ):
            if poses is None:
                continue
            poses = _check(group, poses, tail)
            f.create_dataset(group, data=poses)
            if energy is not None:
                energy = np.asarray(energy, float).reshape(-1)
                if len(energy) != len(poses):
                    raise ValueError(f"{group}: {len(energy)} energies for {len(poses)} poses")
                f.create_dataset(group.split("/")[0] + "/energy", data=energy)
        for index, region in enumerate(grasps.target_regions):
            f.create_dataset(f"target_regions/{index}", data=_check("target region", region, (3,)))
        f.create_dataset("meta/config", data=json.dumps(config, sort_keys=True), dtype=string)
    return path
