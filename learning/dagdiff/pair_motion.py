"""How far a DAGDiff step moved pairs, and whether they collide: the measures of its analyses.

``analysis/dagdiff_heads.py`` (collision guidance alone) and ``analysis/dagdiff_drift.py``
(the sampler's tail from training pairs) both move data pairs and judge where they end.
"""

from __future__ import annotations

import numpy as np


def pair_colliding(scene, X_WG: np.ndarray) -> np.ndarray:
    """(M,) whether the scene's exact query finds either gripper of (M, 2, 4, 4) pairs in the
    object or the two grippers in each other (GCR's test)."""
    contacts = scene.contacts(X_WG)
    return contacts.object_collision.any(1) | contacts.gripper_collision


def pair_displacement(
    X: np.ndarray, Y: np.ndarray, centre_G: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(mm the closing-region centre moved, degrees turned) per pair from X to Y, each the
    larger of the pair's two arms.

    Args:
        X, Y: (M, 2, 4, 4) poses before and after, m. centre_G: (2, 3) each arm's
            closing-region centre in its G, m.
    """
    c0 = np.einsum("kaij,aj->kai", X[..., :3, :3], centre_G) + X[..., :3, 3]
    c1 = np.einsum("kaij,aj->kai", Y[..., :3, :3], centre_G) + Y[..., :3, 3]
    R = np.einsum("kaji,kajl->kail", X[..., :3, :3], Y[..., :3, :3])
    cos = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1) / 2, -1, 1)
    return 1000 * np.linalg.norm(c1 - c0, axis=-1).max(1), np.degrees(np.arccos(cos)).max(1)
