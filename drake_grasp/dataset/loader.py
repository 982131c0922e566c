"""Training samples from data set files: object point cloud, a grasp pair, its labels.

``GraspSampleLoader`` walks a list of grasp files (any layout that
:func:`drake_grasp.dataset.readers.read_grasp_file` reads) and yields one ``TrainingSample`` per
grasp: the object's surface points (``num_points`` of them, drawn with a seeded generator from
the file's stored point cloud, or from its mesh for DG16M/DA2/ACRONYM files), the pose(s) and the
label with the per-grasp qualities. Files are read one at a time.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from drake_grasp.dataset.readers import GraspDataset, read_grasp_file


@dataclass(frozen=True)
class TrainingSample:
    """One training example.

    Attributes:
        points: (P, 3) object surface points in W, metres.
        X_WG: (2, 4, 4) left and right gripper poses (or (4, 4) single-arm) in W.
        label: force-closure (or simulation) success.
        qualities: metric name -> value of this grasp.
        source: the file it came from.
    """

    points: np.ndarray
    X_WG: np.ndarray
    label: bool
    qualities: dict[str, float] = field(default_factory=dict)
    source: str = ""


def object_points(
    data: GraspDataset, num_points: int, rng: np.random.Generator, mesh_root: Path | None
) -> np.ndarray:
    """(num_points, 3) surface points of the file's object, metres in W.

    Raises:
        FileNotFoundError: the file stores no point cloud and its mesh cannot be found.
    """
    if data.point_cloud is not None and len(data.point_cloud):
        cloud = data.point_cloud
        pick = rng.choice(len(cloud), num_points, replace=len(cloud) < num_points)
        return cloud[pick]
    mesh_path = Path(data.object_file)
    if mesh_root is not None and not mesh_path.is_absolute():
        mesh_path = mesh_root / mesh_path
    if not mesh_path.is_file():
        raise FileNotFoundError(
            f"{str(data.path)!r} has no point cloud and its mesh {str(mesh_path)!r} is missing; "
            "pass mesh_root= the folder the file's object/file is relative to"
        )
    mesh = trimesh.load(mesh_path, force="mesh")
    if np.isfinite(data.scale):
        mesh.apply_scale(data.scale)
    points, _ = trimesh.sample.sample_surface(mesh, num_points, seed=rng)
    return np.asarray(points)


class GraspSampleLoader:
    """Iterates over (point cloud, grasp, labels) samples of grasp files.

    Args:
        paths: grasp files.
        num_points: points per cloud (the thesis' learners use 1000).
        seed: seed of the point draws and of the shuffle.
        shuffle: shuffle the grasps within each file.
        mesh_root: folder that relative ``object/file`` entries of foreign files refer to.
    """

    def __init__(
        self,
        paths: Sequence[str | os.PathLike],
        *,
        num_points: int = 1000,
        seed: int = 0,
        shuffle: bool = False,
        mesh_root: str | os.PathLike | None = None,
    ):
        self.paths = [Path(p) for p in paths]
        self.num_points = int(num_points)
        self.seed = int(seed)
        self.shuffle = shuffle
        self.mesh_root = Path(mesh_root) if mesh_root is not None else None

    def __iter__(self) -> Iterator[TrainingSample]:
        rng = np.random.default_rng(self.seed)
        for path in self.paths:
            data = read_grasp_file(path)
            points = object_points(data, self.num_points, rng, self.mesh_root)
            order = rng.permutation(len(data)) if self.shuffle else np.arange(len(data))
            for i in order:
                yield TrainingSample(
                    points=points,
                    X_WG=data.X_WG[i],
                    label=bool(data.labels[i]),
                    qualities={
                        k: float(np.asarray(v)[i])
                        for k, v in data.qualities.items()
                        if np.asarray(v).shape[:1] == (len(data),)
                    },
                    source=str(path),
                )
