"""Grasp files of held-out objects, evaluated once per object (cached) and pooled per split.

The held-out experiments (the learners' Tables 3.1, 3.2, 4.2, 5.1 and 5.2) score every method's
grasps on objects that training never saw: the held-out instances and categories that
``analysis/build_learning_dataset.py`` builds, one data set file per object under
``DATA/<split>/``. Each method's grasps of an object are one generated-grasps file, scored by
``evaluate_file`` (the code behind ``drake-grasp evaluate``), so every method is scored by one
evaluator. This module holds what those experiments share and what needs no learner:

* ``held_out_files``: the objects of the splits;
* ``write_baselines``: the data set pipeline's pairs of an object (antipodal singles paired at
  random or farthest apart, force-closure passing pairs) as generated files;
* ``evaluation_record``: one file's rates as counts and its failures, a JSON record cached with
  ``cache_keys.cached_record`` under a key made of what the evaluation reads
  (``evaluation_key``: the poses, the object, the grippers, the lift settings, the regions and
  the seed; not the file's bytes, which also hold where its checkpoint or data set file lay and
  that checkpoint's sha256, so that a file sampled again from a re-saved checkpoint, or a
  baseline written from a data set in another folder, reads its record back);
* ``pooled``, ``pooled_rates``, ``write_rows``: a method's rates pooled over the objects of a
  split, written in the layout of ``drake-grasp evaluate --json``'s overall rates, which the
  tables of ``drake_grasp.reporting.tables`` read.

The learners' side (sampling a file from a checkpoint, target regions from the cloud a model
sees, training budgets) is ``learning.held_out``.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import h5py
import numpy as np

from drake_grasp.dataset.generated import GeneratedGrasps, write_generated_file
from drake_grasp.evaluation.cache_keys import (
    cached_record,
    file_digest,
    lift_physics_key,
    source_digests,
)
from drake_grasp.evaluation.evaluate import evaluate_file
from drake_grasp.evaluation.metrics import METRICS, Rate
from drake_grasp.evaluation.pairings import table_pairs
from drake_grasp.evaluation.report import json_text
from drake_grasp.evaluation.sources import load_source
from drake_grasp.files import write_text_atomic
from drake_grasp.grippers import load_gripper
from drake_grasp.simulation import LiftConfig

__all__ = [
    "EVALUATION_VERSION",
    "SPLITS",
    "add_earlier_records",
    "add_selection_arguments",
    "earlier_record",
    "earlier_runs_line",
    "evaluation_key",
    "evaluation_record",
    "held_out_files",
    "label_disagreement",
    "pairs_digest",
    "pairs_formed",
    "pooled",
    "pooled_rates",
    "regions_digest",
    "write_baselines",
    "write_rows",
]

SPLITS = ("held_out_instances", "held_out_categories")
# Version of the records' keys; bumped when what a record holds or how it is scored changes.
# 2: FCE's contacts where the pad presses (issue 23, commit 4bde7e9). On the same poses the
#    evaluator of version 1 (commit 04e0ca0) and today's differ: bar_s100's antipodal_random
#    pairs pass 12 then 11 of 20, its fc_selected pairs 20 then 19 (analysis/README.md).
EVALUATION_VERSION = 2
# Pairing of ``table_pairs`` -> the method name of its baseline files.
BASELINE_METHODS = {
    "random": "antipodal_random",
    "farthest": "antipodal_farthest",
    "fc_selected": "fc_selected",
}


def add_selection_arguments(parser) -> None:
    """The held-out scripts' ``--splits`` (of ``SPLITS``) and ``--only GLOB`` (file names kept),
    the arguments of ``held_out_files``."""
    parser.add_argument(
        "--splits", nargs="+", choices=SPLITS, default=list(SPLITS), help="held-out splits"
    )
    parser.add_argument("--only", default="*.h5", help="held-out file names kept (a glob)")


def held_out_files(
    data_root: str | os.PathLike, splits: Sequence[str] = SPLITS, pattern: str = "*.h5"
) -> list[tuple[str, Path]]:
    """(split, data set file) of every held-out object under ``data_root``, split by split
    (``splits``, of ``SPLITS``, in that order), files in name order; ``pattern``: the file
    names kept (a glob, e.g. ``*_s100.h5`` for one seed of each category).

    Raises:
        FileNotFoundError: a split's folder is missing (naming the script that builds it).
        ValueError: a split that is not one of ``SPLITS``.
    """
    unknown = sorted(set(splits) - set(SPLITS))
    if unknown:
        raise ValueError(f"unknown held-out splits {unknown}; choose from {', '.join(SPLITS)}")
    found = []
    for split in (s for s in SPLITS if s in splits):
        folder = Path(data_root) / split
        if not folder.is_dir():
            raise FileNotFoundError(
                f"no folder {folder}: build it with analysis/build_learning_dataset.py"
            )
        found += [(split, path) for path in sorted(folder.glob(pattern))]
    return found


def write_baselines(
    data,
    folder: str | os.PathLike,
    *,
    pairs: int,
    seed: int,
    pairings: Sequence[str] = ("random", "farthest"),
) -> dict[str, Path]:
    """The data set pipeline's pairs of one object as generated files (kept where they exist).

    Args:
        data: the object's data set file, a ``GraspDataset``.
        folder: files root; a method's file is ``folder/METHOD/<data file name>``.
        pairs: most pairs per pairing.
        seed: seed of ``drake_grasp.evaluation.pairings.table_pairs``.
        pairings: of ``table_pairs``: "random" and "farthest" pair the antipodal singles
            (methods ``antipodal_random``, ``antipodal_farthest``), "fc_selected" takes the
            file's force-closure passing pairs (method ``fc_selected``).

    Returns:
        method -> the file of its pairs.
    """
    data_file = Path(data.path)
    names = tuple(data.config["build"]["grippers"])
    grippers = tuple(load_gripper(n) for n in names)
    chosen = table_pairs(data, grippers, count=pairs, seed=seed, pairings=tuple(pairings))
    out = {}
    for pairing, X_WG in chosen.items():
        method = BASELINE_METHODS[pairing]
        path = Path(folder) / method / data_file.name
        if not path.exists():
            write_generated_file(
                path,
                GeneratedGrasps(
                    object_file=data.category,
                    object_seed=data.object_seed,
                    category=data.category,
                    gripper_names=names,
                    pairs=X_WG,
                    config={
                        "generator": method,
                        "source": str(data_file),
                        "source_sha256": file_digest(data_file),
                        "seed": seed,
                    },
                ),
            )
        out[method] = path
    return out


def regions_digest(regions: Sequence[np.ndarray]) -> str:
    """sha256 (hex) of target regions' points (m, in W), concatenated in order."""
    return hashlib.sha256(np.concatenate(regions).tobytes()).hexdigest()


