"""``write_report``: a data set folder in, one report folder out (index.html and index.md).

The report is two steps: the measurements (``drake_grasp.evaluation.measure_folder``: lifts of
each file's kept pairs and Table 4.3's pairings, cached per object) and the pages made from them
(``drake_grasp.reporting.report_content``: tables, plots, pictures, headline). Generated-grasps
files (a learner's samples, ``drake_grasp.dataset.generated``) in the folder have no labels: they
are scored by the evaluator as ``drake-grasp evaluate`` scores them
(``drake_grasp.reporting.generated_files``), and the label-dependent sections cover the data set
files only (the page says so). The report folder::

    index.html, index.md       every table inline, every plot and picture linked, headline numbers
    summary.json               the headline numbers and per-object measurements (a program's view)
    tables/                    Table 4.3, per-object evaluation, data set summary, generated
                               files (.md, .tex)
    evaluation/                evaluation JSON of each Table 4.3 pairing, of the lifted pairs and
                               of the generated files (generated.json, generated_singles.json;
                               the schema of ``drake-grasp evaluate --json``; analysis/tables.py
                               reads them)
    plots/                     stability plots (``drake_grasp.reporting.stability_plots``)
    pictures/                  one picture per object and the gallery
    html/                      Meshcat recordings of a few lifts (open in a browser)
    objects/                   per-object measurements; a rerun with the same files and settings
                               reads them instead of simulating again
    report_log.jsonl           one line per object: done / cached / failed and why

A file that cannot be measured (not ours, unreadable, its object cannot be rebuilt) is logged
and listed in the report; the others are still measured.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_grasp.dataset import GraspDataset
from drake_grasp.evaluation import json_text, load_source
from drake_grasp.evaluation.measurements import (
    FolderMeasurements,
    ObjectMeasurements,
    data_set_files,
    measure_folder,
)
from drake_grasp.evaluation.metrics import INVALID_POSE, rigid_pose_mask
from drake_grasp.evaluation.recordings import record_lifts
from drake_grasp.evaluation.sources import EvaluationSource
from drake_grasp.evaluation.summaries import pairing_evaluations, summarize
from drake_grasp.files import write_text_atomic
from drake_grasp.reporting.generated_files import (
    GeneratedMeasurements,
    absent_sections_lines,
    generated_evaluations,
    generated_headline,
    is_generated_file,
    measure_generated_files,
    write_generated_pictures,
    write_generated_tables,
)
from drake_grasp.reporting.pictures import LabelledPairs, choose_pairs_to_draw, write_gallery
from drake_grasp.reporting.records import PairRecords
from drake_grasp.reporting.report_config import ReportConfig
from drake_grasp.reporting.report_content import (
    build_failures,
    category_counts,
    headline,
    headline_lines,
    page_blocks,
    write_evaluations,
    write_tables,
)
from drake_grasp.reporting.report_page import Links, page_html, page_markdown
from drake_grasp.reporting.stability_plots import write_stability_plots
from drake_grasp.visualization.grasp_pictures import render_grasp_pairs


@dataclass
class Report:
    """What ``write_report`` wrote and found.

    Attributes:
        out_dir: the report folder. index_html, index_md, summary: its main files.
        headline: the headline numbers (also in summary.json; strict JSON values).
        objects: the measured data set files.
        errors: (file, message) of the files that could not be measured.
        generated: the scored generated-grasps files.
    """

    out_dir: Path
    index_html: Path
    index_md: Path
    summary: Path
    headline: dict
    objects: list[ObjectMeasurements] = field(default_factory=list)
    errors: list[tuple[str, str]] = field(default_factory=list)
    generated: list[GeneratedMeasurements] = field(default_factory=list)


def write_report(
    data_dir: str | os.PathLike,
    out_dir: str | os.PathLike,
    config: ReportConfig | None = None,
    *,
    progress: Callable[[str], None] | None = print,
    executor=None,
) -> Report:
    """Measures every data set file of ``data_dir`` and writes the report into ``out_dir``.

    Args:
        data_dir: a folder of our data set files (``drake-grasp build --out``) and/or
            generated-grasps files, or one file.
        out_dir: the report folder (created; files in it are replaced atomically).
        config: what to measure and draw (``ReportConfig()``).
        progress: called with one line per object and stage (None: silent).
        executor: an executor with ``map`` for the lifts (see ``measure_folder``).

    Returns:
        The written report.

    Raises:
        FileNotFoundError: no such folder, or a folder without data set files.
        RuntimeError: no file of the folder could be measured (each one's reason is logged).
    """
    from drake_grasp.evaluation.measurements import lift_pool

    config = config or ReportConfig()
    say = progress or (lambda _: None)
    data_dir, out = Path(data_dir), Path(out_dir)
    if not data_dir.exists():
        raise FileNotFoundError(f"no data set folder or file '{data_dir}'")
    files = data_set_files(data_dir)
    generated_files = [f for f in files if is_generated_file(f)]
    dataset_files = [f for f in files if f not in generated_files]
    start = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    measurement = config.measurement()
    given = contextlib.nullcontext(executor) if executor is not None else None
    # One kept-open lift pool for the data set files and the generated ones.
    with (
        open(out / "report_log.jsonl", "a") as log,
        given or lift_pool(config.workers) as pool,
    ):

        def log_line(entry: dict) -> None:
            log.write(json.dumps(entry) + "\n")
            log.flush()

        measured = FolderMeasurements([], [], [], 0.0)
        if dataset_files:
            measured = measure_folder(
                data_dir,
                measurement,
                cache_dir=out / "objects",
                log=log_line,
                progress=_numbered(say, len(files)),
                executor=pool,
                files=dataset_files,
            )
        generated, errors = measure_generated_files(
            generated_files,
            measurement,
            cache_dir=out / "objects",
            log=log_line,
            progress=say,
            executor=pool,
            first=len(dataset_files) + 1,
            total=len(files),
        )
    measured.errors.extend(errors)
    if not measured.objects and not generated:
        raise RuntimeError(
            f"no data set file of '{data_dir}' could be analysed; see {out / 'report_log.jsonl'}"
        )
    build_dir = data_dir if data_dir.is_dir() else data_dir.parent
    return write_report_pages(
        measured, out, config, build_dir=build_dir, start=start, say=say, generated=generated
    )


def _numbered(say: Callable[[str], None], total: int) -> Callable[[str], None]:
    """``say`` with each "[k/n]" line numbered out of all ``total`` files of the report (the
    data set files come first, then the generated ones)."""

    def line(text: str) -> None:
        match = re.match(r"\[(\d+)/\d+\]", text)
        say(f"[{match[1]}/{total}]{text[match.end() :]}" if match else text)

    return line


def write_report_pages(
    measured: FolderMeasurements,
    out: Path,
    config: ReportConfig,
    *,
    build_dir: Path,
    start: float,
    say: Callable[[str], None],
    generated: list[GeneratedMeasurements] | None = None,
) -> Report:
    """Writes the report folder from the measurements (nothing is simulated but the recordings'
    re-runs of measured episodes). The label-dependent sections are made from the data set
    files (``measured``) only, and left out, with the reason on the page, without them."""
    objects = measured.objects
    generated = list(generated or [])
    evaluations = pairing_evaluations(objects)
    scored = generated_evaluations(generated)
    write_evaluations((evaluations if objects else {}) | scored, out / "evaluation")
    summary = summarize(objects)
    say("tables")
    # Each file and its object are read once for everything below.
    sources = {m.file: load_source(m.file) for m in objects}
    tables, plots, pictures, recordings = {}, None, {}, []
    if objects:
        tables = write_tables(
            objects,
            evaluations,
            summary,
            out / "tables",
            table_pairs=config.table_pairs,
            table_sim_pairs=config.table_sim_pairs,
        )
    tables |= write_generated_tables(
        scored, out / "tables", table_pairs=config.table_pairs, sim_pairs=config.sim_pairs
    )
    if objects:
        say("stability plots")
        records = PairRecords.concatenate([pair_records(m, sources[m.file].data) for m in objects])
        plots = write_stability_plots(records, category_counts(objects), out / "plots")
    say("pictures")
    if objects:
        pictures = write_pictures(objects, sources, config, out / "pictures")
    pictures |= write_generated_pictures(
        generated, per_label=config.picture_pairs, seed=config.seed, folder=out / "pictures"
    )
    if objects:
        say("Meshcat recordings")
        recordings = record_lifts(
            objects, sources, count=config.html_pairs, lift=config.lift, folder=out / "html"
        )
    numbers = headline(objects, summary, evaluations, seconds=time.perf_counter() - start)
    if generated:
        numbers["generated"] = generated_headline(generated, scored)
    summary_json = {
        "headline": numbers,
        "config": {k: v for k, v in config.measurement_key().items() if k != "lift"},
        "plots": None if plots is None else plots.to_dict(),
        "objects": [
            {
                "name": m.name,
                "category": m.category,
                "file": m.file,
                "pairs_labelled": m.pairs_labelled,
                "pairs_passing": m.pairs_passing,
                "pairs_lifted": len(m.sim_gsr),
                "held": int(m.sim_gsr.sum()),
                "seconds": m.seconds,
            }
            for m in objects
        ],
        "generated": scored,
        "errors": [{"file": f, "error": e} for f, e in measured.errors],
    }
    summary_path = write_text_atomic(out / "summary.json", json_text(summary_json))
    failures = build_failures(build_dir)
    blocks = page_blocks(
        numbers,
        tables,
        plots,
        pictures,
        recordings,
        measured.errors,
        failures,
        absent=tuple(absent_sections_lines(len(objects), generated)),
    )
    own_files = (
        ("summary.json", summary_path, ": the numbers, for programs"),
        ("index.md", out / "index.md", ": this page in Markdown"),
    )
    blocks.insert(2, Links(own_files))  # after the title and the headline numbers
    index_md = write_text_atomic(out / "index.md", page_markdown(blocks, out))
    index_html = write_text_atomic(out / "index.html", page_html(blocks, out))
    return Report(
        out, index_html, index_md, summary_path, numbers, objects, measured.errors, generated
    )


def pair_records(measured: ObjectMeasurements, data: GraspDataset) -> PairRecords:
    """The file's kept pairs with their labels and qualities, and the lift outcome of the
    lifted ones (NaN for the others and for invalid poses, which were never simulated)."""
    sim_success = np.full(len(data), np.nan)
    simulated = measured.sim_reason != INVALID_POSE
    sim_success[measured.sim_index[simulated]] = measured.sim_gsr[simulated].astype(float)
    return PairRecords.from_dataset(data, object_name=measured.name, sim_success=sim_success)


def write_pictures(
    objects: list[ObjectMeasurements],
    sources: dict[str, EvaluationSource],
    config: ReportConfig,
    folder: Path,
) -> dict[str, Path]:
    """pictures/<object>.png for every object and pictures/gallery.png; name -> path."""
    from drake_grasp.grippers import load_gripper

    pictures, panels = {}, []
    for m in objects:
        source = sources[m.file]
        data = source.data
        grippers = tuple(load_gripper(g) for g in m.grippers)
        drawable = rigid_pose_mask(data.X_WG)  # an invalid pose has nothing to draw
        X_WG, labels = choose_pairs_to_draw(
            data.X_WG[drawable],
            np.asarray(data.labels, bool)[drawable],
            m.colliding_pairs,
            per_label=config.picture_pairs,
            seed=config.seed,
        )
        title = (
            f"{m.name} ({m.category}, {m.mass:.2f} kg): {m.pairs_passing} of "
            f"{m.pairs_labelled} pairs in force closure"
        )
        pictures[m.name] = render_grasp_pairs(
            source.obj.mesh, grippers, X_WG, folder / f"{m.name}.png", labels=labels, title=title
        )
        if len(panels) < config.gallery_objects:
            one_each = _one_per_label(X_WG, labels)
            panels.append(LabelledPairs(m.name, source.obj.mesh, grippers, *one_each))
    if panels:
        pictures["gallery"] = write_gallery(panels, folder / "gallery.png")
    return pictures


def _one_per_label(X_WG: np.ndarray, labels: tuple[str, ...]) -> tuple[np.ndarray, tuple]:
    first: dict[str, int] = {}
    for k, label in enumerate(labels):
        first.setdefault(label, k)
    index = sorted(first.values())
    return X_WG[index], tuple(labels[k] for k in index)


def print_headline(report: Report) -> None:
    """Prints where the report is and its headline numbers."""
    print(f"report: {report.index_html} (and {report.index_md.name})")
    for line in headline_lines(report.headline):
        print(f"  {line}")
    for file, error in report.errors:
        print(f"  not analysed: {file}: {error}")
