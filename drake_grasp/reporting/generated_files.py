"""Generated-grasps files in a report: scored by the evaluator, since they carry no labels.

A generated-grasps file (``drake_grasp.dataset.generated``: a learner's samples) holds poses
only: no contacts, no force-closure labels, no stored qualities, no antipodal singles to pair.
So the report scores it exactly as ``drake-grasp evaluate`` does, through the same function
(``drake_grasp.evaluation.evaluate_file``), and nothing label-dependent is made from it:

* pairs (``grasps/grasps``): FCE and GCR over up to ``table_pairs`` of its pairs, GSR over up
  to ``sim_pairs`` of them lifted (each a seeded random subset when the file holds more, the
  same subset ``drake-grasp evaluate FILE --limit K --subset random --seed S`` scores; all
  pairs, as plain ``drake-grasp evaluate FILE``, when it holds fewer);
* single-arm grasps only (``singles/transforms``): GCR over up to ``table_pairs`` of them; FCE
  and GSR are dual-arm metrics, reported as not applicable with ``evaluate``'s note.

The measurements of one file, a ``GeneratedMeasurements``, hold the evaluator's JSON rows
(``drake_grasp.evaluation.file_to_json``); they are cached like a data set file's
(``REPORT_DIR/objects/<stem>.generated.json``) and read back by a rerun while the poses, the
object, the grippers and the settings are the same (``cache_keys.source_digests``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from drake_grasp.dataset import detect_format, read_grasp_file
from drake_grasp.evaluation import (
    EvaluationReport,
    FileEvaluation,
    PairOutcomes,
    Rate,
    evaluate_file,
    file_to_json,
    json_text,
    report_to_json,
)
from drake_grasp.evaluation.cache_keys import (
    lift_physics_key,
    read_cached,
    source_digests,
    write_cached,
)
from drake_grasp.evaluation.measurements import MeasurementConfig
from drake_grasp.evaluation.metrics import METRICS
from drake_grasp.evaluation.sources import load_source
from drake_grasp.reporting.pictures import choose_pairs_to_draw
from drake_grasp.reporting.table_format import Table
from drake_grasp.reporting.tables import per_object_table, write_table

# 2: the lift as ``cache_keys.lift_physics_key`` (the settings that can change an outcome).
# 3: the file by what is read of it (``cache_keys.source_digests``), not by its sha256.
GENERATED_CACHE_VERSION = 3
CACHE_SUFFIX = ".generated.json"


def is_generated_file(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a generated-grasps file (False for anything unreadable: the data set
    measurements then report why)."""
    try:
        with h5py.File(path, "r") as f:
            return detect_format(f) == "generated"
    except (OSError, ValueError):
        return False


@dataclass
class GeneratedMeasurements:
    """The evaluator's scores of one generated-grasps file.

    Attributes:
        name: the evaluator's row name (the object, e.g. "bucket").
        file: the generated file.
        dual_arm: whether the file's grasps are pairs (else single-arm grasps).
        scored: ``file_to_json`` row (per pair) of FCE and GCR over up to ``table_pairs``.
        lifted: ``file_to_json`` row of GSR over up to ``sim_pairs`` lifted pairs; None for
            single-arm grasps or ``sim_pairs`` 0.
        seconds: time the scoring took, s.
        key: what the scores depend on (file digest and settings).
    """

    name: str
    file: str
    dual_arm: bool
    scored: dict
    lifted: dict | None
    seconds: float
    key: dict

    @property
    def lifts(self) -> int:
        """Pairs lifted in the simulation."""
        return 0 if self.lifted is None else int(self.lifted["pairs"])

    def row(self) -> FileEvaluation:
        """One evaluator row: FCE and GCR of the scored pairs, GSR of the lifted ones."""
        rates = {m: _rate(self.scored[m]) for m in METRICS}
        failures = dict(self.scored.get("failures") or {})
        notes = list(self.scored.get("notes") or [])
        if self.lifted is not None:
            rates["gsr"] = _rate(self.lifted["gsr"])
            failures.update({"gsr": (self.lifted.get("failures") or {}).get("gsr", {})})
            if self.lifted["pairs"] != self.scored["pairs"]:
                notes.append(
                    f"GSR: {self.lifted['pairs']} of {self.lifted['pairs_in_file']} pairs "
                    "lifted (random, seeded)"
                )
        elif self.dual_arm:
            rates["gsr"] = Rate.missing("no pair lifted (sim_pairs 0)")
        return FileEvaluation(
            name=self.name,
            file=self.file,
            format=str(self.scored["format"]),
            grippers=tuple(self.scored["grippers"]),
            preset=str(self.scored["preset"]),
            pairs_in_file=int(self.scored["pairs_in_file"]),
            outcomes=PairOutcomes(index=np.asarray(self.scored["per_pair"]["index"], np.int64)),
            rates=rates,
            failures=failures,
            notes=notes,
        )

    def to_json(self) -> dict:
        return json.loads(json_text(dataclasses.asdict(self), indent=None))

    @staticmethod
    def from_json(data: dict) -> GeneratedMeasurements:
        return GeneratedMeasurements(**data)


