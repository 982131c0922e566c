"""The report's content from the measurements: evaluation JSON, tables, headline, index page.

Nothing here measures: every number comes from ``ObjectMeasurements`` (``drake_grasp.evaluation``)
and the pooled numbers of ``drake_grasp.evaluation.summaries``; this module lays them out. Every
rate is printed with its count and its 95 % Wilson interval, every ROC AUC with its
Hanley-McNeil interval and class sizes.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from drake_grasp.dataset.build_log import read_build_log
from drake_grasp.evaluation import Rate, json_safe, json_text
from drake_grasp.evaluation.measurements import ObjectMeasurements
from drake_grasp.evaluation.pairings import PAIRING_TITLES
from drake_grasp.evaluation.recordings import Recording
from drake_grasp.evaluation.summaries import ProtocolSummary, pairings_present, pool_caption
from drake_grasp.files import write_text_atomic
from drake_grasp.reporting.records import CategoryCounts
from drake_grasp.reporting.report_page import Block, Bullets, Heading, Images, Links, TableBlock
from drake_grasp.reporting.stability_numbers import StabilityPlots
from drake_grasp.reporting.table_format import Cell, Column, Row, Table
from drake_grasp.reporting.tables import method_table, per_object_table, write_table

# A written table: the table, its Markdown file and its LaTeX file.
WrittenTable = tuple[Table, Path, Path]


def write_evaluations(evaluations: dict[str, dict], folder: Path) -> None:
    """Writes evaluation/<pairing>.json and evaluation/lifted.json (strict JSON)."""
    for name, evaluation in evaluations.items():
        write_text_atomic(folder / f"{name}.json", json_text(evaluation))


def category_counts(objects: list[ObjectMeasurements]) -> list[CategoryCounts]:
    """Labelled and passing candidate pairs per category, summed over its objects."""
    by_category: dict[str, list[ObjectMeasurements]] = {}
    for m in objects:
        by_category.setdefault(m.category, []).append(m)
    return [
        CategoryCounts(
            category=c,
            objects=len(group),
            labelled=sum(m.pairs_labelled for m in group),
            passing=sum(m.pairs_passing for m in group),
        )
        for c, group in sorted(by_category.items())
    ]


def pairing_table(
    evaluations: dict[str, dict],
    summary: ProtocolSummary,
    objects: list[ObjectMeasurements],
    *,
    table_pairs: int,
    table_sim_pairs: int,
) -> Table:
    """Thesis Table 4.3 (FCE, GSR, GCR of each pairing, pooled over the same objects: those
    where every row has lifts, ``summaries.matched_objects``; the caption names the others)."""
    present = pairings_present(objects)
    table = method_table(
        {PAIRING_TITLES[p]: evaluations[p] for p in present},
        ("fce", "gsr", "gcr"),
        title="Table 4.3",
        caption="Dual-arm grasp pairs formed from the same single-arm grasps by random pairing, "
        "farthest-apart pairing and force-closure selection (DG16M: a random subset of the "
        "passing pairs, and the passing pairs of largest robust margin); the rows pooled "
        f"{summary.matched_caption()}.",
        row_header="Generation technique",
        label="tab:pairing",
    )
    lifted = {p: summary.pairings[p]["gsr"].total for p in present}
    notes = [
        f"Per object: up to {table_pairs} pairs of each pairing scored for FCE and GCR, "
        f"{table_sim_pairs} of them (seeded) lifted for GSR.",
        "Distinct single-arm grasps in each pairing's pairs (both arms, the compared objects): "
        + ", ".join(f"{PAIRING_TITLES[p]} {summary.distinct_singles[p]}" for p in present)
        + f"; lifted pairs: {', '.join(f'{PAIRING_TITLES[p]} {lifted[p]}' for p in present)}.",
    ]
    if none := [m.name for m in objects if m.pairs_passing == 0]:
        notes.append(f"No pair passes force closure on {', '.join(none)}: no selected pairs there.")
    return dataclasses.replace(table, notes=(*table.notes, *notes))


def dataset_summary_table(objects: list[ObjectMeasurements]) -> Table:
    """The data set's objects: category, mass, labelled pairs and the fraction that passed."""
    rows = []
    for m in objects:
        cells = (Cell("fce", m.pairs_passing, m.pairs_labelled, _fraction(m)),)
        labels = (m.name, m.category, f"{m.mass:.2f}", str(m.pairs_kept))
        rows.append(Row(m.name, labels, cells, m.file))
    labelled = sum(m.pairs_labelled for m in objects)
    passing = sum(m.pairs_passing for m in objects)
    total = (Cell("fce", passing, labelled, passing / labelled if labelled else None),)
    rows.append(Row("all", ("All objects", "", "", ""), total, ranked=False, group="total"))
    notes = [
        f"{m.name}: the file predates the build counts; its kept pairs are counted"
        for m in objects
        if not m.counts_complete
    ]
    return Table.build(
        "Data set",
        f"The {len(objects)} objects of the data set: candidate pairs labelled by the build "
        f"and the fraction passing force closure (preset {objects[0].preset}).",
        ("Object", "Category", "Mass (kg)", "Pairs kept"),
        (Column("Passing (%)", None),),
        rows,
        notes=notes,
        bold_best=False,
    )


