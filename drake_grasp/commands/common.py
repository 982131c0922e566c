"""What every sub-command shares: counts checked where parsed, JSON output, config-backed flags.

Config-backed flags: a command whose settings live in a config dataclass (``BuildConfig``,
``ReportConfig``) declares, for each such flag, the dataclass field it sets (a dotted path such
as ``"sampling.num_grasps"``), never a default of its own; the parser's defaults are read from
the dataclass (or from ``--config FILE``), so there is one place for each default.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import re
import sys
from pathlib import Path
from typing import Any


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows every option's default, except where the help text already says it."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        hidden = action.default is None or action.default is False
        if "default" in text or hidden or action.default == argparse.SUPPRESS:
            return text
        return super()._get_help_string(action)


def count(minimum: int):
    """An argparse type: an integer of at least ``minimum`` (argparse's error names the flag)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < minimum:
            wanted = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
            raise argparse.ArgumentTypeError(f"must be {wanted}, got {value}")
        return value

    return parse


positive_int = count(1)
non_negative_int = count(0)


def positive_float(text: str) -> float:
    """An argparse type: a positive finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def add_torch_options(parser: argparse.ArgumentParser) -> None:
    """Adds ``--device`` and ``--threads``, the torch options of the learning commands."""
    parser.add_argument("--device", choices=("cpu", "cuda", "auto"), default="cpu", help="device")
    parser.add_argument(
        "--threads",
        type=positive_int,
        help="torch CPU threads (default: the free cores, i.e. the cores less the 1-minute load "
        "average, split over the processes, at least 1; a resumed training keeps its own; "
        "torch's own default of one per core oversubscribes a busy machine)",
    )


def import_learning(args: argparse.Namespace):
    """The ``learning`` package, torch's CPU threads set from ``--threads`` or, without it,
    ``learning.training.threads.default_threads()`` (``train`` settles its own: a resumed run keeps
    its recorded count).

    torch and the learners are imported only when a command runs: the core imports without them.
    """
    import torch

    import learning
    from learning.training.threads import run_threads

    torch.set_num_threads(run_threads(args.threads))
    return learning


def load_yaml_config(config_class: type, path: str) -> Any:
    """The ``config_class`` (``BuildConfig``, ``ReportConfig``) of a YAML file's ``--config``.

    Every value is type-checked against its field first (``drake_grasp.config_types``), so that
    a mistyped one is named by its dotted key (Drake's loader says ``invalid literal for int()``
    for ``seed: fast``); what the check does not know (Drake's own structs, a data set file, a
    file that is not YAML) is left to ``from_yaml``.

    Raises:
        FileNotFoundError: ``path`` is not a file (naming it).
        ValueError: an unknown key or a value of another type (naming the file, the dotted key,
            the expected type and the value), or what ``from_yaml`` refuses.
    """
    if not Path(path).is_file():
        raise FileNotFoundError(f"no such file '{path}'")
    _check_yaml_types(config_class, path)
    return config_class.from_yaml(path)


def _check_yaml_types(config_class: type, path: str) -> None:
    """Raises ValueError for a mistyped or unknown key of a YAML file of ``config_class``."""
    import yaml

    from drake_grasp.config_types import check_mapping, field_types

    try:
        document = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError):
        return  # not YAML text (e.g. a data set file): from_yaml says what it is
    if not isinstance(document, dict) or not dataclasses.is_dataclass(config_class):
        return
    if "build" in document and "build" not in field_types(config_class):
        # A data set file's meta/config: its build entry is the config (BuildConfig.from_yaml).
        document = document["build"]
        if not isinstance(document, dict):
            return
        path = f"{path}: build"
    check_mapping(document, config_class, where=str(path))


def for_command_line(message: str) -> str:
    """A library message as a command-line user reads it: keyword arguments become flags."""
    return re.sub(r"\bscale=([0-9.eE+-]+)", r"--scale \1", message)


def print_json(value: Any) -> None:
    """Prints ``value`` as strict JSON: NaN and infinities as null (``allow_nan=False``)."""
    from drake_grasp.evaluation.report import json_text  # the evaluator's one JSON writer

    print(json_text(value))
    sys.stdout.flush()


def field_value(config: Any, path: str) -> Any:
    """The value of the dotted field ``path`` of a (nested) dataclass, lists for tuples."""
    value = config
    for name in path.split("."):
        value = getattr(value, name)
    return list(value) if isinstance(value, tuple) else value


def replace_field(config: Any, path: str, value: Any) -> Any:
    """A copy of the (nested, frozen) dataclass with the dotted field ``path`` set to ``value``."""
    head, _, rest = path.partition(".")
    if rest:
        value = replace_field(getattr(config, head), rest, value)
    elif isinstance(getattr(config, head), tuple):
        value = tuple(value)
    return dataclasses.replace(config, **{head: value})


def config_defaults(config: Any, fields: dict[str, str]) -> dict[str, Any]:
    """Parser defaults (option dest -> value) of the flags ``fields`` (dest -> field path)."""
    return {dest: field_value(config, path) for dest, path in fields.items()}


def apply_flags(config: Any, args: argparse.Namespace, fields: dict[str, str]) -> Any:
    """``config`` with every flag of ``fields`` set from the parsed arguments."""
    for dest, path in fields.items():
        config = replace_field(config, path, getattr(args, dest))
    return config


class ProgressExecutor:
    """An executor (``map``) for ``simulate_lift`` that reports the pairs of each lift task done.

    Args:
        pool: a ``concurrent.futures`` executor, or None to run the tasks in this process.
        on_pairs: called with the number of pairs of each finished task.
        bar: a tqdm bar whose total grows by the pairs of every batch submitted (or None).
    """

    def __init__(self, pool, on_pairs, bar=None) -> None:
        self.pool, self.on_pairs, self.bar = pool, on_pairs, bar

    def map(self, fn, tasks) -> list:
        """``fn`` of every task (a ``LiftTask``), in order; progress as each one ends."""
        from concurrent.futures import as_completed

        tasks = list(tasks)
        if self.bar is not None:
            self.bar.total += sum(len(task.X_WG) for task in tasks)
            self.bar.refresh()
        if self.pool is None:
            results = []
            for task in tasks:
                results.append(fn(task))
                self.on_pairs(len(task.X_WG))
            return results
        futures = {self.pool.submit(fn, task): task for task in tasks}
        for future in as_completed(futures):
            self.on_pairs(len(futures[future].X_WG))
        return [future.result() for future in futures]
