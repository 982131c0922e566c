"""DA2's dual-arm force-closure test (Zhai et al., "DA2 Dataset: Toward Dexterity-Aware Dual-Arm
Grasping", RA-L 2022), batched over pairs, and how often its labels disagree with ours.

    da2 = da2_force_closure(p_WC, n_WC, obj.mesh.centroid)   # p_WC, n_WC: (N, 4, 3)
    da2.stable, da2.loss_8a, da2.loss_8b, da2.min_eigenvalue
    label_disagreement(read_grasp_file(path))                 # file built with --labels da2

Source. The released code, github.com/ymxlzgy/DA2 (read at commit ba905d08):

* ``dexnet/grasping/force_closure_detection.py``, class ``FCLoss``: ``x_to_G`` (the grasp
  matrix), ``loss_8a`` (the eigenvalue penalty), ``loss_8b`` (the wrench of the normals),
  ``eps = 0.01``. ``fc_loss`` returns (loss_8a, loss_8b); its friction term ``loss_8c`` is
  commented out, so ``FCLoss.mu`` is never used: there is no friction cone in the test.
* ``dexnet/grasping/quality.py``, ``PointGraspMetrics3D.Dual_force_closure_batch``: the
  thresholds, ``loss_8a < 0.01`` and ``loss_8b < 1``, each value set to 0 where it fails
  ("0 is not qualified"); it returns ``(loss_8a * loss_8b, loss_8b)``.
* ``dexnet/grasping/grasp_sampler.py``, ``GraspSampler.generate_grasps``: calls it on the four
  contact points of a pair with ``-grasp_normals`` (the inward normals), keeps the pairs where
  ``a * 1e3 != 0``, and stores ``1 - loss_8b`` as ``qualities/Force_closure`` (this is the
  labelling that ``scripts/generate_dual_dataset*.py`` ran). Before sampling it translates the
  mesh so that trimesh's ``mesh.centroid`` (the area-weighted surface centroid) is the origin:
  moments are about that point.

``FCLoss`` is the differentiable force-closure estimator of Liu et al. (RA-L 2021); its loss
names follow that paper's eqs. 8a-8c, which read as conditions G G^T >= eps I and G c = 0 for
the unit normals c (plus the friction term DA2 leaves out). The DA2 paper's own text was not
available here; this module implements the released code. Definitions, for K contacts at p_i (about
the reference point R) with unit inward normals n_i, each contact pushing with a unit force
along its normal, no external wrench, no force bound, no mass:

    G = [[I, ..., I], [[p_1]x, ..., [p_K]x]]                 (6, 3K); forces in W, m for torques
    loss_8a = sum_k max(eps - lambda_k(G G^T), 0)^2          eps = 0.01 (m^2 on the torque block)
    loss_8b = ||G c||^2 = ||sum_i n_i||^2 + ||sum_i p_i x n_i||^2,   c = (n_1, ..., n_K)

(so the sign convention of the normals cannot change a DA2 label: ||G (-c)|| = ||G c||).

Rules (``rule=``):

* ``"released"`` (the default, what labelled the DA2 data set): stable when
  0 < loss_8a < 0.01 and 0 < loss_8b < 1, the batch function read literally. Because every
  eigenvalue of the PSD matrix G G^T is >= 0, loss_8a <= 6 eps^2 = 6e-4 < 0.01 always, so the
  first condition reduces to loss_8a > 0, i.e. lambda_min(G G^T) < eps; and an exactly balanced
  pair (loss_8b = 0) is rejected by the 0-means-failed encoding.
* ``"strict"``: lambda_min(G G^T) >= eps and loss_8b < 1, the estimator's intent (8a as a
  condition, 8b under DA2's threshold).

Why the released rule's eigenvalue condition is (almost) always met, and the strict one never,
for parallel-jaw pairs: take the torque direction u along the line through the midpoints of
the two grippers' contact segments (lengths d_1, d_2). The Schur complement of the force block
of G G^T is sum_i [q_i]x [q_i]x^T with q_i the contacts about their mean, and
u^T (...) u = sum_i |q_i x u|^2 <= (d_1^2 + d_2^2) / 2, so lambda_min(G G^T) <= (d_1^2 + d_2^2) / 2,
below eps = 0.01 m^2 whenever both contact spans are under 0.1 m (the Robotiq 2F-85 opens
0.085 m, the Franka hand 0.08 m). So on real pairs the DA2 label is 0 < loss_8b < 1: the summed
unit normals and their moments nearly cancel. Nothing in it depends on the object's weight, the
friction coefficient or a force limit; and because it asks nothing of the rank, one gripper's
two antipodal contacts pass it too (DA2's pairing removes such pairs beforehand: it drops pairs
whose grasps are closer than 0.05 by ``ParallelJawPtGrasp3D.array_distance``).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

# FCLoss.eps: the eigenvalue floor of G G^T, m^2 on the torque block (contacts in metres).
DA2_EIGENVALUE_EPS = 0.01
# Dual_force_closure_batch: loss_8a must stay below this (-)...
DA2_LOSS_8A_MAX = 0.01
# ...and loss_8b = ||G c||^2 below this (mixed units: squared unit forces and squared metres).
DA2_LOSS_8B_MAX = 1.0
DA2_RULES = ("released", "strict")
# The quality name under which `drake-grasp build --labels da2` stores the released label.
DA2_QUALITY = "da2_force_closure"


@dataclass(frozen=True)
class DA2Result:
    """DA2's force-closure test of N grasps.

    Attributes:
        stable: (N,) bool, passes under the chosen rule.
        loss_8a: (N,) sum_k max(eps - lambda_k(G G^T), 0)^2 (m^4 on the torque block).
        loss_8b: (N,) ||G c||^2, the squared wrench of unit forces along the inward normals.
        min_eigenvalue: (N,) lambda_min(G G^T).
        quality: (N,) 1 - loss_8b, what DA2 stores as ``qualities/Force_closure`` (for the
            pairs it keeps).
        rule: "released" or "strict".
    """

    stable: np.ndarray
    loss_8a: np.ndarray
    loss_8b: np.ndarray
    min_eigenvalue: np.ndarray
    quality: np.ndarray
    rule: str


def da2_grasp_matrix(p_WC: np.ndarray, p_WR: np.ndarray) -> np.ndarray:
    """DA2's grasp matrix (``FCLoss.x_to_G``): forces in W, moments about R, no contact frames.

    Args:
        p_WC: (N, K, 3) contact points in W, m.
        p_WR: (3,) or (N, 3) the reference point R in W, m.

    Returns:
        (N, 6, 3K) G, with G[:, :3, 3i:3i+3] = I and G[:, 3:, 3i:3i+3] = [p_RCi]x.
    """
    p_RC = np.asarray(p_WC, float) - np.asarray(p_WR, float).reshape(-1, 1, 3)
    n, k = p_RC.shape[:2]
    x, y, z = p_RC[..., 0], p_RC[..., 1], p_RC[..., 2]
    zero = np.zeros_like(x)
    skew = np.stack(
        [np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)],
        axis=-2,
    )  # (N, K, 3, 3), skew[..., r, c] = [p]x[r, c]
    eye = np.broadcast_to(np.eye(3), (n, k, 3, 3))
    blocks = np.concatenate([eye, skew], axis=-2)  # (N, K, 6, 3)
    return blocks.transpose(0, 2, 1, 3).reshape(n, 6, 3 * k)


def da2_force_closure(
    p_WC: np.ndarray,
    n_WC: np.ndarray,
    p_WR: np.ndarray,
    *,
    rule: str = "released",
) -> DA2Result:
    """DA2's dual-arm force-closure test of N grasps (see the module docstring for the source).

    Args:
        p_WC: (N, K, 3) contact points in W, m (K = 4 for a dual-arm pair; any K >= 1 works).
        n_WC: (N, K, 3) inward contact normals in W (normalised here: DA2's forces are unit).
        p_WR: (3,) or (N, 3) the point in W the moments are taken about, m. DA2 used the mesh's
            surface centroid (trimesh ``mesh.centroid``).
        rule: "released" (DA2's batch code, the default) or "strict" (see the module
            docstring).

    Returns:
        The labels and the two losses.

    Raises:
        ValueError: shapes that differ or are not (N, K, 3), a non-finite value, a normal of
            zero length, or an unknown rule.
    """
    if rule not in DA2_RULES:
        raise ValueError(f"rule={rule!r} is not known; choose one of {DA2_RULES}")
    p = np.asarray(p_WC, float)
    normals = np.asarray(n_WC, float)
    if p.ndim != 3 or p.shape[-1] != 3 or normals.shape != p.shape:
        raise ValueError(
            f"p_WC and n_WC must both be (N, K, 3); got {p.shape} and {normals.shape} "
            "(one grasp: add a leading axis)"
        )
    if not (np.isfinite(p).all() and np.isfinite(normals).all()):
        raise ValueError(
            "p_WC or n_WC holds NaN or inf; label only pairs whose contacts were all found"
        )
    length = np.linalg.norm(normals, axis=-1, keepdims=True)
    if p.size and not (length > 0).all():
        raise ValueError("n_WC holds a normal of zero length; pass unit inward normals")
    c = (normals / np.where(length > 0, length, 1.0)).reshape(len(p), 3 * p.shape[1], 1)
    G = da2_grasp_matrix(p, p_WR)
    eigenvalues = np.linalg.eigvalsh(G @ G.transpose(0, 2, 1))  # (N, 6), ascending
    loss_8a = np.sum(np.maximum(DA2_EIGENVALUE_EPS - eigenvalues, 0.0) ** 2, axis=-1)
    loss_8b = np.sum((G @ c)[..., 0] ** 2, axis=-1)
    if rule == "released":
        stable = (loss_8a > 0) & (loss_8a < DA2_LOSS_8A_MAX)
        stable &= (loss_8b > 0) & (loss_8b < DA2_LOSS_8B_MAX)
    else:
        stable = (eigenvalues[:, 0] >= DA2_EIGENVALUE_EPS) & (loss_8b < DA2_LOSS_8B_MAX)
    return DA2Result(
        stable=stable,
        loss_8a=loss_8a,
        loss_8b=loss_8b,
        min_eigenvalue=eigenvalues[:, 0],
        quality=1.0 - loss_8b,
        rule=rule,
    )


def label_disagreement(data, *, key: str = DA2_QUALITY) -> dict[str, int | float]:
    """How often our force-closure labels and DA2's disagree on the same pairs.

    Args:
        data: a ``GraspDataset`` (``drake_grasp.dataset.read_grasp_file``) of a file built with
            ``--labels da2``, or an iterable of them (counts summed over the files).
        key: the quality holding the DA2 label.

    Returns:
        {"n", "ours_pass_da2_fail", "ours_fail_da2_pass", "both_pass", "both_fail",
        "agreement"}: pair counts, and the fraction of pairs with equal labels (NaN for n = 0).

    Raises:
        KeyError: a data set without the quality ``key`` (built without ``--labels da2``).
        ValueError: a quality whose length differs from the labels'.
    """
    datasets = [data] if hasattr(data, "labels") else list(_as_iterable(data))
    names = ("ours_pass_da2_fail", "ours_fail_da2_pass", "both_pass", "both_fail")
    counts = dict.fromkeys(names, 0)
    n = 0
    for item in datasets:
        if key not in item.qualities:
            raise KeyError(
                f"{getattr(item, 'path', 'the data set')}: no quality {key!r} (has "
                f"{sorted(item.qualities)}); rebuild it with 'drake-grasp build --labels da2'"
            )
        ours = np.asarray(item.labels, bool).reshape(-1)
        theirs = np.asarray(item.qualities[key]).reshape(-1).astype(bool)
        if ours.shape != theirs.shape:
            raise ValueError(
                f"{getattr(item, 'path', 'the data set')}: {key!r} has {theirs.size} values for "
                f"{ours.size} labels"
            )
        counts["ours_pass_da2_fail"] += int(np.sum(ours & ~theirs))
        counts["ours_fail_da2_pass"] += int(np.sum(~ours & theirs))
        counts["both_pass"] += int(np.sum(ours & theirs))
        counts["both_fail"] += int(np.sum(~ours & ~theirs))
        n += ours.size
    agree = counts["both_pass"] + counts["both_fail"]
    return {"n": n, **counts, "agreement": agree / n if n else float("nan")}


def _as_iterable(data) -> Iterable:
    if isinstance(data, (str, bytes)) or not isinstance(data, Iterable):
        raise TypeError(
            f"data must be a GraspDataset or an iterable of them, got {type(data).__name__}"
        )
    return data