def _rate(entry: dict) -> Rate:
    """The ``Rate`` of a JSON rate (``Rate.to_dict``)."""
    if entry.get("value") is None and not entry.get("total") and entry.get("note"):
        return Rate.missing(str(entry["note"]))
    return Rate(int(entry["count"]), int(entry["total"]), str(entry.get("note", "")))


def measurement_key(path: Path, config: MeasurementConfig) -> dict:
    """What a generated file's scores depend on (not the workers): the poses and the object
    ``evaluate_file`` reads (``cache_keys.source_digests``), not the file's bytes, whose
    ``meta/config`` also holds where the checkpoint lay and its sha256."""
    return {
        "version": GENERATED_CACHE_VERSION,
        **source_digests(load_source(path)),
        "table_pairs": config.table_pairs,
        "sim_pairs": config.sim_pairs,
        "seed": config.seed,
        "lift": lift_physics_key(config.lift),
    }


def measure_generated(
    path: str | os.PathLike,
    config: MeasurementConfig,
    *,
    cache_dir: str | os.PathLike | None = None,
    executor=None,
) -> tuple[GeneratedMeasurements, bool]:
    """Scores one generated-grasps file with the evaluator (see the module docstring).

    Args:
        path: the generated file.
        config: how many pairs are scored (``table_pairs``) and lifted (``sim_pairs``), the
            seed, the lift protocol and the workers.
        cache_dir: folder of cached scores; None: no cache.
        executor: a kept-open simulation pool (``drake_grasp.simulation.lift_worker_pool``).

    Returns:
        The scores, and whether they came from the cache.

    Raises:
        FileNotFoundError, ValueError: the file or its object cannot be read (naming them).
    """
    path = Path(path)
    key = measurement_key(path, config)
    cache = Path(cache_dir) / f"{path.stem}{CACHE_SUFFIX}" if cache_dir is not None else None
    found = read_cached(cache, key, parse=GeneratedMeasurements.from_json)
    if found.hit:
        return found.value, True
    start = time.perf_counter()
    common = {"subset": "random", "seed": config.seed}
    dual_arm = read_grasp_file(path).dual_arm
    # Single-arm grasps: FCE and GSR come back not applicable (evaluate's note), unsimulated.
    metrics = ("fce", "gcr") if dual_arm else ("fce", "gcr", "gsr")
    scored = evaluate_file(path, metrics=metrics, limit=config.table_pairs, **common)
    lifted = None
    if dual_arm and config.sim_pairs > 0:
        lifted = evaluate_file(
            path,
            metrics=("gsr",),
            limit=config.sim_pairs,
            workers=config.workers,
            lift_config=config.lift,
            executor=executor,
            **common,
        )
    measured = GeneratedMeasurements(
        name=scored.name,
        file=str(path),
        dual_arm=dual_arm,
        scored=file_to_json(scored, per_pair=True),
        lifted=None if lifted is None else file_to_json(lifted),
        seconds=time.perf_counter() - start,
        key=key,
    )
    # A simulation that crashed is not a measurement: such scores are not cached.
    crashed = lifted is not None and any(
        r.startswith("simulation_error") for r in lifted.failures.get("gsr", {})
    )
    if cache is not None and not crashed:
        write_cached(cache, measured.to_json())
    return measured, False


