"""``drake-grasp evaluate FILE``: FCE, GCR, GSR and TG of a grasp file or a folder of them.

FILE is one of our data set files, a DG16M, DA2 or ACRONYM file, or a folder of them (one row
per object, plus the overall row pooled over all pairs). Contacts are recomputed with the Drake
scene; the rules are in ``drake_grasp.evaluation.metrics``. Exit status: 0, 1 when some file of
a folder could not be evaluated (listed), 2 for bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drake_grasp.commands.common import (
    ProgressExecutor,
    positive_float,
    positive_int,
    print_json,
)
from drake_grasp.stability.presets import PRESETS

METRIC_CHOICES = ("fce", "gcr", "gsr", "tg")


def _metrics(text: str) -> tuple[str, ...]:
    names = tuple(m.strip().lower() for m in text.split(",") if m.strip())
    unknown = [m for m in names if m not in METRIC_CHOICES]
    if unknown or not names:
        raise argparse.ArgumentTypeError(
            f"unknown metrics {unknown or text!r}; choose from {','.join(METRIC_CHOICES)}"
        )
    return names


def register(subparsers) -> None:
    evaluate = subparsers.add_parser(
        "evaluate",
        help="score grasp pairs: force closure (FCE), collisions (GCR), lift simulation (GSR), "
        "target regions (TG)",
        description=__doc__.splitlines()[0],
    )
    evaluate.set_defaults(handler=run, configure=add_options)


def add_options(evaluate: argparse.ArgumentParser) -> None:
    """Adds the options of ``evaluate`` (defaults from ``evaluate_file``'s)."""
    from drake_grasp.evaluation import TG_THRESHOLD_M

    evaluate.add_argument("file", help="grasp file (ours, DG16M, DA2, ACRONYM) or a folder")
    evaluate.add_argument(
        "--mesh",
        help="object mesh, for files whose object/file is not here; a generated file's stored "
        "mesh hash must match it",
    )
    evaluate.add_argument(
        "--allow-mesh-mismatch",
        action="store_true",
        help="evaluate even on a mesh that is not the one a generated file was made on (warned)",
    )
    mesh = evaluate.add_argument_group("with --mesh (overrides of the file's object values)")
    mesh.add_argument("--scale", type=positive_float, help="mesh scale (0.001 for mm files)")
    mesh.add_argument("--mass", type=positive_float, help="object mass, kg")
    mesh.add_argument("--friction", type=positive_float, help="Coulomb friction coefficient")
    evaluate.add_argument(
        "--gripper",
        nargs="+",
        metavar="NAME",
        help="gripper, or left and right grippers (default: the file's; robotiq_2f85 for "
        "DG16M/DA2, panda_hand for ACRONYM)",
    )
    evaluate.add_argument(
        "--preset",
        choices=tuple(PRESETS),
        help="force-closure preset (default: our file's build preset; dg16m for DG16M/DA2)",
    )
    evaluate.add_argument(
        "--metrics",
        type=_metrics,
        default=METRIC_CHOICES,
        help="comma-separated subset of fce,gcr,gsr,tg (default: all; tg needs --target-region "
        "or a generated file's stored regions)",
    )
    evaluate.add_argument(
        "--target-region",
        action="append",
        metavar="R",
        help="TG target region: a point 'x,y,z' in W (m) or a file of (K, 3) points (.npy or "
        "text rows); give it twice for one region per arm (matched in either order); default: "
        "a generated file's stored regions",
    )
    evaluate.add_argument(
        "--tg-threshold",
        type=positive_float,
        default=TG_THRESHOLD_M,
        help="TG distance threshold, m (thesis: 0.06)",
    )
    evaluate.add_argument(
        "--limit", type=positive_int, help="evaluate only N pairs per file (default: all)"
    )
    evaluate.add_argument(
        "--subset",
        choices=("first", "random"),
        default="first",
        help="with --limit: the first N pairs, or N drawn with --seed",
    )
    evaluate.add_argument("--seed", type=int, default=0, help="subset and simulation seed")
    evaluate.add_argument(
        "--config", metavar="FILE", help="LiftConfig YAML of GSR's lift (default: LiftConfig())"
    )
    evaluate.add_argument(
        "--workers", type=positive_int, help="simulation processes (default: CPUs)"
    )
    evaluate.add_argument("--per-pair", action="store_true", help="per-pair results in --json")
    evaluate.add_argument("--no-progress", action="store_true", help="no progress output")
    evaluate.add_argument("--json", action="store_true", help="print the report as JSON")


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from drake_grasp.evaluation import evaluate_path, format_report, parse_region_points
    from drake_grasp.evaluation.evaluate import MESH_MISMATCH_NOTE, grasp_files
    from drake_grasp.evaluation.report import report_to_json
    from drake_grasp.simulation import lift_worker_pool

    if args.gripper is not None and len(args.gripper) not in (1, 2):
        raise ValueError(f"--gripper takes one or two names, got {len(args.gripper)}")
    grippers = None
    if args.gripper is not None:
        grippers = (args.gripper[0], args.gripper[-1])
    regions = None
    if args.target_region:
        if len(args.target_region) > 2:
            raise ValueError("--target-region is given once, or twice (one region per arm)")
        regions = [parse_region_points(r) for r in args.target_region]
    overrides = {k: getattr(args, k) for k in ("scale", "mass", "friction")}
    overrides = {k: v for k, v in overrides.items() if v is not None}
    if overrides and args.mesh is None:
        given = ", ".join(f"--{k}" for k in overrides)
        raise ValueError(f"{given} apply with --mesh only; pass the object's mesh with --mesh")
    lift_config = None
    if args.config is not None:
        from drake_grasp.simulation import LiftConfig

        if not Path(args.config).is_file():
            raise FileNotFoundError(f"--config '{args.config}' does not exist")
        lift_config = LiftConfig.from_yaml(args.config)

    path = Path(args.file)
    total = len(grasp_files(path)) if path.is_dir() else 1
    # Progress on stderr: files done, and within a file the pairs lifted (GSR, the slow part).
    files_bar = tqdm(
        total=total, desc="files", unit="file", disable=args.no_progress, file=sys.stderr
    )
    pairs_bar = tqdm(
        total=0,
        desc="pairs lifted",
        unit="pair",
        disable=args.no_progress or "gsr" not in args.metrics,
        file=sys.stderr,
    )

    def progress(name: str) -> None:
        files_bar.set_postfix_str(name)
        files_bar.update(1)

    try:
        # One pool for every file: its workers keep their diagrams across files.
        with lift_worker_pool(args.workers) as pool:
            report = evaluate_path(
                args.file,
                progress=progress,
                metrics=args.metrics,
                mesh=args.mesh,
                grippers=grippers,
                preset=args.preset,
                target_regions=regions,
                tg_threshold=args.tg_threshold,
                limit=args.limit,
                subset=args.subset,
                seed=args.seed,
                workers=args.workers,
                lift_config=lift_config,
                mesh_overrides=overrides or None,
                executor=ProgressExecutor(pool, pairs_bar.update, pairs_bar),
                allow_mesh_mismatch=args.allow_mesh_mismatch,
            )
    finally:
        files_bar.close()
        pairs_bar.close()
    for row in report.files:
        for note in row.notes:
            if note.startswith(MESH_MISMATCH_NOTE):
                print(f"drake-grasp: warning: {note}", file=sys.stderr)
    if args.json:
        print_json(report_to_json(report, per_pair=args.per_pair))
    else:
        print(format_report(report, args.metrics))
    return 1 if report.errors else 0
