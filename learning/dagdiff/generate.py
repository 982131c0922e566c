"""Generating dual-arm pairs with a DAGDiff checkpoint, written as a generated-grasps file.

The object is a library object (name, dimension seed), a mesh file (with a scale) or a bare
point cloud, as for CGDF (``learning.generation.objects``); sampling runs in the object's frame W,
so ``drake-grasp evaluate FILE`` scores the pairs where they are. The file holds ``grasps/grasps``
(N, 2, 4, 4) and ``grasps/energy`` (N,), no singles.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import drake_grasp
from learning.cgdf.model import gripper_query_points
from learning.dagdiff.sampler import sample_pairs
from learning.diffusion.langevin import energy_filter
from learning.generation.chunks import SamplingProgress, chunk_sizes, derived_seed
from learning.generation.objects import GenerationRequest, load_generator
from learning.generation.output import checkpoint_meta, write_generation


@dataclass
class PairGenerationResult:
    """Generated pairs (W, metres).

    Attributes:
        pairs: (N, 2, 4, 4) X_WG after the energy filter, lowest energy first. energy: (N,).
        cloud: (P, 3) the cloud the model saw. grippers: (left, right) names.
        fc_guidance, collision_guidance: which guidance the sampler used.
        path: the file written, or None.
        shortfall: why fewer pairs than asked were kept, or None (all of them).
    """

    pairs: np.ndarray
    energy: np.ndarray
    cloud: np.ndarray
    grippers: tuple[str, str]
    fc_guidance: bool
    collision_guidance: bool
    path: Path | None
    shortfall: str | None = None


def _guidance(asked: bool | None, trained: bool, enabled: bool, name: str, ckpt) -> bool:
    if asked is None:
        return trained and enabled
    if asked and not trained:
        raise ValueError(
            f"checkpoint {str(ckpt)!r} has no trained {name} head; train its stage "
            f"(drake-grasp train dagdiff --stage ...) or sample without {name} guidance"
        )
    return bool(asked)


def generate(
    ckpt: str | os.PathLike | None = None,
    *,
    fc_guidance: bool | None = None,
    collision_guidance: bool | None = None,
    **request,
) -> PairGenerationResult:
    """Generates n dual-arm pairs on one object with a DAGDiff checkpoint.

    Args:
        ckpt: the checkpoint (``drake-grasp train dagdiff``; the last stage's holds every head);
            None: the shipped ``small`` one (learning/checkpoints/README.md).
        fc_guidance, collision_guidance: use the FC / collision head (None: where the
            checkpoint trained it and its config enables it; False: the ablations).
        request: the fields of ``learning.generation.objects.GenerationRequest``, as keywords:
            n, out, object (object_seed) | mesh (scale) | points, seed, device, grippers, chunk,
            progress, overwrite.
            n: pairs wanted; ``ceil(n / sampler.energy_quantile)`` chains run, the energy
            filter keeps those at or below the quantile and the n lowest-energy of them are
            written. grippers: (left, right) names, None: the checkpoint's; other grippers
            move their own query points (the model's features are the trained ones). seed: of
            the cloud draw and the first chunk's chains (later chunks' are
            ``derived_seed(seed, chunk index)``). chunk: pair chains run at once.

    Raises:
        ValueError: not exactly one of object, mesh and points; a checkpoint of another learner;
            guidance asked of a head that was not trained; a cloud that cannot be used.
        TypeError: a keyword that is not a request field.
        FileNotFoundError: no checkpoint file.
        IsADirectoryError, PermissionError, FileExistsError: ``out`` cannot be written
            (found before any sampling; ``overwrite``: an existing file may be replaced).
    """
    request = GenerationRequest(**request)
    n, out, seed, chunk, grippers = (
        request.n,
        request.out,
        request.seed,
        request.chunk,
        request.grippers,
    )
    ckpt, model, config, state, source = load_generator(ckpt, "dagdiff", request)
    names = tuple(state["grippers"]) if grippers is None else tuple(grippers)
    if len(names) != 2:
        raise ValueError(f"--gripper takes (left, right) names, got {list(names)}")
    if grippers is not None:
        specs = [drake_grasp.load_gripper(g) for g in names]
        model.set_query_points([gripper_query_points(g, config.model.query_points) for g in specs])
    trained = [bool(v) for v in model.heads_trained]
    fc = _guidance(fc_guidance, trained[0], config.fc_head, "force-closure", ckpt)
    collision = _guidance(collision_guidance, trained[1], config.collision_head, "collision", ckpt)
    cloud = source.cloud
    quantile = config.sampler.energy_quantile
    chains = n if quantile >= 1.0 else math.ceil(n / quantile)
    bar = SamplingProgress(chains, chunk=chunk, unit="pair", enabled=request.progress)
    X_chunks, energy_chunks = [np.zeros((0, 2, 4, 4))], [np.zeros(0)]
    try:
        for index, size in enumerate(chunk_sizes(chains, chunk)):
            X, energy = sample_pairs(
                model,
                cloud,
                size,
                config=config,
                seed=seed if index == 0 else derived_seed(seed, 0, index),
                fc_guidance=fc,
                collision_guidance=collision,
            )
            X_chunks.append(X)
            energy_chunks.append(energy)
            bar(size)
    finally:
        bar.close()
    X, energy = np.concatenate(X_chunks), np.concatenate(energy_chunks)
    keep = np.flatnonzero(energy_filter(energy, quantile))
    keep = keep[np.argsort(energy[keep], kind="stable")][:n]
    shortfall = None
    if len(keep) < n:
        shortfall = (
            f"only {len(keep)} of {n} pairs: the energy filter (quantile {quantile:g}) kept "
            f"{len(keep)} of the {chains} sampled"
        )
    result = PairGenerationResult(
        X[keep], energy[keep], cloud, names, fc, collision, None, shortfall=shortfall
    )
    if out is not None:
        meta = checkpoint_meta("dagdiff", ckpt, state, seed=seed, n=n) | {
            "sampler": dict(vars(config.sampler)),
            "diffusion": dict(vars(config.diffusion)),
            "fc_guidance": fc,
            "collision_guidance": collision,
            "sampled": int(chains),
            "kept": len(keep),
            "pairs": "dagdiff",
            "chunk": int(chunk),
            "pairs_asked": int(n),
            "pairs_made": len(keep),
            "pairs_short": shortfall,
        }
        result.path = write_generation(
            out, source, names, meta, pairs=result.pairs, pairs_energy=result.energy
        )
    return result
