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

import os
from collections.abc import Sequence

import numpy as np

import drake_grasp
from drake_grasp.evaluation.metrics import TG_THRESHOLD_M
from learning.cgdf.config import check_learner
from learning.cgdf.sampler import sample_grasps
from learning.diffusion.langevin import energy_filter
from learning.generation.chunks import DEFAULT_CHUNK, SamplingProgress, chunk_sizes
from learning.generation.inputs import check_grippers
from learning.generation.objects import load_generator
from learning.generation.output import GenerationResult, checkpoint_meta
from learning.generation.regions import TargetRegion, on_region
from learning.generation.single_arm import region_parts, single_arm_result


def generate(
    ckpt: str | os.PathLike | None = None,
    *,
    learner: str = "cgdf",
    n: int,
    out: str | os.PathLike | None = None,
    object: str | None = None,  # noqa: A002 (the command line's --object)
    object_seed: int = 0,
    mesh: str | os.PathLike | None = None,
    scale: float | None = None,
    points: np.ndarray | str | os.PathLike | None = None,
    target_region: TargetRegion | str | Sequence[TargetRegion | str] | None = None,
    region_mode: str = "guided",
    pairs: bool = False,
    seed: int = 0,
    device: str = "cpu",
    grippers: Sequence[str] | None = None,
    chunk: int = DEFAULT_CHUNK,
    progress: bool = False,
    overwrite: bool = True,
) -> GenerationResult:
    """Generates grasps on one object with a CGDF or SE(3)-DiF checkpoint.

    Args:
        ckpt: the checkpoint (``drake-grasp train LEARNER``); None: the learner's ``small``
            checkpoint that ships with the package (``LearnerSpec.shipped_checkpoint``, see
            learning/checkpoints/README.md).
        learner: "cgdf" or "se3dif": the learner the checkpoint must be of; the file's
            ``meta/config`` "generator" names it.
        n: grasps to sample (pairs: pairs wanted; 2 n singles are sampled for them).
        out: generated-grasps file to write (``.h5``), or None.
        object: library name, with ``object_seed``; or ``mesh`` (with ``scale``); or
            ``points``, a (P, 3) cloud in m (array or ``.npy``) with no object for the evaluator.
        target_region: sample on this region (``TargetRegion`` or its text), or on each of
            two regions, one per arm (with ``pairs``: n grasps on each region, paired across
            them by summed energy; the singles written are both regions' grasps).
        region_mode: "guided" (part-guided diffusion) or "filter" (the naive alternative of
            the sample-efficiency ablation: sample on the whole object, keep the grasps whose
            centre is within the TG threshold, 6 cm, of a part point).
        pairs: also form dual-arm pairs by the farthest-region heuristic (at most n; the
            result's ``shortfall`` says why where fewer).
        seed: of the cloud draw and the sampler. device: "cpu", "cuda" or "auto".
        grippers: (left, right) asked for; both must be the checkpoint's gripper (None: it).
        chunk: Langevin chains run at once (``DEFAULT_CHUNK``; memory is one chunk's).
        progress: a tqdm bar on stderr, and for n over one chunk the cost said up front.
        overwrite: whether an existing ``out`` may be replaced (the command: ``--overwrite``).

    Raises:
        ValueError: not exactly one of object, mesh and points (naming them); a cloud, a
            gripper or a target region that cannot be used; more than two regions, or two
            without ``pairs``; a checkpoint of another learner.
        FileNotFoundError: no checkpoint file (or none shipped for the learner).
        IsADirectoryError, PermissionError, FileExistsError: ``out`` cannot be written
            (found before any sampling).
    """
    check_learner(learner)
    if region_mode not in ("guided", "filter"):
        raise ValueError(f"region_mode must be 'guided' or 'filter', got {region_mode!r}")
    chunk_sizes(1, chunk)
    ckpt, model, config, state, source = load_generator(
        ckpt,
        learner,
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
    guided = bool(parts) and region_mode == "guided"
    bar = SamplingProgress(count * max(1, len(parts)), chunk=chunk, enabled=progress)

    def sample_part(part, part_seed: int):
        X, energy = sample_grasps(
            model,
            cloud,
            count,
            config=config,
            seed=part_seed,
            part=part if guided else None,
            chunk=chunk,
            progress=bar,
        )
        keep = energy_filter(energy, config.sampler.energy_quantile)
        if part is not None and not guided:
            keep &= on_region(X, part, gripper.tcp_offset, TG_THRESHOLD_M)
        return X[keep], energy[keep], count

    meta = checkpoint_meta(learner, ckpt, state, seed=seed, n=n) | {
        "sampler": dict(vars(config.sampler)),
        "diffusion": dict(vars(config.diffusion)),
        "part_guided": guided,
        "region_filter": bool(parts) and not guided,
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