def evaluation_key(
    grasp_file: str | os.PathLike, regions: Sequence[np.ndarray], *, seed: int
) -> dict[str, object]:
    """The key of a held-out evaluation: what ``evaluate_file`` reads of the file and of the
    object it names, not the file's bytes.

    Parts: ``cache_keys.source_digests`` (the poses, the object's name, mesh and mass
    properties, the grippers, the preset), "lift" (the default ``LiftConfig``'s settings that
    can change an outcome), "seed" (of the lifts) and "regions" (the target regions TG is
    measured against). A generated file's ``meta/config`` (the checkpoint's path and sha256,
    the data set file's path) is not read by the evaluation, so not keyed.
    """
    return {
        "version": EVALUATION_VERSION,
        **source_digests(load_source(grasp_file)),
        "lift": lift_physics_key(LiftConfig()),
        "seed": seed,
        "regions": regions_digest(regions),
    }


def pairs_digest(grasp_file: str | os.PathLike) -> str:
    """sha256 (hex) of a generated file's object and pairs, not its bytes: a ranked file is
    written again on every run, and HDF5 may store times."""
    with h5py.File(grasp_file) as f:
        digest = hashlib.sha256(f["object/file"][()])
        digest.update(np.ascontiguousarray(f["grasps/grasps"][()]).tobytes())
        digest.update(str(json.loads(f["meta/config"][()])["object"]).encode())
    return digest.hexdigest()


def evaluation_record(
    method: str,
    grasp_file: str | os.PathLike,
    cache: str | os.PathLike,
    key: Mapping,
    *,
    metrics: Sequence[str] = METRICS,
    target_regions: list[np.ndarray] | None = None,
    seed: int,
    workers: int | None,
    executor=None,
) -> dict:
    """One method's evaluation of one object's file, read from ``cache`` when made with ``key``.

    Args:
        method: the method's name, stored in the record.
        grasp_file: the generated file of the method's grasps on the object.
        cache: the record's JSON file.
        key: what the evaluation reads (``evaluation_key``, or a caller's own).
        metrics: of ``evaluate_file``.
        target_regions: the regions TG is measured against (m, in W).
        seed: seed of the lifts.
        workers: lift processes. executor: a kept-open lift pool (``lift_pool``).

    Returns:
        {"key", "object", "method", "rates": {metric: ``Rate.to_dict`` with "computed"},
        "failures": {metric: {reason: count}}, "pairs": pairs in the file}.
    """
    metrics = tuple(metrics)

    def compute() -> dict:
        row = evaluate_file(
            grasp_file,
            metrics=metrics,
            target_regions=target_regions,
            seed=seed,
            workers=workers,
            executor=executor,
        )
        return {
            "key": dict(key),
            "object": row.name,
            "method": method,
            "rates": {
                m: row.rates[m].to_dict() | {"computed": row.rates[m].computed} for m in metrics
            },
            "failures": row.failures,
            "pairs": row.pairs_in_file,
        }

    return cached_record(cache, key, compute)


