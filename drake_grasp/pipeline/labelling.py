"""Force-closure labels of candidate pairs, streamed in chunks, and the pairs a data set keeps.

Every candidate pair is labelled by :func:`drake_grasp.stability.force_closure` (the batched,
certified solver, with the MathematicalProgram reference for the pairs it cannot certify), one
chunk at a time so that memory stays bounded whatever the number of pairs. A data set keeps up
to ``max_passing`` passing pairs (DG16M: 2000) and failures for negatives (by default as many as
the passing pairs kept, at least ``min_failed``). Which ones: each pair gets a seeded random key
and the smallest keys of each class are kept, which is the same as a uniform random subset and
can be decided chunk by chunk (two bounded buffers). The quality metrics, which cost far more
than the label, are computed on the kept pairs only.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from drake_grasp.stability import (
    ferrari_canny,
    force_closure,
    grasp_matrix,
    grasp_quality_volume,
    min_singular_value,
    resolve_physics,
    robust_margin,
)

ALL_METRICS = ("q_volume", "min_singular", "ferrari_canny", "robust_margin")


@dataclass(frozen=True)
class LabelConfig:
    """Parameters of labelling and of the selection of the pairs a data set keeps.

    Attributes:
        preset: physics preset of the force-closure test ("physical" or "dg16m").
        method: "batched" (certified, with the reference fallback) or "mathematicalprogram".
        max_passing: passing pairs kept at most (DG16M: 2000).
        failed_per_passing: failures kept per passing pair kept.
        min_failed: failures kept at least (when there are that many).
        chunk_size: pairs labelled per chunk.
        metrics: quality metrics computed on the kept pairs (subset of ALL_METRICS).
        ferrari_canny_cone_edges: edges of the polyhedral friction cones of the Ferrari-Canny
            metric. 4 (a pyramid) by default: Qhull's cost grows steeply with the 6-D point
            count (measured 1.0 / 2.6 / 6.6 ms per pair for 4 / 6 / 8 edges), and at 8 edges
            the metric alone would cost ~26 s per object for 4000 kept pairs. The pyramid's
            epsilon is a lower bound of the 8-edge one (~20 % lower on the chair).
    """

    preset: str = "physical"
    method: str = "batched"
    max_passing: int = 2000
    failed_per_passing: float = 1.0
    min_failed: int = 200
    chunk_size: int = 16384
    metrics: tuple[str, ...] = ALL_METRICS
    ferrari_canny_cone_edges: int = 4


@dataclass
class LabelledPairs:
    """The kept pairs of one object with their labels and qualities.

    Attributes:
        index: (S, 2) [left single, right single] of each kept pair, sorted.
        X_WG: (S, 2, 4, 4) poses of the left and right grippers in W.
        p_WC: (S, 4, 3) contact points in W, m, ordered [l f1, l f2, r f1, r f2].
        n_WC: (S, 4, 3) inward unit normals in W.
        forces: (S, 4, 3) optimal contact forces in W, N (NaN where no optimisation ran).
        residual: (S,) optimal residual wrench norm (NaN where none).
        stable: (S,) force-closure label.
        rank: (S,) grasp matrix rank.
        status: (S,) solver status strings.
        method: (S,) which solver path answered.
        qualities: metric name -> (S,) values.
        num_labelled: pairs labelled (all candidates).
        num_passing: passing pairs among them.
        method_counts: solver path -> pairs it answered, over all labelled pairs.
    """

    index: np.ndarray
    X_WG: np.ndarray
    p_WC: np.ndarray
    n_WC: np.ndarray
    forces: np.ndarray
    residual: np.ndarray
    stable: np.ndarray
    rank: np.ndarray
    status: np.ndarray
    method: np.ndarray
    qualities: dict[str, np.ndarray] = field(default_factory=dict)
    num_labelled: int = 0
    num_passing: int = 0
    method_counts: dict[str, int] = field(default_factory=dict)

    @property
    def passing_indices(self) -> np.ndarray:
        """Indices of the kept passing pairs (DG16M's fc_passing_indices)."""
        return np.flatnonzero(self.stable)

    @property
    def failed_indices(self) -> np.ndarray:
        """Indices of the kept failed pairs (DG16M's fc_failed_indices)."""
        return np.flatnonzero(~self.stable)


_ROW_FIELDS = ("index", "p_WC", "n_WC", "forces", "residual", "stable", "rank", "status", "method")


def pair_contacts(left, right, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K, 4, 3) contact points and normals of pairs ``index`` of two ``SingleGrasps`` sets."""
    p_WC = np.concatenate([left.p_WC[index[:, 0]], right.p_WC[index[:, 1]]], axis=1)
    n_WC = np.concatenate([left.n_WC[index[:, 0]], right.n_WC[index[:, 1]]], axis=1)
    return p_WC, n_WC


def _keep_smallest(buffer: dict | None, rows: dict, keys: np.ndarray, limit: int) -> dict:
    """Merges ``rows`` into ``buffer`` and keeps the ``limit`` rows of smallest key."""
    rows = {**rows, "key": keys}
    if buffer is not None:
        rows = {k: np.concatenate([buffer[k], rows[k]]) for k in rows}
    order = np.argsort(rows["key"], kind="stable")[:limit]
    return {k: v[order] for k, v in rows.items()}


def label_pairs(
    left,
    right,
    index: np.ndarray,
    obj,
    grippers,
    *,
    config: LabelConfig | None = None,
    seed: int = 0,
    progress=None,
) -> LabelledPairs:
    """Labels all candidate pairs and returns the ones a data set keeps, with their qualities.

    Args:
        left, right: the ``SingleGrasps`` of the left and right grippers.
        index: (K, 2) candidate pairs [left single, right single].
        obj: the object (com, mass, friction).
        grippers: the (left, right) ``GripperSpec``.
        config: labelling parameters.
        seed: random seed of the kept subset.
        progress: optional callable(num_pairs_done) called after each chunk.

    Returns:
        The kept pairs (sorted by pair index) and the counts over all labelled pairs.
    """
    config = config or LabelConfig()
    keys = np.random.default_rng(seed).random(len(index))
    max_failed = max(
        config.min_failed, int(np.ceil(config.failed_per_passing * config.max_passing))
    )
    buffers: dict[bool, dict | None] = {True: None, False: None}
    num_passing = 0
    methods: Counter = Counter()
    for s in range(0, len(index), config.chunk_size):
        chunk = index[s : s + config.chunk_size]
        p_WC, n_WC = pair_contacts(left, right, chunk)
        fc = force_closure(
            p_WC,
            n_WC,
            obj,
            preset=config.preset,
            grippers=grippers,
            method=config.method,
            chunk_size=config.chunk_size,
        )
        num_passing += int(fc.stable.sum())
        methods.update(fc.method.tolist())
        rows = {
            "index": chunk,
            "p_WC": p_WC,
            "n_WC": n_WC,
            "forces": fc.forces,
            "residual": fc.residual,
            "stable": fc.stable,
            "rank": fc.rank,
            "status": fc.status.astype("U14"),
            "method": fc.method.astype("U19"),
        }
        for label, limit in ((True, config.max_passing), (False, max_failed)):
            mask = fc.stable == label
            buffers[label] = _keep_smallest(
                buffers[label],
                {k: v[mask] for k, v in rows.items()},
                keys[s : s + config.chunk_size][mask],
                limit,
            )
        if progress is not None:
            progress(len(chunk))
    passing = _truncate(buffers[True], config.max_passing)
    num_failed_kept = max(
        config.min_failed, int(np.ceil(config.failed_per_passing * _len(passing)))
    )
    failed = _truncate(buffers[False], num_failed_kept)
    kept = _merge_sorted([passing, failed])
    X_WG = np.stack([left.X_WG[kept["index"][:, 0]], right.X_WG[kept["index"][:, 1]]], axis=1)
    result = LabelledPairs(
        X_WG=X_WG,
        num_labelled=len(index),
        num_passing=num_passing,
        method_counts=dict(sorted(methods.items())),
        **{k: kept[k] for k in _ROW_FIELDS},
    )
    result.qualities = compute_qualities(result, obj, grippers, config)
    return result


def compute_qualities(pairs: LabelledPairs, obj, grippers, config: LabelConfig) -> dict:
    """The configured quality metrics of the kept pairs (see :mod:`drake_grasp.stability`).

    The robust margin is 0 by definition for a pair that fails the force-closure test, so it is
    solved for the passing pairs only.
    """
    physics = resolve_physics(obj, config.preset, grippers=grippers)
    unknown = set(config.metrics) - set(ALL_METRICS)
    if unknown:
        raise ValueError(f"unknown metrics {sorted(unknown)}; choose from {ALL_METRICS}")
    n = len(pairs.stable)
    out: dict[str, np.ndarray] = {"rank": pairs.rank.astype(np.int64)}
    out["collision"] = np.zeros(n, dtype=bool)
    if n == 0:
        return out | {name: np.zeros(0) for name in config.metrics}
    G = grasp_matrix(pairs.p_WC, pairs.n_WC, physics.p_WCm)
    if "q_volume" in config.metrics:
        out["q_volume"] = grasp_quality_volume(G)
    if "min_singular" in config.metrics:
        out["min_singular"] = min_singular_value(G)
    if "ferrari_canny" in config.metrics:
        out["ferrari_canny"] = ferrari_canny(
            pairs.p_WC,
            pairs.n_WC,
            physics.p_WCm,
            mu=physics.mu,
            num_cone_edges=config.ferrari_canny_cone_edges,
        )
    if "robust_margin" in config.metrics:
        margin = np.zeros(n)
        ok = np.flatnonzero(pairs.stable)
        if ok.size:
            margin[ok] = robust_margin(
                pairs.p_WC[ok], pairs.n_WC[ok], obj, preset=config.preset, grippers=grippers
            )
        out["robust_margin"] = margin
    return out


def _len(rows: dict | None) -> int:
    return 0 if rows is None else len(rows["key"])


def _truncate(rows: dict | None, limit: int) -> dict | None:
    return None if rows is None else {k: v[:limit] for k, v in rows.items()}


def _merge_sorted(parts: list[dict | None]) -> dict:
    parts = [p for p in parts if p is not None]
    rows = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    order = np.lexsort((rows["index"][:, 1], rows["index"][:, 0]))
    return {k: v[order] for k, v in rows.items()}
