"""Generating grasps with a trained CGDF (or SE(3)-DiF) checkpoint, written as a grasps file.

The object is a library object (name, dimension seed), a mesh file (with a scale), or a bare
point cloud; its cloud of ``data.num_points`` surface points is drawn with the seed. Sampling
runs in the object's frame W (the model centres on the cloud mean itself), so the poses written
are X_WG of the object where it is, and ``drake-grasp evaluate FILE`` scores them as they are.

What is checked before any sampling (``learning.generation.inputs``): the object (a
``--points`` cloud is read and checked like a mesh), the gripper asked against the checkpoint's,
the target regions (finite, on the object) and that the output file can be written. Sampling
runs ``DEFAULT_CHUNK`` chains at a time (``learning.generation.chunks``), so memory does not grow
with n; a ``progress`` bar shows the chains done and, for n over one chunk, the cost up front.
Pairs: 2 n singles are sampled (n on each of two regions) and paired, each single used once;
where they hold fewer than n collision-free pairs, the shortfall and its reason are stated (the
result's ``shortfall``, printed by the command, and ``meta/config``'s pairs_asked / pairs_made
/ pairs_short), never silent. The file stores the mesh's hash and scale
(``drake_grasp.dataset.generated``) and the target regions, so that ``evaluate`` checks the
object and recomputes TG from the file alone.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import numpy as np

from drake_grasp.evaluation.metrics import TG_THRESHOLD_M
from learning.cgdf.config import check_learner
from learning.cgdf.sampler import sample_grasps
from learning.diffusion.langevin import energy_filter
from learning.generation.objects import GenerationRequest
from learning.generation.output import GenerationResult
from learning.generation.regions import TargetRegion, on_region
from learning.generation.single_arm import PartSampler, generate_single_arm


def generate(
    ckpt: str | os.PathLike | None = None,
    *,
    learner: str = "cgdf",
    target_region: TargetRegion | str | Sequence[TargetRegion | str] | None = None,
    region_mode: str = "guided",
    pairs: bool = False,
    **request,
) -> GenerationResult:
    """Generates grasps on one object with a CGDF or SE(3)-DiF checkpoint.

    Args:
        ckpt: the checkpoint (``drake-grasp train LEARNER``); None: the learner's ``small``
            checkpoint that ships with the package (``LearnerSpec.shipped_checkpoint``, see
            learning/checkpoints/README.md).
        learner: "cgdf" or "se3dif": the learner the checkpoint must be of; the file's
            ``meta/config`` "generator" names it.
        target_region: sample on this region (``TargetRegion`` or its text), or on each of
            two regions, one per arm (with ``pairs``: n grasps on each region, paired across
            them by summed energy; the singles written are both regions' grasps).
        region_mode: "guided" (part-guided diffusion) or "filter" (the naive alternative of
            the sample-efficiency ablation: sample on the whole object, keep the grasps whose
            centre is within the TG threshold, 6 cm, of a part point).
        pairs: also form dual-arm pairs by the farthest-region heuristic (at most n; the
            result's ``shortfall`` says why where fewer).
        request: the fields of ``learning.generation.objects.GenerationRequest``, as keywords:
            n, out, object (object_seed) | mesh (scale) | points, seed, device, grippers, chunk,
            progress, overwrite.
            n: grasps wanted (with ``pairs``: pairs wanted; 2 n singles are sampled for
            them); with ``sampler.energy_quantile`` q < 1, ceil(n / q) chains run and the n
            lowest-energy of those at or below the quantile are kept, as DAGDiff's pairs;
            grippers: both must be the checkpoint's gripper; chunk: Langevin chains.

    Raises:
        ValueError: not exactly one of object, mesh and points (naming them); a cloud, a
            gripper or a target region that cannot be used; more than two regions, or two
            without ``pairs``; a checkpoint of another learner.
        TypeError: a keyword that is not a request field.
        FileNotFoundError: no checkpoint file (or none shipped for the learner).
        IsADirectoryError, PermissionError, FileExistsError: ``out`` cannot be written
            (found before any sampling).
    """
    check_learner(learner)
    if region_mode not in ("guided", "filter"):
        raise ValueError(f"region_mode must be 'guided' or 'filter', got {region_mode!r}")
    request = GenerationRequest(**request)

    def sampler(loaded, count: int, parts: list, gripper) -> PartSampler:
        model, config, cloud = loaded.model, loaded.config, loaded.source.cloud
        guided = bool(parts) and region_mode == "guided"

        # As DAGDiff's: ceil(count / quantile) chains, so that the filter leaves count.
        quantile = config.sampler.energy_quantile
        chains = count if quantile >= 1.0 else math.ceil(count / quantile)

        def sample_part(part, part_seed: int, progress):
            X, energy = sample_grasps(
                model,
                cloud,
                chains,
                config=config,
                seed=part_seed,
                part=part if guided else None,
                chunk=request.chunk,
                progress=progress,
            )
            keep = energy_filter(energy, quantile)
            if part is not None and not guided:
                keep &= on_region(X, part, gripper.tcp_offset, TG_THRESHOLD_M)
            kept = np.flatnonzero(keep)
            # In sample order, as before the filter left more than count.
            kept = np.sort(kept[np.argsort(energy[kept], kind="stable")[:count]])
            return X[kept], energy[kept], chains

        meta = {
            "sampler": dict(vars(config.sampler)),
            "diffusion": dict(vars(config.diffusion)),
            "part_guided": guided,
            "region_filter": bool(parts) and not guided,
        }
        return PartSampler(sample_part, chains, meta)

    return generate_single_arm(
        ckpt, learner, request, target_region=target_region, pairs=pairs, sampler=sampler
    )