def earlier_record(
    cache: str | os.PathLike, method: str, data_file: str | os.PathLike
) -> dict | None:
    """The record an earlier run cached of ``method`` on ``data_file``'s object (None if none),
    as ``evaluation_record`` writes it in ``cache/METHOD/<stem>.json``.

    A page shows every method evaluated on its objects, not only those of the run that writes
    it: one learner's rows are added (its ``--methods`` alone) without drawing the others'
    samples again, which any change to a sampler's arithmetic would make other chains. Each
    record's key says which grasps, mesh, lift settings and seed it measured.

    Raises:
        ValueError: the file holds another method's record.
    """
    stem = Path(data_file).stem
    path = Path(cache) / method / f"{stem}.json"
    if not path.exists():
        return None
    record = json.loads(path.read_text())
    if record.get("method") != method:
        raise ValueError(f"{path}: holds a record of {record.get('method')!r}, not of {method!r}")
    return record


def add_earlier_records(
    records: dict, split: str, data_file: str | os.PathLike, methods, cache_of
) -> set[str]:
    """Adds to ``records[(split, method)]`` the ``earlier_record`` of each of ``methods`` on
    ``data_file``'s object, from the folder ``cache_of(method)``; returns the methods found."""
    found = set()
    for method in methods:
        record = earlier_record(cache_of(method), method, data_file)
        if record is not None:
            records.setdefault((split, method), []).append(record)
            found.add(method)
    return found


def earlier_runs_line(methods: set[str]) -> str:
    """The sentence a page adds after its command for the rows ``earlier_record`` read back
    ("" when none): which methods came from the records of earlier runs."""
    if not methods:
        return ""
    return (
        f" Read back from the records of earlier runs (`analysis/README.md` gives their "
        f"commands): {', '.join(sorted(methods))}."
    )


def pooled(records: Sequence[Mapping], metric: str) -> Rate:
    """A metric's rate over several objects' records (those where it was computed); missing
    when it was computed on none."""
    rates = [
        Rate(r["rates"][metric]["count"], r["rates"][metric]["total"])
        if r["rates"][metric]["computed"]
        else Rate.missing("")
        for r in records
    ]
    return Rate.pooled(rates)


def pooled_rates(records: Sequence[Mapping], metrics: Sequence[str]) -> dict[str, dict]:
    """metric -> its pooled rate as ``Rate.to_dict`` (value, count, total, interval): the
    overall rates of ``drake-grasp evaluate --json``, which ``reporting.tables`` reads."""
    return {m: pooled(records, m).to_dict() for m in metrics}


def pairs_formed(records: Sequence[Mapping], asked: int) -> str:
    """ "446/480": the pairs a method formed over the objects of its records, of those asked
    (``asked`` per object; a learner's pairing may form fewer)."""
    return f"{sum(r['pairs'] for r in records)}/{asked * len(records)}"


def label_disagreement(ours: np.ndarray, da2: np.ndarray) -> dict[str, int]:
    """How often two labels of the same candidate pairs differ (Table 4.2's data sets).

    Args:
        ours, da2: (N,) bool, our force-closure label and DA2's of each pair.

    Returns:
        {"n", "both_pass", "both_fail", "ours_pass_da2_fail", "ours_fail_da2_pass"}.
    """
    ours, da2 = np.asarray(ours, bool), np.asarray(da2, bool)
    return {
        "n": int(len(ours)),
        "ours_pass_da2_fail": int(np.sum(ours & ~da2)),
        "ours_fail_da2_pass": int(np.sum(~ours & da2)),
        "both_pass": int(np.sum(ours & da2)),
        "both_fail": int(np.sum(~ours & ~da2)),
    }


def write_rows(
    records: Mapping[tuple[str, str], Sequence[Mapping]], folder: str | os.PathLike
) -> dict[tuple[str, str], Path]:
    """Each (split, method)'s pooled rates as ``folder/SPLIT/METHOD.json``.

    The layout is ``drake-grasp evaluate --json``'s overall rates (``fce``, ``gcr``, ``gsr``,
    ``tg``), with the objects pooled and the method, so ``analysis/tables.py --row
    LABEL=FILE`` and ``reporting.tables`` read them. Records without rates (Chamfer
    distances) are not rows.
    """
    paths = {}
    for (split, method), found in sorted(records.items()):
        if not found or "rates" not in found[0]:
            continue
        record = pooled_rates(found, METRICS) | {
            "objects": [r["object"] for r in found],
            "method": method,
        }
        path = Path(folder) / split / f"{method}.json"
        write_text_atomic(path, json_text(record) + "\n")
        paths[split, method] = path
    return paths
