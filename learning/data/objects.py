"""The learning data set: per object a surface cloud, positive grasps and SDF points.

Data set folders are what ``drake-grasp build`` writes (one HDF5 file per object); they are read
through ``drake_grasp.dataset.read_grasp_file`` and their object is rebuilt the way the
evaluator does (``drake_grasp.evaluation.sources.load_source``: a library object from its name
and dimension seed, or the file's mesh). Per object:

* positives: the learned gripper's poses in the file's force-closure passing pairs (each arm
  that carries that gripper), duplicates removed;
* a pool of surface points, and SDF training points near the surface (Gaussian offsets) and
  uniform in the object's bounds grown by a margin, with their signed distance to the true mesh
  (m, positive outside); both cached beside the data set in ``.learning_cache/`` (atomic .npz,
  keyed by the file's bytes and the settings);
* a draw (``ObjectDataset.draw``): ``num_points`` pool points, grasps and SDF points, all moved
  so the cloud mean is the origin, then rotated about z through it (or by a uniform rotation
  with ``augment="so3"``).

Splits are by object: the training split leaves out ``held_out_seeds`` and
``held_out_categories``; the held-out split is exactly those objects.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import torch
import trimesh

from drake_grasp.evaluation.cache_keys import file_digest
from drake_grasp.evaluation.sources import load_source
from drake_grasp.files import atomic_output
from learning.data.config import DataConfig
from learning.data.transforms import draw_frame

CACHE_FOLDER = ".learning_cache"
CACHE_VERSION = 1


@dataclass
class ObjectData:
    """One object's learning data (metres, in the file's frame W).

    Attributes:
        name: the build's object name (e.g. "bar_s0"). category: library category or "mesh".
        object_seed: library dimension seed (-1 for mesh files).
        path: the data set file.
        grasps: (G, 4, 4) positive X_WG of the learned gripper.
        surface: (P, 3) surface point pool. sdf_points: (S, 3). sdf: (S,) m, positive outside.
    """

    name: str
    category: str
    object_seed: int
    path: Path
    grasps: np.ndarray
    surface: np.ndarray
    sdf_points: np.ndarray
    sdf: np.ndarray


def dataset_hash(paths: list[Path]) -> str:
    """sha256 over the names and bytes of a data set's files (hex; order independent)."""
    digest = hashlib.sha256()
    for path in sorted(paths, key=lambda p: p.name):
        digest.update(path.name.encode())
        digest.update(file_digest(path).encode())
    return digest.hexdigest()


def data_files(data: str | os.PathLike | list) -> list[Path]:
    """The ``.h5`` files of a folder (or the given files), sorted by name.

    Raises:
        FileNotFoundError: no such folder, or it holds no ``.h5`` file.
    """
    if isinstance(data, list | tuple):
        return sorted((Path(p) for p in data), key=lambda p: p.name)
    folder = Path(data)
    if folder.is_file():
        return [folder]
    if not folder.is_dir():
        raise FileNotFoundError(f"--data {str(folder)!r} is neither a folder nor a file")
    files = sorted(p for p in folder.glob("*.h5") if not p.name.endswith(".partial"))
    if not files:
        raise FileNotFoundError(
            f"data set folder {str(folder)!r} holds no .h5 file; build one with drake-grasp build"
        )
    return files


def file_grippers(path: Path) -> tuple[str, str]:
    """(left, right) gripper models of a data set file.

    Our files store them (``gripper/names``) and are read without rebuilding their object;
    other layouts get the evaluator's rule (``load_source``).
    """
    with h5py.File(path, "r") as f:
        if "gripper/names" in f:
            names = [n.decode() if isinstance(n, bytes) else str(n) for n in f["gripper/names"][()]]
            if len(names) == 2:
                return names[0], names[1]
    return tuple(load_source(path).gripper_names)


def learned_gripper(files: list[Path], grippers: list[tuple[str, str]], gripper: str, data) -> str:
    """The one gripper a single-arm learner learns from these files; every file must carry it.

    Args:
        files: the data set's files. grippers: their (left, right) grippers (``file_grippers``).
        gripper: the config's ``data.gripper``; "" takes the first file's left gripper (its
            right one if only that one is in every file).
        data: the data set as given, for messages.

    Raises:
        ValueError: a file without that gripper (naming a file of each gripper and how to split
            the folder): its grasps would be left out of the training without a word.
    """
    carried = [set(pair) for pair in grippers]
    if gripper:
        chosen = gripper
    else:
        common = [g for g in grippers[0] if all(g in c for c in carried)]
        chosen = common[0] if common else grippers[0][0]
    holding = [f for f, c in zip(files, carried, strict=True) if chosen in c]
    lacking = [
        (f, pair) for f, pair, c in zip(files, grippers, carried, strict=True) if chosen not in c
    ]
    if not lacking:
        return chosen
    other, other_pair = lacking[0]
    other_names = " and ".join(sorted(set(other_pair)))
    if not holding:
        raise ValueError(
            f"data set {str(data)!r}: no file has the gripper {chosen!r} (data.gripper; "
            f"{other.name} has {other_names}); set data.gripper to a gripper of the files"
        )
    raise ValueError(
        f"data set {str(data)!r} mixes grippers: {holding[0].name} has {chosen}, {other.name} "
        f"has {other_names} ({len(lacking)} of {len(files)} files without {chosen}); a learner "
        "learns one gripper: put each gripper's files in a folder of their own (build --gripper "
        "NAME --out DIR per gripper) and train on one"
    )


