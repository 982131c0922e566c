"""``drake-grasp grippers list``: the gripper models."""

from __future__ import annotations

import argparse
import json


def register(subparsers) -> None:
    grippers = subparsers.add_parser("grippers", help="the gripper models in models/sdf")
    commands = grippers.add_subparsers(dest="grippers_command", required=True)
    listing = commands.add_parser("list", help="list the gripper models")
    listing.add_argument("--json", action="store_true", help="print JSON")
    listing.set_defaults(handler=list_grippers)


def list_grippers(args: argparse.Namespace) -> int:
    from drake_grasp.grippers import available_grippers, load_gripper

    rows = [
        {
            "name": spec.name,
            "max_width_m": spec.max_width,
            "grip_force_N": spec.grip_force,
            "tcp_offset_m": spec.tcp_offset,
            "sdf": str(spec.sdf_path),
        }
        for spec in map(load_gripper, available_grippers())
    ]
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    for r in rows:
        print(
            f"{r['name']:14s} opening {r['max_width_m']:.3f} m  grip {r['grip_force_N']:.0f} N  "
            f"tcp {r['tcp_offset_m']:.4f} m  {r['sdf']}"
        )
    return 0
