"""DAGDiff's held-out learning curve: FCE, GSR and GCR against the backbone's training steps.

Each checkpoint given is a DAGDiff run with its heads (the collision stage's checkpoint, whose
``backbone_record`` names the backbone's steps); its pairs on every held-out instance are
generated and evaluated exactly as ``analysis/dual_arm_held_out.py`` does for Table 5.1 (same
files root, same evaluation cache layout, same pairs per object), so the curve's last point can
be the table's row. Writes ``OUT/learning_curve_dagdiff.png`` and ``.json``.

Usage: python analysis/dagdiff_learning_curve.py --data DATA_ROOT --ckpt CKPT [CKPT ...]
       [--out dual_arm_held_out] [--split held_out_instances] [--only GLOB] [--pairs 20]
       [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from drake_grasp.dataset import read_grasp_file
from drake_grasp.evaluation import json_text
from drake_grasp.evaluation.cache_keys import file_digest
from drake_grasp.evaluation.held_out import held_out_files, pooled_rates
from drake_grasp.evaluation.measurements import lift_pool
from drake_grasp.files import write_text_atomic
from drake_grasp.reporting.command_lines import analysis_folder, command_line
from drake_grasp.reporting.plot_helpers import new_figure, save_figure

ROOT = Path(__file__).resolve().parent.parent
METRICS = (("fce", "FCE"), ("gsr", "GSR"), ("gcr", "GCR"))


def curve_point(ckpt: Path, args, pool, out: Path, shown: str) -> dict:
    """One checkpoint's pooled rates over the split, and its training budget (``shown``: the
    checkpoint's path as the page gives it)."""
    import learning
    from learning.held_out import evaluation_of, held_out_regions, write_dagdiff
    from learning.registry import shipped_checkpoint
    from learning.training.checkpoints import read_checkpoint
    from learning.training.loop import backbone_lineage

    record = read_checkpoint(ckpt)
    # Runs written before records held their backbone's: read it where the config names it.
    backbone = record.get("backbone_record") or backbone_lineage(record["config"]["backbone"]) or {}
    # Files and cache entries are per checkpoint: its hash names the method folder.
    method = f"dagdiff_{file_digest(ckpt)[:12]}"
    _, cgdf_config, _ = learning.load_checkpoint(shipped_checkpoint("cgdf"))
    records = []
    for _, data_file in held_out_files(args.data, [args.split], args.only):
        data = read_grasp_file(data_file)
        regions = held_out_regions(data, cgdf_config, args.seed)
        path = write_dagdiff(
            data, args.files / method / data_file.name, ckpt, pairs=args.pairs, seed=args.seed
        )
        records.append(
            evaluation_of(
                method,
                path,
                regions,
                out / "evaluations",
                seed=args.seed,
                pool=pool,
                workers=args.workers,
            )
        )
    return {
        "checkpoint": shown,
        "sha256": file_digest(ckpt),
        "backbone_steps": int(backbone.get("step", record["step"])),
        "backbone_seconds": float(backbone.get("train_seconds", float("nan"))),
        "head_steps": int(record["step"]),
        "objects": len(records),
        "rates": pooled_rates(records, [m for m, _ in METRICS]),
    }


def plot(points: list[dict], path: Path, title: str) -> None:
    figure = new_figure(6, 3.5)
    axis = figure.subplots()
    steps = [p["backbone_steps"] for p in points]
    for metric, name in METRICS:
        values = [100 * (p["rates"][metric]["value"] or 0.0) for p in points]
        axis.plot(steps, values, marker="o", label=name)
    axis.set_xlabel("backbone training steps (small)")
    axis.set_ylabel("% of pairs (held out)")
    axis.set_title(title)
    axis.legend()
    save_figure(figure, path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, type=Path, help="build_learning_dataset's --out")
    parser.add_argument("--ckpt", required=True, nargs="+", type=Path, help="DAGDiff checkpoints")
    parser.add_argument("--out", default="dual_arm_held_out", help="folder under analysis/")
    parser.add_argument("--split", default="held_out_instances")
    parser.add_argument("--only", default="*.h5", help="held-out file names kept (a glob)")
    parser.add_argument("--files", type=Path, help="grasp files' folder (default: DATA/cgdf_eval)")
    parser.add_argument("--pairs", type=int, default=20, help="pairs per object")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(1)  # the lift workers take the other cores
    args.files = args.files or args.data / "cgdf_eval"
    out = analysis_folder(args.out, ROOT)
    command = command_line(
        "python analysis/dagdiff_learning_curve.py", argv or sys.argv[1:], root=ROOT
    )
    with lift_pool(args.workers) as pool:
        points = [
            curve_point(ckpt, args, pool, out, command.shown.get(str(ckpt), str(ckpt)))
            for ckpt in args.ckpt
        ]
    points.sort(key=lambda p: p["backbone_steps"])
    result = {"command": command.text, "split": args.split, "pairs_per_object": args.pairs}
    write_text_atomic(out / "learning_curve_dagdiff.json", json_text(result | {"points": points}))
    plot(points, out / "learning_curve_dagdiff.png", f"DAGDiff small, {args.split}")
    print(json.dumps(points, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
