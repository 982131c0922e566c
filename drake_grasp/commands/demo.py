"""``drake-grasp demo``: the README's main job (a small data set and its report)."""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    from drake_grasp.demo import DEMO_GRIPPERS, DEMO_OBJECTS

    demo = subparsers.add_parser(
        "demo",
        help="build a data set of a few embedded objects, lift a subset, write the report",
    )
    demo.add_argument("--out", default="demo_output", help="output folder")
    demo.add_argument(
        "--objects", nargs="+", default=list(DEMO_OBJECTS), metavar="NAME", help="library objects"
    )
    demo.add_argument(
        "--gripper",
        nargs=2,
        default=list(DEMO_GRIPPERS),
        metavar=("LEFT", "RIGHT"),
        help="left and right gripper models",
    )
    demo.add_argument("--singles", type=int, default=120, help="single-arm grasps per gripper")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--workers", type=int, help="processes (default: CPUs)")
    demo.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from drake_grasp.demo import run_demo

    run_demo(
        args.out,
        objects=tuple(args.objects),
        grippers=tuple(args.gripper),
        singles=args.singles,
        seed=args.seed,
        workers=args.workers,
    )
    return 0
