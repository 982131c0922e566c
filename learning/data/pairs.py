"""The dual-arm learning data set: per object its labelled pairs, both label sources, the cloud.

DAGDiff (chapter 5) and the stability classifiers (chapter 4) learn from pairs, passing and
failing alike, where CGDF learns from the single grasps of the passing ones
(``learning.data.objects``). Per object file:

* the labelled pairs ``grasps/grasps`` (N, 2, 4, 4) with our force-closure label (the file's
  ``fc_passing_indices``) and DA2's (``grasps/qualities/da2_force_closure`` where the build
  stored it, ``build --labels da2``; otherwise DA2's rule on the stored contacts, the same
  function: ``drake_grasp.stability.da2.da2_force_closure``), so both label sources sit on the
  same candidate pairs;
* the file's single grasps, and the surface pool and SDF points of ``learning.data.objects`` (the
  same cache beside the data set).

Splits are ``learning.data.objects``'s (by object seed and category).
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from drake_grasp.evaluation.sources import load_source
from drake_grasp.stability.da2 import DA2_QUALITY, da2_force_closure
from learning.data.config import DataConfig
from learning.data.objects import (
    check_split,
    data_files,
    dataset_hash,
    file_grippers,
    load_object_data,
    read_split,
    split_name,
    used_files_summary,
)
from learning.data.transforms import draw_frame


@dataclass
class PairObjectData:
    """One object's labelled pairs (metres, in the file's frame W).

    Attributes:
        name, category, object_seed, path: as ``learning.data.objects.ObjectData``.
        gripper_names: (left, right) gripper models of the pairs.
        pairs: (N, 2, 4, 4) X_WG of every labelled pair. labels: (N,) bool, ours (passes the
            force-closure SOCP). da2_labels: (N,) bool, DA2's rule.
        contact_points, contact_normals: (N, 4, 3) in W (inward normals; NaN where not found).
        singles: (M, 4, 4) the file's single grasps.
        surface: (P, 3) surface pool. sdf_points: (S, 3). sdf: (S,) m, positive outside.
    """

    name: str
    category: str
    object_seed: int
    path: Path
    gripper_names: tuple[str, str]
    pairs: np.ndarray
    labels: np.ndarray
    da2_labels: np.ndarray
    contact_points: np.ndarray
    contact_normals: np.ndarray
    singles: np.ndarray
    surface: np.ndarray
    sdf_points: np.ndarray
    sdf: np.ndarray

    def label_array(self, source: str) -> np.ndarray:
        """(N,) bool labels of a source: "ours" or "da2".

        Raises:
            ValueError: another source.
        """
        if source == "ours":
            return self.labels
        if source == "da2":
            return self.da2_labels
        raise ValueError(f"label source must be 'ours' or 'da2', got {source!r}")


def da2_labels_of(data, obj) -> np.ndarray:
    """(N,) bool DA2 labels of a ``GraspDataset``'s pairs: stored, or computed on its contacts.

    Pairs with a contact that was not found (NaN) fail, as DA2's sampler keeps only grasps with
    both contacts.

    Raises:
        ValueError: the file stores neither DA2 labels nor contacts (naming it).
    """
    stored = data.qualities.get(DA2_QUALITY)
    if stored is not None:
        return np.asarray(stored, float) > 0
    if data.contact_points is None or data.contact_normals is None:
        raise ValueError(
            f"{data.path}: no {DA2_QUALITY} labels and no contacts to compute them from; "
            "rebuild it with drake-grasp build --labels da2"
        )
    p, n = np.asarray(data.contact_points, float), np.asarray(data.contact_normals, float)
    found = np.isfinite(p).all((1, 2)) & np.isfinite(n).all((1, 2))
    found &= (np.linalg.norm(n, axis=-1) > 0).all(1)
    labels = np.zeros(len(p), bool)
    if found.any():
        # DA2 took moments about trimesh's surface centroid (drake_grasp.stability.da2).
        labels[found] = da2_force_closure(p[found], n[found], obj.mesh.centroid).stable
    return labels


def load_pair_object(path: Path, config: DataConfig) -> PairObjectData:
    """One file's ``PairObjectData`` (its surface and SDF from ``learning.data.objects``'s cache).

    Raises:
        ValueError: a file without dual-arm pairs (naming it).
    """
    source = load_source(path)
    data = source.data
    X = np.asarray(data.X_WG, float)
    if not data.dual_arm or X.ndim != 4:
        raise ValueError(f"{path}: holds no dual-arm pairs (grasps/grasps of shape (N, 2, 4, 4))")
    single = load_object_data(path, config, source.gripper_names[0], source=source)
    nan = np.full((len(X), 4, 3), np.nan)
    singles = data.singles if data.singles is not None else np.zeros((0, 4, 4))
    return PairObjectData(
        name=single.name,
        category=single.category,
        object_seed=single.object_seed,
        path=path,
        gripper_names=tuple(source.gripper_names),
        pairs=X,
        labels=np.asarray(data.labels, bool),
        da2_labels=da2_labels_of(data, source.obj),
        contact_points=nan if data.contact_points is None else np.asarray(data.contact_points),
        contact_normals=nan if data.contact_normals is None else np.asarray(data.contact_normals),
        singles=np.asarray(singles, float),
        surface=single.surface,
        sdf_points=single.sdf_points,
        sdf=single.sdf,
    )


def one_gripper_pair(files: list[Path], data) -> tuple[str, str]:
    """The (left, right) grippers every file of a data set has (``file_grippers``).

    Raises:
        ValueError: files of two pairs (naming a file of each and how to split the folder).
    """
    pairs = [file_grippers(path) for path in files]
    for path, pair in zip(files, pairs, strict=True):
        if pair != pairs[0]:
            raise ValueError(
                f"data set {str(data)!r} mixes gripper pairs: {files[0].name} has "
                f"{' + '.join(pairs[0])}, {path.name} has {' + '.join(pair)}; a pair learner "
                "learns one (left, right) pair: put each pair's files in a folder of their own "
                "(build --gripper LEFT RIGHT --out DIR per pair) and train on one"
            )
    return pairs[0]


class PairDataset(torch.utils.data.Dataset):
    """The objects of a data set with their labelled pairs (a torch ``Dataset``).

    Args:
        data: a data set folder (or a list of files).
        config: what to serve (``num_points``, SDF sizes, ``augment``, the held-out split).
        split: "train" (without the held-out objects), "held_out" or "all".
        seed: of ``__getitem__``'s draws. progress: a tqdm bar on stderr over the files.
        pairs_per_object: pairs of ``__getitem__``'s draws.

    Raises:
        ValueError: files whose grippers differ (before any file is read); the split holds no
            object with labelled pairs.
    """

    def __init__(
        self,
        data: str | os.PathLike | list,
        config: DataConfig,
        *,
        split: str = "train",
        seed: int = 0,
        progress: bool = False,
        pairs_per_object: int = 64,
    ):
        check_split(split)
        self.config, self.seed, self.pairs_per_object = config, seed, pairs_per_object
        self.files = data_files(data)
        # Before any file's SDF cache is computed: a pair learner's model is built for one
        # (left, right) pair, so files of another pair cannot be used.
        self.grippers: tuple[str, str] = one_gripper_pair(self.files, data)
        objects, held_out = read_split(
            self.files,
            lambda path: load_pair_object(path, config),
            split,
            config,
            progress=progress,
            desc="reading pair data",
        )
        empty = [o.name for o in objects if len(o.pairs) == 0]
        self.objects = [o for o in objects if len(o.pairs)]
        if not self.objects:
            raise ValueError(f"data set {str(data)!r}: no {split} object has labelled pairs")
        self.summary = used_files_summary(
            self.files,
            self.objects,
            {split_name(split): held_out, "without labelled pairs: " + ", ".join(empty): empty},
        )
        if progress:
            print(self.summary, file=sys.stderr)
        self.hash = dataset_hash([o.path for o in self.objects])

    def __len__(self) -> int:
        return len(self.objects)

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        rng = np.random.default_rng([self.seed, index])
        return self.draw(index, rng, pairs=self.pairs_per_object)

    def draw(
        self,
        index: int,
        rng: np.random.Generator,
        *,
        pairs: int,
        balance: float | None = 0.5,
        balance_on: str = "labels",
        singles: int = 0,
        extra_pairs: int = 0,
        extra_balance: float | None = 1.0,
    ) -> dict[str, torch.Tensor]:
        """One object's example (float32 tensors, metres, cloud mean at the origin, augmented).

        Args:
            index: the object. rng: the draw's generator. pairs: K, pairs drawn.
            balance: the share of the K pairs drawn from those whose ``balance_on`` label is
                True (the rest from the others; with replacement; a class that is empty gives
                its share to the other); None: uniform over all pairs.
            balance_on: "labels" (ours) or "da2_labels".
            singles: G, single grasps drawn (with replacement; 0: none).
            extra_pairs: J, pairs drawn apart from the K (with replacement; 0: none), a share
                ``extra_balance`` of them passing ``balance_on`` (1.0: passing only, where the
                object has any; None: uniform).

        Returns:
            cloud (P, 3), pairs (K, 2, 4, 4) X_OG, labels (K,), da2_labels (K,), sdf_points
            (S, 3), sdf (S,), and singles (G, 4, 4) and extra_pairs (J, 2, 4, 4) when asked,
            all in the draw's one frame.
        """
        obj, config = self.objects[index], self.config
        if balance_on not in ("labels", "da2_labels"):
            raise ValueError(f"balance_on must be 'labels' or 'da2_labels', got {balance_on!r}")
        cloud = obj.surface[rng.choice(len(obj.surface), config.num_points, replace=False)]
        chosen = balanced_indices(getattr(obj, balance_on), pairs, balance, rng)
        X = obj.pairs[chosen].copy()
        pick = rng.integers(0, len(obj.sdf), config.sdf_points_per_object)
        sdf_points, sdf = obj.sdf_points[pick], obj.sdf[pick]
        frame = draw_frame(cloud, config.augment, rng)
        item = {
            "cloud": frame.points(cloud),
            "pairs": frame.poses(X),
            "labels": obj.labels[chosen].astype(float),
            "da2_labels": obj.da2_labels[chosen].astype(float),
            "sdf_points": frame.points(sdf_points),
            "sdf": sdf,
        }
        if singles:
            if len(obj.singles) == 0:
                raise ValueError(f"{obj.path}: no single grasps (singles/transforms) to draw")
            drawn = obj.singles[rng.integers(0, len(obj.singles), singles)]
            item["singles"] = frame.poses(drawn)
        if extra_pairs:
            extra = balanced_indices(getattr(obj, balance_on), extra_pairs, extra_balance, rng)
            item["extra_pairs"] = frame.poses(obj.pairs[extra])
        return {key: torch.as_tensor(value, dtype=torch.float32) for key, value in item.items()}


def balanced_indices(
    labels: np.ndarray, count: int, balance: float | None, rng: np.random.Generator
) -> np.ndarray:
    """(count,) indices, a ``balance`` share of them where ``labels`` is True (with replacement).

    None draws uniformly; a class that is empty leaves all ``count`` to the other.
    """
    labels = np.asarray(labels, bool)
    if balance is None:
        return rng.integers(0, len(labels), count)
    positive, negative = np.flatnonzero(labels), np.flatnonzero(~labels)
    n_positive = int(round(balance * count)) if len(negative) else count
    n_positive = n_positive if len(positive) else 0
    return np.concatenate(
        [
            positive[rng.integers(0, len(positive), n_positive)] if n_positive else [],
            negative[rng.integers(0, len(negative), count - n_positive)]
            if count - n_positive
            else [],
        ]
    ).astype(np.int64)
