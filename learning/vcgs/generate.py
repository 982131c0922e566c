"""Generating grasps with a trained VCGS checkpoint, written as a generated-grasps file.

The object and its cloud are CGDF's (``learning.generation.objects.generation_object``: a library
object, a mesh or a bare cloud, ``data.num_points`` surface points drawn with the seed). The
cloud is centred on its mean for the model (as in training) and the grasps are moved back, so
the poses written are X_WG of the object where it is. A target region (CGDF's forms,
``learning.generation.regions.parse_target_region``) becomes the cloud's mask (each region point
marks its nearest cloud point); without one the mask is all ones. Per mask, z ~ N(0, I) decodes
ceil(n / keep_fraction) grasps and the evaluator keeps the best n; the stored energy is the
negated evaluator logit (low: good, as CGDF's energies). Pairs as CGDF's: by the farthest-region
rule (``farthest_region_pairs``) over 2 n grasps, or one region per arm (``region_pairs``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

import drake_grasp
from learning.generation.chunks import DEFAULT_CHUNK, SamplingProgress, chunk_sizes
from learning.generation.inputs import check_grippers
from learning.generation.objects import load_generator
from learning.generation.output import GenerationResult, checkpoint_meta
from learning.generation.regions import TargetRegion
from learning.generation.single_arm import region_parts, single_arm_result
from learning.vcgs.sampler import sample_count, sample_vcgs


def generate(
    ckpt: str | os.PathLike | None = None,
    *,
    n: int,
    out: str | os.PathLike | None = None,
    object: str | None = None,  # noqa: A002 (the command line's --object)
    object_seed: int = 0,
    mesh: str | os.PathLike | None = None,
    scale: float | None = None,
    points: np.ndarray | str | os.PathLike | None = None,
    target_region: TargetRegion | str | Sequence[TargetRegion | str] | None = None,
    pairs: bool = False,
    seed: int = 0,
    device: str = "cpu",
    grippers: Sequence[str] | None = None,
    chunk: int = DEFAULT_CHUNK,
    progress: bool = False,
    overwrite: bool = True,
) -> GenerationResult:
    """Generates grasps on one object with a VCGS checkpoint (``drake-grasp train vcgs``).

    Args:
        ckpt: the checkpoint (None: the shipped ``small`` one).
        n: grasps to deliver (pairs: pairs wanted; 2 n singles are sampled for them, or n on
            each of two regions).
        out: generated-grasps file to write (``.h5``), or None.
        object: library name, with ``object_seed``; or ``mesh`` (with ``scale``); or
            ``points``, a (P, 3) cloud in m (array or ``.npy``).
        target_region: sample on this region (``TargetRegion`` or its text), or on each of two
            regions, one per arm (with ``pairs``; the singles written are both regions').
        pairs: also form dual-arm pairs (farthest regions, or across the two regions; at most
            n, the result's ``shortfall`` says why where fewer).
        seed: of the cloud draw and of z (region i's samples use seed + i).
        device: "cpu", "cuda" or "auto".
        grippers: (left, right) asked for; both must be the checkpoint's gripper (None: it).
        chunk: grasps decoded at once. progress: a tqdm bar on stderr.

    Returns:
        A ``GenerationResult`` (energy: the negated evaluator logits).

    Raises:
        ValueError: not exactly one of object, mesh and points; a cloud, a gripper or a
            target region that cannot be used; more than two regions, or two without
            ``pairs``; a checkpoint of another learner (naming it).
        FileNotFoundError: no checkpoint file.
        IsADirectoryError, PermissionError, FileExistsError: ``out`` cannot be written
            (found before any sampling; ``overwrite``: an existing file may be replaced).
    """
    chunk_sizes(1, chunk)
    ckpt, model, config, state, source = load_generator(
        ckpt,
        "vcgs",
        device=device,
        object=object,
        object_seed=object_seed,
        mesh=mesh,
        scale=scale,
        points=points,
        seed=seed,
        out=out,
        overwrite=overwrite,
    )
    check_grippers(grippers, state["gripper"], ckpt)
    gripper = drake_grasp.load_gripper(state["gripper"])
    cloud = source.cloud
    parts, count = region_parts(
        target_region, cloud, part_points=config.sampler.part_points, pairs=pairs, n=n
    )
    keep_fraction = config.sampler.keep_fraction
    bar = SamplingProgress(
        sample_count(count, keep_fraction) * max(1, len(parts)), chunk=chunk, enabled=progress
    )

    def sample_part(part, part_seed: int):
        return sample_vcgs(
            model,
            cloud,
            count,
            keep_fraction=keep_fraction,
            seed=part_seed,
            part=part,
            chunk=chunk,
            progress=bar,
        )

    meta = checkpoint_meta("vcgs", ckpt, state, seed=seed, n=n) | {
        "sampler": dict(vars(config.sampler)),
        "latent_dim": int(config.model.latent_dim),
        "region_conditioned": bool(parts),
        "chunk": int(chunk),
    }
    try:
        return single_arm_result(
            sample_part,
            parts,
            seed=seed,
            source=source,
            gripper=gripper,
            n=n,
            pairs=pairs,
            regions=config.sampler.regions,
            out=out,
            meta=meta,
        )
    finally:
        bar.close()