def write_tables(
    objects: list[ObjectMeasurements],
    evaluations: dict[str, dict],
    summary: ProtocolSummary,
    folder: Path,
    *,
    table_pairs: int,
    table_sim_pairs: int,
) -> dict[str, WrittenTable]:
    """Writes tables/table_4_3, lifted_per_object and dataset (.md and .tex)."""
    tables = {
        "table_4_3": pairing_table(
            evaluations,
            summary,
            objects,
            table_pairs=table_pairs,
            table_sim_pairs=table_sim_pairs,
        ),
        "lifted_per_object": per_object_table(
            evaluations["lifted"],
            ("fce", "gsr", "gcr"),
            title="Lifted pairs",
            caption="A seeded random subset of each file's kept pairs (passing and failing), "
            "scored again by the evaluator and lifted in the Drake simulation.",
        ),
        "dataset": dataset_summary_table(objects),
    }
    return {k: (t, *write_table(t, folder, k)) for k, t in tables.items()}


def headline(
    objects: list[ObjectMeasurements],
    summary: ProtocolSummary,
    evaluations: dict[str, dict],
    *,
    seconds: float,
) -> dict:
    """The headline numbers (summary.json's "headline", ``drake-grasp report --json``)."""
    return json_safe(
        {
            "objects": len(objects),
            "pairs_labelled": sum(m.pairs_labelled for m in objects),
            "pairs_lifted": sum(m.lifted for m in objects),
            "table_4_3": {
                p: {k: r.to_dict() for k, r in rates.items()}
                for p, rates in summary.pairings.items()
            },
            "table_4_3_objects": list(summary.matched),
            "table_4_3_excluded": summary.excluded,
            "lifted": {k: evaluations["lifted"][k] for k in ("fce", "gsr", "gcr")},
            "auc": {k: a.to_dict() for k, a in summary.aucs.items()},
            "auc_given_stable": {k: a.to_dict() for k, a in summary.aucs_given_stable.items()},
            "confusion": summary.agreement.to_dict(),
            "seconds": seconds,
            "measurement_seconds": summary.seconds,
        }
    )


def headline_lines(h: dict) -> list[str]:
    """The headline numbers as sentences (the index page's list and the command's output)."""
    lines = []
    if h["objects"]:
        lines.append(
            f"{h['objects']} objects, {h['pairs_labelled']:,} candidate pairs labelled, "
            f"{h['pairs_lifted']} pairs lifted in the Drake simulation (measured in "
            f"{h['measurement_seconds']:.0f} s; this run {h['seconds']:.0f} s). Rates: % "
            "(count/total) [95 % Wilson interval]."
        )
    if h["table_4_3"] and "table_4_3_objects" in h:
        caption = pool_caption(len(h["table_4_3_objects"]), h.get("table_4_3_excluded") or {})
        lines.append(f"Table 4.3's pairings, pooled {caption}:")
    for p, rates in h["table_4_3"].items():
        lines.append(
            f"{PAIRING_TITLES[p]}: FCE {rate_text(rates['fce'])}, GSR {rate_text(rates['gsr'])}"
        )
    for name, auc in h["auc"].items():
        stable = h["auc_given_stable"].get(name)
        lines.append(
            f"ROC AUC of {name} as a predictor of a held lift: {auc_text(auc)} over the lifted "
            f"pairs; {auc_text(stable)} over those in force closure"
        )
    confusion = h.get("confusion") or {}
    if confusion.get("n"):
        lines.append(
            f"force-closure label and lift outcome agree on {rate_text(confusion['agreement'])} "
            f"of the lifted pairs (lift success of the pairs labelled stable "
            f"{rate_text(confusion['success_given_stable'])}, of the others "
            f"{rate_text(confusion['success_given_unstable'])})"
        )
    return lines + generated_lines(h.get("generated"))