def used_files_summary(files: list[Path], used: list, left_out: dict[str, list]) -> str:
    """One line saying how many of a data set's files a training uses, and why not the others.

    Args:
        files: the data set's files. used: the objects used.
        left_out: reason -> the names of the objects left out for it (empty ones not shown).
    """
    reasons = [f"{len(names)} {why}" for why, names in left_out.items() if names]
    why = f" ({'; '.join(reasons)})" if reasons else ""
    return f"data set: {len(used)} of {len(files)} files used{why}"


def split_name(split: str) -> str:
    """What the objects outside a split are ("held out" for the training split)."""
    return "held out" if split == "train" else "training objects"


def positive_grasps(source, gripper: str) -> np.ndarray:
    """(G, 4, 4) unique poses of ``gripper`` in the passing pairs of an ``EvaluationSource``."""
    data = source.data
    X = np.asarray(data.X_WG, float)
    if not data.dual_arm:
        X = X[:, None]
    X = X[np.asarray(data.labels, bool)]
    arms = [a for a, name in enumerate(source.gripper_names[: X.shape[1]]) if name == gripper]
    poses = np.concatenate([X[:, a] for a in arms]) if arms else np.zeros((0, 4, 4))
    if len(poses) == 0:
        return poses
    _, first = np.unique(poses.reshape(len(poses), -1).round(12), axis=0, return_index=True)
    return poses[np.sort(first)]


def signed_distance(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """(S,) signed distance (m) of points to a watertight mesh, positive outside."""
    # trimesh's convention is the opposite (positive inside).
    return -trimesh.proximity.signed_distance(mesh, points)


def sdf_samples(mesh: trimesh.Trimesh, config: DataConfig, rng: np.random.Generator):
    """(points (S, 3), sdf (S,)) near the surface and uniform in the grown bounds."""
    count = config.sdf_cache_points
    near = int(round(config.sdf_near_fraction * count))
    surface, _ = trimesh.sample.sample_surface(mesh, near, seed=rng)
    near_points = surface + rng.normal(0.0, config.sdf_near_std, size=surface.shape)
    low, high = mesh.bounds[0] - config.sdf_box_margin, mesh.bounds[1] + config.sdf_box_margin
    far_points = rng.uniform(low, high, size=(count - near, 3))
    points = np.concatenate([near_points, far_points])
    return points, signed_distance(mesh, points)


def _cache_key(path: Path, config: DataConfig) -> str:
    settings = {
        "version": CACHE_VERSION,
        "file": file_digest(path),
        "pool": 10 * config.num_points,
        "sdf": [
            config.sdf_cache_points,
            config.sdf_near_fraction,
            config.sdf_near_std,
            config.sdf_box_margin,
        ],
    }
    return hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:16]


def load_object_data(path: Path, config: DataConfig, gripper: str, *, source=None) -> ObjectData:
    """One file's ``ObjectData``, from the cache beside it or computed (and cached).

    ``source``: the file's ``EvaluationSource`` if already loaded (None: loaded here).
    """
    source = load_source(path) if source is None else source
    info = source.data.config.get("object", {})
    category = source.data.category or ("mesh" if Path(source.data.object_file).suffix else "")
    seed = int(info.get("object_seed", -1)) if category != "mesh" else -1
    key = _cache_key(path, config)
    cache = path.parent / CACHE_FOLDER / f"{path.stem}.{key}.npz"
    if cache.is_file():
        stored = np.load(cache)
        surface, sdf_points, sdf = stored["surface"], stored["sdf_points"], stored["sdf"]
    else:
        mesh = source.obj.mesh
        # The cache's content depends only on the file and the settings: seed from the key.
        rng = np.random.default_rng(int(key, 16))
        surface, _ = trimesh.sample.sample_surface(mesh, 10 * config.num_points, seed=rng)
        sdf_points, sdf = sdf_samples(mesh, config, rng)
        with atomic_output(cache) as temporary:
            np.savez(temporary, surface=surface, sdf_points=sdf_points, sdf=sdf)
    return ObjectData(
        name=source.name,
        category=category,
        object_seed=seed,
        path=path,
        grasps=positive_grasps(source, gripper),
        surface=np.asarray(surface, float),
        sdf_points=np.asarray(sdf_points, float),
        sdf=np.asarray(sdf, float),
    )


