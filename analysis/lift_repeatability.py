"""How well the lift agrees with itself when the grasp poses move slightly (issue 23).

Reads a lift experiment's measurements (``OUT/<protocol>/objects/*.json``), lifts each lifted
kept pair again with each gripper's pose moved by a random rigid motion (``--translation`` m
along a random direction, ``--rotation`` rad about a random axis through the gripper origin;
``label_fidelity.perturbed_lift``), and prints, pooled and on each half of the objects, how
often the two lifts agree: no label that reads the poses only to that precision can agree with
the lift more often than the lift does with itself. ``--translation 0 --rotation 0`` checks
that the rerun reproduces the records.

Usage: PYTHONPATH=. python analysis/lift_repeatability.py LIFT_OUT [--protocol default]
           [--translation 5e-4] [--rotation 0.0087] [--seed 0] [--half-a NAME ...] [--json F]

``--json`` writes one row per pair: the recorded outcome, the new one with its reason, and the
object's largest displacement (m) and rotation (rad) relative to the grippers in the new lift.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from drake_grasp.evaluation.label_fidelity import perturbed_lift
from drake_grasp.evaluation.sources import load_source
from drake_grasp.files import write_text_atomic


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("lift_out", type=Path, help="a lift experiment's --out folder")
    parser.add_argument("--protocol", default="default")
    parser.add_argument("--translation", type=float, default=5.0e-4, help="m")
    parser.add_argument("--rotation", type=float, default=float(np.radians(0.5)), help="rad")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--half-a", nargs="*", default=None, help="object names of half A")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    records = sorted((args.lift_out / args.protocol / "objects").glob("*.json"))
    if not records:
        print(f"{args.lift_out}: no measurements (run lift_experiment.py)", file=sys.stderr)
        return 2
    rows = []
    for number, path in enumerate(records):
        record = json.loads(path.read_text())
        index = np.asarray(record["sim_index"], int)
        again = perturbed_lift(
            load_source(record["file"]),
            index,
            translation=args.translation,
            rotation=args.rotation,
            seed=args.seed + number,
        )
        for i, held in enumerate(record["sim_gsr"]):
            rows.append(
                {
                    "object": record["name"],
                    "held": bool(held),
                    "again": bool(again.success[i]),
                    "reason_again": str(again.reason[i]),
                    "displacement": float(again.displacement[i]),
                    "rotation": float(again.rotation[i]),
                }
            )
        print(f"{record['name']}: {len(index)} pairs lifted again", file=sys.stderr)
    names = sorted({r["object"] for r in rows})
    half_a = set(args.half_a) if args.half_a is not None else set(names[::2])
    held = np.array([r["held"] for r in rows])
    again = np.array([r["again"] for r in rows])
    in_a = np.array([r["object"] in half_a for r in rows])
    print(
        f"{len(rows)} pairs, poses moved {args.translation * 1e3:g} mm and "
        f"{np.degrees(args.rotation):g} degrees; half A: {sorted(half_a)}"
    )
    for name, mask in (("pooled", np.ones(len(rows), bool)), ("half A", in_a), ("half B", ~in_a)):
        agree = held[mask] == again[mask]
        print(
            f"{name:7s} agreement {100 * agree.mean():.1f} % ({agree.sum()}/{mask.sum()}); "
            f"held first {held[mask].sum()}, again {again[mask].sum()}, "
            f"held only first {int((held & ~again & mask).sum())}, "
            f"only again {int((~held & again & mask).sum())}"
        )
    if args.json is not None:
        write_text_atomic(args.json, json.dumps(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