def generated_lines(generated: dict | None) -> list[str]:
    """The generated files' headline numbers (``generated_headline``) as sentences."""
    if not generated:
        return []
    lines = [
        f"{generated['files']} generated-grasps files (no labels of their own), scored by the "
        f"evaluator as drake-grasp evaluate scores them; {generated['pairs_lifted']} of their "
        "pairs lifted. Rates: % (count/total) [95 % Wilson interval]."
    ]
    if "pairs" in generated:
        rates = generated["pairs"]
        lines.append(
            f"Generated pairs ({generated['pair_files']} files): FCE {rate_text(rates['fce'])}, "
            f"GSR {rate_text(rates['gsr'])}, GCR (lower is better) {rate_text(rates['gcr'])}"
        )
    if "singles" in generated:
        lines.append(
            f"Generated single-arm grasps ({generated['single_arm_files']} files): GCR (lower "
            f"is better) {rate_text(generated['singles']['gcr'])}; FCE and GSR are dual-arm "
            "metrics, not applicable"
        )
    return lines


def rate_text(rate: dict | None) -> str:
    """A rate dict ({"value", "count", "total", "interval"}) as "41.0 % (41/100) [31.9, 50.8]"."""
    if not rate or rate.get("value") is None:
        return "-"
    low, high = rate.get("interval") or Rate(rate["count"], rate["total"]).interval
    return (
        f"{100 * rate['value']:.1f} % ({rate['count']}/{rate['total']}) "
        f"[{100 * low:.1f}, {100 * high:.1f}]"
    )


def auc_text(auc: dict | None) -> str:
    """An AUC dict (``AucEstimate.to_dict``) as "0.540 [0.470, 0.610] (120 held, 60 failed)"."""
    if not auc or auc.get("auc") is None:
        counts = "" if not auc else f" ({auc['n_positive']} held, {auc['n_negative']} failed)"
        return "- (needs held and failed lifts)" + counts
    low, high = auc["interval"]
    return (
        f"{auc['auc']:.3f} [{low:.3f}, {high:.3f}] ({auc['n_positive']} held, "
        f"{auc['n_negative']} failed)"
    )


def _fraction(m: ObjectMeasurements) -> float | None:
    return m.pairs_passing / m.pairs_labelled if m.pairs_labelled else None


def build_failures(data_dir: Path) -> list[tuple[str, str]]:
    """(object, reason) of the objects the build could not make (their last build log entry);
    [] without a log."""
    entries = read_build_log(data_dir)
    return [
        (n, str(e.get("reason", "")))
        for n, e in sorted(entries.items())
        if e.get("status") == "failed"
    ]


def page_blocks(
    headline_numbers: dict,
    tables: dict[str, WrittenTable],
    plots: StabilityPlots | None,
    pictures: dict[str, Path],
    recordings: list[Recording],
    errors: list[tuple[str, str]],
    failures: list[tuple[str, str]],
    *,
    absent: tuple[str, ...] = (),
) -> list[Block]:
    """The index page's content, in reading order.

    The data set sections (Table 4.3, stability plots, lifted pairs, data set) appear where
    ``tables`` holds them and ``plots`` is given; ``absent`` says why the label-dependent ones
    are missing or partial (generated files); the generated files' tables follow them.
    """
    blocks: list[Block] = [
        Heading("drake-grasp report", 1),
        Bullets(tuple(headline_lines(headline_numbers))),
    ]
    if absent:
        blocks.append(Bullets(absent))
    if "table_4_3" in tables:
        table, *files = tables["table_4_3"]
        blocks.append(TableBlock(table, tuple(files)))
    if plots is not None:
        blocks += [Heading("Stability plots"), Images(tuple((p.stem, p) for p in plots.paths))]
    if "lifted_per_object" in tables:
        table, *files = tables["lifted_per_object"]
        blocks.append(TableBlock(table, tuple(files)))
    if "dataset" in tables:
        table, *files = tables["dataset"]
        blocks += [Heading("Data set"), TableBlock(table, tuple(files))]
    if failures:
        blocks.append(Bullets(tuple(f"not built: {n}: {r}" for n, r in failures)))
    generated = [k for k in ("generated", "generated_singles") if k in tables]
    if generated:
        blocks.append(Heading("Generated grasps"))
    for key in generated:
        table, *files = tables[key]
        blocks.append(TableBlock(table, tuple(files)))
    if pictures:
        blocks += [Heading("Grasp pictures"), Images(tuple(pictures.items()))]
    if recordings:
        blocks.append(Heading("Lift recordings (Meshcat)"))
        links = [
            (f"{r.object} pair {r.pair}", r.path, f": {r.reason}{_disagreement(r)}")
            for r in recordings
        ]
        blocks.append(Links(tuple(links)))
    if errors:
        blocks += [Heading("Files not analysed"), Bullets(tuple(f"{f}: {e}" for f, e in errors))]
    return blocks


def _disagreement(recording: Recording) -> str:
    return "" if recording.agrees else " (the report's batch measured the other outcome)"