def check_split(split: str) -> None:
    """Raises ValueError unless ``split`` is "train", "held_out" or "all" (naming them)."""
    if split not in ("train", "held_out", "all"):
        raise ValueError(f"split must be 'train', 'held_out' or 'all', got {split!r}")


def read_split(
    files: list[Path], read, split: str, config: DataConfig, *, progress: bool, desc: str
) -> tuple[list, list[str]]:
    """The objects of a split, read from a data set's files, and the names of those left out.

    Both data sets' split by object (``is_held_out``): "train" leaves out the held-out objects,
    "held_out" keeps only them, "all" keeps every object.

    Args:
        files: the data set's files. read: file -> its object (read once: it rebuilds the
            object). progress: a tqdm bar on stderr over the files, titled ``desc``.

    """
    if progress:
        from tqdm import tqdm

        files = tqdm(files, desc=desc, unit="file", file=sys.stderr)
    objects = [read(path) for path in files]
    if split == "all":
        return objects, []
    keep_held_out = split == "held_out"
    held_out = [o.name for o in objects if is_held_out(o, config) != keep_held_out]
    return [o for o in objects if is_held_out(o, config) == keep_held_out], held_out


def is_held_out(obj: ObjectData, config: DataConfig) -> bool:
    return obj.category in config.held_out_categories or (
        obj.object_seed >= 0 and obj.object_seed in config.held_out_seeds
    )


class ObjectDataset(torch.utils.data.Dataset):
    """The objects of a data set with positives of one gripper (a torch ``Dataset``).

    Args:
        data: a data set folder (or a list of files).
        config: what to serve.
        split: "train" (without the held-out objects), "held_out" or "all".
        seed: of ``__getitem__``'s draws (index i, draw ``seed``).
        progress: a tqdm bar on stderr over the files (the first read of a file computes its
            SDF cache: seconds per object), then one line of how many files are used
            (``summary``).

    Attributes:
        gripper: the learned gripper. objects: the split's objects with positives.
        summary: how many of the files are used, and why not the others (held out, no
            positives).

    Raises:
        ValueError: a file without the learned gripper (``learned_gripper``, before any file is
            read); the split holds no object with positive grasps of the gripper.
    """

    def __init__(
        self,
        data: str | os.PathLike | list,
        config: DataConfig,
        *,
        split: str = "train",
        seed: int = 0,
        progress: bool = False,
    ):
        check_split(split)
        self.config, self.seed = config, seed
        self.files = data_files(data)
        # Before any file's SDF cache is computed: a file without the learned gripper would be
        # read and then dropped (no positives) while the bar counted it.
        self.gripper = learned_gripper(
            self.files, [file_grippers(p) for p in self.files], config.gripper, data
        )
        objects, held_out = read_split(
            self.files,
            lambda path: load_object_data(path, config, self.gripper),
            split,
            config,
            progress=progress,
            desc="reading data",
        )
        self.skipped = [o.name for o in objects if len(o.grasps) == 0]
        self.objects = [o for o in objects if len(o.grasps)]
        if not self.objects:
            raise ValueError(
                f"data set {str(data)!r}: no {split} object has force-closure pairs with the "
                f"gripper {self.gripper!r} (objects: {', '.join(o.name for o in objects)})"
            )
        self.summary = used_files_summary(
            self.files,
            self.objects,
            {
                split_name(split): held_out,
                f"without force-closure pairs of {self.gripper}: "
                + ", ".join(self.skipped): self.skipped,
            },
        )
        if progress:
            print(self.summary, file=sys.stderr)
        self.hash = dataset_hash([o.path for o in self.objects])

    def __len__(self) -> int:
        return len(self.objects)

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        return self.draw(index, np.random.default_rng([self.seed, index]))

    def draw(self, index: int, rng: np.random.Generator) -> dict[str, torch.Tensor]:
        """One object's training example (float32 tensors, metres, cloud mean at the origin).

        Returns:
            cloud (P, 3), grasps (G, 4, 4) X_OG, sdf_points (S, 3), sdf (S,).
        """
        obj, config = self.objects[index], self.config
        cloud = obj.surface[rng.choice(len(obj.surface), config.num_points, replace=False)]
        grasps = obj.grasps[rng.integers(0, len(obj.grasps), config.grasps_per_object)]
        pick = rng.integers(0, len(obj.sdf), config.sdf_points_per_object)
        sdf_points, sdf = obj.sdf_points[pick], obj.sdf[pick]
        frame = draw_frame(cloud, config.augment, rng)
        return {
            "cloud": torch.as_tensor(frame.points(cloud), dtype=torch.float32),
            "grasps": torch.as_tensor(frame.poses(grasps), dtype=torch.float32),
            "sdf_points": torch.as_tensor(frame.points(sdf_points), dtype=torch.float32),
            "sdf": torch.as_tensor(sdf, dtype=torch.float32),
        }
