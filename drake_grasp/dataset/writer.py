"""Writes one object's data set file (docs/design.md layout, a superset of DG16M's), atomically.

The file is first written under a temporary name in the same folder, flushed to disk, then
renamed over the final name (``os.replace`` is atomic on POSIX), so a reader or a resumed build
never sees a partial file under the final name. Nothing in the file depends on the time or the
machine (no HDF5 timestamps, no wall-clock numbers): the same inputs give the same bytes.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

# Suffix of files being written; a build removes leftovers with it before redoing an object.
PARTIAL_SUFFIX = ".partial"
FORMAT_VERSION = 1


@dataclass
class ObjectRecord:
    """Everything one data set file holds (shapes as in docs/design.md).

    Attributes:
        object_file: library name (e.g. "bucket") or mesh path of the object.
        scale: mesh scale applied when loading (-).
        mass: kg. com: (3,) m in W. friction: -. category: library category or "mesh".
        gripper_names: (left, right). max_width: (2,) m. grip_force: (2,) N.
        grasps: (N, 2, 4, 4) X_WG of the left and right grippers.
        contact_points, contact_normals, contact_forces: (N, 4, 3) in W (m, -, N).
        loss_values: (N,) SOCP residual. stable: (N,) labels.
        qualities: name -> (N,) per-pair metrics.
        singles_transforms: (M, 4, 4); singles_contact_points, singles_contact_normals (M, 2, 3);
            singles_arm: (M,) 0 for the left gripper's singles, 1 for the right one's.
        point_cloud: (P, 3) points sampled on the object's surface, m in W.
        config: JSON-serialisable build configuration (preset, parameters, seed, versions);
            a build stores ``BuildConfig.to_dict()`` under ``build``, which
            ``BuildConfig.from_data_file`` / ``from_dict`` load back into an equal config.
        counts: JSON-serialisable counts of the build: ``pairs_labelled`` (all candidate pairs
            labelled, not only the kept ones), ``pairs_passing`` and ``solver_paths``.
    """

    object_file: str
    scale: float
    mass: float
    com: np.ndarray
    friction: float
    category: str
    gripper_names: tuple[str, str]
    max_width: np.ndarray
    grip_force: np.ndarray
    grasps: np.ndarray
    contact_points: np.ndarray
    contact_normals: np.ndarray
    contact_forces: np.ndarray
    loss_values: np.ndarray
    stable: np.ndarray
    qualities: dict[str, np.ndarray] = field(default_factory=dict)
    singles_transforms: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)))
    singles_contact_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 3)))
    singles_contact_normals: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 3)))
    singles_arm: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int8))
    point_cloud: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    config: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)


def _put(group: h5py.Group, name: str, value) -> None:
    # track_times=False keeps creation times out of the object headers (byte-identical files).
    if isinstance(value, str):
        group.create_dataset(name, data=value, dtype=h5py.string_dtype(), track_times=False)
        return
    array = np.asarray(value)
    if array.dtype.kind == "U":
        array = array.astype(object)
        group.create_dataset(name, data=array, dtype=h5py.string_dtype(), track_times=False)
        return
    group.create_dataset(name, data=array, track_times=False)


def write_object_file(path: str | os.PathLike, record: ObjectRecord) -> Path:
    """Writes ``record`` to ``path`` atomically (temporary file, fsync, rename).

    Args:
        path: final file name (``.h5``).
        record: the file's contents.

    Returns:
        The final path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + PARTIAL_SUFFIX)
    stable = np.asarray(record.stable, dtype=bool)
    with h5py.File(partial, "w", track_order=False) as f:
        f.attrs["format"] = "drake_grasp"
        f.attrs["format_version"] = FORMAT_VERSION
        obj = f.create_group("object", track_order=False)
        _put(obj, "file", record.object_file)
        _put(obj, "scale", float(record.scale))
        _put(obj, "mass", float(record.mass))
        _put(obj, "com", np.asarray(record.com, float))
        _put(obj, "friction", float(record.friction))
        _put(obj, "category", record.category)
        _put(obj, "point_cloud", np.asarray(record.point_cloud, float))
        grip = f.create_group("gripper")
        _put(grip, "names", np.asarray(record.gripper_names, dtype=str))
        _put(grip, "max_width", np.asarray(record.max_width, float))
        _put(grip, "force", np.asarray(record.grip_force, float))
        grasps = f.create_group("grasps")
        _put(grasps, "grasps", np.asarray(record.grasps, float).reshape(-1, 2, 4, 4))
        _put(grasps, "contact_points", np.asarray(record.contact_points, float).reshape(-1, 4, 3))
        _put(grasps, "contact_normals", np.asarray(record.contact_normals, float).reshape(-1, 4, 3))
        _put(grasps, "contact_forces", np.asarray(record.contact_forces, float).reshape(-1, 4, 3))
        _put(grasps, "loss_values", np.asarray(record.loss_values, float))
        _put(grasps, "fc_passing_indices", np.flatnonzero(stable).astype(np.int64))
        _put(grasps, "fc_failed_indices", np.flatnonzero(~stable).astype(np.int64))
        qualities = grasps.create_group("qualities")
        for name in sorted(record.qualities):
            _put(qualities, name, record.qualities[name])
        singles = f.create_group("singles")
        _put(singles, "transforms", np.asarray(record.singles_transforms, float).reshape(-1, 4, 4))
        _put(singles, "contact_points", np.asarray(record.singles_contact_points, float))
        _put(singles, "contact_normals", np.asarray(record.singles_contact_normals, float))
        _put(singles, "arm", np.asarray(record.singles_arm, np.int8))
        meta = f.create_group("meta")
        _put(meta, "config", json.dumps(record.config, sort_keys=True))
        _put(meta, "counts", json.dumps(record.counts, sort_keys=True))
    with open(partial, "rb+") as handle:
        os.fsync(handle.fileno())
    os.replace(partial, path)
    return path
