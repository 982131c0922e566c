"""Readers of grasp data set files: ours, DG16M, DA2 and ACRONYM, into one dataclass.

Layouts (one HDF5 file per object):

* ``drake_grasp`` (ours, docs/design.md): DG16M's keys plus ``grasps/contact_normals``,
  ``grasps/qualities/*``, ``singles/*``, ``gripper/*``, ``meta/config``; root attribute
  ``format = "drake_grasp"``.
* ``dg16m``: ``grasps/grasps`` (N, 2, 4, 4), ``grasps/contact_points``,
  ``grasps/contact_forces``, ``grasps/loss_values``, ``grasps/fc_passing_indices``,
  ``grasps/fc_failed_indices``, ``object/{file, scale, mass, com}``.
* ``da2``: ``grasps/transforms`` (N, 2, 4, 4), ``grasps/qualities/{Force_closure, Dexterity,
  Torque_optimization}``, ``object/{file, scale}``. A pair is labelled positive where
  Force_closure is positive.
* ``acronym``: single-arm ``grasps/transforms`` (N, 4, 4),
  ``grasps/qualities/flex/object_in_gripper``, ``object/{file, scale, mass}``.
* ``generated``: a learner's (or any method's) grasps, ``drake_grasp.dataset.generated``:
  ``grasps/grasps`` (N, 2, 4, 4) and/or ``singles/transforms`` (M, 4, 4), optional energies, no
  labels; root attribute ``format = "drake_grasp_generated"``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

FORMATS = ("drake_grasp", "dg16m", "da2", "acronym", "generated")


@dataclass
class GraspDataset:
    """The grasps of one object file, whatever its layout.

    Attributes:
        path: the file read.
        format: one of FORMATS.
        object_file: the object's mesh file or library name, as stored.
        scale: mesh scale (-); NaN when not stored.
        mass: kg; NaN when not stored.
        com: (3,) m in W; NaN when not stored.
        X_WG: (N, 2, 4, 4) dual-arm poses, or (N, 4, 4) single-arm (ACRONYM).
        labels: (N,) bool: passes force closure (DG16M, ours, DA2) or holds in simulation
            (ACRONYM).
        qualities: metric name -> (N,) values (as stored; DA2's and ACRONYM's names kept).
        contact_points: (N, 4, 3) or None. contact_normals: (N, 4, 3) or None.
        contact_forces: (N, 4, 3) or None. loss_values: (N,) or None.
        singles: (M, 4, 4) single-arm grasps or None (ours only).
        singles_arm: (M,) 0 for the left gripper's singles, 1 for the right one's, or None
            (ours only; one set of singles serves both arms when the grippers are equal).
        point_cloud: (P, 3) surface points or None (ours only).
        category: the object's library category ("mesh" for a mesh file; "" when not stored).
        config: build configuration (ours only), else {}.
        counts: build counts (ours: ``pairs_labelled``, ``pairs_passing``, ``solver_paths``;
            files written before the counts were stored, and other layouts: {}).
    """

    path: Path
    format: str
    object_file: str
    scale: float
    mass: float
    com: np.ndarray
    X_WG: np.ndarray
    labels: np.ndarray
    qualities: dict[str, np.ndarray] = field(default_factory=dict)
    contact_points: np.ndarray | None = None
    contact_normals: np.ndarray | None = None
    contact_forces: np.ndarray | None = None
    loss_values: np.ndarray | None = None
    singles: np.ndarray | None = None
    singles_arm: np.ndarray | None = None
    point_cloud: np.ndarray | None = None
    category: str = ""
    config: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.X_WG)

    @property
    def dual_arm(self) -> bool:
        return self.X_WG.ndim == 4

    @property
    def object_seed(self) -> int:
        """The library dimension seed our build made the object with; -1 when none is recorded
        (a mesh file's data set, a foreign layout)."""
        return int(self.config.get("object", {}).get("object_seed", -1))


def detect_format(f: h5py.File) -> str:
    """The layout of an open file (one of FORMATS).

    Raises:
        ValueError: naming the file and the keys it lacks.
    """
    if f.attrs.get("format") == "drake_grasp":
        return "drake_grasp"
    if f.attrs.get("format") == "drake_grasp_generated":
        return "generated"  # drake_grasp.dataset.generated
    if "grasps/grasps" in f and "grasps/fc_passing_indices" in f:
        return "dg16m"
    if "grasps/transforms" in f:
        shape = f["grasps/transforms"].shape
        if len(shape) == 4 and "grasps/qualities/Force_closure" in f:
            return "da2"
        if len(shape) == 3 and "grasps/qualities/flex/object_in_gripper" in f:
            return "acronym"
    raise ValueError(
        f"{f.filename!r} is not a known grasp file: expected grasps/grasps with "
        "grasps/fc_passing_indices (DG16M, drake_grasp), grasps/transforms (N, 2, 4, 4) with "
        "grasps/qualities/Force_closure (DA2), or grasps/transforms (N, 4, 4) with "
        "grasps/qualities/flex/object_in_gripper (ACRONYM)"
    )


def _text(value) -> str:
    value = value[()] if hasattr(value, "shape") else value
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.ndarray):
        value = value.reshape(-1)[0] if value.size else ""
        return value.decode() if isinstance(value, bytes) else str(value)
    return str(value)


