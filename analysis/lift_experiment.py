"""The lift experiment (thesis Table 4.3 and Fig. 4.4) on a folder of data set files.

For each lift protocol (the default ``LiftConfig`` and every ``--protocol NAME=YAML``), every
file of DATA_DIR is measured by ``drake_grasp.evaluation`` (the report's measurements): Table
4.3's pairings (random, farthest without reused singles, force-closure selected at random and by
robust margin) scored for FCE and GCR and lifted for GSR, and a seeded subset of each file's kept
pairs lifted against its force-closure label. The page ``OUT/README.md`` holds, per protocol,
Table 4.3 with 95 % Wilson intervals, the label-vs-lift confusion and agreement, the ROC AUCs of
Q(G) and the robust margin with Hanley-McNeil intervals, and the command line and wall times.
Measurements are cached per protocol and object (``OUT/<protocol>/objects/``): a rerun with the
same files and settings reads them back.

Usage: python analysis/lift_experiment.py DATA_DIR --out NAME [--protocol NAME=YAML ...]
       [--sim-pairs 100] [--table-pairs 200] [--table-sim-pairs 25] [--seed 0] [--workers N]

``--out NAME`` is a folder under ``analysis/`` (or any path with a separator). The experiment's
question needs >= 500 lifts per pairing: with 20 objects, ``--table-sim-pairs 25``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

from drake_grasp.evaluation import json_text
from drake_grasp.evaluation.measurements import (
    MeasurementConfig,
    measure_folder,
    resolve_lift_config,
)
from drake_grasp.evaluation.summaries import pairing_evaluations, summarize
from drake_grasp.files import write_text_atomic
from drake_grasp.reporting.command_lines import analysis_folder, command_line
from drake_grasp.reporting.experiment_page import ProtocolSection, experiment_markdown
from drake_grasp.reporting.report_content import write_evaluations

ANALYSIS = Path(__file__).resolve().parent
DEFAULT_PROTOCOL = "default"


def parse_protocol(text: str) -> tuple[str, str]:
    """(name, YAML path) of a ``--protocol NAME=YAML``."""
    name, sep, path = text.partition("=")
    if not sep or not name.strip() or not path.strip() or "/" in name:
        raise argparse.ArgumentTypeError(f"--protocol {text!r}: expected NAME=LIFT_CONFIG.yaml")
    return name.strip(), path.strip()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    defaults = MeasurementConfig()
    parser.add_argument("data_dir", type=Path, help="folder of data set files (.h5)")
    parser.add_argument("--out", required=True, help="folder name under analysis/ (or a path)")
    parser.add_argument(
        "--protocol",
        action="append",
        type=parse_protocol,
        default=[],
        metavar="NAME=YAML",
        help="a second (third, ...) lift protocol: a LiftConfig YAML file",
    )
    parser.add_argument("--sim-pairs", type=int, default=100, help="kept pairs lifted per file")
    parser.add_argument(
        "--table-pairs", type=int, default=defaults.table_pairs, help="pairs per pairing scored"
    )
    parser.add_argument(
        "--table-sim-pairs", type=int, default=25, help="pairs per pairing and file lifted"
    )
    parser.add_argument("--seed", type=int, default=defaults.seed)
    parser.add_argument("--workers", type=int, default=None, help="simulation processes")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    args = parser.parse_args(argv)
    names = [DEFAULT_PROTOCOL] + [name for name, _ in args.protocol]
    if len(set(names)) != len(names):
        parser.error(f"protocol names must differ (and not be '{DEFAULT_PROTOCOL}'): {names}")
    command = command_line(
        "PYTHONPATH=. python analysis/lift_experiment.py",
        sys.argv[1:] if argv is None else argv,
        root=ANALYSIS.parent,
        described={"DATA": "the data set folder (`drake-grasp build ... --out DATA`)"},
    )
    try:
        protocols = [(DEFAULT_PROTOCOL, resolve_lift_config(None), "LiftConfig()")]
        protocols += [
            (n, resolve_lift_config(p), command.shown.get(p, p)) for n, p in args.protocol
        ]
        base = MeasurementConfig(
            sim_pairs=args.sim_pairs,
            table_pairs=args.table_pairs,
            table_sim_pairs=args.table_sim_pairs,
            seed=args.seed,
            workers=args.workers,
        )
    except (ValueError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    out = analysis_folder(args.out, ANALYSIS.parent)
    say = (lambda _: None) if args.quiet else (lambda line: print(line, file=sys.stderr))
    start = time.perf_counter()
    sections, errors = [], []
    for name, lift, source in protocols:
        say(f"protocol {name}")
        folder = out / name
        config = dataclasses.replace(base, lift=lift)
        try:
            measured = measure_folder(
                args.data_dir, config, cache_dir=folder / "objects", progress=say
            )
        except FileNotFoundError as error:
            print(f"error: {error}", file=sys.stderr)
            return 2
        if not measured.objects:
            print(f"error: no file of '{args.data_dir}' could be measured", file=sys.stderr)
            return 1
        errors += measured.errors
        evaluations = pairing_evaluations(measured.objects)
        write_evaluations(evaluations, folder / "evaluation")
        summary = summarize(measured.objects, protocol=name)
        write_text_atomic(folder / "summary.json", json_text(summary.to_dict()))
        sections.append(ProtocolSection(summary, evaluations, source, measured.seconds))
    data = command.shown.get(str(args.data_dir), str(args.data_dir))
    settings = (
        f"Data: `{data}`. Per file: {args.sim_pairs} kept pairs lifted, up to "
        f"{args.table_pairs} pairs of each pairing scored and {args.table_sim_pairs} of them "
        f"lifted; seed {args.seed}. Rates: % (count/total) [95 % Wilson interval]."
    )
    if command.variables:
        settings += " " + command.variables_line()
    if errors:
        settings += " Files not measured: " + "; ".join(f"{f}: {e}" for f, e in errors) + "."
    page = experiment_markdown(
        sections,
        title="Lift experiment: Table 4.3 and the force-closure label against the lift",
        commands=[command.text],
        settings=settings,
        wall_seconds=time.perf_counter() - start,
    )
    path = write_text_atomic(out / "README.md", page)
    print(page)
    print(f"wrote {path}", file=sys.stderr)
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
