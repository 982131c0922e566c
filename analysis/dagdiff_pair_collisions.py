"""What makes a DAGDiff pair collide: the object, or the two grippers in each other.

The fit gate's pair GCR counts a pair when either gripper is in the object or the two grippers
are in each other (``drake_grasp.evaluation.metrics``' GCR), without saying which. For one
checkpoint, this samples ``--n`` pairs on each gate object of ``--data`` exactly as the gate does
(``generate --raw``, sampler seed 0) and splits the colliding pairs with the scene's exact query:
those with an object collision, and those whose only collision is gripper against gripper.

    .venv/bin/python analysis/dagdiff_pair_collisions.py --data $DATA \\
        --ckpt $RUNS/dagdiff_sum_distinct_no_fc_head_long/snapshots/step_4400.pt \\
        --out analysis/recipe_ablations/drift/pair_collisions.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

import drake_grasp
from drake_grasp.evaluation.report import json_text
from drake_grasp.files import write_text_atomic
from learning.fit_gate import gate_objects
from learning.registry import learner_spec


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, type=Path)
    parser.add_argument("--ckpt", required=True, type=Path)
    parser.add_argument("--n", type=int, default=64, help="pairs per object")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", required=True, type=Path, help="a JSON file")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    spec = learner_spec("dagdiff")
    rows = []
    for obj in gate_objects(args.data):
        result = spec.generate(
            args.ckpt,
            n=args.n,
            object=obj.category,
            object_seed=obj.object_seed,
            seed=args.seed,
            raw=True,
        )
        grippers = tuple(drake_grasp.load_gripper(g) for g in result.grippers)
        grasp_object = drake_grasp.load_object(obj.category, seed=obj.object_seed)
        contacts = drake_grasp.GraspScene(grasp_object, grippers=grippers).contacts(result.pairs)
        with_object = contacts.object_collision.any(1)
        grippers_only = contacts.gripper_collision & ~with_object
        rows.append(
            {
                "object": obj.name,
                "pairs": int(len(result.pairs)),
                "object_collision": int(with_object.sum()),
                "gripper_gripper_only": int(grippers_only.sum()),
            }
        )
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    write_text_atomic(args.out, json_text({"checkpoint": args.ckpt.name, "rows": rows}) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
