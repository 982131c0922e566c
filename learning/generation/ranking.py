"""Ranking candidate pairs with a stability classifier: the top K per object (thesis 4.4).

A data set file's stored pairs (passing and failing: the candidates) are scored by a classifier
checkpoint (``learning.classifiers.spec``), and the K highest scores, ties broken by the
smaller pair index, are written as a generated-grasps file (``drake_grasp.dataset.generated``)
that ``drake-grasp evaluate`` scores like any method's output::

    from learning.generation.ranking import rank_folder
    files = rank_folder("runs/gpd_da2/checkpoint.pt", "held_out_instances/", out="top/", k=10)
    # drake-grasp evaluate top/ --json

The classifier sees what it saw in training: ``data.num_points`` surface points of the object
(drawn with ``seed``), the cloud mean at the origin, no rotation.
"""

from __future__ import annotations

import os
import zlib
from pathlib import Path

import numpy as np
import torch

from drake_grasp.dataset import read_grasp_file
from drake_grasp.dataset.generated import GeneratedGrasps, write_generated_file
from drake_grasp.evaluation.measurements import file_digest
from learning.registry import learner_spec, learners_of_kind


def top_k(scores: np.ndarray, k: int) -> np.ndarray:
    """Indices of the ``k`` highest scores, highest first, equal scores by the smaller index.

    Raises:
        ValueError: a negative ``k``, or scores that are not finite.
    """
    scores = np.asarray(scores, float).reshape(-1)
    if k < 0:
        raise ValueError(f"k must be non-negative, got {k}")
    if not np.isfinite(scores).all():
        raise ValueError("scores hold NaN or inf; the classifier's output is broken")
    return np.lexsort((np.arange(len(scores)), -scores))[:k]


def pool_cloud(surface: np.ndarray, num_points: int, *, seed: int) -> np.ndarray:
    """(num_points, 3) points of a surface pool drawn without replacement with ``seed``."""
    rng = np.random.default_rng(seed)
    return surface[rng.choice(len(surface), num_points, replace=False)]


@torch.no_grad()
def score_pairs(
    model, cloud_W: np.ndarray, pairs_W: np.ndarray, *, chunk: int = 128, device: str = "cpu"
) -> np.ndarray:
    """(N,) probabilities that each pair is stable.

    Args:
        model: a classifier (``forward(cloud, pairs)`` -> logits, see
            ``learning.classifiers.model``).
        cloud_W: (P, 3) the object cloud, m, in W. pairs_W: (N, 2, 4, 4) X_WG.
        chunk: pairs per forward pass (memory).
    """
    centre = cloud_W.mean(0)
    cloud = torch.as_tensor(cloud_W - centre, dtype=torch.float32, device=device)[None]
    pairs = np.array(pairs_W, float)
    pairs[..., :3, 3] -= centre
    out = []
    for start in range(0, len(pairs), chunk):
        X = torch.as_tensor(pairs[start : start + chunk], dtype=torch.float32, device=device)
        out.append(torch.sigmoid(model(cloud, X[None]))[0].cpu().numpy())
    return np.concatenate(out) if out else np.zeros(0)


def candidate_subset(count: int, candidates: int | None, *, seed: int, name: str) -> np.ndarray:
    """Sorted indices of the candidates scored: all ``count`` (None), or a uniform subset of
    ``candidates`` drawn from the seed and the object's name (the same for every classifier)."""
    if candidates is None or candidates >= count:
        return np.arange(count)
    if candidates <= 0:
        raise ValueError(f"candidates must be positive, got {candidates}")
    rng = np.random.default_rng([seed, zlib.crc32(name.encode())])
    return np.sort(rng.choice(count, candidates, replace=False))


def rank_file(
    model,
    config,
    obj,
    out: str | os.PathLike,
    *,
    k: int,
    seed: int = 0,
    candidates: int | None = None,
    meta: dict | None = None,
    device: str = "cpu",
) -> Path:
    """Scores one object's stored pairs and writes the top ``k`` as a generated-grasps file.

    Args:
        model, config: a classifier and its config (``learning.load_checkpoint``).
        obj: the object's ``learning.data.pairs.PairObjectData`` (pairs, surface, gripper names).
        out: the file to write (``.h5``).
        k: pairs kept (all of them when the file has fewer).
        seed: of the cloud draw and the candidate subset.
        candidates: score only this many of the stored pairs (``candidate_subset``; None: all).
        meta: extra fields of the file's ``meta/config`` (e.g. the checkpoint's hash).

    Returns:
        ``out``. Its ``meta/config`` holds the kept pairs' indices in the data set file and
        their scores (``pairs_energy`` is minus the score: low is good, as for the learners).
    """
    index = candidate_subset(len(obj.pairs), candidates, seed=seed, name=obj.name)
    cloud = pool_cloud(obj.surface, config.data.num_points, seed=seed)
    scores = score_pairs(model, cloud, obj.pairs[index], device=device)
    meta = {**(meta or {}), "seed": int(seed)}
    return write_ranked(obj, scores, out, k=k, meta=meta, index=index)


