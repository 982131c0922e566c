"""Stability plots of a folder of data set files (ours), without running any simulation.

Pools the labelled pairs of every ``*.h5`` file in DATA_DIR into ``PairRecords`` (sim_success
from ``grasps/qualities/sim_success`` where a file has it, NaN otherwise), counts each category's
labelled and passing candidate pairs, and writes the plots of
``drake_grasp.reporting.stability_plots`` into --out, with their numbers in
``stability_plots.json``.

Category counts (every candidate pair labelled, not only the kept ones) come from each file's
``meta/counts``, else from the build's ``build_log.jsonl`` in DATA_DIR (older files), else from
the pairs the file kept, whose passing fraction is not the true one (a file keeps up to
max_passing passing pairs and about as many failing ones); the script then says so, on screen
and in the picture.

Usage: python analysis/stability_plots.py DATA_DIR --out DIR [--json]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from drake_grasp.dataset import read_grasp_file
from drake_grasp.dataset.build_log import read_build_log
from drake_grasp.evaluation.report import json_text
from drake_grasp.evaluation.statistics import auc_interval, wilson_interval
from drake_grasp.files import write_text_atomic
from drake_grasp.reporting.records import CategoryCounts, PairRecords
from drake_grasp.reporting.stability_plots import write_stability_plots


def auc_text(auc: float, n_positive: int, n_negative: int) -> str:
    """ "0.540 [0.470, 0.610] (120/60)"; "n/a (120/0)" when undefined."""
    interval = auc_interval(auc, n_positive, n_negative)
    if interval is None:
        return f"n/a ({n_positive}/{n_negative})"
    return f"{auc:.3f} [{interval[0]:.3f}, {interval[1]:.3f}] ({n_positive}/{n_negative})"


def rate_text(count: int, total: int) -> str:
    """ "41.0 % [31.9, 50.8]" (95 % Wilson interval); "n/a" when total is 0."""
    interval = wilson_interval(count, total)
    if interval is None:
        return "n/a"
    return f"{100 * count / total:.1f} % [{100 * interval[0]:.1f}, {100 * interval[1]:.1f}]"


def build_log_counts(data_dir: Path) -> dict[str, tuple[int, int]]:
    """Object name -> (labelled, passing) from each object's last "done" build log entry."""
    return {
        name: (int(entry["num_pairs"]), int(entry["num_passing"]))
        for name, entry in read_build_log(data_dir, status="done").items()
    }


def file_records(path: Path) -> tuple[PairRecords, str, tuple[int, int] | None]:
    """The labelled pairs of one file, its category and the (labelled, passing) counts of its
    build from ``meta/counts`` (None for files written before the counts were stored)."""
    data = read_grasp_file(path)
    records = PairRecords.from_dataset(data, object_name=path.stem)
    counts = None
    if "pairs_labelled" in data.counts and "pairs_passing" in data.counts:
        counts = (int(data.counts["pairs_labelled"]), int(data.counts["pairs_passing"]))
    return records, data.category or "mesh", counts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("data_dir", type=Path, help="folder of data set files (*.h5)")
    parser.add_argument("--out", type=Path, required=True, help="folder for the PNGs")
    parser.add_argument("--json", action="store_true", help="print the numbers as JSON")
    args = parser.parse_args(argv)
    files = sorted(args.data_dir.glob("*.h5"))
    if not files:
        parser.error(f"no *.h5 files in {str(args.data_dir)!r}")

    logged = build_log_counts(args.data_dir)
    parts, per_category, kept_only = [], {}, []
    for path in files:
        records, category, counts = file_records(path)
        counts = counts or logged.get(path.stem)
        if counts is None:
            counts = (len(records), int(records.fc_stable.sum()))
            kept_only.append(path.stem)
        objects, labelled, passing = per_category.get(category, (0, 0, 0))
        per_category[category] = (objects + 1, labelled + counts[0], passing + counts[1])
        parts.append(records)
    if len({(p.preset, p.threshold) for p in parts}) > 1:
        raise ValueError("the files were labelled with different presets or thresholds")
    records = PairRecords.concatenate(parts)
    categories = [CategoryCounts(c, *v) for c, v in sorted(per_category.items())]
    note = ""
    if kept_only:
        note = (
            f"{len(kept_only)} of {len(files)} files: fractions of the kept pairs only "
            "(no meta/counts in the file, no build log)"
        )
        print(f"note: {note}: {', '.join(kept_only)}")

    plots = write_stability_plots(records, categories, args.out, category_note=note)
    summary = plots.to_dict()
    write_text_atomic(args.out / "stability_plots.json", json_text(summary) + "\n")
    if args.json:
        print(json_text(summary))
        return 0
    print(
        f"{len(records)} pairs from {len(files)} files, {int(records.simulated.sum())} "
        f"simulated; preset {records.preset}, threshold {records.threshold:g} N"
    )
    print("ROC AUC [95 % Hanley-McNeil interval] (positives/negatives)")
    print(f"{'quality':14s} {'AUC, held lift':>32s} {'AUC, force-closure label':>32s}")
    for name, s in plots.separation.items():
        sim = auc_text(s.auc, s.n_success, s.n_failure)
        fc = auc_text(s.auc_force_closure, s.n_fc_passing, s.n_fc_failing)
        print(f"{name:14s} {sim:>32s} {fc:>32s}")
    r = plots.residuals
    print(
        f"residual medians (N): passing {r.median_passing:.3g}, failing {r.median_failing:.3g}"
        f"; {r.n_clipped} below {r.floor:g}"
    )
    for c in categories:
        share = rate_text(c.passing, c.labelled)
        print(f"  {c.category:14s} {c.passing:>8d}/{c.labelled:<8d} {share}")
    k = plots.confusion
    print(
        f"confusion (force closure x simulation): tp {k.tp}, fp {k.fp}, fn {k.fn}, tn {k.tn}; "
        f"agreement {rate_text(k.tp + k.tn, k.n)}"
    )
    print(f"wrote {len(plots.paths)} PNGs to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
