"""The CGDF training and held-out data sets (issue 13, item 8), built with ``drake-grasp build``.

Three folders under ``--out``:

* ``train/``: 12 categories with enough passing pairs (tray, bucket, saucepan, frying_pan,
  crate, monitor, stool, bar, drone, guitar, basket, suitcase) x dimension seeds 0-9;
* ``held_out_instances/``: the same categories at seeds 100 and 101 (never trained on:
  ``DataConfig.held_out_seeds``);
* ``held_out_categories/``: chair and ladder (``DataConfig.held_out_categories``), seeds 0-4.

Each folder is one ``drake-grasp build --resume`` (DG16M's 500 singles per gripper, preset
``physical``, the Franka hand on both arms), so an interrupted run continues where it stopped.
The wall time of each folder goes to ``build_times.json``. Measured on the 2-core machine
(2026-12-16, ``--out DATA``, default options): train 467.9 s for 120 objects (3.9 s per
object, 11.2 M pairs labelled, 46.1 % passing), held-out instances 234.3 s for 24, held-out
categories 132.9 s for 10 (both while CGDF's SDF cache was being filled on the same cores):
13.9 minutes in all.

Usage: python analysis/build_learning_dataset.py --out data/cgdf [--workers 2] [--singles 500]
       [--train-seeds 0 1 ...] [--dry-run]
Then: drake-grasp train cgdf --data data/cgdf/train --config small --minutes 60 --out runs/cgdf
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from drake_grasp.cli import main as drake_grasp
from drake_grasp.files import write_text_atomic

TRAIN_CATEGORIES = [
    "tray",
    "bucket",
    "saucepan",
    "frying_pan",
    "crate",
    "monitor",
    "stool",
    "bar",
    "drone",
    "guitar",
    "basket",
    "suitcase",
]
HELD_OUT_SEEDS = [100, 101]
HELD_OUT_CATEGORIES = ["chair", "ladder"]


def build_commands(args: argparse.Namespace) -> dict[str, list[str]]:
    """Folder name -> ``drake-grasp build`` arguments."""
    common = ["--singles", str(args.singles), "--workers", str(args.workers), "--resume"]
    if args.no_progress:
        common.append("--no-progress")

    def build(names, seeds, folder):
        return [
            "build",
            "--objects",
            *names,
            "--object-seeds",
            *map(str, seeds),
            "--out",
            str(Path(args.out) / folder),
            *common,
        ]

    return {
        "train": build(args.categories, args.train_seeds, "train"),
        "held_out_instances": build(args.categories, HELD_OUT_SEEDS, "held_out_instances"),
        "held_out_categories": build(
            args.held_out_categories, args.held_out_category_seeds, "held_out_categories"
        ),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="root folder of the three data sets")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--singles", type=int, default=500, help="singles per gripper")
    parser.add_argument("--categories", nargs="+", default=TRAIN_CATEGORIES)
    parser.add_argument("--train-seeds", nargs="+", type=int, default=list(range(10)))
    parser.add_argument("--held-out-categories", nargs="+", default=HELD_OUT_CATEGORIES)
    parser.add_argument("--held-out-category-seeds", nargs="+", type=int, default=list(range(5)))
    parser.add_argument("--dry-run", action="store_true", help="print the commands only")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args()
    commands = build_commands(args)
    times = {}
    for folder, argv in commands.items():
        print("drake-grasp " + " ".join(argv), flush=True)
        if args.dry_run:
            continue
        start = time.monotonic()
        status = drake_grasp(argv)
        times[folder] = {"seconds": round(time.monotonic() - start, 1), "status": status}
        if status not in (0, 1):
            return status
    if not args.dry_run:
        path = Path(args.out) / "build_times.json"
        write_text_atomic(path, json.dumps(times, indent=2) + "\n")
        print(json.dumps(times, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
