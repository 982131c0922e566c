"""``drake-grasp demo``: the README's main job (a small data set and its report)."""

from __future__ import annotations

import argparse

from drake_grasp.commands.common import count, positive_int


def register(subparsers) -> None:
    demo = subparsers.add_parser(
        "demo",
        help="build a data set of a few embedded objects, lift a subset, write the report",
        description="Build a data set of a few embedded objects, lift a subset, write the report.",
    )
    demo.set_defaults(handler=run, configure=add_options)


def add_options(demo: argparse.ArgumentParser) -> None:
    """Adds the options of ``demo`` (defaults from ``run_demo``'s)."""
    import inspect

    from drake_grasp.demo import run_demo

    defaults = {
        name: p.default
        for name, p in inspect.signature(run_demo).parameters.items()
        if p.default is not inspect.Parameter.empty
    }
    demo.add_argument("--out", default="demo_output", help="output folder")
    demo.add_argument(
        "--objects",
        nargs="+",
        default=list(defaults["objects"]),
        metavar="NAME",
        help="library objects",
    )
    demo.add_argument(
        "--gripper",
        nargs=2,
        default=list(defaults["grippers"]),
        metavar=("LEFT", "RIGHT"),
        help="left and right gripper models",
    )
    demo.add_argument(
        "--singles",
        type=count(2),
        default=defaults["singles"],
        help="single-arm grasps per gripper",
    )
    demo.add_argument("--seed", type=int, default=defaults["seed"], help="build and report seed")
    demo.add_argument("--workers", type=positive_int, help="processes (default: CPUs)")
    demo.add_argument(
        "--overwrite",
        action="store_true",
        help="replace data set files of --out built with other settings",
    )


def run(args: argparse.Namespace) -> int:
    from drake_grasp.demo import run_demo
    from drake_grasp.files import folder_lock, writable_folder
    from drake_grasp.objects import library_names

    unknown = sorted(set(args.objects) - set(library_names()))
    if unknown:
        raise ValueError(
            f"--objects: unknown library objects {unknown}; see 'drake-grasp objects list'"
        )
    out = writable_folder(args.out, flag="--out")
    with folder_lock(out, what="drake-grasp demo"):
        run_demo(
            out,
            objects=tuple(args.objects),
            grippers=tuple(args.gripper),
            singles=args.singles,
            seed=args.seed,
            workers=args.workers,
            overwrite=args.overwrite,
        )
    return 0
