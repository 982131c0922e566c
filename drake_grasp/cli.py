"""The ``drake-grasp`` command line: one entry point, one module per sub-command.

Exit status, for every sub-command: 0 done; 1 some of the work failed (listed); 2 bad input
(a bad option, a missing or unwritable file, a busy output folder), always as one line on stderr,
checked before the work starts; 130 interrupted (Ctrl-C), after the finished part is logged.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Sequence
from importlib import metadata

from drake_grasp.commands import (
    build,
    demo,
    evaluate,
    generate,
    grippers,
    objects,
    report,
    simulate,
    train,
)
from drake_grasp.commands.common import HelpFormatter, config_defaults, for_command_line

# Each module registers one sub-command (drake_grasp/commands/); add new ones here, one a line.
COMMAND_MODULES = (
    objects,
    grippers,
    build,
    evaluate,
    simulate,
    report,
    train,
    generate,
    demo,
)

EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for Ctrl-C
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what `yes | head` reports


def _version() -> str:
    try:
        return metadata.version("drake-grasp")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


def _selected_command(argv: Sequence[str]) -> str | None:
    """The sub-command named in ``argv`` (its first word that is not an option)."""
    return next((word for word in argv if not word.startswith("-")), None)


def build_parser(argv: Sequence[str] = ()) -> argparse.ArgumentParser:
    """Returns the argument parser of ``drake-grasp``.

    Args:
        argv: the command line; the options of the sub-command it names are added (a
            sub-command may defer its options, whose defaults come from config dataclasses
            with heavy imports, with ``set_defaults(configure=add_options)``).
    """
    return _build_parser(argv)[0]


def _build_parser(argv: Sequence[str]) -> tuple[argparse.ArgumentParser, dict]:
    parser = _Parser(
        prog="drake-grasp", description="Physically stable dual-arm grasping on Drake."
    )
    parser.add_argument("--version", action="version", version=f"drake-grasp {_version()}")
    subparsers = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for module in COMMAND_MODULES:
        module.register(subparsers)
    selected = subparsers.choices.get(_selected_command(argv) or "")
    if selected is not None and selected.get_default("configure") is not None:
        selected.get_default("configure")(selected)
        selected.set_defaults(configure=None)
    return parser, subparsers.choices


class _Parser(argparse.ArgumentParser):
    """Every default shown in ``--help``; a bad option is one line on stderr (exit status 2)."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    """Parses ``argv``; with ``--config FILE`` the file's values become the flags' defaults.

    A sub-command whose flags set config fields declares ``config_loader`` (path -> config)
    and ``config_fields`` (option dest -> dotted field) with ``set_defaults``; flags given on
    the command line then override the file's values, and the loaded config is
    ``args.loaded_config``.
    """
    parser, subparsers = _build_parser(argv)
    args = parser.parse_args(argv)
    loader = getattr(args, "config_loader", None)
    if loader is None or getattr(args, "config", None) is None:
        return args
    try:
        config = loader(args.config)
    except (OSError, ValueError, RuntimeError, TypeError, AttributeError, KeyError) as error:
        parser.exit(EXIT_BAD_INPUT, f"drake-grasp: error: --config {args.config!r}: {error}\n")
    subparsers[args.command].set_defaults(
        **config_defaults(config, args.config_fields), loaded_config=config
    )
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Runs ``drake-grasp``; returns the exit status (see the module docstring).

    Under torchrun (WORLD_SIZE > 1, torch.distributed imported) the process ends here with
    ``os._exit`` once its output is flushed: even with its gloo group destroyed, a rank
    aborted at interpreter exit now and then ("terminate called without an active
    exception", a gloo thread never joined), after its work was done and written, and torchrun
    then failed the run.
    """
    status = _run(sys.argv[1:] if argv is None else list(argv))
    if int(os.environ.get("WORLD_SIZE", "1")) > 1 and "torch.distributed" in sys.modules:
        logging.shutdown()  # what the skipped exit handlers would have flushed
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    return status


def _run(argv: list[str]) -> int:
    """``main``'s work: the command's exit status."""
    try:
        try:
            args = parse_args(argv)
        except SystemExit as done:  # --help, --version, or a bad option (already printed)
            return done.code if isinstance(done.code, int) else EXIT_BAD_INPUT
        status = args.handler(args)
        sys.stdout.flush()  # a closed pipe shows here, not in Python's exit-time flush
        return status
    except KeyboardInterrupt as interrupt:
        detail = str(interrupt)
        print(f"drake-grasp: interrupted{': ' + detail if detail else ''}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # The reader (e.g. `| head`) has gone: say nothing, and let Python's exit-time flush of
        # stdout go to /dev/null instead of raising again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except (ValueError, OSError) as error:  # FileNotFoundError, PermissionError, MeshError...
        print(f"drake-grasp: error: {for_command_line(str(error))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except RuntimeError as error:  # FolderInUseError is bad input; the rest, failed work
        from drake_grasp.files import FolderInUseError

        print(f"drake-grasp: error: {for_command_line(str(error))}", file=sys.stderr)
        return EXIT_BAD_INPUT if isinstance(error, FolderInUseError) else EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
