"""The ``drake-grasp`` command line: one entry point with sub-commands."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence


def _objects_list(args: argparse.Namespace) -> int:
    from drake_grasp.objects import describe_library

    entries = describe_library()
    if args.json:
        print(json.dumps(entries, indent=2))
        return 0
    print(f"{'name':12s} {'mass (kg)':>12s}  description")
    for entry in entries:
        low, high = entry["mass_range_kg"]
        print(f"{entry['name']:12s} {low:5.1f} - {high:4.1f}  {entry['description']}")
    return 0


def _objects_export(args: argparse.Namespace) -> int:
    from drake_grasp.objects import export_object, load_object

    obj = load_object(args.name, seed=args.seed)
    path = export_object(obj, args.out)
    print(
        f"wrote {obj.name} (seed {args.seed}, {len(obj.mesh.faces)} faces, "
        f"{obj.mass:.2f} kg) to {path}"
    )
    return 0


def _grippers_list(args: argparse.Namespace) -> int:
    from drake_grasp.grippers import available_grippers, load_gripper

    specs = [load_gripper(name) for name in available_grippers()]
    rows = [
        {
            "name": s.name,
            "max_width_m": s.max_width,
            "grip_force_N": s.grip_force,
            "tcp_offset_m": s.tcp_offset,
            "sdf": str(s.sdf_path),
        }
        for s in specs
    ]
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        for r in rows:
            print(
                f"{r['name']:14s} opening {r['max_width_m']:.3f} m  grip {r['grip_force_N']:.0f} N"
                f"  tcp {r['tcp_offset_m']:.4f} m  {r['sdf']}"
            )
    return 0


def _demo(args: argparse.Namespace) -> int:
    from drake_grasp.demo import run_demo

    run_demo(args.out, object_name=args.object, grippers=tuple(args.gripper), seed=args.seed)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Returns the argument parser of ``drake-grasp``."""
    parser = argparse.ArgumentParser(
        prog="drake-grasp", description="Physically stable dual-arm grasping on Drake."
    )
    commands = parser.add_subparsers(dest="command", required=True)

    objects = commands.add_parser("objects", help="the built-in object library")
    objects_commands = objects.add_subparsers(dest="objects_command", required=True)
    listing = objects_commands.add_parser("list", help="list the library's categories")
    listing.add_argument("--json", action="store_true", help="print JSON")
    listing.set_defaults(handler=_objects_list)
    export = objects_commands.add_parser("export", help="write a library object as a mesh file")
    export.add_argument("name", help="library name, e.g. bucket")
    export.add_argument("--out", required=True, help="output file (.obj, .stl, .ply)")
    export.add_argument("--seed", type=int, default=0, help="seed of the object's dimensions")
    export.set_defaults(handler=_objects_export)

    grippers = commands.add_parser("grippers", help="the gripper models in models/sdf")
    grippers_commands = grippers.add_subparsers(dest="grippers_command", required=True)
    grippers_list = grippers_commands.add_parser("list", help="list the gripper models")
    grippers_list.add_argument("--json", action="store_true", help="print JSON")
    grippers_list.set_defaults(handler=_grippers_list)

    demo = commands.add_parser("demo", help="scene, one dual-arm pair, contacts and a picture")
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
    demo.set_defaults(handler=_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Runs ``drake-grasp``; returns the exit status (2 for bad input, with a one-line error)."""
    args = build_parser().parse_args(argv)
    try:
        return args.handler(args)
    except (ValueError, FileNotFoundError) as error:
        print(f"drake-grasp: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
