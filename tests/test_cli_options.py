"""Command-line options: counts checked where parsed, defaults from the config dataclasses, help.

Each bad count must be refused by the parser (exit status 2, one line naming the flag) before
any work; every flag that sets a config field must take its default from the dataclass (never a
second literal); ``--help`` must show every default; ``--version`` must answer.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import json
from importlib import metadata
from pathlib import Path

import pytest

from drake_grasp.cli import COMMAND_MODULES, build_parser, main, parse_args
from drake_grasp.commands import build as build_command
from drake_grasp.commands import report as report_command
from drake_grasp.commands.common import field_value

COMMANDS_DIR = Path(build_command.__file__).parent

# (argv, the flag the one-line error must name). Before: most were accepted (a negative slice
# of the passing pairs, a pool of 0 workers) or failed deep inside the work.
BAD_COUNTS = [
    (["build", "--objects", "bucket", "--out", "x", "--max-passing", "-1"], "--max-passing"),
    (["build", "--objects", "bucket", "--out", "x", "--max-passing", "0"], "--max-passing"),
    (["build", "--objects", "bucket", "--out", "x", "--workers", "0"], "--workers"),
    (["build", "--objects", "bucket", "--out", "x", "--workers", "-3"], "--workers"),
    (["build", "--objects", "bucket", "--out", "x", "--singles", "1"], "--singles"),
    (["build", "--objects", "bucket", "--out", "x", "--object-seeds", "-1"], "--object-seeds"),
    (["build", "--meshes", "m", "--out", "x", "--scale", "-0.001"], "--scale"),
    (["build", "--meshes", "m", "--out", "x", "--mass", "0"], "--mass"),
    (["build", "--meshes", "m", "--out", "x", "--friction", "nan"], "--friction"),
    (["demo", "--singles", "-1"], "--singles"),
    (["demo", "--workers", "0"], "--workers"),
    (["evaluate", "f.h5", "--limit", "0"], "--limit"),
    (["evaluate", "f.h5", "--limit", "-2"], "--limit"),
    (["evaluate", "f.h5", "--workers", "0"], "--workers"),
    (["evaluate", "f.h5", "--tg-threshold", "-1"], "--tg-threshold"),
    (["report", "d", "--out", "r", "--sim-pairs", "-1"], "--sim-pairs"),
    (["report", "d", "--out", "r", "--table-pairs", "-1"], "--table-pairs"),
    (["report", "d", "--out", "r", "--table-sim-pairs", "-5"], "--table-sim-pairs"),
    (["report", "d", "--out", "r", "--html-pairs", "-1"], "--html-pairs"),
    (["report", "d", "--out", "r", "--workers", "0"], "--workers"),
    (["simulate", "f.npz", "--index", "-1"], "--index"),
    (["simulate", "f.npz", "--mass", "-2"], "--mass"),
    (["build", "--objects", "bucket", "--out", "x", "--singles", "many"], "--singles"),
]


@pytest.mark.parametrize(("argv", "flag"), BAD_COUNTS, ids=[" ".join(a) for a, _ in BAD_COUNTS])
def test_bad_counts_are_refused_where_parsed(argv, flag, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert flag in err and "Traceback" not in err
    assert not (tmp_path / "x").exists() and not (tmp_path / "r").exists()


def test_build_gripper_is_checked_in_the_parent(tmp_path, capsys):
    # Before: exit status 1, found only inside each worker, after the pool had started.
    out = tmp_path / "data"
    assert main(["build", "--objects", "bucket", "--out", str(out), "--gripper", "no_hand"]) == 2
    err = capsys.readouterr().err
    assert "--gripper no_hand" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_build_object_overrides_apply_to_meshes_only(tmp_path, capsys):
    argv = ["build", "--objects", "bucket", "--out", str(tmp_path / "d"), "--scale", "0.001"]
    assert main(argv) == 2
    assert "--scale" in capsys.readouterr().err


def _parse(argv: list[str]) -> argparse.Namespace:
    return build_parser(argv).parse_args(argv)


@pytest.mark.parametrize(
    ("argv", "module", "config_class"),
    [
        (["build", "--objects", "bucket", "--out", "x"], build_command, "BuildConfig"),
        (["report", "d", "--out", "r"], report_command, "ReportConfig"),
    ],
)
def test_flag_defaults_are_the_config_dataclass_defaults(argv, module, config_class):
    from drake_grasp.pipeline import BuildConfig
    from drake_grasp.reporting import ReportConfig

    config = {"BuildConfig": BuildConfig, "ReportConfig": ReportConfig}[config_class]()
    args = _parse(argv)
    assert module.CONFIG_FIELDS, "the command maps no flag to its config"
    for dest, path in module.CONFIG_FIELDS.items():
        assert getattr(args, dest) == field_value(config, path), dest
    # No flag given: the command's config is the dataclass's default config.
    if config_class == "BuildConfig":
        assert build_command.make_config(args) == config


def test_no_command_declares_a_literal_numeric_default():
    """A lint rule: a count's default is read from a dataclass or signature, never written.

    Allowed literals: seeds (0 by convention; a seed that sets a config field is checked by
    the test above) and simulate's pair index. Before: --singles 500, --max-passing 2000,
    --sim-pairs 24, ... were declared again in the commands.
    """
    offenders = []
    for path in sorted(COMMANDS_DIR.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if not (
                isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "add_argument"
            ):
                continue
            flag = next((a.value for a in node.args if isinstance(a, ast.Constant)), "?")
            for keyword in node.keywords:
                value = keyword.value
                if (
                    keyword.arg == "default"
                    and isinstance(value, ast.Constant)
                    and isinstance(value.value, int | float)
                    and not isinstance(value.value, bool)
                    and not flag.endswith("seed")
                    and (path.name, flag) != ("simulate.py", "--index")
                ):
                    offenders.append(f"{path.name} {flag}={value.value}")
    assert not offenders, offenders


def test_config_file_sets_defaults_and_flags_override_it(tmp_path):
    from drake_grasp.pipeline import BuildConfig

    written = dataclasses.replace(BuildConfig(), seed=7)
    written = build_command.apply_flags(
        written, argparse.Namespace(singles=40), {"singles": "sampling.num_grasps"}
    )
    # A previous build's meta/config (JSON, the build entry) is a valid --config file.
    path = tmp_path / "meta_config.json"
    path.write_text(json.dumps({"build": written.to_dict(), "object": {"source": "bucket"}}))
    argv = ["build", "--objects", "bucket", "--out", "x", "--config", str(path)]
    args = parse_args(argv)
    assert (args.seed, args.singles) == (7, 40)
    assert build_command.make_config(args) == written
    args = parse_args([*argv, "--singles", "30"])
    assert (args.seed, args.singles) == (7, 30)
    assert build_command.make_config(args).sampling.num_grasps == 30


def test_missing_config_file_is_one_line(tmp_path, capsys):
    argv = ["build", "--objects", "bucket", "--out", "x", "--config", str(tmp_path / "no.yaml")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--config" in err and len(err.strip().splitlines()) == 1


def _actions(parser: argparse.ArgumentParser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield from _actions(sub)
        else:
            yield parser, action


@pytest.mark.parametrize("command", [m.__name__.rsplit(".", 1)[1] for m in COMMAND_MODULES])
def test_help_shows_every_default(command):
    parser = build_parser([command])
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[
        command
    ]
    for owner, action in _actions(sub):
        default = action.default
        if default is None or default is False or default == argparse.SUPPRESS:
            continue
        text = owner._get_formatter()._get_help_string(action) or ""
        assert "default" in text, f"{command} {action.option_strings or action.dest}: {text!r}"


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"drake-grasp {metadata.version('drake-grasp')}"


def test_report_config_file_sets_defaults_and_flags_override_it(tmp_path):
    path = tmp_path / "report.yaml"
    path.write_text("sim_pairs: 5\nseed: 3\nlift:\n  lift_height: 0.2\n")
    argv = ["report", "d", "--out", "r", "--config", str(path)]
    args = parse_args(argv)
    assert (args.sim_pairs, args.seed) == (5, 3)
    config = report_command.apply_flags(args.loaded_config, args, report_command.CONFIG_FIELDS)
    assert (config.sim_pairs, config.seed, config.lift.lift_height) == (5, 3, 0.2)
    args = parse_args([*argv, "--seed", "4"])
    assert (
        report_command.apply_flags(args.loaded_config, args, report_command.CONFIG_FIELDS).seed == 4
    )
