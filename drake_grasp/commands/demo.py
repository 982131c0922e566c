"""``drake-grasp demo``: the README's main job."""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    demo = subparsers.add_parser("demo", help="scene, one dual-arm pair, contacts and a picture")
    demo.add_argument("--out", default="demo_output", help="output folder")
    demo.add_argument("--object", default="bucket", help="library object")
    demo.add_argument(
        "--gripper",
        nargs=2,
        default=["panda_hand", "robotiq_2f85"],
        metavar=("LEFT", "RIGHT"),
        help="left and right gripper models",
    )
    demo.add_argument("--seed", type=int, default=0)
    demo.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from drake_grasp.demo import run_demo

    run_demo(args.out, object_name=args.object, grippers=tuple(args.gripper), seed=args.seed)
    return 0
