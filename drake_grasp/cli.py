"""The ``drake-grasp`` command line: one entry point, one module per sub-command."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from drake_grasp.commands import build, demo, evaluate, grippers, objects, report, simulate

# Each module registers one sub-command (drake_grasp/commands/); add new ones here.
COMMAND_MODULES = (objects, grippers, build, evaluate, simulate, report, demo)


def build_parser() -> argparse.ArgumentParser:
    """Returns the argument parser of ``drake-grasp``."""
    parser = argparse.ArgumentParser(
        prog="drake-grasp", description="Physically stable dual-arm grasping on Drake."
    )
    subparsers = parser.add_subparsers(dest="command", required=True)
    for module in COMMAND_MODULES:
        module.register(subparsers)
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
