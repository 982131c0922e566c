"""Thesis Table 4.2 on held-out objects: stability classifiers trained on our labels vs DA2's.

For every classifier checkpoint given (Dual-PointNetGPD and the CGDF-Classifier, each trained
with ``--labels ours`` and ``--labels da2``: the learner and label source are read from the
checkpoint), and for each held-out split (``held_out_instances``, ``held_out_categories`` under
``--data``), the candidate pairs of every object (the data set file's stored pairs, passing and
failing) are scored, the top K per object are written as generated-grasps files
(``learning.generation.ranking``) and scored by ``drake_grasp.evaluation.evaluate_file``, the code
behind ``drake-grasp evaluate``: FCE (force closure, recomputed from the poses) and GSR (the lift).

A ``random`` row ranks the same candidates by a seeded uniform score: the base rate of the
candidate set. The label disagreement rows count, on the same candidate pairs, how often our
label and DA2's differ (``learning.data.pairs``: DA2's rule on the stored contacts, or the
stored ``da2_force_closure`` labels).

Evaluations are cached per row and object (``OUT/evaluations/``), keyed by the top-K file's
hash, the metrics and the seed, so a rerun reads them back. ``OUT/README.md`` gets the tables
(``drake_grasp.reporting.tables.table_4_2``) and each checkpoint's training budget.

Usage: python analysis/table_4_2.py --data DATA_ROOT --ckpt CKPT [CKPT ...] --out NAME
       [--k 10] [--workers 2] [--seed 0] [--splits held_out_instances held_out_categories]
       [--only GLOB]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import h5py
import numpy as np

from drake_grasp.evaluation.cache_keys import file_digest
from drake_grasp.evaluation.held_out import (
    EVALUATION_VERSION,
    add_selection_arguments,
    evaluation_record,
    held_out_files,
    label_disagreement,
    pairs_digest,
    pooled,
    pooled_rates,
)
from drake_grasp.evaluation.measurements import lift_pool
from drake_grasp.files import write_text_atomic
from drake_grasp.reporting.command_lines import analysis_folder, command_line
from drake_grasp.reporting.table_format import rate_text
from drake_grasp.reporting.tables import label_disagreement_markdown, table_4_2

ROOT = Path(__file__).resolve().parent.parent
METRICS = ("fce", "gsr")
LABEL_COLUMNS = {"ours": "our labels (SOCP)", "da2": "DA2 labels"}
DESCRIBED = {"DATA": "the folder `python analysis/build_learning_dataset.py --out DATA` writes"}
# --ckpt names one or several runs: CKPT, or CKPT_1, CKPT_2, ...
DESCRIBED |= {
    name: "a classifier run (`drake-grasp train pointnetgpd|cgdf-classifier --labels "
    "ours|da2`; learner and labels are read from it)"
    for name in ["CKPT", *(f"CKPT_{k}" for k in range(1, 9))]
}


def ranked_files(
    ckpt: Path, folder: list[Path], out: Path, *, k: int, seed: int, candidates: int | None, dataset
) -> list[Path]:
    """The top-K files of a checkpoint on a split's files: reused where an earlier run wrote them
    with the same checkpoint, K and seed; ranked (``learning.generation.ranking.rank_folder``)
    otherwise."""
    from learning.generation.ranking import rank_folder

    digest = file_digest(ckpt)
    paths = [out / obj.path.name for obj in dataset.objects]

    def current(path: Path) -> bool:
        if not path.is_file():
            return False
        with h5py.File(path) as f:
            meta = json.loads(f["meta/config"][()])
        wanted = (digest, k, seed, candidates)
        return (
            meta.get("checkpoint_sha256"),
            meta.get("k"),
            meta.get("seed"),
            meta.get("candidates_asked"),
        ) == wanted

    if all(current(path) for path in paths):
        return paths
    return rank_folder(
        ckpt,
        folder,
        out=out,
        k=k,
        seed=seed,
        candidates=candidates,
        dataset=dataset,
        meta={"candidates_asked": candidates},
    )


def evaluation_of(
    row: str, grasp_file: Path, cache: Path, *, seed: int, pool, workers: int
) -> dict:
    """FCE and GSR of one top-K file (cached, keyed by its pairs, not its bytes)."""
    key = {"version": EVALUATION_VERSION, "pairs": pairs_digest(grasp_file), "seed": seed}
    key["metrics"] = list(METRICS)
    return evaluation_record(
        row,
        grasp_file,
        cache / f"{grasp_file.stem}.json",
        key,
        metrics=METRICS,
        seed=seed,
        workers=workers,
        executor=pool,
    )


def describe(ckpt: Path) -> tuple[str, str, str]:
    """(learner, display name, label source) of a classifier checkpoint."""
    import learning
    from learning.registry import learner_spec

    _, config, record = learning.load_checkpoint(ckpt)
    learner = record.get("learner", "cgdf")
    if learner_spec(learner).kind != "classifier":
        raise ValueError(f"--ckpt {ckpt}: a {learner} checkpoint, not a stability classifier")
    return learner, learner_spec(learner).display_name, config.labels


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, type=Path, help="folder holding the splits")
    parser.add_argument("--ckpt", required=True, nargs="+", type=Path, help="classifier runs")
    parser.add_argument("--out", required=True, help="folder under analysis/ (or a path)")
    parser.add_argument("--k", type=int, default=10, help="top-ranked pairs kept per object")
    parser.add_argument(
        "--candidates",
        type=int,
        help="score a seeded subset of this many stored pairs per object (default: all), the "
        "same subset for every row",
    )
    add_selection_arguments(parser)
    parser.add_argument("--workers", type=int, default=2, help="lift simulation processes")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    import torch

    from learning.data.pairs import PairDataset
    from learning.generation.ranking import candidate_subset, write_ranked
    from learning.held_out import classifier_budget_line
    from learning.training.loop import load_checkpoint

    # The lift workers take the other cores; more torch threads only oversubscribe them.
    torch.set_num_threads(1)
    out = analysis_folder(args.out, ROOT)
    command = command_line(
        "python analysis/table_4_2.py", argv or sys.argv[1:], root=ROOT, described=DESCRIBED
    )
    rows = [(ckpt, *describe(ckpt)) for ckpt in args.ckpt]
    start = time.monotonic()
    sections = []
    with lift_pool(args.workers) as pool:
        for split in args.splits:
            folder = [path for _, path in held_out_files(args.data, [split], args.only)]
            if not folder:
                raise FileNotFoundError(f"no {args.only} file in {args.data / split}")
            datasets = {}  # one PairDataset per data config (the SDF cache key)
            files: dict[str, list[Path]] = {}
            for ckpt, learner, _, labels in rows:
                _, config, _ = load_checkpoint(ckpt)
                key = json.dumps(config.to_dict()["data"], sort_keys=True)
                if key not in datasets:
                    datasets[key] = PairDataset(folder, config.data, split="all")
                row = f"{learner}_{labels}_{ckpt.parent.name}"
                files[row] = ranked_files(
                    ckpt,
                    folder,
                    out / "ranked" / split / row,
                    k=args.k,
                    seed=args.seed,
                    candidates=args.candidates,
                    dataset=datasets[key],
                )
            objects = next(iter(datasets.values())).objects
            rng = np.random.default_rng(args.seed)
            files["random"], subsets = [], []
            for obj in objects:
                index = candidate_subset(
                    len(obj.pairs), args.candidates, seed=args.seed, name=obj.name
                )
                subsets.append(index)
                files["random"].append(
                    write_ranked(
                        obj,
                        rng.random(len(index)),
                        out / "ranked" / split / "random" / obj.path.name,
                        k=args.k,
                        meta={"generator": "random", "seed": args.seed},
                        index=index,
                    )
                )
            evaluations, records_of = {}, {}
            for row, paths in files.items():
                records = [
                    evaluation_of(
                        row,
                        path,
                        out / "evaluations" / split / row,
                        seed=args.seed,
                        pool=pool,
                        workers=args.workers,
                    )
                    for path in paths
                ]
                records_of[row] = records
                evaluations[row] = pooled_rates(records, METRICS) | {"objects": len(records)}
                print(f"{split}/{row}: {evaluations[row]}", file=sys.stderr, flush=True)
            by_model: dict[str, dict[str, dict]] = {}
            for ckpt, learner, display, labels in rows:
                row = f"{learner}_{labels}_{ckpt.parent.name}"
                by_model.setdefault(display, {})[LABEL_COLUMNS[labels]] = evaluations[row]
            table = table_4_2(by_model, metrics=METRICS)
            random = {m: pooled(records_of["random"], m) for m in METRICS}
            sections += [
                f"## {split.replace('_', ' ')} ({len(objects)} objects, top {args.k} each)",
                "",
                table.to_markdown(),
                "",
                f"Random {args.k} of the same candidates per object: "
                + ", ".join(
                    f"{m.upper()} {rate_text(r.value, r.count, r.total)}" for m, r in random.items()
                )
                + ".",
                "",
                "Label disagreement on the candidate pairs of these objects:",
                "",
                label_disagreement_markdown(
                    label_disagreement(
                        np.concatenate(
                            [o.labels[i] for o, i in zip(objects, subsets, strict=True)]
                        ),
                        np.concatenate(
                            [o.da2_labels[i] for o, i in zip(objects, subsets, strict=True)]
                        ),
                    )
                ),
                "",
            ]
    seconds = time.monotonic() - start
    text = "\n".join(
        [
            "# Table 4.2: stability classifiers on our labels vs DA2's (held-out objects)",
            "",
            "Written by `analysis/table_4_2.py`. Each classifier scores the stored candidate",
            "pairs of a held-out object (passing and failing, as the data set file holds them);",
            f"its top {args.k} per object are evaluated as `drake-grasp evaluate` does (FCE:",
            "force closure recomputed from the poses; GSR: the lift simulation). Cells: percent",
            "(count/total) over all objects of the split. Candidates scored per object: "
            + (
                "all stored pairs."
                if args.candidates is None
                else f"{args.candidates} "
                "(a seeded subset of the stored pairs, the same for every row)."
            ),
            "",
            "Training budgets:",
            "",
            *[
                f"- {classifier_budget_line(ckpt, command.shown.get(str(ckpt), str(ckpt)))}"
                for ckpt, *_ in rows
            ],
            "",
            f"Command: `{command.text}` ({seconds / 60:.1f} min, evaluations read from cache not",
            "counted again)." + (f" {command.variables_line()}" if command.variables else ""),
            "",
            *sections,
        ]
    )
    write_text_atomic(out / "README.md", text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
