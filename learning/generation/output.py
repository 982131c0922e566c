"""Writing generated grasps: the file every generator writes and the ``meta/config`` it holds.

The file stores the mesh's hash and scale (``drake_grasp.dataset.generated``) and the target
regions, so that ``evaluate`` checks the object and recomputes TG from the file alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from drake_grasp.dataset.generated import GeneratedGrasps, write_generated_file
from drake_grasp.evaluation.cache_keys import file_digest
from learning.generation.objects import GenerationObject


@dataclass
class GenerationResult:
    """Generated grasps (W, metres).

    Attributes:
        singles: (M, 4, 4) X_WG after the energy filter. energy: (M,).
        pairs: (N, 2, 4, 4) or None. pairs_energy: (N,) or None.
        cloud: (P, 3) the cloud the model saw. part: (K, 3) the target part or None.
        path: the file written, or None.
        shortfall: why fewer pairs than asked were made, or None (all of them).
        checked: whether Drake's query checked every grasp and pair written
            (``learning.generation.checked``). note: why nothing was checked (a bare cloud), or
            None. check: what was checked (``meta/config``'s "check": counts, factor, rounds,
            ranking), or None.
    """

    singles: np.ndarray
    energy: np.ndarray
    pairs: np.ndarray | None
    pairs_energy: np.ndarray | None
    cloud: np.ndarray
    part: np.ndarray | None
    path: Path | None
    shortfall: str | None = None
    checked: bool = False
    note: str | None = None
    check: dict | None = None


def checkpoint_meta(generator: str, ckpt: Path, state: dict, *, seed: int, n: int) -> dict:
    """The ``meta/config`` fields every generated file has: generator, checkpoint (path,
    sha256, steps), data set hash, seed, n and the torch CPU threads it sampled with (a seed
    gives the same samples at the same thread count only: another count sums in another order,
    and the Langevin chains amplify the last bits; benchmarks/RESULTS.md, 2026-12-24 evening)."""
    return {
        "generator": generator,
        "checkpoint": str(ckpt),
        "checkpoint_sha256": file_digest(ckpt),
        "checkpoint_steps": int(state["step"]),
        "dataset_hash": state["dataset_hash"],
        "seed": int(seed),
        "n": int(n),
        "torch_threads": torch.get_num_threads(),
    }


def write_generation(
    out,
    source: GenerationObject,
    gripper_names: tuple[str, str],
    meta: dict,
    *,
    singles: np.ndarray | None = None,
    singles_energy: np.ndarray | None = None,
    pairs: np.ndarray | None = None,
    pairs_energy: np.ndarray | None = None,
    target_regions: Sequence[np.ndarray] = (),
) -> Path:
    """Writes a generated-grasps file of ``source``'s object and the target regions sampled on.

    ``meta`` gains its "object": source, seed, name, scale and the mesh's sha256 (for the
    evaluator's check; none for a bare cloud).
    """
    meta = meta | {
        "object": {
            "source": source.object_file,
            "object_seed": source.object_seed,
            "name": source.name,
            "scale": float(source.scale),
        }
        | ({"mesh_sha256": source.mesh_sha256} if source.mesh_sha256 else {})
    }
    return write_generated_file(
        out,
        GeneratedGrasps(
            object_file=source.object_file,
            object_seed=source.object_seed,
            scale=source.scale,
            category=source.category,
            gripper_names=gripper_names,
            singles=singles,
            singles_energy=singles_energy,
            pairs=pairs,
            pairs_energy=pairs_energy,
            config=meta,
            target_regions=[np.asarray(region, float) for region in target_regions],
        ),
    )
