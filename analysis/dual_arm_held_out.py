"""Dual-arm pair generators on held-out objects: thesis Tables 5.1 and 5.2 (issue 15).

The objects, grasp files, evaluation and caching are ``analysis/cgdf_held_out.py``'s (the
held-out instances and categories that ``analysis/build_learning_dataset.py`` builds; every
method's pairs written as a generated-grasps file and scored by
``drake_grasp.evaluation.evaluate_file``, the code behind ``drake-grasp evaluate``), so the rows
that script already evaluated (CGDF-farthest and the two antipodal baselines, same files, same
keys) are read from its cache. Methods:

* ``dagdiff``: DAGDiff pairs (force-closure guidance, then the collision refinement), the
  quantile energy filter of its config; Table 5.2's variants ``dagdiff_no_fc`` (a backbone
  trained without the FC head, sampled without FC guidance), ``dagdiff_no_collision`` (the full
  model sampled without the collision refinement's guidance) and ``dagdiff_fc_after`` (the FC
  head trained afterwards on the frozen no-FC backbone);
* ``cgdf_farthest``, ``vcgs_farthest``: single-arm learners paired by the farthest-region rule;
* ``antipodal_random``, ``antipodal_farthest``: the pipeline's antipodal singles paired at
  random and farthest apart; ``fc_selected``: the pipeline's force-closure passing pairs of the
  object's own file (an oracle: the labels are the criterion FCE measures).

Usage: python analysis/dual_arm_held_out.py --data DATA_ROOT --out NAME --dagdiff-ckpt CKPT
       [--dagdiff-no-fc-ckpt CKPT] [--dagdiff-fc-after-ckpt CKPT] [--vcgs-ckpt CKPT]
       [--pairs 20] [--methods ...] [--workers 2] [--seed 0]
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

from cgdf_held_out import (
    SPLITS,
    budget_line,
    cell,
    evaluation_of,
    generated_by,
    held_out_files,
    object_regions,
    out_folder,
    pooled,
    shown,
    write_baselines,
    write_generated,
    write_rows,
)

from drake_grasp.dataset import read_grasp_file
from drake_grasp.evaluation.measurements import lift_pool
from drake_grasp.files import write_text_atomic
from drake_grasp.objects import load_object

ANALYSIS = Path(__file__).resolve().parent
TABLE_5_1 = (
    ("DAGDiff", "dagdiff"),
    ("CGDF-farthest", "cgdf_farthest"),
    ("VCGS-farthest", "vcgs_farthest"),
    ("antipodal random", "antipodal_random"),
    ("antipodal farthest", "antipodal_farthest"),
    ("force-closure selected (oracle)", "fc_selected"),
)
TABLE_5_2 = (
    ("DAGDiff (full)", "dagdiff"),
    ("w/o FC head", "dagdiff_no_fc"),
    ("w/o collision head", "dagdiff_no_collision"),
    ("FC head trained afterwards", "dagdiff_fc_after"),
)
METHODS = tuple(dict.fromkeys(m for _, m in TABLE_5_1 + TABLE_5_2))
BASELINES = {"antipodal_random": "random", "antipodal_farthest": "farthest", "fc_selected": None}
# Methods whose files and evaluations analysis/cgdf_held_out.py already made (same keys).
SHARED_WITH_CGDF = ("cgdf_farthest", "vcgs_farthest", "antipodal_random", "antipodal_farthest")


def dagdiff_runs(args) -> dict[str, tuple[Path, dict]]:
    """method -> (checkpoint, options of ``learning.dagdiff_generation.generate``)."""
    runs = {}
    if args.dagdiff_ckpt:
        runs["dagdiff"] = (args.dagdiff_ckpt, {})
        runs["dagdiff_no_collision"] = (args.dagdiff_ckpt, {"collision_guidance": False})
    if args.dagdiff_no_fc_ckpt:
        runs["dagdiff_no_fc"] = (args.dagdiff_no_fc_ckpt, {"fc_guidance": False})
    if args.dagdiff_fc_after_ckpt:
        runs["dagdiff_fc_after"] = (args.dagdiff_fc_after_ckpt, {})
    return runs


def write_method_file(method: str, data, path: Path, args, *, runs: dict) -> bool:
    """Writes a DAGDiff method's grasp file for a held-out object (unless it is there, from the
    same checkpoint); False: the method's checkpoint was not given."""
    if method not in runs:
        return False
    from learning.dagdiff_generation import generate

    ckpt, options = runs[method]
    if not generated_by(path, ckpt):
        generate(
            ckpt,
            n=args.pairs,
            object=data.category,
            object_seed=data.object_seed,
            seed=args.seed,
            out=path,
            **options,
        )
    return True


