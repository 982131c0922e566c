"""DG16M's grasp distance and the pruning of near-duplicate grasps.

The distance between two single-arm grasps a and b (DG16M's released code) is

    d(a, b) = |c_a - c_b| + w (2 / pi) acos(z_a . z_b),

with c the fingertip centre (the point ``tcp_offset`` along +z_G from G's origin, m), z the
approach axis and w = 0.005 m the weight of a right angle between the axes (a half-turn adds
2 w). Pruning keeps a grasp only if it is farther than a threshold (DG16M: 0.0025 m) from every
grasp kept before it.
"""

from __future__ import annotations

import numpy as np

# One definition of the grasp centre for sampling, pairing and evaluation (re-exported here).
from drake_grasp.poses import grasp_centers

# DG16M's weight of the angle term (m per right angle) and its pruning threshold (m).
ANGLE_WEIGHT = 0.005
PRUNE_DISTANCE = 0.0025


def grasp_distance(
    c_a: np.ndarray,
    z_a: np.ndarray,
    c_b: np.ndarray,
    z_b: np.ndarray,
    *,
    angle_weight: float = ANGLE_WEIGHT,
) -> np.ndarray:
    """DG16M's distance between grasps, broadcasting over leading axes.

    Args:
        c_a, c_b: (..., 3) fingertip centres in W, metres.
        z_a, z_b: (..., 3) unit approach axes in W.
        angle_weight: metres per right angle between the approach axes.

    Returns:
        (...) distances, metres.
    """
    cos = np.clip(np.sum(z_a * z_b, axis=-1), -1.0, 1.0)
    return np.linalg.norm(c_a - c_b, axis=-1) + angle_weight * (2.0 / np.pi) * np.arccos(cos)


def prune_near_duplicates(
    X_WG: np.ndarray,
    tcp_offset: float,
    *,
    threshold: float = PRUNE_DISTANCE,
    angle_weight: float = ANGLE_WEIGHT,
    limit: int | None = None,
) -> np.ndarray:
    """Greedy pruning in the given order: keeps a grasp farther than ``threshold`` from all kept.

    Args:
        X_WG: (M, 4, 4) poses in W.
        tcp_offset: fingertip depth along +z_G, metres.
        threshold: pruning distance, metres.
        angle_weight: metres per right angle.
        limit: stop once this many are kept (None: no limit).

    Returns:
        Indices of the kept grasps, increasing.
    """
    centers, axes = grasp_centers(X_WG, tcp_offset), X_WG[:, :3, 2]
    kept: list[int] = []
    kept_c = np.empty((len(X_WG), 3))
    kept_z = np.empty((len(X_WG), 3))
    for i in range(len(X_WG)):
        if limit is not None and len(kept) >= limit:
            break
        k = len(kept)
        if k:
            d = grasp_distance(
                centers[i], axes[i], kept_c[:k], kept_z[:k], angle_weight=angle_weight
            )
            if d.min() <= threshold:
                continue
        kept.append(i)
        kept_c[k], kept_z[k] = centers[i], axes[i]
    return np.asarray(kept, dtype=np.int64)
