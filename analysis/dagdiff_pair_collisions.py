"""What makes a DAGDiff pair collide: the object, or the two grippers in each other.

The fit gate's pair GCR counts a pair when either gripper is in the object or the two grippers
are in each other (``drake_grasp.evaluation.metrics``' GCR), without saying which. For one
checkpoint, this samples ``--n`` pairs on each gate object of ``--data`` exactly as the gate does
(``generate --raw``, sampler seed 0) and splits the colliding pairs with the scene's exact query:
those with an object collision, and those whose only collision is gripper against gripper.
Beside them, what the model itself calls colliding (``learning.dagdiff.predicted_collisions``,
what ``sampler.select_clearance`` ranks last): its SDF against each gripper's boxes, split by the
scene's verdict on that gripper (at ``--clearance``, default the checkpoint's
``sampler.select_clearance`` or 0), with the least SDF it predicts at the grippers in the object
beside the true one (the mesh's), the collision head's verdict where it was trained, and the two
grippers' boxes against each other.

    .venv/bin/python analysis/dagdiff_pair_collisions.py --data $DATA \\
        --ckpt $RUNS/dagdiff_sum_distinct_no_fc_head_long/snapshots/step_4400.pt \\
        --out analysis/recipe_ablations/drift/pair_collisions.json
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
from drake_grasp.files import write_text_atomic
from learning.dagdiff.arm_separation import ArmSeparation
from learning.dagdiff.predicted_collisions import box_surface_points, predicted_clearance
from learning.data.objects import signed_distance
from learning.diffusion.schedule import FINAL_PHASE
from learning.fit_gate import gate_objects
from learning.registry import learner_spec
from learning.training.loop import load_checkpoint


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, type=Path)
    parser.add_argument("--ckpt", required=True, type=Path)
    parser.add_argument("--n", type=int, default=64, help="pairs per object")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--clearance", type=float, help="m, of the SDF's verdict")
    parser.add_argument("--out", required=True, type=Path, help="a JSON file")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    spec = learner_spec("dagdiff")
    model, config, _ = load_checkpoint(args.ckpt, learner="dagdiff")
    clearance = args.clearance
    if clearance is None:
        clearance = config.sampler.select_clearance or 0.0
    head_trained = bool(model.heads_trained[1])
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
        least = predicted_clearance(model, result.cloud, result.pairs, grippers)
        sdf_in = least < clearance
        arms_overlap = ArmSeparation(grippers).colliding(torch.as_tensor(result.pairs)).numpy()
        in_object = contacts.object_collision
        arms_in_object = np.nonzero(in_object)[1]
        true_least = [
            signed_distance(
                grasp_object.mesh, box_surface_points(grippers[arm]) @ X[:3, :3].T + X[:3, 3]
            ).min()
            for X, arm in zip(result.pairs[in_object], arms_in_object, strict=True)
        ]
        head = {}
        if head_trained:
            with torch.no_grad():
                dtype = next(model.parameters()).dtype
                context = model.encode(torch.as_tensor(result.cloud, dtype=dtype)[None])
                X = torch.as_tensor(result.pairs, dtype=dtype)[None]
                t = torch.full(X.shape[:2], FINAL_PHASE, dtype=dtype)
                logits = [model.collision_logit(context, X[:, :, arm], t, arm)[0] for arm in (0, 1)]
                called = (torch.stack(logits, -1) < 0).numpy()
            head = {
                "collision_head_flags_of_grasps_in_object": int((called & in_object).sum()),
                "collision_head_flags_of_grasps_clear_of_it": int((called & ~in_object).sum()),
            }
        rows.append(
            {
                "object": obj.name,
                "pairs": int(len(result.pairs)),
                "object_collision": int(with_object.sum()),
                "gripper_gripper_only": int(grippers_only.sum()),
                "grasps_in_object": int(in_object.sum()),
                "sdf_flags_of_grasps_in_object": int((sdf_in & in_object).sum()),
                "sdf_flags_of_grasps_clear_of_it": int((sdf_in & ~in_object).sum()),
                "median_least_sdf_at_grasps_in_object_mm": {
                    "predicted": _median_mm(least[in_object]),
                    "true": _median_mm(true_least),
                },
                **head,
                "gripper_collisions": int(contacts.gripper_collision.sum()),
                "boxes_flag_of_gripper_collisions": int(
                    (arms_overlap & contacts.gripper_collision).sum()
                ),
                "boxes_flag_of_the_others": int((arms_overlap & ~contacts.gripper_collision).sum()),
            }
        )
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    record = {"checkpoint": args.ckpt.name, "clearance": clearance, "rows": rows}
    write_text_atomic(args.out, json_text(record) + "\n")
    return 0


def _median_mm(values) -> float | None:
    return round(1000 * float(np.median(values)), 1) if len(values) else None


if __name__ == "__main__":
    raise SystemExit(main())
