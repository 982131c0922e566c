"""Generating dual-arm pairs with a DAGDiff checkpoint, written as a generated-grasps file.

The object is a library object (name, dimension seed), a mesh file (with a scale) or a bare
point cloud, as for CGDF (``learning.generation.objects``); sampling runs in the object's frame W,
so ``drake-grasp evaluate FILE`` scores the pairs where they are. The file holds ``grasps/grasps``
(N, 2, 4, 4) and ``grasps/energy`` (N,), no singles.

Where the object's mesh is known (and ``raw`` is not asked) the pairs are checked by Drake
(``learning.generation.checked``): rounds of chains until n pairs pass the evaluator's query
(both grippers close on the object, neither intersects it nor the other), ranked by the FC
head where it was trained, else by energy. A bare cloud's pairs are written raw, said so;
raw pairs are ranked the same way among the energy filter's survivors.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

import drake_grasp
from learning.dagdiff.predicted_collisions import encoded_cloud, predicted_colliding
from learning.dagdiff.sampler import sample_pairs
from learning.diffusion.langevin import energy_filter
from learning.diffusion.schedule import FINAL_PHASE
from learning.generation.checked import (
    DrakeCheck,
    check_meta,
    drake_check,
    next_round,
    round_seed,
    say_round,
    shortfall_line,
    unchecked_meta,
)
from learning.generation.chunks import (
    DEFAULT_CHUNK,
    SamplingProgress,
    chunk_sizes,
    derived_seed,
)
from learning.generation.objects import GenerationRequest, load_generator
from learning.generation.output import checkpoint_meta, write_generation


@dataclass
class PairGenerationResult:
    """Generated pairs (W, metres).

    Attributes:
        pairs: (N, 2, 4, 4) X_WG after the energy filter, best first (``ranked``). energy: (N,).
        cloud: (P, 3) the cloud the model saw. grippers: (left, right) names.
        fc_guidance, collision_guidance: which guidance the sampler used.
        path: the file written, or None.
        shortfall: why fewer pairs than asked were kept, or None (all of them).
        checked: whether Drake's query checked every pair written. note: why nothing was
            checked (a bare cloud), or None. check: what was checked (``meta/config``'s
            "check": counts, factor, rounds, ranking), or None.
    """

    pairs: np.ndarray
    energy: np.ndarray
    cloud: np.ndarray
    grippers: tuple[str, str]
    fc_guidance: bool
    collision_guidance: bool
    path: Path | None
    shortfall: str | None = None
    checked: bool = False
    note: str | None = None
    check: dict | None = None


def default_guidance(model, config) -> tuple[bool, bool]:
    """(FC, collision) guidance when none is asked: each head where the checkpoint trained it
    and its config enables it."""
    trained = [bool(v) for v in model.heads_trained]
    return trained[0] and config.fc_head, trained[1] and config.collision_head


def _guidance(asked: bool | None, trained: bool, default: bool, name: str, ckpt) -> bool:
    if asked is None:
        return default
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
    precision: str | None = None,
    **request,
) -> PairGenerationResult:
    """Generates n dual-arm pairs on one object with a DAGDiff checkpoint.

    Args:
        ckpt: the checkpoint (``drake-grasp train dagdiff``; the last stage's holds every head);
            None: the shipped ``small`` one (learning/checkpoints/README.md).
        fc_guidance, collision_guidance: use the FC / collision head (None: where the
            checkpoint trained it and its config enables it; False: the ablations).
        precision: the sampler's network arithmetic, ``DAGDiffSamplerConfig.precision``
            (None: the checkpoint's); recorded in ``meta/config`` with the other sampler
            fields.
        request: the fields of ``learning.generation.objects.GenerationRequest``, as keywords:
            n, out, object (object_seed) | mesh (scale) | points, seed, device, grippers, chunk,
            progress, overwrite, raw.
            n: pairs wanted; ``ceil(sampler.raw_candidates n / sampler.energy_quantile)``
            chains run (the raw path; checked: rounds of ``START_FACTOR`` times
            ``ceil(n / sampler.checked_quantile)`` and more, up to ``MAX_FACTOR``), the energy
            filter keeps those at or below the quantile (``sampler.select_clearance``: the
            pairs the model calls colliding ranked last) and the n best of them (checked: of
            those that pass Drake's query) are written, ranked by the FC head where it was
            trained, else by energy (``ranked``). grippers: (left, right)
            names, None: the checkpoint's; other grippers move their own query points (the
            model's features are the trained ones). seed: of the cloud draw and the first
            chunk's chains (later chunks' are ``derived_seed(seed, chunk index)``; a checked
            run's later rounds' ``round_seed``). chunk: pair chains run at once. raw: write
            the sampler's pairs unchecked (after the energy filter and the ranking).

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
    if precision is not None:
        config = replace(config, sampler=replace(config.sampler, precision=precision))
    names = tuple(state["grippers"]) if grippers is None else tuple(grippers)
    if len(names) != 2:
        raise ValueError(f"--gripper takes (left, right) names, got {list(names)}")
    specs = [drake_grasp.load_gripper(g) for g in names]
    if grippers is not None:
        model.set_grippers(specs)
    trained = [bool(v) for v in model.heads_trained]
    fc_default, collision_default = default_guidance(model, config)
    fc = _guidance(fc_guidance, trained[0], fc_default, "force-closure", ckpt)
    collision = _guidance(collision_guidance, trained[1], collision_default, "collision", ckpt)
    cloud = source.cloud
    check, note = drake_check(request.raw, source, names)
    quantile = (
        config.sampler.energy_quantile if check is None else config.sampler.checked_energy_quantile
    )
    # The raw path's extra candidates are for the ranking to choose from; the checked path's
    # rounds grow from this base by the pass rate.
    chains = chains_for(n, quantile, config.sampler.raw_candidates if check is None else 1.0)

    def draw(count: int, draw_seed: int) -> tuple[np.ndarray, np.ndarray]:
        """``count`` chains, the energy filter's survivors (X (K, 2, 4, 4), energy (K,))."""
        X, energy = sample_chains(
            model,
            cloud,
            count,
            config=config,
            seed=draw_seed,
            fc=fc,
            collision=collision,
            grippers=specs,
            chunk=chunk,
            progress=request.progress,
        )
        demoted = None
        if config.sampler.select_clearance is not None:
            # Asked a block at a time (``energy_filter``): the cloud encoded once for them all.
            context = encoded_cloud(model, cloud)

            def demoted(index: np.ndarray) -> np.ndarray:
                return predicted_colliding(
                    model, cloud, X[index], specs, config.sampler.select_clearance, context=context
                )

        keep = energy_filter(energy, quantile, demoted)
        return X[keep], energy[keep]

    meta = checkpoint_meta("dagdiff", ckpt, state, seed=seed, n=n) | {
        "sampler": dict(vars(config.sampler)),
        "diffusion": dict(vars(config.diffusion)),
        "fc_guidance": fc,
        "collision_guidance": collision,
        "pairs": "dagdiff",
        "chunk": int(chunk),
        "pairs_asked": int(n),
    }
    if check is None:
        X, energy = draw(chains, seed)
        order, ranked_by = ranked(model, cloud, X, energy)
        X, energy = X[order], energy[order]
        sampled, meta = chains, meta | unchecked_meta(note) | {"ranked_by": ranked_by}
    else:
        X, energy, sampled, meta = _checked(
            model,
            cloud,
            draw,
            check,
            n=n,
            base=chains,
            first=config.sampler.checked_chains,
            seed=seed,
            meta=meta,
            progress=request.progress,
        )
    keep = np.arange(min(n, len(X)))
    shortfall = meta.get("check_short")
    if check is None and len(keep) < n:
        shortfall = (
            f"only {len(keep)} of {n} pairs: the energy filter (quantile {quantile:g}) kept "
            f"{len(keep)} of the {chains} sampled"
        )
    result = PairGenerationResult(
        X[keep],
        energy[keep],
        cloud,
        names,
        fc,
        collision,
        None,
        shortfall=shortfall,
        checked=check is not None,
        note=note,
        check=meta.get("check"),
    )
    if out is not None:
        meta |= {
            "sampled": int(sampled),
            "kept": len(keep),
            "pairs_made": len(keep),
            "pairs_short": shortfall,
        }
        result.path = write_generation(
            out, source, names, meta, pairs=result.pairs, pairs_energy=result.energy
        )
    return result


def chains_for(n: int, quantile: float, candidates: float = 1.0) -> int:
    """Chains to run for n pairs: ``candidates`` survivors of the energy filter (``quantile``)
    per pair, ceil(candidates n / quantile); the checked path's base, its rounds' unit."""
    return math.ceil(n * candidates / quantile)


def object_chains(
    loaded, source, chains: int, seed: int, *, fc_guidance: bool = True
) -> tuple[np.ndarray, np.ndarray, list]:
    """``chains`` chains on ``source``'s cloud as ``generate`` draws them (chunks of
    ``DEFAULT_CHUNK``, the checkpoint's default guidance; ``fc_guidance`` False: without the
    FC head's), for the analyses that replay its selection.

    Args:
        loaded: ``load_checkpoint``'s (model, config, record) of a DAGDiff checkpoint.
        source: the ``GenerationObject`` (``generation_object``, the config's
            ``data.num_points`` drawn with ``seed``, as ``generate`` builds it).

    Returns:
        (X_WG (chains, 2, 4, 4), energy (chains,), the (left, right) gripper specs).
    """
    model, config, state = loaded
    grippers = [drake_grasp.load_gripper(g) for g in state["grippers"]]
    fc, collision = default_guidance(model, config)
    X, energy = sample_chains(
        model,
        source.cloud,
        chains,
        config=config,
        seed=seed,
        fc=fc and fc_guidance,
        collision=collision,
        grippers=grippers,
        chunk=DEFAULT_CHUNK,
        progress=False,
    )
    return X, energy, grippers


def sample_chains(
    model,
    cloud,
    chains: int,
    *,
    config,
    seed: int,
    fc: bool,
    collision: bool,
    grippers,
    chunk: int,
    progress: bool,
):
    """(X (chains, 2, 4, 4), energy (chains,)): ``chains`` pairs sampled ``chunk`` at a time
    (chunk 0 with ``seed``, chunk i with ``derived_seed(seed, 0, i)``) with a progress bar."""
    bar = SamplingProgress(chains, chunk=chunk, unit="pair", enabled=progress)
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
                grippers=grippers,
            )
            X_chunks.append(X)
            energy_chunks.append(energy)
            bar(size)
    finally:
        bar.close()
    return np.concatenate(X_chunks), np.concatenate(energy_chunks)


def _checked(
    model,
    cloud,
    draw,
    check: DrakeCheck,
    *,
    n: int,
    base: int,
    first: int,
    seed: int,
    meta: dict,
    progress,
):
    """The pairs Drake's query passes, best first, in rounds (``learning.generation.checked``).

    Each round draws ``next_round`` chains (the first at least ``first``; ``draw(count,
    seed)``: sampled and energy
    filtered), centres each gripper on its contacts (``check.centred_pairs``) and keeps the
    pairs ``check.pairs`` passes, until n are kept or the cap; they are
    ranked by the FC head's logit at the final phase where it was trained (highest first), else
    by energy (lowest first).

    Returns:
        (X (K, 2, 4, 4), energy (K,), chains sampled, meta with the check's fields).
    """
    X_kept, energy_kept = [np.zeros((0, 2, 4, 4))], [np.zeros(0)]
    sampled = rounds = kept = 0
    while size := next_round(base, n, sampled, kept, first):
        X, energy = draw(size, round_seed(seed, rounds))
        X = check.centred_pairs(X)
        ok = check.pairs(X)
        X_kept.append(X[ok])
        energy_kept.append(energy[ok])
        sampled, rounds, kept = sampled + size, rounds + 1, kept + int(ok.sum())
        say_round(progress, rounds, kept, n, "pair", sampled)
    X, energy = np.concatenate(X_kept), np.concatenate(energy_kept)
    order, ranked_by = ranked(model, cloud, X, energy)
    shortfall = None if kept >= n else shortfall_line(kept, n, "pair", sampled, base)
    meta = meta | check_meta(check, base=base, sampled=sampled, rounds=rounds, ranked_by=ranked_by)
    return X[order], energy[order], sampled, meta | {"check_short": shortfall}


def ranked(model, cloud: np.ndarray, X_WG: np.ndarray, energy: np.ndarray):
    """(order (K,), "fc_head" | "energy"): pairs X_WG (K, 2, 4, 4) best first, by the FC head's
    logit at the final phase where it was trained (highest first), else by energy (lowest
    first); ties in sample order."""
    ranked_by = "fc_head" if bool(model.heads_trained[0]) else "energy"
    score = -fc_logits(model, cloud, X_WG) if ranked_by == "fc_head" else energy
    return np.argsort(score, kind="stable"), ranked_by


def fc_logits(model, cloud: np.ndarray, X_WG: np.ndarray) -> np.ndarray:
    """(K,) the FC head's logits of pairs X_WG (K, 2, 4, 4) at the final phase (clean pairs)."""
    if len(X_WG) == 0:
        return np.zeros(0)
    parameter = next(model.parameters())
    context = encoded_cloud(model, cloud)
    with torch.no_grad():
        X = torch.as_tensor(X_WG, dtype=parameter.dtype, device=parameter.device)[None]
        t = torch.full((1, len(X_WG)), FINAL_PHASE, dtype=parameter.dtype, device=parameter.device)
        return model.fc_logit(context, X, t)[0].cpu().double().numpy()
