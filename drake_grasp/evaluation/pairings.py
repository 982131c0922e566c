"""Thesis Table 4.3's pairings of one data set file: which dual-arm pairs each technique forms.

From the file's single-arm grasps (``singles/transforms``; the left gripper's singles with the
right one's, or one shared set when both arms carry the same gripper) and its labelled pairs:

* ``random``: two singles drawn uniformly (seeded; a single may recur across pairs, as a random
  pairing does);
* ``farthest``: CGDF's heuristic, the pairs whose fingertip centres are farthest apart, drawn
  greedily WITHOUT reusing a single: the farthest pair is taken, its two singles are removed,
  and so on. Without that rule the top pairs all share the few grasps at an object's two
  extremes, so their GSR would rest on a handful of independent grasps;
* ``fc_selected``: DG16M's force-closure selection, a seeded random subset of the file's passing
  pairs (the thesis' row);
* ``margin_selected``: the passing pairs ranked by their robust margin (the largest disturbance
  resisted in every direction on top of gravity, ``grasps/qualities/robust_margin``), best
  first: selection by how much the pair holds, not only whether it holds.

Scoring them is the evaluator's job (``evaluate_pairs``, one definition of FCE, GCR and GSR);
this module only forms the pairs.
"""

from __future__ import annotations

import numpy as np

from drake_grasp.dataset import GraspDataset
from drake_grasp.grippers import GripperSpec
from drake_grasp.pairing import farthest_pairs, random_pairs

# Table 4.3's pairings, in the thesis' row order, then the margin-ranked selection.
PAIRINGS = ("random", "farthest", "fc_selected", "margin_selected")
PAIRING_TITLES = {
    "random": "Random pairs",
    "farthest": "Farthest pairs (no single reused)",
    "fc_selected": "Force-closure selected (DG16M)",
    "margin_selected": "Force-closure selected, by robust margin",
}
MARGIN_QUALITY = "robust_margin"


def arm_singles(data: GraspDataset) -> tuple[np.ndarray, np.ndarray, bool]:
    """The left and right single-arm grasps X_WG (L, 4, 4), (R, 4, 4) and whether they are one set.

    Raises:
        ValueError: the file has too few singles of one arm to form a pair (naming the file).
    """
    if data.singles is None:
        raise ValueError(f"'{data.path}' stores no single-arm grasps (singles/transforms)")
    arm = data.singles_arm if data.singles_arm is not None else np.zeros(len(data.singles), int)
    left, right = data.singles[arm == 0], data.singles[arm == 1]
    same_set = len(right) == 0
    if same_set:
        right = left
    if len(left) == 0 or len(right) == 0 or (same_set and len(left) < 2):
        raise ValueError(f"'{data.path}' has too few single-arm grasps of one arm to pair")
    return left, right, same_set


def farthest_distinct_pairs(
    X_WG_left: np.ndarray,
    X_WG_right: np.ndarray,
    grippers: tuple[GripperSpec, GripperSpec],
    count: int,
    *,
    same_set: bool,
) -> np.ndarray:
    """(K, 2) farthest-apart pairs, greedily, no single used twice (K <= count).

    Pairs are taken in order of decreasing distance between the fingertip centres (ties by
    index); a pair is skipped when either of its singles is already used (with ``same_set``, a
    single used by either arm). K falls short of ``count`` when the singles run out: at most
    min(L, R) pairs, or L // 2 from one shared set.
    """
    # Every combination, farthest first: L * R bounds the number of combinations.
    ranked = farthest_pairs(
        X_WG_left, X_WG_right, grippers, len(X_WG_left) * len(X_WG_right), same_set=same_set
    )
    used_left = np.zeros(len(X_WG_left), bool)
    used_right = used_left if same_set else np.zeros(len(X_WG_right), bool)
    chosen = []
    for i, j in ranked:
        if len(chosen) >= count:
            break
        if used_left[i] or used_right[j]:
            continue
        used_left[i] = used_right[j] = True
        chosen.append((i, j))
    return np.asarray(chosen, np.int64).reshape(-1, 2)


def margin_ranked_pairs(data: GraspDataset, count: int) -> np.ndarray:
    """(K,) indices of the file's passing pairs with the largest robust margin, best first.

    Raises:
        ValueError: the file stores no robust margin (built without that quality metric).
    """
    if MARGIN_QUALITY not in data.qualities:
        raise ValueError(
            f"'{data.path}' stores no grasps/qualities/{MARGIN_QUALITY}; build it with the "
            "robust margin among the quality metrics to rank pairs by it"
        )
    passing = np.flatnonzero(data.labels)
    margin = np.asarray(data.qualities[MARGIN_QUALITY], float)[passing]
    margin = np.where(np.isfinite(margin), margin, -np.inf)  # a failed solve ranks last
    order = np.lexsort((passing, -margin))
    return passing[order[:count]]


def table_pairs(
    data: GraspDataset,
    grippers: tuple[GripperSpec, GripperSpec],
    *,
    count: int,
    seed: int,
    pairings: tuple[str, ...] = PAIRINGS,
) -> dict[str, np.ndarray]:
    """The pairs of each pairing of one file: name -> (K, 2, 4, 4) X_WG, K <= count.

    Args:
        data: one of our data set files (singles, labels and qualities).
        grippers: the (left, right) gripper specs.
        count: most pairs per pairing.
        seed: seed of the random pairs and the random subset of passing pairs.
        pairings: which of ``PAIRINGS``; "margin_selected" is left out of the result for a
            file that stores no robust margin (built without that quality metric).
    """
    unknown = sorted(set(pairings) - set(PAIRINGS))
    if unknown:
        raise ValueError(f"unknown pairings {unknown}; choose from {', '.join(PAIRINGS)}")
    left, right, same_set = arm_singles(data)
    out: dict[str, np.ndarray] = {}
    if "random" in pairings:
        i = random_pairs(len(left), len(right), count, same_set=same_set, seed=seed)
        out["random"] = np.stack([left[i[:, 0]], right[i[:, 1]]], axis=1)
    if "farthest" in pairings:
        i = farthest_distinct_pairs(left, right, grippers, count, same_set=same_set)
        out["farthest"] = np.stack([left[i[:, 0]], right[i[:, 1]]], axis=1)
    if "fc_selected" in pairings:
        passing = np.flatnonzero(data.labels)
        chosen = np.random.default_rng([seed, 2]).permutation(len(passing))[:count]
        out["fc_selected"] = data.X_WG[np.sort(passing[chosen])]
    if "margin_selected" in pairings and MARGIN_QUALITY in data.qualities:
        out["margin_selected"] = data.X_WG[margin_ranked_pairs(data, count)]
    return {m: out[m].reshape(-1, 2, 4, 4) for m in PAIRINGS if m in out}


def distinct_singles(pairs: np.ndarray) -> int:
    """Distinct single-arm poses used by pairs X_WG (K, 2, 4, 4), both arms counted apart."""
    return sum(len(np.unique(pairs[:, arm].reshape(len(pairs), 16), axis=0)) for arm in (0, 1))
