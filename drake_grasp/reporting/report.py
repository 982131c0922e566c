"""``write_report``: a data set folder in, one report folder out (index.html and index.md).

The report folder::

    index.html, index.md       every table inline, every plot and picture linked, headline numbers
    summary.json               the headline numbers and per-object measurements (a program's view)
    tables/                    Table 4.3, per-object evaluation, data set summary (.md, .tex)
    evaluation/                evaluation JSON of each Table 4.3 pairing and of the lifted pairs
                               (the schema of ``drake-grasp evaluate --json``; analysis/tables.py
                               reads them)
    plots/                     stability plots (``drake_grasp.reporting.stability_plots``)
    pictures/                  one picture per object and the gallery
    html/                      Meshcat recordings of a few lifts (open in a browser)
    objects/                   per-object measurements; a rerun with the same files and settings
                               reads them instead of simulating again
    report_log.jsonl           one line per object: done / cached / failed and why

A file that cannot be analysed (not ours, unreadable, its object cannot be rebuilt) is logged
and listed in the report; the others are still analysed.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_grasp.evaluation import (
    METRICS,
    EvaluationReport,
    FileEvaluation,
    PairOutcomes,
    Rate,
    load_source,
    report_to_json,
)
from drake_grasp.evaluation.evaluate import grasp_files
from drake_grasp.evaluation.metrics import failure_counts
from drake_grasp.files import write_text_atomic
from drake_grasp.pipeline.build_log import read_build_log
from drake_grasp.reporting.object_analysis import (
    METHOD_TITLES,
    METHODS,
    ObjectAnalysis,
    ReportConfig,
    analyse_object,
    pair_records,
    table_pairs,
)
from drake_grasp.reporting.pictures import (
    LabelledPairs,
    choose_pairs_to_draw,
    write_gallery,
)
from drake_grasp.reporting.records import CategoryCounts, PairRecords
from drake_grasp.reporting.report_page import (
    Bullets,
    Heading,
    Images,
    Links,
    TableBlock,
    page_html,
    page_markdown,
)
from drake_grasp.reporting.stability_plots import write_stability_plots
from drake_grasp.reporting.table_format import Table
from drake_grasp.reporting.tables import per_object_table, table_4_3, write_table
from drake_grasp.visualization.grasp_pictures import render_grasp_pairs


@dataclass
class Report:
    """What ``write_report`` wrote and found.

    Attributes:
        out_dir: the report folder. index_html, index_md, summary: its main files.
        headline: the headline numbers (also in summary.json).
        objects: the analysed objects.
        errors: (file, message) of the files that could not be analysed.
    """

    out_dir: Path
    index_html: Path
    index_md: Path
    summary: Path
    headline: dict
    objects: list[ObjectAnalysis] = field(default_factory=list)
    errors: list[tuple[str, str]] = field(default_factory=list)


def write_report(
    data_dir: str | os.PathLike,
    out_dir: str | os.PathLike,
    config: ReportConfig | None = None,
    *,
    progress: Callable[[str], None] | None = print,
) -> Report:
    """Analyses every data set file of ``data_dir`` and writes the report into ``out_dir``.

    Args:
        data_dir: a folder of our data set files (``drake-grasp build --out``), or one file.
        out_dir: the report folder (created; files in it are replaced atomically).
        config: what to measure (``ReportConfig()``).
        progress: called with one line per object and stage (None: silent).

    Returns:
        The written report.

    Raises:
        FileNotFoundError: no such folder, or a folder without data set files.
        RuntimeError: no file of the folder could be analysed (each one's reason is logged).
    """
    from drake_grasp.simulation import lift_worker_pool

    config = config or ReportConfig()
    say = progress or (lambda _: None)
    data_dir, out = Path(data_dir), Path(out_dir)
    files = _data_set_files(data_dir)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    analyses, errors = [], []
    with lift_worker_pool(config.workers) as pool, open(out / "report_log.jsonl", "a") as log:
        for k, path in enumerate(files):
            begin = time.perf_counter()
            try:
                analysis, cached = analyse_object(
                    path, config, cache_dir=out / "objects", executor=pool
                )
            except (OSError, ValueError, KeyError, RuntimeError) as error:
                message = f"{type(error).__name__}: {error}"
                errors.append((str(path), message))
                log.write(json.dumps({"file": str(path), "status": "failed", "reason": message}))
                log.write("\n")
                say(f"[{k + 1}/{len(files)}] {path.name}: failed: {message}")
                continue
            analyses.append(analysis)
            status = "cached" if cached else "done"
            log.write(json.dumps({"file": str(path), "status": status, "object": analysis.name}))
            log.write("\n")
            log.flush()
            gsr = Rate(int(analysis.sim_gsr.sum()), len(analysis.sim_gsr)).value
            say(
                f"[{k + 1}/{len(files)}] {analysis.name}: {status}, {len(analysis.sim_gsr)} "
                f"pairs lifted (held {_percent(gsr)}), {time.perf_counter() - begin:.1f} s"
            )
    if not analyses:
        raise RuntimeError(
            f"no data set file of '{data_dir}' could be analysed; see {out / 'report_log.jsonl'}"
        )
    evaluations = _write_evaluations(analyses, out / "evaluation")
    say("tables")
    # Each file and its object are read once for everything below.
    sources = {a.file: load_source(a.file) for a in analyses}
    tables = _write_tables(analyses, sources, evaluations, config, out / "tables")
    say("stability plots")
    records = PairRecords.concatenate([pair_records(a, sources[a.file].data) for a in analyses])
    plots = write_stability_plots(records, category_counts(analyses), out / "plots")
    say("pictures")
    pictures = _write_pictures(analyses, sources, config, out / "pictures")
    say("Meshcat recordings")
    recordings = _write_recordings(analyses, sources, config, out / "html")
    headline = _headline(analyses, evaluations, plots, time.perf_counter() - start)
    summary = {
        "headline": headline,
        "config": {k: v for k, v in config.measurement_key().items() if k != "lift"},
        "plots": plots.to_dict(),
        "objects": [
            {
                "name": a.name,
                "category": a.category,
                "file": a.file,
                "pairs_labelled": a.pairs_labelled,
                "pairs_passing": a.pairs_passing,
                "pairs_lifted": len(a.sim_gsr),
                "held": int(a.sim_gsr.sum()),
                "seconds": a.seconds,
            }
            for a in analyses
        ],
        "errors": [{"file": f, "error": e} for f, e in errors],
    }
    summary_path = write_text_atomic(out / "summary.json", json.dumps(summary, indent=2))
    failures = build_failures(data_dir if data_dir.is_dir() else data_dir.parent)
    blocks = page_blocks(headline, tables, plots, pictures, recordings, errors, failures)
    index_md = write_text_atomic(out / "index.md", page_markdown(blocks, out))
    index_html = write_text_atomic(out / "index.html", page_html(blocks, out))
    return Report(out, index_html, index_md, summary_path, headline, analyses, errors)


def _data_set_files(data_dir: Path) -> list[Path]:
    if data_dir.is_file():
        return [data_dir]
    if not data_dir.is_dir():
        raise FileNotFoundError(f"no data set folder or file '{data_dir}'")
    files = grasp_files(data_dir)
    if not files:
        raise FileNotFoundError(
            f"folder '{data_dir}' holds no data set files (.h5); build one with "
            "'drake-grasp build --out DIR'"
        )
    return files


def category_counts(analyses: list[ObjectAnalysis]) -> list[CategoryCounts]:
    """Labelled and passing candidate pairs per category, summed over its objects."""
    by_category: dict[str, list[ObjectAnalysis]] = {}
    for a in analyses:
        by_category.setdefault(a.category, []).append(a)
    return [
        CategoryCounts(
            category=c,
            objects=len(group),
            labelled=sum(a.pairs_labelled for a in group),
            passing=sum(a.pairs_passing for a in group),
        )
        for c, group in sorted(by_category.items())
    ]


def _file_row(a: ObjectAnalysis, rates: dict[str, Rate], failures: dict, pairs: int):
    """One object's row of an evaluation, as ``drake-grasp evaluate`` makes them."""
    missing = Rate.missing("not measured by the report")
    return FileEvaluation(
        name=a.name,
        file=a.file,
        format="drake_grasp",
        grippers=a.grippers,
        preset=a.preset,
        pairs_in_file=a.pairs_kept,
        outcomes=PairOutcomes(index=np.arange(pairs)),
        rates={m: rates.get(m, missing) for m in METRICS},
        failures=failures,
    )


def _evaluation(rows: list) -> dict:
    """The evaluation JSON (``drake-grasp evaluate --json`` schema) of per-object rows."""
    overall = {m: Rate.pooled([row.rates[m] for row in rows]) for m in METRICS}
    return report_to_json(EvaluationReport(rows, overall))


def _write_evaluations(analyses: list[ObjectAnalysis], folder: Path) -> dict[str, dict]:
    """Writes evaluation/<pairing>.json and evaluation/lifted.json; returns them by name."""
    evaluations = {
        m: _evaluation(
            [
                _file_row(a, a.methods[m], a.method_failures[m], a.methods[m]["fce"].total)
                for a in analyses
            ]
        )
        for m in METHODS
    }
    rows = []
    for a in analyses:
        n = len(a.sim_gsr)
        rates = {
            "fce": Rate(int(a.sim_fce.sum()), n),
            "gcr": Rate(int(a.sim_collision.sum()), n),
            "gsr": Rate(int(a.sim_gsr.sum()), n),
        }
        failures = failure_counts(PairOutcomes(index=a.sim_index, gsr_reason=a.sim_reason))
        rows.append(_file_row(a, rates, failures, n))
    evaluations["lifted"] = _evaluation(rows)
    for name, evaluation in evaluations.items():
        write_text_atomic(folder / f"{name}.json", json.dumps(evaluation, indent=2))
    return evaluations


def dataset_summary_table(analyses: list[ObjectAnalysis]) -> Table:
    """The data set's objects: category, mass, labelled pairs and the fraction that passed."""
    from drake_grasp.reporting.table_format import Cell, Column, Row

    rows = []
    for a in analyses:
        cells = (Cell("fce", a.pairs_passing, a.pairs_labelled, _fraction(a)),)
        labels = (a.name, a.category, f"{a.mass:.2f}", str(a.pairs_kept))
        rows.append(Row(a.name, labels, cells, a.file))
    labelled = sum(a.pairs_labelled for a in analyses)
    passing = sum(a.pairs_passing for a in analyses)
    total = (Cell("fce", passing, labelled, passing / labelled if labelled else None),)
    rows.append(Row("all", ("All objects", "", "", ""), total, ranked=False, group="total"))
    notes = [
        f"{a.name}: the file predates the build counts; its kept pairs are counted"
        for a in analyses
        if not a.counts_complete
    ]
    return Table.build(
        "Data set",
        f"The {len(analyses)} objects of the data set: candidate pairs labelled by the build "
        f"and the fraction passing force closure (preset {analyses[0].preset}).",
        ("Object", "Category", "Mass (kg)", "Pairs kept"),
        (Column("Passing (%)", None),),
        rows,
        notes=notes,
        bold_best=False,
    )


def distinct_singles(
    analyses: list[ObjectAnalysis], sources: dict, config: ReportConfig
) -> dict[str, int]:
    """Pairing -> distinct single-arm grasps its pairs use (both arms, summed over objects).

    Farthest pairs reuse the few grasps at an object's extremes, so their GSR rests on fewer
    independent grasps than the number of pairs suggests.
    """
    from drake_grasp.grippers import load_gripper

    counts = dict.fromkeys(METHODS, 0)
    for a in analyses:
        grippers = tuple(load_gripper(g) for g in a.grippers)
        for m, X_WG in table_pairs(sources[a.file].data, grippers, config).items():
            for arm in (0, 1):
                counts[m] += len(np.unique(X_WG[:, arm].reshape(len(X_WG), 16), axis=0))
    return counts


def _write_tables(
    analyses, sources, evaluations, config: ReportConfig, folder: Path
) -> dict[str, tuple[Table, Path, Path]]:
    pairing = table_4_3(
        random=evaluations["random"],
        farthest=evaluations["farthest"],
        fc_selected=evaluations["fc_selected"],
        metrics=("fce", "gsr", "gcr"),
    )
    singles = distinct_singles(analyses, sources, config)
    lifted = {m: sum(a.methods[m]["gsr"].total for a in analyses) for m in METHODS}
    pairing = dataclasses.replace(
        pairing,
        notes=(
            *pairing.notes,
            f"Per object: {config.table_pairs} pairs of each pairing scored for FCE and GCR, "
            f"{config.table_sim_pairs} of them (seeded) lifted for GSR.",
            "Distinct single-arm grasps in each pairing's pairs (both arms, all objects): "
            + ", ".join(f"{METHOD_TITLES[m]} {singles[m]}" for m in METHODS)
            + f"; lifted pairs: {', '.join(str(lifted[m]) for m in METHODS)}.",
            *(
                [f"No pair passes force closure on {', '.join(none)}: no selected pairs there."]
                if (none := [a.name for a in analyses if a.pairs_passing == 0])
                else []
            ),
        ),
    )
    tables = {
        "table_4_3": pairing,
        "lifted_per_object": per_object_table(
            evaluations["lifted"],
            ("fce", "gsr", "gcr"),
            title="Lifted pairs",
            caption="A seeded random subset of each file's kept pairs (passing and failing), "
            "scored again by the evaluator and lifted in the Drake simulation.",
        ),
        "dataset": dataset_summary_table(analyses),
    }
    return {k: (t, *write_table(t, folder, k)) for k, t in tables.items()}


def _write_pictures(analyses, sources, config: ReportConfig, folder: Path) -> dict[str, Path]:
    """pictures/<object>.png for every object and pictures/gallery.png; name -> path."""
    from drake_grasp.grippers import load_gripper

    pictures, panels = {}, []
    for a in analyses:
        source = sources[a.file]
        data = source.data
        grippers = tuple(load_gripper(g) for g in a.grippers)
        X_WG, labels = choose_pairs_to_draw(
            data.X_WG,
            data.labels,
            a.colliding_pairs,
            per_label=config.picture_pairs,
            seed=config.seed,
        )
        title = (
            f"{a.name} ({a.category}, {a.mass:.2f} kg): {a.pairs_passing} of "
            f"{a.pairs_labelled} pairs in force closure"
        )
        pictures[a.name] = render_grasp_pairs(
            source.obj.mesh, grippers, X_WG, folder / f"{a.name}.png", labels=labels, title=title
        )
        if len(panels) < config.gallery_objects:
            one_each = _one_per_label(X_WG, labels)
            panels.append(LabelledPairs(a.name, source.obj.mesh, grippers, *one_each))
    if panels:
        pictures["gallery"] = write_gallery(panels, folder / "gallery.png")
    return pictures


def _one_per_label(X_WG: np.ndarray, labels: tuple[str, ...]) -> tuple[np.ndarray, tuple]:
    first = {}
    for k, label in enumerate(labels):
        first.setdefault(label, k)
    index = sorted(first.values())
    return X_WG[index], tuple(labels[k] for k in index)


def _write_recordings(analyses, sources, config: ReportConfig, folder: Path) -> list[dict]:
    """Meshcat HTML of up to ``html_pairs`` lifted pairs: held ones and failed ones alternately.

    Each recording re-runs its pair's episode (the same protocol and seed), so its outcome is
    the measured one; a pair whose recording disagrees says so.
    """
    from drake_grasp.grippers import load_gripper
    from drake_grasp.simulation import write_lift_html

    # Candidates in report order: held pairs, and failures worth watching (simulated, not
    # rejected up front for starting in collision); then alternate between the two.
    candidates = {
        held: [
            (a.name, int(k), a)
            for a in analyses
            for k in np.flatnonzero(
                (a.sim_gsr == held) & (held | (a.sim_reason != "initial_penetration"))
            )
        ]
        for held in (True, False)
    }
    chosen = []
    for k in range(config.html_pairs):
        pool = candidates[k % 2 == 0]
        if pool:
            chosen.append(pool.pop(0))
    recordings = []
    for name, k, a in chosen:
        source = sources[a.file]
        X_WG = source.data.X_WG[a.sim_index[k]]
        grippers = tuple(load_gripper(g) for g in a.grippers)
        path = folder / f"{name}_pair{int(a.sim_index[k])}.html"
        result = write_lift_html(source.obj, grippers, X_WG, path, config=config.lift)
        recordings.append(
            {
                "object": name,
                "pair": int(a.sim_index[k]),
                "path": path,
                "reason": str(result.reason[0]),
                "measured_held": bool(a.sim_gsr[k]),
                "recorded_held": bool(result.success[0]),
            }
        )
    return recordings


def _headline(analyses, evaluations, plots, seconds: float) -> dict:
    rates = {m: {k: evaluations[m][k] for k in ("fce", "gsr", "gcr")} for m in (*METHODS, "lifted")}
    summary = plots.to_dict()
    return {
        "objects": len(analyses),
        "pairs_labelled": sum(a.pairs_labelled for a in analyses),
        "pairs_lifted": sum(len(a.sim_gsr) for a in analyses)
        + sum(a.methods[m]["gsr"].total for a in analyses for m in METHODS),
        "table_4_3": {m: rates[m] for m in METHODS},
        "lifted": rates["lifted"],
        "auc": summary.get("roc_auc", {}),
        "auc_given_stable": summary.get("roc_auc_given_stable", {}),
        "confusion": summary.get("confusion", {}),
        "seconds": seconds,
        "measurement_seconds": sum(a.seconds for a in analyses),
    }


def headline_lines(headline: dict) -> list[str]:
    """The headline numbers as sentences (the index page's list and the command's output)."""
    h = headline
    lines = [
        f"{h['objects']} objects, {h['pairs_labelled']:,} candidate pairs labelled, "
        f"{h['pairs_lifted']} pairs lifted in the Drake simulation (measured in "
        f"{h['measurement_seconds']:.0f} s; this run {h['seconds']:.0f} s)."
    ]
    for m in METHODS:
        r = h["table_4_3"][m]
        lines.append(f"{METHOD_TITLES[m]}: FCE {_rate_text(r['fce'])}, GSR {_rate_text(r['gsr'])}")
    for name, value in h["auc"].items():
        lines.append(
            f"ROC AUC of {name} as a predictor of a held lift: {_number(value)} over the lifted "
            f"pairs, {_number(h['auc_given_stable'].get(name))} over those in force closure"
        )
    confusion = h.get("confusion") or {}
    if confusion.get("agreement") is not None:
        lines.append(
            f"force-closure label and lift outcome agree on {_number(confusion['agreement'])} "
            "of the lifted pairs"
        )
    return lines


def print_headline(report: Report) -> None:
    """Prints where the report is and its headline numbers."""
    print(f"report: {report.index_html} (and {report.index_md.name})")
    for line in headline_lines(report.headline):
        print(f"  {line}")
    for file, error in report.errors:
        print(f"  not analysed: {file}: {error}")


def _percent(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.0f} %"


def _fraction(a: ObjectAnalysis) -> float | None:
    return a.pairs_passing / a.pairs_labelled if a.pairs_labelled else None


def _rate_text(rate: dict) -> str:
    if rate.get("value") is None:
        return "-"
    return f"{100 * rate['value']:.1f} % ({rate['count']}/{rate['total']})"


def _number(value) -> str:
    return "-" if value is None or not np.isfinite(value) else f"{value:.3f}"


def build_failures(data_dir: Path) -> list[tuple[str, str]]:
    """(object, reason) of the objects the build could not make (their last build log entry);
    [] without a log."""
    entries = read_build_log(data_dir)
    return [
        (n, str(e.get("reason", "")))
        for n, e in sorted(entries.items())
        if e.get("status") == "failed"
    ]


def page_blocks(headline, tables, plots, pictures, recordings, errors, failures) -> list:
    """The index page's content, in reading order."""
    blocks = [Heading("drake-grasp report", 1), Bullets(tuple(headline_lines(headline)))]
    table, *files = tables["table_4_3"]
    blocks += [TableBlock(table, tuple(files)), Heading("Stability plots")]
    blocks.append(Images(tuple((p.stem, p) for p in plots.paths)))
    table, *files = tables["lifted_per_object"]
    blocks.append(TableBlock(table, tuple(files)))
    table, *files = tables["dataset"]
    blocks += [Heading("Data set"), TableBlock(table, tuple(files))]
    if failures:
        blocks.append(Bullets(tuple(f"not built: {n}: {r}" for n, r in failures)))
    blocks.append(Images(tuple(pictures.items())))
    if recordings:
        blocks.append(Heading("Lift recordings (Meshcat)"))
        links = [
            (f"{r['object']} pair {r['pair']}", r["path"], f": {r['reason']}{_disagreement(r)}")
            for r in recordings
        ]
        blocks.append(Links(tuple(links)))
    if errors:
        blocks += [Heading("Files not analysed"), Bullets(tuple(f"{f}: {e}" for f, e in errors))]
    return blocks


def _disagreement(recording: dict) -> str:
    if recording["measured_held"] == recording["recorded_held"]:
        return ""
    return " (the report's batch measured the other outcome)"
