"""CGDF on held-out objects, in the layout of thesis Tables 3.1 and 3.2 (issue 13).

Every number here comes from objects that training never saw: the held-out instances (seeds
100-101 of the training categories) and the held-out categories (chair, ladder) that
``analysis/build_learning_dataset.py`` builds. Per object, up to seven grasp files are written
(all generated-grasps files, so one evaluator scores every method the same way) and evaluated by
``drake_grasp.evaluation.evaluate_file``, the code behind ``drake-grasp evaluate``:

* ``antipodal_random``, ``antipodal_farthest``: the baselines, random pairs and farthest
  pairs (no single reused) of the data set pipeline's antipodal singles of that object's file;
* ``cgdf_farthest``: CGDF pairs by the farthest-region heuristic (Table 5.1's CGDF row), and
  ``se3dif_farthest`` the same with SE(3)-DiF (CGDF's model with the global encoder: the
  baseline of Table 3.1 and the "w/o conv" ablation) when ``--se3dif-ckpt`` is given;
  ``vcgs_farthest`` the same with VCGS's unconstrained samples (``--vcgs-ckpt``);
* ``cgdf_regions``: the constrained setting, one target region per arm: part-guided sampling
  on each region and pairs across them (TG against both regions, matched in either order);
  ``se3dif_regions`` the same with SE(3)-DiF's part guidance, ``vcgs_regions`` with VCGS
  conditioned on each region's mask;
* ``cgdf_guided`` and ``cgdf_unguided`` (single grasps): the sample-efficiency ablation of
  Table 3.2, the share of sampled grasps within the TG threshold (6 cm) of the first region with
  part guidance, and without it (the naive "sample on the whole object, keep those on the
  region", whose kept share is exactly this rate);
* ``cgdf_chamfer``, ``se3dif_chamfer``: Table 3.2's first row, the Chamfer distance of the SDF
  head's zero level set to the true mesh (``learning.cgdf.reconstruction``).

The two target regions of an object are its two extremes on the cloud the model sees: the
first two farthest-point samples (the cloud point farthest from the mean, then the point
farthest from it), each grown to the ``sampler.part_points`` nearest cloud points. They are fixed
by the object and the seed, never chosen by looking at results.

Evaluations are cached per method and object (``OUT/evaluations/``), keyed by the grasp file's
hash and the settings, so a rerun (or ``--methods`` in stages) reads them back. Each method's
pooled rates over a split are written as ``OUT/rows/SPLIT/METHOD.json`` in the layout of
``drake-grasp evaluate --json``; Table 3.1 is built from them by ``reporting.tables``
(``OUT/table_3_1_SPLIT.md`` and ``.tex``), and ``OUT/README.md`` embeds it with Table 3.2 and
the training budget read from the checkpoints (``drake_grasp.reporting.held_out_pages``). The
code is the package's: ``drake_grasp.evaluation.held_out`` (baselines, cached evaluation,
pooling) and ``learning.held_out`` (regions, sampling, Chamfer, budgets).

Usage: python analysis/cgdf_held_out.py --data DATA_ROOT --out NAME [--ckpt CKPT]
       [--se3dif-ckpt CKPT] [--vcgs-ckpt CKPT] [--pairs 20] [--singles 64] [--methods ...]
       [--workers 2] [--seed 0]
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
from drake_grasp.reporting.held_out_pages import cgdf_page

ROOT = Path(__file__).resolve().parent.parent
BASELINES = ("antipodal_random", "antipodal_farthest")
LEARNER_METHODS = (
    "vcgs_farthest",
    "vcgs_regions",
    "se3dif_farthest",
    "se3dif_regions",
    "cgdf_farthest",
    "cgdf_regions",
    "cgdf_guided",
    "cgdf_unguided",
    "vcgs_farthest_checked",
    "vcgs_regions_checked",
    "se3dif_farthest_checked",
    "se3dif_regions_checked",
    "cgdf_farthest_checked",
    "cgdf_regions_checked",
)
CHAMFER_METHODS = ("cgdf_chamfer", "se3dif_chamfer")
METHODS = BASELINES + LEARNER_METHODS + CHAMFER_METHODS
DATA_MEANING = {"DATA": "the folder `python analysis/build_learning_dataset.py --out DATA` writes"}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, type=Path, help="build_learning_dataset's --out")
    parser.add_argument("--out", required=True, help="folder under analysis/ (or a path)")
    parser.add_argument("--ckpt", type=Path, help="CGDF checkpoint (default: the shipped one)")
    parser.add_argument("--se3dif-ckpt", type=Path, help="SE(3)-DiF checkpoint (its rows)")
    parser.add_argument("--vcgs-ckpt", type=Path, help="VCGS checkpoint (its rows)")
    parser.add_argument("--files", type=Path, help="grasp files' folder (default: DATA/cgdf_eval)")
    parser.add_argument("--pairs", type=int, default=20, help="pairs per object and method")
    parser.add_argument("--singles", type=int, default=64, help="single grasps, Table 3.2")
    parser.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    add_selection_arguments(parser)
    args = parser.parse_args(argv)
    import torch

    import learning
    from learning.held_out import (
        budget_line,
        chamfer_record,
        evaluation_of,
        held_out_regions,
        write_generated,
    )
    from learning.registry import shipped_checkpoint

    # The lift workers take the other cores; more torch threads only oversubscribe them.
    torch.set_num_threads(1)

    checkpoints = {"cgdf": args.ckpt or shipped_checkpoint("cgdf")}
    if args.se3dif_ckpt is not None:
        checkpoints["se3dif"] = args.se3dif_ckpt
    if args.vcgs_ckpt is not None:
        checkpoints["vcgs"] = args.vcgs_ckpt
    out = analysis_folder(args.out, ROOT)
    files_root = args.files or args.data / "cgdf_eval"
    command = command_line(
        "python analysis/cgdf_held_out.py",
        argv or sys.argv[1:],
        root=ROOT,
        described=DATA_MEANING,
    )
    _, config, _ = learning.load_checkpoint(checkpoints["cgdf"])
    start = time.monotonic()
    records: dict[tuple[str, str], list[dict]] = {}
    read_back: set[str] = set()
    wanted = set(args.methods)
    with lift_pool(args.workers) as pool:
        for k, (split, data_file) in enumerate(held_out_files(args.data, args.splits, args.only)):
            data = read_grasp_file(data_file)
            regions = held_out_regions(data, config, args.seed)
            files = {}
            if wanted & set(BASELINES):
                files |= write_baselines(data, files_root, pairs=args.pairs, seed=args.seed)
            files |= write_generated(
                data,
                files_root,
                regions,
                checkpoints=checkpoints,
                methods=wanted,
                pairs=args.pairs,
                singles=args.singles,
                seed=args.seed,
            )
            for method in CHAMFER_METHODS:
                learner = method.split("_")[0]
                if method in wanted and learner in checkpoints:
                    ckpt = checkpoints[learner]
                    record = chamfer_record(method, ckpt, data, out / "evaluations", seed=args.seed)
                    records.setdefault((split, method), []).append(record)
            for method in METHODS:
                if method in wanted and method in files:
                    record = evaluation_of(
                        method,
                        files[method],
                        regions,
                        out / "evaluations",
                        seed=args.seed,
                        pool=pool,
                        workers=args.workers,
                    )
                    records.setdefault((split, method), []).append(record)
            read_back |= add_earlier_records(
                records,
                split,
                data_file,
                sorted(set(METHODS) - wanted),
                lambda _: out / "evaluations",
            )
            print(f"[{k + 1}] {split}/{data_file.name} done", file=sys.stderr, flush=True)
    minutes = (time.monotonic() - start) / 60
    text = cgdf_page(
        records,
        write_rows(records, out / "rows"),
        out,
        budget="; ".join(budget_line(path) for path in checkpoints.values()),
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