def generated_evaluation(files: list[GeneratedMeasurements]) -> dict:
    """The files as one evaluation JSON (``drake-grasp evaluate --json`` schema), pooled."""
    rows = [m.row() for m in files]
    overall = {k: Rate.pooled([row.rates[k] for row in rows]) for k in METRICS}
    return report_to_json(EvaluationReport(rows, overall))


def generated_evaluations(files: list[GeneratedMeasurements]) -> dict[str, dict]:
    """Name ("generated": pair files, "generated_singles": single-arm files) -> evaluation JSON,
    for the kinds present."""
    out = {}
    for name, dual_arm in (("generated", True), ("generated_singles", False)):
        part = [m for m in files if m.dual_arm == dual_arm]
        if part:
            out[name] = generated_evaluation(part)
    return out


def measure_generated_files(
    files: list[Path],
    config: MeasurementConfig,
    *,
    cache_dir: str | os.PathLike | None = None,
    log: Callable[[dict], None] | None = None,
    progress: Callable[[str], None] | None = None,
    executor=None,
    first: int = 1,
    total: int | None = None,
) -> tuple[list[GeneratedMeasurements], list[tuple[str, str]]]:
    """Scores each generated file (``measure_generated``); a file that cannot be scored is
    logged and listed, the others are still scored.

    Args:
        files: the generated files.
        config, cache_dir, executor: as ``measure_generated``.
        log: called with one dict per file, as ``measure_folder``'s.
        progress: called with one line per file, "[k/total] name: ...".
        first: k of the first file. total: the files of the whole report (default: these).

    Returns:
        The scored files and (file, message) of the others.
    """
    say = progress or (lambda _: None)
    note = log or (lambda _: None)
    total = len(files) if total is None else total
    measured, errors = [], []
    for k, file in enumerate(files, start=first):
        begin = time.perf_counter()
        try:
            scores, from_cache = measure_generated(
                file, config, cache_dir=cache_dir, executor=executor
            )
        except (OSError, ValueError, KeyError, RuntimeError) as error:
            message = f"{type(error).__name__}: {error}"
            errors.append((str(file), message))
            note({"file": str(file), "status": "failed", "reason": message})
            say(f"[{k}/{total}] {file.name}: failed: {message}")
            continue
        measured.append(scores)
        status = "cached" if from_cache else "done"
        note({"file": str(file), "status": status, "object": scores.name, "generated": True})
        say(
            f"[{k}/{total}] {file.name} (generated, {scores.name}): {status}, "
            f"{scores.lifts} pairs lifted, {time.perf_counter() - begin:.1f} s"
        )
    return measured, errors


def write_generated_tables(
    evaluations: dict[str, dict],
    folder: Path,
    *,
    table_pairs: int,
    sim_pairs: int,
) -> dict[str, tuple[Table, Path, Path]]:
    """Writes tables/generated (pair files: FCE, GSR, GCR) and tables/generated_singles
    (single-arm files: GCR), for the kinds present (.md and .tex)."""
    tables = {}
    if "generated" in evaluations:
        tables["generated"] = per_object_table(
            _named_by_file(evaluations["generated"]),
            ("fce", "gsr", "gcr"),
            title="Generated grasp pairs",
            caption="The pairs of each generated-grasps file, scored by the evaluator "
            f"(drake-grasp evaluate): FCE and GCR over up to {table_pairs} pairs per file, GSR "
            f"over up to {sim_pairs} of them lifted (seeded random subsets when a file holds "
            "more).",
        )
    if "generated_singles" in evaluations:
        tables["generated_singles"] = per_object_table(
            _named_by_file(evaluations["generated_singles"]),
            ("gcr",),
            title="Generated single-arm grasps",
            caption="The single-arm grasps of each generated-grasps file without pairs, scored "
            f"by the evaluator (drake-grasp evaluate): GCR over up to {table_pairs} grasps per "
            "file; FCE and GSR are dual-arm metrics, not applicable.",
        )
    return {k: (t, *write_table(t, folder, k)) for k, t in tables.items()}