def _scalar(f: h5py.File, key: str) -> float:
    return float(np.asarray(f[key][()]).reshape(-1)[0]) if key in f else float("nan")


def _array(f: h5py.File, key: str) -> np.ndarray | None:
    return np.asarray(f[key][()]) if key in f else None


def _qualities(group: h5py.Group, prefix: str = "") -> dict[str, np.ndarray]:
    out = {}
    for name, item in group.items():
        if isinstance(item, h5py.Group):
            out.update(_qualities(item, f"{prefix}{name}/"))
        else:
            out[prefix + name] = np.asarray(item[()])
    return out


def read_grasp_file(path: str | os.PathLike) -> GraspDataset:
    """Reads one grasp file of any supported layout.

    Raises:
        FileNotFoundError: no such file.
        ValueError: the file is not HDF5 or not a known layout (naming it).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no grasp file {str(path)!r}")
    try:
        f = h5py.File(path, "r")
    except OSError as error:
        raise ValueError(f"{str(path)!r} is not a readable HDF5 file ({error})") from error
    with f:
        fmt = detect_format(f)
        com = _array(f, "object/com")
        common = {
            "path": path,
            "format": fmt,
            "object_file": _text(f["object/file"]) if "object/file" in f else "",
            "scale": _scalar(f, "object/scale"),
            "mass": _scalar(f, "object/mass"),
            "com": np.full(3, np.nan) if com is None else np.asarray(com, float).reshape(3),
        }
        if fmt == "generated":
            return _read_generated(f, common)
        qualities = _qualities(f["grasps/qualities"]) if "grasps/qualities" in f else {}
        if fmt in ("drake_grasp", "dg16m"):
            X_WG = np.asarray(f["grasps/grasps"][()], float)
            labels = np.zeros(len(X_WG), bool)
            labels[np.asarray(f["grasps/fc_passing_indices"][()], np.int64)] = True
            extra = {}
            if fmt == "drake_grasp":
                extra = {
                    "contact_normals": _array(f, "grasps/contact_normals"),
                    "singles": _array(f, "singles/transforms"),
                    "singles_arm": _array(f, "singles/arm"),
                    "point_cloud": _array(f, "object/point_cloud"),
                    "category": _text(f["object/category"]) if "object/category" in f else "",
                    "config": json.loads(_text(f["meta/config"])) if "meta/config" in f else {},
                    "counts": json.loads(_text(f["meta/counts"])) if "meta/counts" in f else {},
                }
            return GraspDataset(
                X_WG=X_WG,
                labels=labels,
                qualities=qualities,
                contact_points=_array(f, "grasps/contact_points"),
                contact_forces=_array(f, "grasps/contact_forces"),
                loss_values=_array(f, "grasps/loss_values"),
                **common,
                **extra,
            )
        X_WG = np.asarray(f["grasps/transforms"][()], float)
        if fmt == "da2":
            labels = qualities["Force_closure"].reshape(-1) > 0
        else:
            labels = qualities["flex/object_in_gripper"].reshape(-1) > 0
        return GraspDataset(X_WG=X_WG, labels=labels, qualities=qualities, **common)


def _read_generated(f: h5py.File, common: dict) -> GraspDataset:
    """A generated-grasps file: pairs where stored, else singles; no labels (all False)."""
    singles = _array(f, "singles/transforms")
    dual = "grasps/grasps" in f
    X_WG = np.asarray(f["grasps/grasps"][()] if dual else singles, float)
    energy = _array(f, "grasps/energy" if dual else "singles/energy")
    return GraspDataset(
        X_WG=X_WG,
        labels=np.zeros(len(X_WG), bool),
        qualities={} if energy is None else {"energy": np.asarray(energy, float)},
        singles=singles,
        category=_text(f["object/category"]) if "object/category" in f else "",
        config=json.loads(_text(f["meta/config"])) if "meta/config" in f else {},
        **common,
    )


def is_complete_file(path: str | os.PathLike) -> bool:
    """Whether ``path`` is one of our data set files that reads back completely."""
    try:
        data = read_grasp_file(path)
    except (OSError, ValueError, KeyError):
        return False
    return data.format == "drake_grasp"
