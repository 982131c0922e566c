"""``drake-grasp objects list|export``: the built-in object library."""

from __future__ import annotations

import argparse
import json

from drake_grasp.commands.common import non_negative_int


def register(subparsers) -> None:
    objects = subparsers.add_parser("objects", help="the built-in object library")
    commands = objects.add_subparsers(dest="objects_command", required=True)
    listing = commands.add_parser("list", help="list the library's categories")
    listing.add_argument("--json", action="store_true", help="print JSON")
    listing.set_defaults(handler=list_objects)
    export = commands.add_parser("export", help="write a library object as a mesh file")
    export.add_argument("name", help="library name, e.g. bucket")
    export.add_argument("--out", required=True, help="output file (.obj, .stl, .ply, .off, .glb)")
    export.add_argument(
        "--seed", type=non_negative_int, default=0, help="seed of the object's dimensions"
    )
    export.set_defaults(handler=export_object)


def list_objects(args: argparse.Namespace) -> int:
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


def export_object(args: argparse.Namespace) -> int:
    from drake_grasp.files import writable_file
    from drake_grasp.objects import export_object, load_object

    writable_file(args.out, flag="--out")
    obj = load_object(args.name, seed=args.seed)
    path = export_object(obj, args.out)
    print(
        f"wrote {obj.name} (seed {args.seed}, {len(obj.mesh.faces)} faces, "
        f"{obj.mass:.2f} kg) to {path}"
    )
    return 0
