"""What the single-arm generators (CGDF, SE(3)-DiF, VCGS) share: regions, the draw, pairing.

Pairs: 2 n singles are sampled (n on each of two regions) and paired, each single used once;
where they hold fewer than n collision-free pairs, the shortfall and its reason are stated (the
result's ``shortfall``, printed by the command, and ``meta/config``'s pairs_asked / pairs_made
/ pairs_short), never silent. Where the object's mesh is known and ``raw`` is not asked, the
samples are checked by Drake first (``checked_single_arm_result``, ``learning.generation.checked``):
only the singles and pairs the evaluator's query passes are written.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

import drake_grasp
from learning.generation.checked import (
    CheckCounts,
    DrakeCheck,
    check_meta,
    drake_check,
    next_round,
    round_seed,
    say_round,
    shortfall_line,
    unchecked_meta,
)
from learning.generation.chunks import SamplingProgress
from learning.generation.inputs import check_grippers, check_region
from learning.generation.objects import (
    GenerationObject,
    GenerationRequest,
    LoadedGenerator,
    load_generator,
)
from learning.generation.output import GenerationResult, checkpoint_meta, write_generation
from learning.generation.pairs import farthest_region_pairs, region_pairs
from learning.generation.regions import target_regions


def region_parts(
    target_region, cloud: np.ndarray, *, part_points: int, pairs: bool, n: int
) -> tuple[list[np.ndarray], int]:
    """The target parts of a single-arm generator's ``target_region`` and the samples per part.

    Returns:
        (parts: 0, 1 or 2 (K, 3) point sets in W, samples to draw for each part (or for the whole
        object): n, or 2 n where one set of samples must give n pairs).

    Raises:
        ValueError: two regions without ``pairs``; more than two (``target_regions``).
    """
    regions = target_regions(target_region)
    if len(regions) == 2 and not pairs:
        raise ValueError("two target regions (one per arm) need --pairs")
    for region in regions:
        check_region(region, cloud)
    parts = [region.part(cloud, part_points) for region in regions]
    return parts, n if len(parts) == 2 else (2 * n if pairs else n)


SamplePart = Callable[[np.ndarray | None, int], tuple[np.ndarray, np.ndarray, int]]
"""A single-arm generator's sampling on one part: (part (K, 3) or None for the whole object,
seed) -> (X_WG (M, 4, 4) and energies (M,) of the samples kept, samples drawn)."""


def sample_parts(
    sample_part: SamplePart, parts: list[np.ndarray], seed: int
) -> tuple[list[np.ndarray], list[np.ndarray], int]:
    """Every part's samples (the whole object's where there is no part): the per-region loop of
    every single-arm generator. Part i samples with seed + i, so that region B's samples are not
    region A's copy.

    Returns:
        (X_WG per part, energies per part, samples drawn in all).
    """
    X_parts, energy_parts, sampled = [], [], 0
    for index, part in enumerate(parts or [None]):
        X, energy, drawn = sample_part(part, seed + index)
        X_parts.append(X)
        energy_parts.append(energy)
        sampled += drawn
    return X_parts, energy_parts, sampled


def single_arm_result(
    sample_part: SamplePart,
    parts: list[np.ndarray],
    *,
    seed: int,
    source: GenerationObject,
    gripper,
    n: int,
    pairs: bool,
    regions: int,
    out,
    meta: dict,
) -> GenerationResult:
    """A single-arm generator's raw result: its samples, the pairs where asked, the file written.

    Args:
        sample_part: samples one part (``SamplePart``), for each of ``parts`` (the 0, 1 or 2
            target parts, stored in the file) with ``seed`` + its index. n: pairs asked (with
            ``pairs``).
        meta: the generator's ``meta/config``; it gains kept, sampled, regions, the pairing,
            and with ``pairs`` pairs_asked, pairs_made and pairs_short (why fewer, or null).
    """
    X_parts, energy_parts, sampled = sample_parts(sample_part, parts, seed)
    pair_X = pair_energy = shortfall = None
    if pairs:
        pair_X, pair_energy = pair_singles(
            X_parts, energy_parts, source.cloud, gripper, n, regions=regions
        )
        if len(pair_X) < n:
            kept = sum(len(X) for X in X_parts)
            where = "across the two regions" if len(parts) == 2 else f"among {regions} regions"
            shortfall = (
                f"only {len(pair_X)} of {n} pairs: the {kept} grasps kept of {sampled} sampled "
                f"hold no more pairs {where} whose grippers do not collide (each grasp is used "
                "once); ask for more, or try another --sample-seed"
            )
    X, energy = np.concatenate(X_parts), np.concatenate(energy_parts)
    return _written(
        GenerationResult(X, energy, pair_X, pair_energy, source.cloud, None, None, shortfall),
        parts,
        sampled=sampled,
        source=source,
        gripper=gripper,
        n=n,
        pairs=pairs,
        out=out,
        meta=meta,
    )


def checked_single_arm_result(
    plan_of: Callable[[int], PartSampler],
    parts: list[np.ndarray],
    *,
    check: DrakeCheck,
    count: int,
    request: GenerationRequest,
    source: GenerationObject,
    gripper,
    pairs: bool,
    regions: int,
    meta: dict,
) -> GenerationResult:
    """A single-arm generator's result checked by Drake (``learning.generation.checked``).

    Rounds of samples on every part (``next_round`` of the raw path's ``count`` per part at a
    time) are centred on their contacts (``check.centred_singles``), and the singles
    ``check.singles`` passes are kept; with ``pairs`` they are paired as the raw path pairs
    them (``pair_singles``) and the pairs ``check.pairs`` passes are kept (the pairing's
    gripper test is not the evaluator's). The rounds stop once n singles (lowest
    energy first) or n pairs are kept, or at the cap (the result's ``shortfall`` says so).

    Args:
        plan_of: the learner's ``PartSampler`` for a number of samples per part.
        parts: the 0, 1 or 2 target parts. count: samples per part of the raw path.
    """
    n, seed = request.n, request.seed
    passed_X: list[list[np.ndarray]] = [[] for _ in parts or [None]]
    passed_energy: list[list[np.ndarray]] = [[] for _ in parts or [None]]
    sampled = rounds = kept = 0
    pair_X = pair_energy = None
    while size := next_round(count, n, sampled, kept):
        plan = plan_of(size)
        bar = SamplingProgress(
            plan.chains * max(1, len(parts)), chunk=request.chunk, enabled=request.progress
        )
        try:
            X_parts, energy_parts, _ = sample_parts(
                lambda part, part_seed, plan=plan, bar=bar: plan.sample(part, part_seed, bar),
                parts,
                round_seed(seed, rounds),
            )
        finally:
            bar.close()
        for index, (X, energy) in enumerate(zip(X_parts, energy_parts, strict=True)):
            X = check.centred_singles(X)
            ok = check.singles(X)
            passed_X[index].append(X[ok])
            passed_energy[index].append(energy[ok])
        sampled, rounds = sampled + size, rounds + 1
        X_kept = [np.concatenate(X) for X in passed_X]
        energy_kept = [np.concatenate(e) for e in passed_energy]
        if pairs:
            pair_X, pair_energy = pair_singles(
                X_kept, energy_kept, source.cloud, gripper, n, regions=regions
            )
            check.pairs_counts = CheckCounts("pair")  # the last pairing's, not every round's
            ok = check.pairs(pair_X)
            pair_X, pair_energy = pair_X[ok], pair_energy[ok]
            kept = len(pair_X)
        else:
            kept = sum(len(X) for X in X_kept)
        say_round(request.progress, rounds, kept, n, "pair" if pairs else "grasp", sampled)
    X, energy = np.concatenate(X_kept), np.concatenate(energy_kept)
    order = np.argsort(energy, kind="stable")[: None if pairs else n]
    unit = "pair" if pairs else "grasp"
    shortfall = None if kept >= n else shortfall_line(kept, n, unit, sampled, count)
    meta = meta | check_meta(check, base=count, sampled=sampled, rounds=rounds, ranked_by="energy")
    meta |= {"check_short": shortfall}
    result = GenerationResult(
        X[order], energy[order], pair_X, pair_energy, source.cloud, None, None, shortfall
    )
    return _written(
        result,
        parts,
        sampled=sampled * max(1, len(parts)),
        source=source,
        gripper=gripper,
        n=n,
        pairs=pairs,
        out=request.out,
        meta=meta,
        checked=True,
    )


def _written(
    result: GenerationResult,
    parts: list[np.ndarray],
    *,
    sampled: int,
    source: GenerationObject,
    gripper,
    n: int,
    pairs: bool,
    out,
    meta: dict,
    checked: bool = False,
) -> GenerationResult:
    """``result`` with its part and its file (where ``out`` is given): meta gains kept,
    sampled, regions, the pairing and, with ``pairs``, pairs_asked / pairs_made / pairs_short."""
    result.part = np.concatenate(parts) if parts else None
    result.checked = checked
    result.check = meta.get("check")
    if out is not None:
        meta = meta | {
            "kept": len(result.singles),
            "sampled": int(sampled),
            "regions": len(parts),
            "pairs": (None if not pairs else "regions" if len(parts) == 2 else "farthest_regions"),
        }
        if pairs:
            meta |= {
                "pairs_asked": int(n),
                "pairs_made": len(result.pairs),
                "pairs_short": result.shortfall,
            }
        result.path = write_generation(
            out,
            source,
            (gripper.name, gripper.name),
            meta,
            singles=result.singles,
            singles_energy=result.energy,
            pairs=result.pairs,
            pairs_energy=result.pairs_energy,
            target_regions=parts,
        )
    return result


def pair_singles(
    X_parts: list[np.ndarray],
    energy_parts: list[np.ndarray],
    cloud: np.ndarray,
    gripper,
    count: int,
    *,
    regions: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Dual-arm pairs of a single-arm learner's samples (same gripper on both arms).

    Args:
        X_parts: (M_i, 4, 4) X_WG of each target region's samples (two regions: one per arm,
            paired across them by summed energy), or one array (pairs by the farthest-region
            heuristic over ``regions`` regions). energy_parts: their (M_i,) energies.
        cloud: (P, 3) the object cloud, m in W. gripper: the ``GripperSpec``. count: pairs.

    Returns:
        (pairs (N, 2, 4, 4), pair energies (N,)), N <= count.
    """
    X, energy = np.concatenate(X_parts), np.concatenate(energy_parts)
    if len(X_parts) == 2:
        in_left = np.arange(len(X)) < len(X_parts[0])
        return region_pairs(X, energy, in_left, (gripper, gripper), count)
    return farthest_region_pairs(X, energy, cloud, (gripper, gripper), count, regions=regions)


class PartSampler(NamedTuple):
    """A single-arm learner's sampler for one request (``generate_single_arm``).

    Attributes:
        sample: (part or None, seed, progress) -> (X_WG kept, energies kept, samples drawn) on
            one part (``SamplePart`` with the progress bar).
        chains: samples drawn per part (for the progress bar's total).
        meta: the learner's fields of ``meta/config`` (its sampler settings, ...).
    """

    sample: Callable
    chains: int
    meta: dict


def generate_single_arm(
    ckpt,
    learner: str,
    request: GenerationRequest,
    *,
    target_region,
    pairs: bool,
    sampler: Callable[[LoadedGenerator, int, list[np.ndarray], object], PartSampler],
) -> GenerationResult:
    """A single-arm learner's generation (CGDF, SE(3)-DiF, VCGS), everything but its sampler.

    The checkpoint and the object (``load_generator``), the gripper asked against the
    checkpoint's, the target regions (``region_parts``), then ``sampler(loaded, samples per
    part, parts, gripper)`` on each part, the pairs where asked and the file
    (``single_arm_result``), with a progress bar over all parts' chains.
    """
    loaded = load_generator(ckpt, learner, request)
    state, config, source = loaded.state, loaded.config, loaded.source
    check_grippers(request.grippers, state["gripper"], loaded.ckpt)
    gripper = drake_grasp.load_gripper(state["gripper"])
    parts, count = region_parts(
        target_region,
        source.cloud,
        part_points=config.sampler.part_points,
        pairs=pairs,
        n=request.n,
    )
    plan = sampler(loaded, count, parts, gripper)
    meta = checkpoint_meta(learner, loaded.ckpt, state, seed=request.seed, n=request.n)
    meta |= plan.meta | {"chunk": int(request.chunk)}
    check, note = drake_check(request.raw, source, (gripper, gripper))
    if check is not None:
        return checked_single_arm_result(
            lambda size: sampler(loaded, size, parts, gripper),
            parts,
            check=check,
            count=count,
            request=request,
            source=source,
            gripper=gripper,
            pairs=pairs,
            regions=config.sampler.regions,
            meta=meta,
        )
    bar = SamplingProgress(
        plan.chains * max(1, len(parts)), chunk=request.chunk, enabled=request.progress
    )
    try:
        result = single_arm_result(
            lambda part, seed: plan.sample(part, seed, bar),
            parts,
            seed=request.seed,
            source=source,
            gripper=gripper,
            n=request.n,
            pairs=pairs,
            regions=config.sampler.regions,
            out=request.out,
            meta=meta | unchecked_meta(note),
        )
    finally:
        bar.close()
    result.note = note
    return result
