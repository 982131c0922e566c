"""Single-arm grasps of one gripper on one object: candidates, pruning, exact scene check.

The stages, in order (DG16M, thesis 4.3.2.1):

1. antipodal candidates with axes in the friction cone (:mod:`antipodal`);
2. a seeded shuffle, then, batch by batch until the target count is reached:
3. a one-sided prefilter that drops candidates whose swept boxes certainly hit the object
   (:mod:`prefilter`; it never drops a grasp the exact check would keep);
4. the exact Drake check: the fingers close on the object (contacts found) and neither palm nor
   fingers touch it anywhere on the last ``approach_sweep`` metres of the approach. The sweep
   is the scene's (``SceneConfig(approach_sweep=0.05)``, its one owner), so that one query
   answers the whole approach (DG16M backs off in 11 steps of 5 mm: 11 queries);
5. greedy pruning of near-duplicates with DG16M's distance against all grasps accepted so far
   (:mod:`pruning`).
"""

# No `from __future__ import annotations`: Drake's yaml_load_typed reads SamplingConfig's field
# types at run time (a build's config embeds it).

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from drake_grasp.sampling.antipodal import antipodal_candidates
from drake_grasp.sampling.prefilter import SurfaceCollisionPrefilter
from drake_grasp.sampling.pruning import ANGLE_WEIGHT, PRUNE_DISTANCE, prune_near_duplicates

if TYPE_CHECKING:
    from drake_grasp.scene import GraspScene


@dataclass
class SamplingConfig:
    """Parameters of single-arm sampling (defaults: DG16M's released code).

    Attributes:
        num_grasps: target number of single-arm grasps per gripper.
        num_surface_points: surface points drawn per round of candidates.
        num_approach_angles: approach angles about each grasp axis.
        mu: friction coefficient of the sampling cone.
        prune_distance: pruning threshold of DG16M's distance, metres.
        angle_weight: DG16M's distance weight of a right angle between approach axes, metres.
        query_batch: candidates per exact scene query batch.
        max_rounds: rounds of fresh candidates before giving up on the target.
        prefilter_points: surface samples of the prefilter (0 disables it).
    """

    num_grasps: int = 500
    num_surface_points: int = 6000
    num_approach_angles: int = 4
    mu: float = 0.4
    prune_distance: float = PRUNE_DISTANCE
    angle_weight: float = ANGLE_WEIGHT
    query_batch: int = 256
    max_rounds: int = 3
    prefilter_points: int = 20000


@dataclass(frozen=True)
class SingleGrasps:
    """Collision-free single-arm grasps of one gripper, with their exact Drake contacts.

    Attributes:
        X_WG: (M, 4, 4) gripper poses in W.
        p_WC: (M, 2, 3) contact points [finger 1 (+x_G), finger 2 (-x_G)] in W, metres: the
            scene's ``single_contacts``, identical to what ``GraspScene.contacts`` returns for
            any pair holding the pose (the contacts of a pose have one definition).
        n_WC: (M, 2, 3) unit inward normals in W.
        widths: (M,) closing widths, metres.
        gripper: the gripper's name.
        num_candidates: antipodal candidates generated.
        num_queries: exact scene queries made.
    """

    X_WG: np.ndarray
    p_WC: np.ndarray
    n_WC: np.ndarray
    widths: np.ndarray
    gripper: str
    num_candidates: int = 0
    num_queries: int = 0

    def __len__(self) -> int:
        return len(self.X_WG)


def sample_single_grasps(
    scene: "GraspScene", *, arm: int = 0, config: SamplingConfig | None = None, seed: int = 0
) -> SingleGrasps:
    """Samples collision-free antipodal grasps of the scene's gripper ``arm``.

    Args:
        scene: a ``GraspScene`` built with ``SceneConfig(approach_sweep=...)`` (m, DG16M:
            0.05), the approach length checked for collisions.
        arm: 0 (left gripper) or 1 (right gripper).
        config: sampling parameters.
        seed: random seed; the same seed gives the same grasps.

    Returns:
        Up to ``config.num_grasps`` grasps, in the order they were accepted.

    Raises:
        ValueError: the scene was built without an approach sweep.
    """
    config = config or SamplingConfig()
    sweep = float(scene.config.approach_sweep)
    if not sweep > 0.0:
        raise ValueError(
            f"the scene's approach_sweep is {sweep} m: sampling checks the approach with the "
            "scene's swept boxes; build the scene with SceneConfig(approach_sweep=0.05) (DG16M)"
        )
    gripper = scene.grippers[arm]
    mesh = scene.obj.mesh
    rng = np.random.default_rng(seed)
    prefilter = None
    if config.prefilter_points > 0:
        prefilter = SurfaceCollisionPrefilter(
            mesh,
            gripper,
            sweep=sweep,
            num_surface_points=config.prefilter_points,
            seed=int(rng.integers(2**31)),
        )
    parts: dict[str, list[np.ndarray]] = {"X_WG": [], "p_WC": [], "n_WC": [], "widths": []}
    num_candidates = num_queries = num_kept = 0
    for _ in range(config.max_rounds):
        if num_kept >= config.num_grasps:
            break
        candidates = antipodal_candidates(
            mesh,
            gripper,
            num_surface_points=config.num_surface_points,
            num_approach_angles=config.num_approach_angles,
            mu=config.mu,
            seed=int(rng.integers(2**31)),
        )
        num_candidates += len(candidates)
        X_round = candidates.X_WG[rng.permutation(len(candidates))]
        for start in range(0, len(X_round), config.query_batch):
            if num_kept >= config.num_grasps:
                break
            batch = X_round[start : start + config.query_batch]
            if prefilter is not None:
                batch = batch[~prefilter.certainly_collides(batch)]
            if not len(batch):
                continue
            contacts = scene.single_contacts(batch, arm=arm)
            num_queries += len(batch)
            ok = contacts.found[:, arm] & ~contacts.object_collision[:, arm]
            ok &= np.isfinite(contacts.points[:, 2 * arm : 2 * arm + 2]).all(axis=(1, 2))
            index = np.flatnonzero(ok)
            # Greedy pruning against every grasp accepted so far, in acceptance order.
            previous = np.concatenate(parts["X_WG"]) if parts["X_WG"] else np.zeros((0, 4, 4))
            keep = prune_near_duplicates(
                np.concatenate([previous, batch[index]]),
                gripper.tcp_offset,
                threshold=config.prune_distance,
                angle_weight=config.angle_weight,
                limit=config.num_grasps,
            )
            index = index[keep[keep >= len(previous)] - len(previous)]
            parts["X_WG"].append(batch[index])
            parts["p_WC"].append(contacts.points[index, 2 * arm : 2 * arm + 2])
            parts["n_WC"].append(contacts.normals[index, 2 * arm : 2 * arm + 2])
            parts["widths"].append(contacts.widths[index, arm])
            num_kept += len(index)
    shapes = {"X_WG": (0, 4, 4), "p_WC": (0, 2, 3), "n_WC": (0, 2, 3), "widths": (0,)}
    arrays = {
        key: np.concatenate(value) if value else np.zeros(shapes[key])
        for key, value in parts.items()
    }
    return SingleGrasps(
        **arrays, gripper=gripper.name, num_candidates=num_candidates, num_queries=num_queries
    )