def write_ranked(
    obj,
    scores: np.ndarray,
    out: str | os.PathLike,
    *,
    k: int,
    meta: dict,
    index: np.ndarray | None = None,
) -> Path:
    """Writes an object's top ``k`` pairs by ``scores`` as a generated-grasps file (see
    ``rank_file``); returns ``out``.

    Args:
        obj: the object's ``PairObjectData``. scores: one per scored pair.
        index: the stored pair each score belongs to (None: scores of all stored pairs).
    """
    scores = np.asarray(scores, float).reshape(-1)
    index = np.arange(len(obj.pairs)) if index is None else np.asarray(index, int)
    if len(scores) != len(index):
        raise ValueError(f"{obj.path}: {len(scores)} scores for {len(index)} pairs")
    best = top_k(scores, k)
    keep = index[best]
    data = read_grasp_file(obj.path)
    info = dict(data.config.get("object", {}))
    info.setdefault("source", data.object_file)
    info.setdefault("name", obj.name)
    grasps = GeneratedGrasps(
        object_file=data.object_file,
        gripper_names=tuple(obj.gripper_names),
        object_seed=int(info.get("object_seed", obj.object_seed)),
        scale=float(data.scale),
        category=data.category,
        pairs=np.asarray(obj.pairs)[keep],
        pairs_energy=-scores[best],
        config={
            **meta,
            "generator": meta.get("generator", "ranking"),
            "k": int(k),
            "candidates": int(len(scores)),
            "indices": keep.tolist(),
            "scores": scores[best].tolist(),
            "object": info,
        },
    )
    return write_generated_file(out, grasps)


def rank_folder(
    checkpoint: str | os.PathLike,
    data: str | os.PathLike | list,
    *,
    out: str | os.PathLike,
    k: int,
    seed: int = 0,
    candidates: int | None = None,
    device: str = "cpu",
    progress: bool = False,
    dataset=None,
    meta: dict | None = None,
) -> list[Path]:
    """Ranks the candidate pairs of every file of a folder (held-out data) with a classifier.

    Args:
        checkpoint: a ``drake-grasp train pointnetgpd|cgdf-classifier`` checkpoint.
        data: a data set folder (or a list of its files); all its objects are ranked.
        out: folder of the top-K files (one per object, named as the data set file).
        k: pairs kept per object. seed: of the cloud draws and candidate subsets.
        candidates: pairs scored per object (a seeded subset of the stored ones; None: all).
        dataset: the folder's ``PairDataset`` if already loaded with the checkpoint's
            ``data`` config (None: loaded here).
        meta: extra fields of every file's ``meta/config``.

    Returns:
        The files written, in the data set's order.

    Raises:
        ValueError: a checkpoint that is not of a classifier (naming its learner).
    """
    from learning.data.pairs import PairDataset
    from learning.training.loop import load_checkpoint

    model, config, record = load_checkpoint(checkpoint, device=device)
    learner = record.get("learner", "cgdf")
    if learner_spec(learner).kind != "classifier":
        raise ValueError(
            f"checkpoint {str(checkpoint)!r} is a {learner} checkpoint; rank with one of "
            f"{', '.join(learners_of_kind('classifier'))} (drake-grasp train pointnetgpd ...)"
        )
    if dataset is None:
        dataset = PairDataset(data, config.data, split="all", seed=seed, progress=progress)
    meta = {
        **(meta or {}),
        "learner": learner,
        "labels": config.labels,
        "checkpoint": Path(checkpoint).name,
        "checkpoint_sha256": file_digest(checkpoint),
        "step": int(record["step"]),
    }
    out = Path(out)
    return [
        rank_file(
            model,
            config,
            obj,
            out / obj.path.name,
            k=k,
            seed=seed,
            candidates=candidates,
            meta=meta,
            device=device,
        )
        for obj in dataset.objects
    ]
