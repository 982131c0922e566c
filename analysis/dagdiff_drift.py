"""DAGDiff's sampler started on its own training pairs: where its last steps take them.

An energy that fits its training pairs keeps a clear data pair clear through the sampler's last
steps. It may still move it along the surface to a neighbouring grasp, so the collisions after
the tail are the measure; the distance moved is reported beside them. For each ``--ckpt`` and
each seed-0 training object of ``--data``, ``--pairs`` force-closure pairs that the scene's
exact query finds clear (of the object and of each other) run the tail of the checkpoint's own
guided schedule (``learning.dagdiff.sampler.guidance_schedule``, the guidance ``generate``
would use) from each ``--tails`` phase on: 1e-3 is the final phase alone (the fit and
refinement steps, noise-free), 0.1 adds the last annealing steps with their noise. Reported per
checkpoint and tail: how far the pairs move (closing-region centre, the larger of the two arms,
mm; rotation, degrees) and how many the same query then finds colliding. The sampler's seed is
fixed, so a rerun gives the same numbers.

    .venv/bin/python analysis/dagdiff_drift.py --data $DATA \\
        --ckpt $RUNS/dagdiff_sum/snapshots/step_3000.pt --out $OUT/drift.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

import drake_grasp
from drake_grasp.evaluation.report import json_text
from drake_grasp.evaluation.sources import load_source
from drake_grasp.files import write_text_atomic
from learning.dagdiff.pair_motion import pair_colliding, pair_displacement
from learning.dagdiff.sampler import guidance_schedule, guided_gradient
from learning.data.pairs import PairDataset
from learning.diffusion.langevin import run_langevin
from learning.diffusion.se3 import nearest_rotation
from learning.training.loop import load_checkpoint


def starts(data, config, pairs: int, seed: int):
    """Per seed-0 training object: (name, scene, cloud (P, 3), clear passing pairs (M, 2, 4, 4))."""
    train = PairDataset(data, config.data, split="train", seed=seed)
    out = []
    for index, obj in enumerate(o for o in train.objects if o.object_seed == 0):
        scene = drake_grasp.GraspScene(load_source(obj.path).obj, grippers=obj.gripper_names)
        rng = np.random.default_rng([seed, index])
        passing = np.flatnonzero(obj.labels)
        tried = obj.pairs[rng.choice(passing, min(len(passing), 4 * pairs), replace=False)]
        clear = tried[~pair_colliding(scene, tried)][:pairs]
        cloud = obj.surface[rng.choice(len(obj.surface), config.data.num_points, replace=False)]
        out.append((obj.name, scene, cloud, clear))
    return out


def tail_row(model, config, objects, max_phase: float, seed: int) -> dict:
    """The schedule's steps at phase <= ``max_phase`` run from each object's pairs."""
    trained = [bool(v) for v in model.heads_trained]
    schedule = guidance_schedule(
        config.sampler,
        config.diffusion,
        fc_guidance=trained[0] and config.fc_head,
        collision_guidance=trained[1] and config.collision_head,
    )
    tail = [step for step in schedule if step.phase <= max_phase + 1e-12]
    k = config.diffusion.translation_scale
    centre_G = model.grasp_centre_G.double().numpy()
    mm, degrees, hits, total = [], [], 0, 0
    for _, scene, cloud, X in objects:
        with torch.no_grad():
            context = model.encode(torch.as_tensor(cloud, dtype=torch.float32)[None])

        def gradient(P: torch.Tensor, step, context=context) -> torch.Tensor:
            return guided_gradient(model, context, P, step, k, config.sampler.collision_term)

        Y = run_langevin(
            torch.as_tensor(X, dtype=torch.float32),
            tail,
            gradient,
            translation_scale=k,
            generator=torch.Generator().manual_seed(seed),
            rotation_update=config.sampler.rotation_update,
        ).double()
        Y[..., :3, :3] = nearest_rotation(Y[..., :3, :3])
        Y = Y.numpy()
        a, b = pair_displacement(X, Y, centre_G)
        mm.append(a)
        degrees.append(b)
        hits += int(pair_colliding(scene, Y).sum())
        total += len(X)
    mm, degrees = np.concatenate(mm), np.concatenate(degrees)
    return {
        "max_phase": max_phase,
        "steps": len(tail),
        "pairs": total,
        "median_mm": float(np.median(mm)),
        "p90_mm": float(np.quantile(mm, 0.9)),
        "median_deg": float(np.median(degrees)),
        "over_5mm": int((mm > 5).sum()),
        "colliding_after": hits,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, type=Path)
    parser.add_argument("--ckpt", nargs="+", required=True, type=Path)
    parser.add_argument("--pairs", type=int, default=32, help="clear passing pairs per object")
    parser.add_argument("--tails", nargs="+", type=float, default=[1e-3, 0.1])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", required=True, type=Path, help="a JSON file")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    rows = []
    for ckpt in args.ckpt:
        model, config, _ = load_checkpoint(ckpt, learner="dagdiff")
        model.eval()
        objects = starts(args.data, config, args.pairs, args.seed)
        for max_phase in args.tails:
            row = {"checkpoint": str(ckpt)} | tail_row(model, config, objects, max_phase, args.seed)
            rows.append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)
    write_text_atomic(args.out, json_text({"command": sys.argv, "rows": rows}) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
