"""The thesis' result tables from evaluation JSON files: loading the JSON, laying out the rows.

Every table is made from the output of ``drake-grasp evaluate FILE_OR_FOLDER --json`` (schema
in ``drake_grasp.evaluation.report``): one evaluation per row (a method, a pairing, a model
trained on a data set). A cell is the row's overall rate of one metric, printed with the counts
behind it and its 95 % Wilson interval, "91.2 (73/80) [83.0, 95.7]", or "-" when the metric was
not computed (the reason is listed under the table). GCR is lower-is-better (arrow down), the
others higher-is-better (arrow up); the best value of each column is bold when more than one row
has one and its interval lies clear of every other row's. The table model and its Markdown and
LaTeX rendering are in ``drake_grasp.reporting.table_format``.

Typical use::

    from drake_grasp.reporting.tables import table_5_1, write_table
    table = table_5_1({"DAGDiff": "eval_dagdiff.json", "CGDF": "eval_cgdf.json"})
    print(table.to_markdown())
    write_table(table, "report/", "table_5_1")   # report/table_5_1.md and .tex

Layouts follow the thesis: Table 3.1 (CGDF; FC, GSR, TG rows per method, unconstrained and
constrained columns), Table 4.2 (DG16M; models x training data sets, FCE and GSR), Table 4.3
(DG16M; random / farthest / force-closure selected pairs, FCE and GSR), Table 5.1 (DAGDiff vs
baselines; FCE, GSR, GCR) and Table 5.2 (DAGDiff ablations; FCE, GSR, GCR).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from drake_grasp.evaluation.metrics import Rate
from drake_grasp.files import write_text_atomic
from drake_grasp.reporting.table_format import (
    METRIC_NAMES,
    Cell,
    Column,
    Row,
    Table,
    rate_text,
)

RATE_KEYS = ("value", "count", "total")
# An evaluation: the loaded JSON dict, or the path of the JSON file.
EvaluationInput = Mapping | str | os.PathLike


def load_evaluation(source: EvaluationInput, *, row: str = "") -> tuple[dict, str]:
    """An evaluation (``drake-grasp evaluate ... --json``) from a dict or a JSON file.

    Args:
        source: the loaded JSON dict, or the path of the JSON file.
        row: the table row it is for (named in errors).

    Returns:
        (the evaluation dict, a description of where it came from: the path or "<dict>").

    Raises:
        FileNotFoundError: no such file (naming the row, the file and how to make it).
        ValueError: the file is not JSON, or not a JSON object.
    """
    who = f"row '{row}': " if row else ""
    if isinstance(source, Mapping):
        return dict(source), "<dict>"
    if not isinstance(source, str | os.PathLike):
        raise ValueError(f"{who}expected an evaluation dict or a JSON path, got {source!r}")
    path = Path(source)
    if not path.is_file():
        raise FileNotFoundError(
            f"{who}evaluation JSON '{path}' does not exist; write it with "
            f"`drake-grasp evaluate GRASPS --json > {path}`"
        )
    try:
        evaluation = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(
            f"{who}'{path}' is not JSON ({error}); write it with `drake-grasp evaluate GRASPS "
            "--json` (the table without --json cannot be read back)"
        ) from error
    if not isinstance(evaluation, dict):
        raise ValueError(f"{who}'{path}' holds a JSON {type(evaluation).__name__}, not an object")
    return evaluation, str(path)


def rate_cell(rate: object, metric: str, *, where: str) -> Cell:
    """The Cell of one rate dict {"value", "count", "total", maybe "note"} of an evaluation.

    The value is recomputed as count / total and checked against the stored one.

    Raises:
        ValueError: naming ``where`` (row and file) and what is missing or inconsistent.
    """
    if not isinstance(rate, Mapping):
        raise ValueError(f"{where}: the '{metric}' entry is {rate!r}, not a rate dict")
    absent = [key for key in RATE_KEYS if key not in rate]
    if absent:
        raise ValueError(f"{where}: the '{metric}' rate has no {', '.join(absent)}")
    count, total, value = rate["count"], rate["total"], rate["value"]
    if not all(isinstance(n, int) and not isinstance(n, bool) for n in (count, total)) or not (
        0 <= count <= total
    ):
        raise ValueError(f"{where}: '{metric}' count {count!r} of total {total!r} is not a rate")
    if value is None:
        return Cell(metric, count, total, None, str(rate.get("note", "") or "not computed"))
    if total == 0 or not math.isclose(float(value), count / total, rel_tol=1e-9, abs_tol=1e-12):
        raise ValueError(
            f"{where}: '{metric}' value {value!r} is not count/total = {count}/{total}"
        )
    return Cell(metric, count, total, count / total)


def _check_metrics(metrics: Sequence[str]) -> tuple[str, ...]:
    metrics = tuple(metrics)
    unknown = [m for m in metrics if m not in METRIC_NAMES]
    if unknown or not metrics:
        raise ValueError(f"unknown metrics {unknown or metrics!r}; choose from fce, gcr, gsr, tg")
    return metrics


def _overall_cell(evaluation: Mapping, metric: str, where: str) -> Cell:
    if metric not in evaluation:
        keys = ", ".join(sorted(map(str, evaluation))) or "none"
        raise ValueError(
            f"{where}: no '{metric}' rate in the evaluation JSON (keys: {keys}); expected the "
            "output of `drake-grasp evaluate GRASPS --json`"
        )
    return rate_cell(evaluation[metric], metric, where=where)


def _error_note(name: str, evaluation: Mapping) -> list[str]:
    errors = evaluation.get("errors") or []
    if not errors:
        return []
    listed = "; ".join(f"{e.get('file', '?')}: {e.get('error', '?')}" for e in errors[:3])
    more = f"; and {len(errors) - 3} more" if len(errors) > 3 else ""
    return [f"{name}: {len(errors)} file(s) not evaluated and not counted ({listed}{more})"]


def _rate_row(
    name: str, source: EvaluationInput, metrics: Sequence[str], labels: Sequence[str] | None = None
) -> tuple[Row, list[str]]:
    """A row of overall rates of one evaluation, and its notes (files not evaluated)."""
    evaluation, origin = load_evaluation(source, row=name)
    where = f"row '{name}' ({origin})"
    cells = tuple(_overall_cell(evaluation, m, where) for m in metrics)
    return Row(name, tuple(labels or (name,)), cells, source=origin), _error_note(name, evaluation)


def _metric_columns(metrics: Sequence[str], group: str = "") -> list[Column]:
    return [Column(f"{METRIC_NAMES[m]} (%)", m, group) for m in metrics]


def method_table(
    rows: Mapping[str, EvaluationInput],
    metrics: Sequence[str],
    *,
    title: str = "",
    caption: str = "",
    row_header: str = "Method",
    label: str = "",
) -> Table:
    """One row per evaluation, one column per metric (its overall rate over all pairs).

    Args:
        rows: row label -> evaluation (dict or JSON path), in the order of the table.
        metrics: columns, a sequence of "fce", "gcr", "gsr", "tg".
        title: e.g. "Table 5.1". caption: what is compared.
        row_header: header of the label column.
        label: LaTeX label key.

    Raises:
        FileNotFoundError, ValueError: a row's file is missing or not an evaluation JSON, or it
            lacks a metric (naming the row and the file).
    """
    metrics = _check_metrics(metrics)
    if not rows:
        raise ValueError(f"{title or 'method table'}: no rows given")
    built, notes = [], []
    for name, source in rows.items():
        row, row_notes = _rate_row(name, source, metrics)
        built.append(row)
        notes += row_notes
    columns = _metric_columns(metrics)
    return Table.build(title, caption, (row_header,), columns, built, notes=notes, label=label)


def matched_evaluations(
    rows: Mapping[str, EvaluationInput],
) -> tuple[dict[str, dict], list[str] | None, dict[str, str]]:
    """Each row's evaluation pooled over the same objects: those where every row has lifts.

    An object where one row has no lifted pairs (no pair passes force closure there, so none is
    selected) would otherwise count in the other rows' pools only. The objects are named by
    their evaluation entries' "object"; an evaluation without per-object entries is kept as it
    is (and nothing is matched). When no row lifted anything (GSR not measured), the objects
    where every row has scored pairs are matched instead.

    Returns:
        (row -> evaluation, its overall rates pooled over the matched objects), the matched
        object names (None when an evaluation has no per-object entries), and object -> why it
        is left out.
    """
    loaded = {name: load_evaluation(source, row=name)[0] for name, source in rows.items()}
    entries = {name: ev.get("objects") for name, ev in loaded.items()}
    if not loaded or any(not isinstance(e, list) for e in entries.values()):
        return loaded, None, {}

    def total(entry: Mapping, metric: str) -> int:
        rate = entry.get(metric) or {}
        return int(rate.get("total") or 0) if rate.get("value") is not None else 0

    by_row = {name: {str(e.get("object")): e for e in es} for name, es in entries.items()}
    lifted = any(total(e, "gsr") for es in entries.values() for e in es)
    metric, what = ("gsr", "lifted") if lifted else ("fce", "scored")
    names = list(dict.fromkeys(n for objects in by_row.values() for n in objects))
    matched, excluded = [], {}
    for obj in names:
        lacking = [r for r, objects in by_row.items() if total(objects.get(obj, {}), metric) == 0]
        if lacking:
            excluded[obj] = f"no {what} pairs in {', '.join(lacking)}"
        else:
            matched.append(obj)
    if not excluded:
        return loaded, matched, {}
    pooled = {}
    for name, evaluation in loaded.items():
        kept = [by_row[name][obj] for obj in matched]
        out = dict(evaluation, objects=kept)
        for m in METRIC_NAMES:
            done = [
                e[m]
                for e in kept
                if isinstance(e.get(m), Mapping) and e[m].get("value") is not None
            ]
            if done:
                count, n = sum(int(r["count"]) for r in done), sum(int(r["total"]) for r in done)
                out[m] = {"value": count / n if n else None, "count": count, "total": n}
        pooled[name] = out
    return pooled, matched, excluded


def table_4_3(
    *,
    random: EvaluationInput,
    farthest: EvaluationInput,
    fc_selected: EvaluationInput,
    margin_selected: EvaluationInput | None = None,
    metrics: Sequence[str] = ("fce", "gsr"),
) -> Table:
    """Thesis Table 4.3: dual-arm pairs formed at random, farthest apart, force-closure selected.

    Every row is pooled over the same objects, those where every row has lifts
    (``matched_evaluations``); the caption names the others.

    Args:
        random: evaluation of randomly paired single-arm grasps.
        farthest: evaluation of the farthest-apart pairs (CGDF's heuristic).
        fc_selected: evaluation of DG16M's force-closure selected pairs.
        margin_selected: optional evaluation of the passing pairs ranked by robust margin.
        metrics: columns (the thesis: FCE and GSR).
    """
    rows = {
        "Random pairs": random,
        "Farthest pairs": farthest,
        "Force-closure selected (DG16M)": fc_selected,
    }
    if margin_selected is not None:
        rows["Force-closure selected, by robust margin"] = margin_selected
    pooled, matched, excluded = matched_evaluations(rows)
    caption = (
        "Dual-arm grasp pairs formed from the same single-arm grasps by random pairing, "
        "farthest-apart pairing and force-closure selection (DG16M)"
    )
    if matched is not None:
        n = len(matched)
        plural = "" if n == 1 else "s"
        caption += f"; the rows pooled over the {n} object{plural} where every row has lifts"
        if excluded:
            caption += "; excluded: " + ", ".join(f"{k} ({v})" for k, v in excluded.items())
    return method_table(
        pooled if excluded else rows,  # unchanged pools keep their files as the rows' sources
        metrics,
        title="Table 4.3",
        caption=caption + ".",
        row_header="Generation technique",
        label="tab:pairing",
    )


def table_5_1(rows: Mapping[str, EvaluationInput]) -> Table:
    """Thesis Table 5.1: dual-arm grasp generation methods (FCE, GSR, GCR)."""
    return method_table(
        rows,
        ("fce", "gsr", "gcr"),
        title="Table 5.1",
        caption="Comparison of dual-arm grasp generation methods: force closure (FCE) and "
        "lift success (GSR), higher is better; grasp collision rate (GCR), lower is better.",
        label="tab:methods",
    )


def table_5_2(rows: Mapping[str, EvaluationInput]) -> Table:
    """Thesis Table 5.2: ablation variants of DAGDiff (FCE, GSR, GCR)."""
    return method_table(
        rows,
        ("fce", "gsr", "gcr"),
        title="Table 5.2",
        caption="Ablation study: DAGDiff with and without its force-closure head, its raw "
        "pairs and those checked by Drake.",
        row_header="Variant",
        label="tab:ablation",
    )


def table_3_1(
    rows_unconstrained: Mapping[str, EvaluationInput],
    rows_constrained: Mapping[str, EvaluationInput],
    *,
    metrics: Sequence[str] = ("fce", "gsr", "tg"),
    title: str = "Table 3.1",
) -> Table:
    """Thesis Table 3.1: FC, GSR and TG of each method, unconstrained and constrained.

    Rows are grouped by metric (FC, GSR, TG), one per method within each group (methods in the
    order first given); the columns are the two settings. A method without an evaluation in a
    setting shows "-" there; a metric row with no value in either setting (TG of a method
    evaluated without target regions) is left out, as in the thesis, and named in the notes.

    Args:
        rows_unconstrained: method -> evaluation of its unconstrained samples.
        rows_constrained: method -> evaluation of its samples constrained to target regions.
        metrics: the row groups, in order (the thesis: FC, GSR, TG; GCR beside it on the
            held-out pages).
        title: e.g. "Table 3.1".
    """
    metrics = _check_metrics(metrics)
    headings = {m: "FC" if m == "fce" else METRIC_NAMES[m] for m in metrics}
    settings = {"unconstrained": rows_unconstrained, "constrained": rows_constrained}
    methods = list(dict.fromkeys([*rows_unconstrained, *rows_constrained]))
    if not methods:
        raise ValueError("Table 3.1: no rows given")
    loaded: dict[tuple[str, str], tuple[dict, str]] = {}
    notes: list[str] = []
    for setting, rows in settings.items():
        for method, source in rows.items():
            loaded[setting, method] = load_evaluation(source, row=f"{method}:{setting}")
            notes += _error_note(f"{method} ({setting})", loaded[setting, method][0])
    built, dropped = [], []
    for metric in metrics:
        heading = f"{headings[metric]} (%)"
        for method in methods:
            cells, sources = [], []
            for setting in settings:
                if (setting, method) not in loaded:
                    cells.append(Cell(metric, note="no evaluation in this setting"))
                    continue
                evaluation, origin = loaded[setting, method]
                where = f"row '{method}:{setting}' ({origin})"
                cells.append(_overall_cell(evaluation, metric, where))
                sources.append(origin)
            if all(cell.value is None for cell in cells):
                reasons = "; ".join(dict.fromkeys(cell.note for cell in cells))
                dropped.append(f"{METRIC_NAMES[metric]} row of {method} left out ({reasons})")
                continue
            row = Row(method, (heading, method), tuple(cells), ", ".join(sources), metric, metric)
            built.append(row)
    columns = (Column("Unconstrained"), Column("Constrained"))
    names = list(headings.values())
    listed = ", ".join(names[:-1]) + f" and {names[-1]}" if len(names) > 1 else names[0]
    return Table.build(
        title,
        f"{listed} of each method in the unconstrained and the constrained (target "
        "region) setting.",
        ("Metric", "Method"),
        columns,
        built,
        notes=notes + dropped,
        label="tab:cgdf",
    )


def table_3_2_markdown(
    chamfer_ours: Sequence[Mapping],
    chamfer_modified: Sequence[Mapping],
    guided: Rate,
    unguided: Rate,
) -> str:
    """Thesis Table 3.2 as Markdown: CGDF against SE(3)-DiF's global encoder (w/o Conv) on the
    Chamfer distance, and part guidance against filtering (w/o PD) on sample efficiency.

    Args:
        chamfer_ours, chamfer_modified: per object {"object", "chamfer_m": m, or None where the
            SDF head has no zero level set} of CGDF and of SE(3)-DiF; the row is the mean over
            the objects where both have a surface, in mm.
        guided, unguided: the share of sampled single grasps on the first target region, with
            part guidance and without it (the filter's kept share).
    """
    ratio = (
        f"{guided.value / unguided.value:.1f}x"
        if guided.value is not None and unguided.value
        else "-"
    )
    lines = [
        "Table 3.2: Chamfer distance (mm, the mean of the two directed mean distances) of the",
        "SDF head's zero level set to the true mesh; sample efficiency, the share of sampled",
        "single grasps on the first region.",
        "",
        "| Modification | Metric | Ours (CGDF) | Modified | Ratio |",
        "|---|---|---|---|---|",
    ]
    if chamfer_ours or chamfer_modified:
        lines.append(_chamfer_row(chamfer_ours, chamfer_modified))
    se = [rate_text(r.value, r.count, r.total) for r in (guided, unguided)]
    lines.append(f"| w/o PD | SE (%) ↑ | {se[0]} | {se[1]} (filter) | {ratio} |")
    return "\n".join(lines) + "\n"


def _chamfer_row(ours: Sequence[Mapping], modified: Sequence[Mapping]) -> str:
    """Table 3.2's Chamfer row: means (mm) over the objects where both SDFs have a surface."""

    def surfaces(records):
        return {r["object"]: r["chamfer_m"] for r in records if r.get("chamfer_m") is not None}

    a, b = surfaces(ours), surfaces(modified)
    common = sorted(set(a) & set(b))
    counts = f"surface on {len(a)}/{len(ours)} and {len(b)}/{len(modified)} objects"
    if not common:
        return f"| w/o Conv | CD (mm) ↓ | - | - | - ({counts}, none in common) |"
    mean_a = 1000 * float(np.mean([a[o] for o in common]))
    mean_b = 1000 * float(np.mean([b[o] for o in common]))
    return (
        f"| w/o Conv | CD (mm) ↓ | {mean_a:.1f} | {mean_b:.1f} | {mean_b / mean_a:.1f}x "
        f"(mean over the {len(common)} objects with a surface in both; {counts}) |"
    )


def label_disagreement_markdown(counts: Mapping[str, int]) -> str:
    """Our label against DA2's on the same candidate pairs, as a Markdown confusion table and
    the share they disagree on (``drake_grasp.evaluation.held_out.label_disagreement``)."""
    n = counts["n"]
    agree = counts["both_pass"] + counts["both_fail"]
    lines = [
        "| | DA2 passes | DA2 fails |",
        "|---|---|---|",
        f"| ours passes | {counts['both_pass']} | {counts['ours_pass_da2_fail']} |",
        f"| ours fails | {counts['ours_fail_da2_pass']} | {counts['both_fail']} |",
        "",
        f"The labels disagree on {n - agree} of {n} candidate pairs "
        f"({100 * (n - agree) / max(n, 1):.1f}%).",
    ]
    return "\n".join(lines)


def table_4_2(
    rows: Mapping[str, Mapping[str, EvaluationInput]],
    *,
    metrics: Sequence[str] = ("fce", "gsr"),
) -> Table:
    """Thesis Table 4.2: models (rows) trained on each data set (column groups), FCE and GSR.

    Args:
        rows: model -> {training data set -> evaluation of the model's grasps}; the data sets
            are the column groups, in the order first given. A model without an evaluation for
            a data set shows "-" there.
        metrics: the columns of each data set (the thesis: FCE and GSR).
    """
    metrics = _check_metrics(metrics)
    if not rows:
        raise ValueError("Table 4.2: no rows given")
    for model, by_dataset in rows.items():
        if not isinstance(by_dataset, Mapping) or set(by_dataset) & {*METRIC_NAMES, "objects"}:
            raise ValueError(
                f"Table 4.2 row '{model}': expected {{data set: evaluation}}, got "
                f"{type(by_dataset).__name__} {str(by_dataset)[:60]!r}"
            )
    datasets = list(dict.fromkeys(d for by_dataset in rows.values() for d in by_dataset))
    built, notes = [], []
    for model, by_dataset in rows.items():
        cells, sources = [], []
        for dataset in datasets:
            if dataset not in by_dataset:
                cells += [Cell(m, note="not trained on this data set") for m in metrics]
                continue
            row, row_notes = _rate_row(f"{model}:{dataset}", by_dataset[dataset], metrics)
            cells += row.cells
            sources.append(row.source)
            notes += row_notes
        built.append(Row(model, (model,), tuple(cells), ", ".join(sources)))
    columns = [c for dataset in datasets for c in _metric_columns(metrics, dataset)]
    return Table.build(
        "Table 4.2",
        "Grasp classifiers trained on each data set: force closure (FCE) and lift success (GSR) "
        "of the grasps they select.",
        ("Model",),
        columns,
        built,
        notes=notes,
        label="tab:datasets",
    )


def per_object_table(
    evaluation: EvaluationInput,
    metrics: Sequence[str] | None = None,
    *,
    title: str = "",
    caption: str = "",
) -> Table:
    """One row per evaluated object (file) with its rates, then the pooled overall row.

    Args:
        evaluation: one evaluation (dict or JSON path) of a file or a folder.
        metrics: columns; default the metrics computed overall (all four when none is).
        title: e.g. "Evaluation of dataset/". caption: what was evaluated.

    Returns:
        The table (no bold: objects are not competitors); the notes list missing metrics,
        the FCE/GSR failure reasons of each object, its remarks and the files not evaluated.
    """
    evaluation, origin = load_evaluation(evaluation, row="per-object")
    if "objects" not in evaluation or not isinstance(evaluation["objects"], list):
        raise ValueError(f"'{origin}': no 'objects' list in the evaluation JSON")
    if metrics is None:
        computed = [m for m in METRIC_NAMES if (evaluation.get(m) or {}).get("value") is not None]
        metrics = computed or tuple(METRIC_NAMES)
    metrics = _check_metrics(metrics)
    rows, notes = [], []
    for k, entry in enumerate(evaluation["objects"]):
        if not isinstance(entry, Mapping):
            raise ValueError(f"'{origin}': objects[{k}] is {entry!r}, not an object entry")
        name = str(entry.get("object", f"object {k}"))
        where = f"object '{name}' of '{origin}'"
        cells = tuple(_overall_cell(entry, m, where) for m in metrics)
        rows.append(Row(name, (name, str(entry.get("pairs", ""))), cells, entry.get("file", "")))
        for metric in ("fce", "gsr"):
            failures = (entry.get("failures") or {}).get(metric)
            if metric in metrics and failures:
                listed = ", ".join(f"{k} {v}" for k, v in sorted(failures.items()))
                notes.append(f"{name}: {METRIC_NAMES[metric]} failures: {listed}")
        notes += [f"{name}: {note}" for note in entry.get("notes", [])]
    where = f"overall of '{origin}'"
    overall = tuple(_overall_cell(evaluation, m, where) for m in metrics)
    pairs = str(evaluation.get("pairs", ""))
    rows.append(
        Row("overall", ("Overall (pooled)", pairs), overall, origin, None, "overall", False)
    )
    return Table.build(
        title,
        caption,
        ("Object", "Pairs"),
        _metric_columns(metrics),
        rows,
        notes=notes + _error_note("evaluation", evaluation),
        bold_best=False,
    )


def write_table(table: Table, out_dir: str | os.PathLike, stem: str) -> tuple[Path, Path]:
    """Writes ``out_dir/stem.md`` and ``out_dir/stem.tex``, each atomically (temp + rename).

    Returns:
        (Markdown path, LaTeX path).
    """
    if not stem or Path(stem).name != stem:
        raise ValueError(f"stem {stem!r} must be a plain file name without folders")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md_path, tex_path = out / f"{stem}.md", out / f"{stem}.tex"
    write_text_atomic(md_path, table.to_markdown())
    write_text_atomic(tex_path, table.to_latex())
    return md_path, tex_path


__all__ = [
    "label_disagreement_markdown",
    "load_evaluation",
    "matched_evaluations",
    "method_table",
    "per_object_table",
    "rate_cell",
    "table_3_1",
    "table_3_2_markdown",
    "table_4_2",
    "table_4_3",
    "table_5_1",
    "table_5_2",
    "write_table",
]
