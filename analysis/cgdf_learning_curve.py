"""A learner's curve on held-out objects: loss and FCE of training snapshots (issues 13, 14).

A folder of snapshots (``step_<N>.pt``, copies of one run's checkpoint taken as it trained, e.g.
by resuming ``drake-grasp train cgdf --steps N`` segment by segment, which gives the same steps
as one uninterrupted run) is measured, in step order, on:

* the training loss (denoising, SDF) of fixed draws from the training objects and the same
  loss on fixed draws from the held-out objects (never trained on): the gap shows overfitting;
* FCE and GCR of CGDF farthest-region pairs on the held-out instances, through the evaluator
  of ``drake-grasp evaluate`` (no lifts: FCE is the cheap, label-free measure of the curve).

Nothing is selected by these numbers: the released checkpoint is the run's last step, fixed
before they were measured. Output: ``OUT/<name>.json`` and ``OUT/<name>.png`` (``--name``,
default ``learning_curve``).

Usage: python analysis/cgdf_learning_curve.py --snapshots RUN/snapshots --data DATA_ROOT
       --out NAME [--draws 16] [--pairs 10] [--seed 0]
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

from drake_grasp.evaluation import evaluate_file, json_text
from drake_grasp.files import atomic_output, write_text_atomic
from drake_grasp.reporting.command_lines import analysis_folder, command_line

ANALYSIS = Path(__file__).resolve().parent
SNAPSHOT = re.compile(r"step_(\d+)\.pt$")


def snapshots(folder: Path) -> list[tuple[int, Path]]:
    """(step, path) of the snapshots in a folder, by step."""
    found = sorted(
        (int(m.group(1)), p) for p in folder.glob("step_*.pt") if (m := SNAPSHOT.search(p.name))
    )
    if not found:
        raise FileNotFoundError(f"no step_<N>.pt snapshots in {folder}")
    return found


def mean_losses(model, dataset, config, *, draws: int, seed: int) -> tuple[float, float]:
    """(denoising, SDF) loss averaged over ``draws`` fixed batches of a dataset (eval mode)."""
    from learning.cgdf.spec import draw_step, step_losses

    model.eval()
    values = []
    slots = np.arange(config.train.objects_per_batch)
    for k in range(draws):
        batch = draw_step(dataset, config, seed, 10**6 + k, slots)
        _, denoise, sdf = step_losses(model, batch, config)
        values.append([float(denoise), float(sdf)])
    return tuple(np.mean(values, axis=0))


def held_out_fce(ckpt: Path, learner: str, files: list[Path], *, pairs: int, seed: int) -> dict:
    """Pooled FCE and GCR counts of farthest-region pairs on held-out data set files."""
    from drake_grasp.dataset import read_grasp_file
    from learning.held_out import write_generated

    counts = {"fce": [0, 0], "gcr": [0, 0]}
    method = f"{learner}_farthest"
    with tempfile.TemporaryDirectory() as folder:
        for file in files:
            data = read_grasp_file(file)
            out = write_generated(
                data,
                Path(folder),
                None,
                checkpoints={learner: ckpt},
                methods={method},
                pairs=pairs,
                singles=0,
                seed=seed,
            )[method]
            row = evaluate_file(out, metrics=("fce", "gcr"), seed=seed)
            for metric in counts:
                counts[metric][0] += row.rates[metric].count
                # FCE counts out of the pairs asked for: a missing pair is a failed one.
                counts[metric][1] += pairs if metric == "fce" else row.rates[metric].total
    return {m: {"count": c, "total": t} for m, (c, t) in counts.items()}


def plot(path: Path, rows: list[dict], title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [r["step"] for r in rows]
    figure, (loss_axis, fce_axis) = plt.subplots(1, 2, figsize=(10, 3.8))
    for key, label, style in (
        ("train_denoise", "denoising, training objects", "-"),
        ("held_out_denoise", "denoising, held-out objects", "--"),
        ("train_sdf", "SDF, training objects", "-"),
        ("held_out_sdf", "SDF, held-out objects", "--"),
    ):
        loss_axis.plot(steps, [r[key] for r in rows], style, marker="o", label=label)
    loss_axis.set_yscale("log")
    loss_axis.set_xlabel("training step")
    loss_axis.set_ylabel("loss (fixed draws, eval mode)")
    loss_axis.legend(fontsize=8)
    fce = [100 * r["fce"]["count"] / max(r["fce"]["total"], 1) for r in rows]
    fce_axis.plot(steps, fce, marker="o", label="CGDF farthest pairs, held-out instances")
    fce_axis.set_xlabel("training step")
    fce_axis.set_ylabel("FCE (%)")
    fce_axis.legend(fontsize=8)
    figure.suptitle(title)
    figure.tight_layout()
    with atomic_output(path) as temporary:
        figure.savefig(temporary, dpi=100, format="png")
    plt.close(figure)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--snapshots", required=True, type=Path)
    parser.add_argument("--data", required=True, type=Path, help="build_learning_dataset's --out")
    parser.add_argument("--out", required=True, help="folder under analysis/ (or a path)")
    parser.add_argument("--draws", type=int, default=16, help="fixed loss batches per split")
    parser.add_argument("--pairs", type=int, default=10, help="pairs per held-out instance")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--name", help="output stem (default: learning_curve)")
    args = parser.parse_args(argv)
    import learning
    from learning.data.objects import ObjectDataset
    from learning.training.loop import checkpoint_learner

    torch.set_num_threads(1)
    out = analysis_folder(args.out, ANALYSIS.parent)
    found = snapshots(args.snapshots)
    _, config, _ = learning.load_checkpoint(found[-1][1])
    train_set = ObjectDataset(args.data / "train", config.data, split="train")
    held_out = ObjectDataset(
        sorted((args.data / "held_out_instances").glob("*.h5"))
        + sorted((args.data / "held_out_categories").glob("*.h5")),
        config.data,
        split="held_out",
    )
    instances = sorted((args.data / "held_out_instances").glob("*.h5"))
    rows = []
    for step, path in found:
        model, config, state = learning.load_checkpoint(path)
        train_denoise, train_sdf = mean_losses(
            model, train_set, config, draws=args.draws, seed=args.seed
        )
        held_denoise, held_sdf = mean_losses(
            model, held_out, config, draws=args.draws, seed=args.seed
        )
        row = {
            "step": step,
            "train_denoise": train_denoise,
            "train_sdf": train_sdf,
            "held_out_denoise": held_denoise,
            "held_out_sdf": held_sdf,
        }
        learner = checkpoint_learner(state)
        row |= held_out_fce(path, learner, instances, pairs=args.pairs, seed=args.seed)
        rows.append(row)
        print(json_text(row, indent=None), file=sys.stderr, flush=True)
    record = {
        # The run's folder as a committed page names it (a variable when outside the repository).
        "snapshots": command_line(
            "", ["--snapshots", str(args.snapshots)], root=ANALYSIS.parent
        ).shown.get(str(args.snapshots), str(args.snapshots)),
        "held_out_objects": len(held_out),
        "training_objects": len(train_set),
        "instances_for_fce": len(instances),
        "pairs_per_instance": args.pairs,
        "rows": rows,
    }
    name = f"{checkpoint_learner(state)} {config.preset}"
    stem = args.name or "learning_curve"
    record["learner"] = name
    write_text_atomic(out / f"{stem}.json", json_text(record) + "\n")
    plot(out / f"{stem}.png", rows, f"{name}: held-out learning curve")
    print(json_text(record))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