def tables_markdown(records: dict, *, budgets: list[str], command: str, seconds: float, asked):
    """Tables 5.1 and 5.2 per split, from the evaluation records."""
    lines = [
        "# Dual-arm pair generators on held-out objects (thesis Tables 5.1 and 5.2)",
        "",
        "Written by `analysis/dual_arm_held_out.py`; every object here is one training never",
        "saw. Cells: percent (count/total); FCE and GSR out of the pairs formed, GCR the share",
        "of pairs in collision (lower is better). The force-closure selected row is an oracle:",
        "the pipeline's own passing pairs of the object (FCE recomputes the criterion that",
        "selected them).",
        "",
        "Training budgets:",
        "",
        *[f"- {line}" for line in budgets],
        "",
        f"Command: `{command}` ({seconds / 60:.1f} min for the evaluations not read from cache).",
        "",
    ]
    for split in SPLITS:
        for title, table in (("Table 5.1", TABLE_5_1), ("Table 5.2", TABLE_5_2)):
            rows = [(label, records.get((split, m), [])) for label, m in table]
            rows = [(label, r) for label, r in rows if r]
            if not rows:
                continue
            objects = max(len(r) for _, r in rows)
            lines += [f"## {title}, {split.replace('_', ' ')} ({objects} objects)", ""]
            lines += [
                "| Method | FCE (%) ↑ | GSR (%) ↑ | GCR (%) ↓ | pairs formed / asked |",
                "|---|---|---|---|---|",
            ]
            for label, found in rows:
                cells = [cell(pooled(found, metric)) for metric in ("fce", "gsr", "gcr")]
                formed = f"{sum(r['pairs'] for r in found)}/{asked * len(found)}"
                lines.append(f"| {label} | {' | '.join(cells)} | {formed} |")
            lines.append("")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, type=Path, help="build_learning_dataset's --out")
    parser.add_argument("--out", default="dual_arm_held_out", help="folder under analysis/")
    parser.add_argument("--dagdiff-ckpt", type=Path, help="DAGDiff (full) checkpoint")
    parser.add_argument("--dagdiff-no-fc-ckpt", type=Path, help="DAGDiff trained without FC")
    parser.add_argument("--dagdiff-fc-after-ckpt", type=Path, help="FC head trained afterwards")
    parser.add_argument("--vcgs-ckpt", type=Path, help="VCGS checkpoint")
    parser.add_argument("--cgdf-ckpt", type=Path, help="CGDF checkpoint (default: shipped)")
    parser.add_argument(
        "--cgdf-results",
        type=Path,
        default=ANALYSIS / "cgdf_held_out",
        help="analysis/cgdf_held_out.py's --out, whose cached rows are reused",
    )
    parser.add_argument("--files", type=Path, help="grasp files' folder (default: DATA/cgdf_eval)")
    parser.add_argument("--pairs", type=int, default=20, help="pairs per object and method")
    parser.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    import torch

    import learning
    from learning.generation import object_cloud

    torch.set_num_threads(1)  # the lift workers take the other cores
    args.cgdf_ckpt = args.cgdf_ckpt or learning.generation.SHIPPED_CHECKPOINT
    out = out_folder(args.out)
    files_root = args.files or args.data / "cgdf_eval"
    command = "python analysis/dual_arm_held_out.py " + shlex.join(argv or sys.argv[1:])
    _, cgdf_config, _ = learning.load_checkpoint(args.cgdf_ckpt)
    runs = dagdiff_runs(args)
    single_arm = {"cgdf": args.cgdf_ckpt} | ({"vcgs": args.vcgs_ckpt} if args.vcgs_ckpt else {})
    start = time.monotonic()
    records: dict[tuple[str, str], list[dict]] = {}
    with lift_pool(args.workers) as pool:
        for k, (split, data_file) in enumerate(held_out_files(args.data)):
            data = read_grasp_file(data_file)
            obj = load_object(data.category, seed=data.object_seed)
            # cgdf_held_out's regions key its cached evaluations (TG is not reported here).
            cloud = object_cloud(obj, cgdf_config.data.num_points, args.seed)
            regions = object_regions(cloud, cgdf_config.sampler.part_points)
            pairings = tuple(p or m for m, p in BASELINES.items() if m in args.methods)
            files = write_baselines(
                data, files_root, pairs=args.pairs, seed=args.seed, pairings=pairings
            )
            # The single-arm learners' files are cgdf_held_out's (same paths, same rule).
            files |= write_generated(
                data,
                files_root,
                regions,
                checkpoints=single_arm,
                methods=set(args.methods),
                pairs=args.pairs,
                singles=0,
                seed=args.seed,
            )
            for method in args.methods:
                path = files_root / method / data_file.name
                if method not in files and write_method_file(method, data, path, args, runs=runs):
                    files[method] = path
            for method in args.methods:
                if method not in files:
                    continue
                cache = (args.cgdf_results if method in SHARED_WITH_CGDF else out) / "evaluations"
                record = evaluation_of(
                    method,
                    files[method],
                    regions,
                    cache,
                    seed=args.seed,
                    pool=pool,
                    workers=args.workers,
                )
                records.setdefault((split, method), []).append(record)
            print(f"[{k + 1}] {split}/{data_file.name} done", file=sys.stderr, flush=True)
    checkpoints = [p for p in (args.dagdiff_ckpt, args.dagdiff_no_fc_ckpt) if p]
    checkpoints += [p for p in (args.dagdiff_fc_after_ckpt, args.vcgs_ckpt, args.cgdf_ckpt) if p]
    budgets = [budget_line(path) for path in checkpoints]
    text = tables_markdown(
        records,
        budgets=budgets,
        command=command,
        seconds=time.monotonic() - start,
        asked=args.pairs,
    )
    text += table_5_files(write_rows(records, out / "rows"), out)
    write_text_atomic(out / "README.md", text)
    print(text)
    return 0


def table_5_files(rows: dict[tuple[str, str], Path], out: Path) -> str:
    """Tables 5.1 and 5.2 per split through ``analysis/tables.py`` (``OUT/table_5_*_SPLIT``
    .md and .tex); returns the Markdown section naming the files and their commands."""
    from drake_grasp.reporting.tables import table_5_1, table_5_2, write_table

    text = ["## Tables 5.1 and 5.2 through analysis/tables.py", ""]
    for split in SPLITS:
        for number, make, table in (("5.1", table_5_1, TABLE_5_1), ("5.2", table_5_2, TABLE_5_2)):
            found = {label: rows[split, m] for label, m in table if (split, m) in rows}
            if not found:
                continue
            stem = f"table_{number.replace('.', '_')}_{split}"
            write_table(make(found), out, stem)
            command = shlex.join(
                ["python", "analysis/tables.py", "--table", number, "--out", shown(out)]
                + ["--stem", stem]
                + [f"--row={label}={shown(path)}" for label, path in found.items()]
            )
            text += [f"`{stem}.md` / `.tex`: `{command}`", ""]
    return "\n".join(text) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
