"""``drake-grasp report DATA_DIR --out REPORT_DIR``: stability plots, tables, pictures, one page.

DATA_DIR is a folder of data set files made by ``drake-grasp build`` (generated-grasps files
there are scored as ``drake-grasp evaluate`` scores them). For each data set file a seeded
subset of its pairs is lifted in the Drake simulation, and thesis Table 4.3's three pairings are
formed from its single-arm grasps and scored; then the stability plots, the tables (Markdown and
LaTeX), a picture per object, a gallery and a few Meshcat recordings are written, all linked from
REPORT_DIR/index.html and index.md. A rerun with the same files and settings reads the finished
objects' measurements back (REPORT_DIR/objects/) instead of simulating again. Exit status: 0, 1
when some file could not be analysed (listed), 2 for bad input (checked before the work), 130
when interrupted (the objects finished so far are kept and read back by a rerun). Progress goes
to stderr. Defaults of the flags that set ``ReportConfig`` fields come from the dataclass, or
from ``--config FILE``.
"""

from __future__ import annotations

import argparse
import sys

from drake_grasp.commands.common import (
    ProgressExecutor,
    apply_flags,
    load_yaml_config,
    non_negative_int,
    positive_int,
    print_json,
)

# Flags that set a ReportConfig field (option dest -> field); their defaults are the
# dataclass's (or --config FILE's), declared nowhere else.
CONFIG_FIELDS = {
    "sim_pairs": "sim_pairs",
    "table_pairs": "table_pairs",
    "table_sim_pairs": "table_sim_pairs",
    "html_pairs": "html_pairs",
    "seed": "seed",
    "workers": "workers",
}


def register(subparsers) -> None:
    report = subparsers.add_parser(
        "report",
        help="stability plots, thesis tables, grasp pictures and an index page of a data set",
        description=__doc__.splitlines()[0],
    )
    report.set_defaults(handler=run, configure=add_options)


def load_config(path: str):
    """The ``ReportConfig`` of a YAML file (fields not given keep their defaults)."""
    from drake_grasp.reporting import ReportConfig

    return load_yaml_config(ReportConfig, path)


def add_options(report: argparse.ArgumentParser) -> None:
    """Adds the options of ``report`` (defaults from ``ReportConfig``)."""
    from drake_grasp.commands.common import config_defaults
    from drake_grasp.reporting import ReportConfig

    report.add_argument(
        "data_dir",
        metavar="DATA_DIR",
        help="folder of data set files (.h5); generated-grasps files are scored like evaluate",
    )
    report.add_argument("--out", required=True, metavar="REPORT_DIR", help="report folder")
    report.add_argument(
        "--config",
        metavar="FILE",
        help="ReportConfig YAML file (its lift: the LiftConfig); flags override it",
    )
    report.add_argument(
        "--sim-pairs", type=non_negative_int, metavar="K", help="pairs of each file lifted"
    )
    report.add_argument(
        "--table-pairs",
        type=non_negative_int,
        metavar="K",
        help="Table 4.3: pairs of each pairing scored per object (FCE, GCR)",
    )
    report.add_argument(
        "--table-sim-pairs",
        type=non_negative_int,
        metavar="K",
        help="Table 4.3: pairs of each pairing lifted per object (GSR)",
    )
    report.add_argument(
        "--html-pairs", type=non_negative_int, metavar="K", help="lifts recorded as Meshcat HTML"
    )
    report.add_argument("--seed", type=int, help="seed of the subsets and lifts")
    report.add_argument("--workers", type=positive_int, help="simulation processes (default: CPUs)")
    report.add_argument("--quiet", action="store_true", help="no progress output")
    report.add_argument("--json", action="store_true", help="print the headline numbers as JSON")
    report.set_defaults(
        **config_defaults(ReportConfig(), CONFIG_FIELDS),
        config_loader=load_config,
        config_fields=CONFIG_FIELDS,
        loaded_config=None,
    )


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from drake_grasp.evaluation.measurements import data_set_files
    from drake_grasp.files import folder_lock, writable_folder
    from drake_grasp.reporting import ReportConfig, print_headline, write_report
    from drake_grasp.simulation import lift_worker_pool

    config = apply_flags(args.loaded_config or ReportConfig(), args, CONFIG_FIELDS)
    files = data_set_files(args.data_dir)  # checked before the report folder is made
    out = writable_folder(args.out, flag="--out")
    quiet = args.quiet or args.json
    # Progress goes to stderr, so that stdout holds only the result (text or --json).
    # Progress on stderr: objects done, and within an object the pairs lifted.
    bar = tqdm(
        total=len(files),
        desc="objects",
        unit="obj",
        disable=quiet,
        file=sys.stderr,
    )
    pairs_bar = tqdm(total=0, desc="pairs lifted", unit="pair", disable=quiet, file=sys.stderr)

    def progress(line: str) -> None:
        if line.startswith("["):  # "[k/n] name: ..." ends an object; the rest are stages
            bar.update(1)
        tqdm.write(line, file=sys.stderr)

    with folder_lock(out, what="drake-grasp report"), lift_worker_pool(config.workers) as pool:
        try:
            report = write_report(
                args.data_dir,
                out,
                config,
                progress=None if quiet else progress,
                executor=ProgressExecutor(pool, pairs_bar.update, pairs_bar),
            )
        except KeyboardInterrupt:
            raise KeyboardInterrupt(
                f"the finished objects are kept in {out / 'objects'}; a rerun reads them back"
            ) from None
        finally:
            bar.close()
            pairs_bar.close()
    if args.json:
        print_json(report.headline | {"index": str(report.index_html)})
    else:
        print_headline(report)
    return 1 if report.errors else 0
