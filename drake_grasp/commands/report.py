"""``drake-grasp report DATA_DIR --out REPORT_DIR``: stability plots, tables, pictures, one page.

DATA_DIR is a folder of data set files made by ``drake-grasp build``. For each file a seeded
subset of its pairs is lifted in the Drake simulation, and thesis Table 4.3's three pairings are
formed from its single-arm grasps and scored; then the stability plots, the tables (Markdown and
LaTeX), a picture per object, a gallery and a few Meshcat recordings are written, all linked from
REPORT_DIR/index.html and index.md. A rerun with the same files and settings reads the finished
objects' measurements back (REPORT_DIR/objects/) instead of simulating again. Exit status: 0, 1
when some file could not be analysed (listed), 2 for bad input.
"""

from __future__ import annotations

import argparse
import json


def register(subparsers) -> None:
    report = subparsers.add_parser(
        "report",
        help="stability plots, thesis tables, grasp pictures and an index page of a data set",
        description=__doc__.splitlines()[0],
    )
    report.add_argument("data_dir", metavar="DATA_DIR", help="folder of data set files (.h5)")
    report.add_argument("--out", required=True, metavar="REPORT_DIR", help="report folder")
    report.add_argument(
        "--sim-pairs", type=int, default=24, metavar="K", help="pairs of each file lifted"
    )
    report.add_argument(
        "--table-pairs",
        type=int,
        default=200,
        metavar="K",
        help="Table 4.3: pairs of each pairing scored per object (FCE, GCR)",
    )
    report.add_argument(
        "--table-sim-pairs",
        type=int,
        default=10,
        metavar="K",
        help="Table 4.3: pairs of each pairing lifted per object (GSR)",
    )
    report.add_argument(
        "--html-pairs", type=int, default=2, metavar="K", help="lifts recorded as Meshcat HTML"
    )
    report.add_argument("--seed", type=int, default=0, help="seed of the subsets and lifts")
    report.add_argument("--workers", type=int, help="simulation processes (default: CPUs)")
    report.add_argument("--quiet", action="store_true", help="no progress lines")
    report.add_argument("--json", action="store_true", help="print the headline numbers as JSON")
    report.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from drake_grasp.reporting import ReportConfig, print_headline, write_report

    config = ReportConfig(
        sim_pairs=args.sim_pairs,
        table_pairs=args.table_pairs,
        table_sim_pairs=args.table_sim_pairs,
        html_pairs=args.html_pairs,
        seed=args.seed,
        workers=args.workers,
    )
    quiet = args.quiet or args.json
    report = write_report(args.data_dir, args.out, config, progress=None if quiet else print)
    if args.json:
        print(json.dumps(report.headline | {"index": str(report.index_html)}, indent=2))
    else:
        print_headline(report)
    return 1 if report.errors else 0
