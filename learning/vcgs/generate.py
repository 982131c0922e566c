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

from learning.generation.objects import GenerationRequest
from learning.generation.output import GenerationResult
from learning.generation.regions import TargetRegion
from learning.generation.single_arm import PartSampler, generate_single_arm
from learning.vcgs.sampler import Refinement, sample_count, sample_vcgs


def generate(
    ckpt: str | os.PathLike | None = None,
    *,
    target_region: TargetRegion | str | Sequence[TargetRegion | str] | None = None,
    pairs: bool = False,
    **request,
) -> GenerationResult:
    """Generates grasps on one object with a VCGS checkpoint (``drake-grasp train vcgs``).

    Args:
        ckpt: the checkpoint (None: the shipped ``small`` one).
        target_region: sample on this region (``TargetRegion`` or its text), or on each of two
            regions, one per arm (with ``pairs``; the singles written are both regions').
        pairs: also form dual-arm pairs (farthest regions, or across the two regions; at most
            n, the result's ``shortfall`` says why where fewer).
        request: the fields of ``learning.generation.objects.GenerationRequest``, as keywords:
            n, out, object (object_seed) | mesh (scale) | points, seed, device, grippers, chunk,
            progress, overwrite.
            n: grasps to deliver (with ``pairs``: pairs wanted; 2 n singles are sampled for
            them, or n on each of two regions); seed: of the cloud draw and of z (region i's
            samples use seed + i); grippers: both must be the checkpoint's gripper; chunk:
            grasps decoded at once.

    Returns:
        A ``GenerationResult`` (energy: the negated evaluator logits).

    Raises:
        ValueError: not exactly one of object, mesh and points; a cloud, a gripper or a
            target region that cannot be used; more than two regions, or two without
            ``pairs``; a checkpoint of another learner (naming it).
        TypeError: a keyword that is not a request field.
        FileNotFoundError: no checkpoint file.
        IsADirectoryError, PermissionError, FileExistsError: ``out`` cannot be written
            (found before any sampling; ``overwrite``: an existing file may be replaced).
    """
    request = GenerationRequest(**request)

    def sampler(loaded, count: int, parts: list, gripper) -> PartSampler:
        config = loaded.config
        keep_fraction = config.sampler.keep_fraction

        def sample_part(part, part_seed: int, progress):
            return sample_vcgs(
                loaded.model,
                loaded.source.cloud,
                count,
                keep_fraction=keep_fraction,
                seed=part_seed,
                part=part,
                chunk=request.chunk,
                progress=progress,
                refinement=Refinement.of(config.sampler),
            )

        meta = {
            "sampler": dict(vars(config.sampler)),
            "latent_dim": int(config.model.latent_dim),
            "region_conditioned": bool(parts),
        }
        return PartSampler(sample_part, sample_count(count, keep_fraction), meta)

    return generate_single_arm(
        ckpt, "vcgs", request, target_region=target_region, pairs=pairs, sampler=sampler
    )