def _named_by_file(evaluation: dict) -> dict:
    """The evaluation with each row named "object (file name)": one object may have several
    generated files."""
    objects = [
        entry | {"object": f"{entry['object']} ({Path(entry['file']).name})"}
        for entry in evaluation["objects"]
    ]
    return evaluation | {"objects": objects}


def generated_headline(files: list[GeneratedMeasurements], evaluations: dict[str, dict]) -> dict:
    """The generated files' headline numbers (summary.json's headline "generated")."""
    out: dict = {"files": len(files), "pairs_lifted": sum(m.lifts for m in files)}
    if "generated" in evaluations:
        evaluation = evaluations["generated"]
        out["pair_files"] = len(evaluation["objects"])
        out["pairs"] = {k: evaluation[k] for k in ("fce", "gcr", "gsr")}
    if "generated_singles" in evaluations:
        evaluation = evaluations["generated_singles"]
        out["single_arm_files"] = len(evaluation["objects"])
        out["singles"] = {"gcr": evaluation["gcr"]}
    return out


LABEL_SECTIONS = (
    "Table 4.3 (pairings of a data set's antipodal single-arm grasps), the stability plots "
    "(stored quality metrics against lift outcomes), the force-closure label against the lift "
    "(confusion) and the ROC AUCs"
)


def absent_sections_lines(dataset_objects: int, files: list[GeneratedMeasurements]) -> list[str]:
    """Why the label-dependent sections are absent, or cover the data set files only."""
    if not files:
        return []
    names = ", ".join(Path(m.file).name for m in files)
    why = (
        "generated-grasps files carry poses only (no force-closure labels, no stored quality "
        "metrics, no antipodal single-arm grasps); they are scored by the evaluator under "
        "'Generated grasps'"
    )
    if not dataset_objects:
        return [f"Absent: {LABEL_SECTIONS}: no file of this report has labels. The {why}."]
    return [
        f"{LABEL_SECTIONS} cover the {dataset_objects} data set files only, not the "
        f"{len(files)} generated-grasps files ({names}): {why}."
    ]


def write_generated_pictures(
    files: list[GeneratedMeasurements], *, per_label: int, seed: int, folder: Path
) -> dict[str, Path]:
    """pictures/generated_<file stem>.png: each pair file's scored pairs by the evaluator's
    outcome (FCE passed: "stable", failed: "unstable", one in collision); name -> path."""
    from drake_grasp.grippers import load_gripper
    from drake_grasp.visualization.grasp_pictures import render_grasp_pairs

    pictures = {}
    for m in files:
        per_pair = m.scored["per_pair"]
        if not m.dual_arm or not per_pair["index"]:
            continue
        source = load_source(m.file)
        X_WG = source.data.X_WG[np.asarray(per_pair["index"], np.int64)]
        valid = np.asarray(per_pair["valid"], bool)
        fce = np.asarray(per_pair["fce"], bool)
        collision = np.asarray(per_pair["collision"], bool)
        clean = valid & ~collision
        X_draw, labels = choose_pairs_to_draw(
            X_WG[clean], fce[clean], X_WG[valid & collision], per_label=per_label, seed=seed
        )
        if not len(X_draw):
            continue
        stem = Path(m.file).stem
        title = (
            f"{m.name} ({Path(m.file).name}, generated): {int(fce.sum())} of {len(fce)} pairs "
            "pass the evaluator's FCE"
        )
        grippers = tuple(load_gripper(g) for g in source.gripper_names)
        pictures[f"generated {stem}"] = render_grasp_pairs(
            source.obj.mesh,
            grippers,
            X_draw,
            folder / f"generated_{stem}.png",
            labels=labels,
            title=title,
        )
    return pictures
