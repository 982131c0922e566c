"""Dual-arm pair generators on held-out objects: thesis Tables 5.1 and 5.2 (issue 15).

The objects, grasp files, evaluation and caching are ``analysis/cgdf_held_out.py``'s, from the
same package code (``drake_grasp.evaluation.held_out``, ``learning.held_out``: the held-out
instances and categories that ``analysis/build_learning_dataset.py`` builds; every method's
pairs written as a generated-grasps file and scored by ``drake_grasp.evaluation.evaluate_file``,
the code behind ``drake-grasp evaluate``), so the rows that script already evaluated
(CGDF-farthest, VCGS-farthest and the two antipodal baselines, same files, same keys) are read
from its cache. Tables 5.1 and 5.2 are built by ``reporting.tables`` and embedded in
``OUT/README.md`` (``drake_grasp.reporting.held_out_pages``). Methods:

* ``dagdiff``: DAGDiff pairs as sampled (force-closure guidance, the energy filter of its
  config), ``dagdiff_checked`` the same checkpoint through ``generate``'s Drake check (pairs
  the scene's query calls closing and clear, ranked by the FC head); Table 5.2's variants
  ``dagdiff_no_fc`` and ``dagdiff_no_fc_checked``: the backbone the FC stage trained on
  (``--dagdiff-no-fc-ckpt``, no FC head), sampled without FC guidance;
* ``cgdf_farthest``, ``vcgs_farthest``: single-arm learners paired by the farthest-region rule,
  and their ``_checked`` methods through the Drake check;
* ``antipodal_random``, ``antipodal_farthest``: the pipeline's antipodal singles paired at
  random and farthest apart; ``fc_selected``: the pipeline's force-closure passing pairs of the
  object's own file (an oracle: the labels are the criterion FCE measures).

Usage: python analysis/dual_arm_held_out.py --data DATA_ROOT --out NAME --dagdiff-ckpt CKPT
       [--dagdiff-no-fc-ckpt CKPT] [--vcgs-ckpt CKPT]
       [--pairs 20] [--methods ...] [--workers 2] [--seed 0]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from drake_grasp.dataset import read_grasp_file
from drake_grasp.evaluation.held_out import (
    add_earlier_records,
    add_selection_arguments,
    earlier_runs_line,
    held_out_files,
    write_baselines,
    write_rows,
)
from drake_grasp.evaluation.measurements import lift_pool
from drake_grasp.files import write_text_atomic
from drake_grasp.reporting.command_lines import analysis_folder, command_line
from drake_grasp.reporting.held_out_pages import TABLE_5_1, TABLE_5_2, dual_arm_page

ROOT = Path(__file__).resolve().parent.parent
METHODS = tuple(dict.fromkeys(m for _, m in TABLE_5_1 + TABLE_5_2))
BASELINES = {"antipodal_random": "random", "antipodal_farthest": "farthest", "fc_selected": None}
# Methods whose files and evaluations analysis/cgdf_held_out.py already made (same keys).
SHARED_WITH_CGDF = (
    "cgdf_farthest",
    "cgdf_farthest_checked",
    "vcgs_farthest",
    "vcgs_farthest_checked",
    "antipodal_random",
    "antipodal_farthest",
)
# What the paths outside the repository are (learning/checkpoints/README.md trains the runs).
DESCRIBED = {
    "DATA": "the folder `python analysis/build_learning_dataset.py --out DATA` writes",
    "DAGDIFF_NO_FC_CKPT": "the backbone the shipped FC stage trained on, "
    "`RUN/backbone/checkpoint.pt` of learning/checkpoints/README.md, re-released with the "
    "shipped file's sampler fields (its `sampler_set_at_release`)",
}


def dagdiff_runs(args) -> dict[str, tuple[Path, dict]]:
    """method -> (checkpoint, options of ``learning.generate_dagdiff``)."""
    runs = {}
    if args.dagdiff_ckpt:
        runs["dagdiff"] = (args.dagdiff_ckpt, {})
        runs["dagdiff_checked"] = (args.dagdiff_ckpt, {"raw": False})
    if args.dagdiff_no_fc_ckpt:
        runs["dagdiff_no_fc"] = (args.dagdiff_no_fc_ckpt, {"fc_guidance": False})
        runs["dagdiff_no_fc_checked"] = (
            args.dagdiff_no_fc_ckpt,
            {"fc_guidance": False, "raw": False},
        )
    return runs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, type=Path, help="build_learning_dataset's --out")
    parser.add_argument("--out", default="dual_arm_held_out", help="folder under analysis/")
    parser.add_argument("--dagdiff-ckpt", type=Path, help="DAGDiff (full) checkpoint")
    parser.add_argument("--dagdiff-no-fc-ckpt", type=Path, help="DAGDiff trained without FC")
    parser.add_argument("--vcgs-ckpt", type=Path, help="VCGS checkpoint")
    parser.add_argument("--cgdf-ckpt", type=Path, help="CGDF checkpoint (default: shipped)")
    parser.add_argument(
        "--cgdf-results",
        type=Path,
        default=ROOT / "analysis" / "cgdf_held_out",
        help="analysis/cgdf_held_out.py's --out, whose cached rows are reused",
    )
    parser.add_argument("--files", type=Path, help="grasp files' folder (default: DATA/cgdf_eval)")
    parser.add_argument("--pairs", type=int, default=20, help="pairs per object and method")
    parser.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    add_selection_arguments(parser)
    args = parser.parse_args(argv)
    import torch

    import learning
    from learning.held_out import (
        budget_line,
        evaluation_of,
        held_out_regions,
        write_dagdiff,
        write_generated,
    )
    from learning.registry import shipped_checkpoint

    torch.set_num_threads(1)  # the lift workers take the other cores
    args.cgdf_ckpt = args.cgdf_ckpt or shipped_checkpoint("cgdf")
    out = analysis_folder(args.out, ROOT)
    files_root = args.files or args.data / "cgdf_eval"
    command = command_line(
        "python analysis/dual_arm_held_out.py",
        argv or sys.argv[1:],
        root=ROOT,
        described=DESCRIBED,
    )
    _, cgdf_config, _ = learning.load_checkpoint(args.cgdf_ckpt)
    runs = dagdiff_runs(args)
    single_arm = {"cgdf": args.cgdf_ckpt} | ({"vcgs": args.vcgs_ckpt} if args.vcgs_ckpt else {})
    start = time.monotonic()
    records: dict[tuple[str, str], list[dict]] = {}
    read_back: set[str] = set()

    def cache_of(method: str) -> Path:
        return (args.cgdf_results if method in SHARED_WITH_CGDF else out) / "evaluations"

    with lift_pool(args.workers) as pool:
        for k, (split, data_file) in enumerate(held_out_files(args.data, args.splits, args.only)):
            data = read_grasp_file(data_file)
            # cgdf_held_out's regions key its cached evaluations (TG is not reported here).
            regions = held_out_regions(data, cgdf_config, args.seed)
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
                if method not in files and method in runs:
                    ckpt, options = runs[method]
                    path = files_root / method / data_file.name
                    files[method] = write_dagdiff(
                        data, path, ckpt, pairs=args.pairs, seed=args.seed, options=options
                    )
            for method in args.methods:
                if method not in files:
                    continue
                record = evaluation_of(
                    method,
                    files[method],
                    regions,
                    cache_of(method),
                    seed=args.seed,
                    pool=pool,
                    workers=args.workers,
                )
                records.setdefault((split, method), []).append(record)
            unasked = [m for m in METHODS if m not in args.methods]
            read_back |= add_earlier_records(records, split, data_file, unasked, cache_of)
            print(f"[{k + 1}] {split}/{data_file.name} done", file=sys.stderr, flush=True)
    checkpoints = [args.dagdiff_ckpt, args.dagdiff_no_fc_ckpt, args.vcgs_ckpt, args.cgdf_ckpt]
    checkpoints = [p for p in checkpoints if p]
    minutes = (time.monotonic() - start) / 60
    text = dual_arm_page(
        records,
        write_rows(records, out / "rows"),
        out,
        budgets=[budget_line(path) for path in checkpoints],
        command=f"Command: `{command.text}` ({minutes:.1f} min for the evaluations not read "
        f"from cache). {command.variables_line()}".rstrip()
        + earlier_runs_line(read_back),
        asked=args.pairs,
        root=ROOT,
    )
    write_text_atomic(out / "README.md", text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
