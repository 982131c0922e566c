"""The thesis' result tables from evaluation JSON files, in Markdown and LaTeX, with counts.

Every table is made from the output of ``drake-grasp evaluate FILE_OR_FOLDER --json`` (schema
in ``drake_grasp.evaluation.report``): one evaluation per row (a method, a pairing, a model
trained on a data set). A cell is the row's overall rate of one metric, printed with the counts
behind it, "91.2 (73/80)", or "-" when the metric was not computed (the reason is listed under
the table). GCR is lower-is-better (arrow down), the others higher-is-better (arrow up); the best
value of each column is bold when more than one row has one.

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
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from drake_grasp.files import write_text_atomic

METRIC_NAMES = {"fce": "FCE", "gcr": "GCR", "gsr": "GSR", "tg": "TG"}
LOWER_IS_BETTER = frozenset({"gcr"})
RATE_KEYS = ("value", "count", "total")
# An evaluation: the loaded JSON dict, or the path of the JSON file.
EvaluationInput = Mapping | str | os.PathLike

_LATEX_SPECIALS = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "↑": r"$\uparrow$",
    "↓": r"$\downarrow$",
    "²": r"\textsuperscript{2}",
    "³": r"\textsuperscript{3}",
    "–": "--",
    "—": "---",
}
_LEGEND = "Cells: percentage of pairs (count/total); ↑ higher is better, ↓ lower is better"


def arrow(metric: str | None) -> str:
    """The arrow of a metric: down for lower-is-better (GCR), up for the others, "" for None."""
    if metric is None:
        return ""
    return "↓" if metric in LOWER_IS_BETTER else "↑"


def escape_latex(text: str) -> str:
    """``text`` with LaTeX's special characters (``& % $ # _ { } ~ ^ \\``) escaped."""
    return "".join(_LATEX_SPECIALS.get(char, char) for char in text)


@dataclass(frozen=True)
class Cell:
    """One rate of a table: ``count`` of ``total`` pairs.

    Attributes:
        metric: "fce", "gcr", "gsr" or "tg".
        count: pairs counted (passing; for GCR, colliding).
        total: pairs evaluated.
        value: count / total in [0, 1], or None when the metric was not computed.
        note: why the metric is missing ("" when computed).
        bold: the best value of its column.
    """

    metric: str
    count: int = 0
    total: int = 0
    value: float | None = None
    note: str = ""
    bold: bool = False

    def text(self, decimals: int = 1) -> str:
        """The percentage and its counts, "91.2 (73/80)"; "-" when not computed."""
        if self.value is None:
            return "-"
        return f"{100 * self.value:.{decimals}f} ({self.count}/{self.total})"


@dataclass(frozen=True)
class Column:
    """A column of rates.

    Attributes:
        header: e.g. "FCE (%)" (the arrow of ``metric`` is added when rendered).
        metric: the metric of every cell of the column; None when the rows name the metrics
            (Table 3.1, whose columns are settings).
        group: a header spanning consecutive columns with the same group (Table 4.2's data
            sets), or "".
    """

    header: str
    metric: str | None = None
    group: str = ""


@dataclass(frozen=True)
class Row:
    """A row: its labels and one cell per column.

    Attributes:
        name: the row's name in notes and errors (the method).
        labels: one text per label column (e.g. ("FC (%)", "CGDF") in Table 3.1).
        cells: one Cell per column.
        source: where the cells come from (the JSON files).
        metric: the metric of the row's cells when the rows name the metrics (Table 3.1);
            its arrow follows the first label.
        group: rows compared for the best value (and separated by a rule in LaTeX).
        ranked: whether the row takes part in the best-value comparison (not a pooled row).
    """

    name: str
    labels: tuple[str, ...]
    cells: tuple[Cell, ...]
    source: str = ""
    metric: str | None = None
    group: str = ""
    ranked: bool = True


@dataclass(frozen=True)
class Table:
    """A result table: label columns, rate columns, rows and notes.

    Build one with ``Table.build`` (marks the best values and lists the missing ones) or the
    ``table_*`` functions.

    Attributes:
        title: e.g. "Table 5.1".
        caption: one or two sentences of what is compared.
        label_headers: headers of the label columns, e.g. ("Method",).
        columns: the rate columns.
        rows: the rows, in order.
        notes: remarks printed under the table (missing metrics and why, files not evaluated).
        label: the LaTeX ``\\label`` key ("" for none).
        decimals: decimals of the printed percentages.
    """

    title: str
    caption: str
    label_headers: tuple[str, ...]
    columns: tuple[Column, ...]
    rows: tuple[Row, ...]
    notes: tuple[str, ...] = ()
    label: str = ""
    decimals: int = 1

    def __post_init__(self) -> None:
        for row in self.rows:
            if len(row.labels) != len(self.label_headers) or len(row.cells) != len(self.columns):
                raise ValueError(
                    f"row '{row.name}' has {len(row.labels)} labels and {len(row.cells)} cells; "
                    f"the table has {len(self.label_headers)} label columns and "
                    f"{len(self.columns)} rate columns"
                )

    @staticmethod
    def build(
        title: str,
        caption: str,
        label_headers: Sequence[str],
        columns: Sequence[Column],
        rows: Sequence[Row],
        *,
        notes: Sequence[str] = (),
        label: str = "",
        bold_best: bool = True,
    ) -> Table:
        """A Table whose best cells are bold and whose notes list every missing cell first."""
        rows = tuple(rows)
        if bold_best:
            rows = _mark_best(rows)
        missing = _missing_notes(rows, tuple(columns))
        notes = tuple(missing) + tuple(notes)
        return Table(title, caption, tuple(label_headers), tuple(columns), rows, notes, label)

    def _shown_labels(self) -> list[list[str]]:
        """Labels as printed: a first label equal to the row above's is left blank."""
        shown, previous = [], None
        for row in self.rows:
            labels = list(row.labels)
            if labels and row.metric is not None and labels[0]:
                labels[0] = f"{labels[0]} {arrow(row.metric)}"
            if len(labels) > 1 and row.labels[0] == previous:
                labels[0] = ""
            previous = row.labels[0] if row.labels else None
            shown.append(labels)
        return shown

    def legend(self) -> str:
        """What the cells mean, and what bold marks when a cell is bold."""
        bold = any(cell.bold for row in self.rows for cell in row.cells)
        return _LEGEND + ("; bold: best per column." if bold else ".")

    def to_markdown(self) -> str:
        """The table in GitHub Markdown: title and caption, the table, the legend and notes."""

        def esc(text: str) -> str:
            return text.replace("|", "\\|")

        headers = list(self.label_headers)
        for column in self.columns:
            header = f"{column.header} {arrow(column.metric)}".strip()
            headers.append(f"{column.group}: {header}" if column.group else header)
        lines = []
        if self.title or self.caption:
            lines += [f"**{self.title}.** {self.caption}".strip() if self.title else self.caption]
            lines.append("")
        lines.append("| " + " | ".join(esc(h) for h in headers) + " |")
        lines.append("|" + ":---|" * len(self.label_headers) + "---:|" * len(self.columns))
        for row, labels in zip(self.rows, self._shown_labels(), strict=True):
            cells = [esc(label) for label in labels]
            for cell in row.cells:
                text = cell.text(self.decimals)
                cells.append(f"**{text}**" if cell.bold else text)
            lines.append("| " + " | ".join(cells) + " |")
        lines += ["", self.legend()]
        if self.notes:
            lines += [""] + [f"- {note}" for note in self.notes]
        return "\n".join(lines) + "\n"

    def to_latex(self) -> str:
        """The table as a LaTeX ``table`` float (booktabs), every text escaped."""
        n_labels = len(self.label_headers)
        spec = "l" * n_labels + "r" * len(self.columns)
        lines = [f"% {escape_latex(self.title)} (drake-grasp)" if self.title else "% drake-grasp"]
        lines += [r"\begin{table}[htbp]", r"  \centering"]
        if self.caption or self.title:
            lines.append(f"  \\caption{{{escape_latex(self.caption or self.title)}}}")
        if self.label:
            lines.append(f"  \\label{{{self.label}}}")
        lines += [f"  \\begin{{tabular}}{{{spec}}}", r"    \toprule"]
        groups = _column_groups(self.columns)
        if any(name for name, _, _ in groups):
            spans, rules = [""] * n_labels, []
            for name, start, stop in groups:
                first, last = n_labels + start + 1, n_labels + stop
                spans.append(f"\\multicolumn{{{stop - start}}}{{c}}{{{escape_latex(name)}}}")
                if name:
                    rules.append(f"\\cmidrule(lr){{{first}-{last}}}")
            lines.append("    " + " & ".join(spans) + r" \\")
            lines.append("    " + " ".join(rules))
        headers = [escape_latex(h) for h in self.label_headers]
        headers += [escape_latex(f"{c.header} {arrow(c.metric)}".strip()) for c in self.columns]
        lines += ["    " + " & ".join(headers) + r" \\", r"    \midrule"]
        previous_group = self.rows[0].group if self.rows else ""
        for row, labels in zip(self.rows, self._shown_labels(), strict=True):
            if row.group != previous_group:
                lines.append(r"    \midrule")
            previous_group = row.group
            cells = [escape_latex(label) for label in labels]
            for cell in row.cells:
                text = "--" if cell.value is None else escape_latex(cell.text(self.decimals))
                cells.append(f"\\textbf{{{text}}}" if cell.bold else text)
            lines.append("    " + " & ".join(cells) + r" \\")
        lines += [r"    \bottomrule", r"  \end{tabular}", r"  \par\smallskip"]
        footnote = [escape_latex(self.legend())] + [escape_latex(note) for note in self.notes]
        lines.append("  {\\footnotesize " + " \\\\\n   ".join(footnote) + "\\par}")
        lines.append(r"\end{table}")
        return "\n".join(lines) + "\n"

    def to_dict(self) -> dict:
        """The table as JSON-serialisable data (values in [0, 1], None where not computed)."""
        return json.loads(json.dumps(asdict(self)))


def _column_groups(columns: Sequence[Column]) -> list[tuple[str, int, int]]:
    """(group, first, stop) runs of consecutive columns sharing a group name."""
    runs: list[tuple[str, int, int]] = []
    for j, column in enumerate(columns):
        if runs and runs[-1][0] == column.group:
            runs[-1] = (column.group, runs[-1][1], j + 1)
        else:
            runs.append((column.group, j, j + 1))
    return runs


def _mark_best(rows: tuple[Row, ...]) -> tuple[Row, ...]:
    """Rows with the best cell of each column bold, per row group and metric (ties: all)."""
    bold: set[tuple[int, int]] = set()
    n_columns = len(rows[0].cells) if rows else 0
    for j in range(n_columns):
        buckets: dict[tuple[str, str], list[int]] = {}
        for i, row in enumerate(rows):
            if row.ranked and row.cells[j].value is not None:
                buckets.setdefault((row.group, row.cells[j].metric), []).append(i)
        for (_, metric), members in buckets.items():
            if len(members) < 2:
                continue
            values = [rows[i].cells[j].value for i in members]
            best = min(values) if metric in LOWER_IS_BETTER else max(values)
            bold.update((i, j) for i, v in zip(members, values, strict=True) if _same(v, best))
    return tuple(
        replace(row, cells=tuple(replace(c, bold=(i, j) in bold) for j, c in enumerate(row.cells)))
        for i, row in enumerate(rows)
    )


def _same(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-15)


def _missing_notes(rows: tuple[Row, ...], columns: tuple[Column, ...]) -> list[str]:
    """One note per (column, reason): which rows show "-" and why."""
    missing: dict[tuple[str, str], list[str]] = {}
    for row in rows:
        for column, cell in zip(columns, row.cells, strict=True):
            if cell.value is None:
                where = METRIC_NAMES.get(cell.metric, cell.metric)
                if column.metric is None:
                    where = f"{where} ({column.header.lower()})"
                elif column.group:
                    where = f"{where} ({column.group})"
                missing.setdefault((where, cell.note or "not computed"), []).append(row.name)
    return [
        f"{where} not computed for {', '.join(dict.fromkeys(names))}: {note}"
        for (where, note), names in missing.items()
    ]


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


def table_4_3(
    *,
    random: EvaluationInput,
    farthest: EvaluationInput,
    fc_selected: EvaluationInput,
    metrics: Sequence[str] = ("fce", "gsr"),
) -> Table:
    """Thesis Table 4.3: dual-arm pairs formed at random, farthest apart, force-closure selected.

    Args:
        random: evaluation of randomly paired single-arm grasps.
        farthest: evaluation of the farthest-apart pairs (CGDF's heuristic).
        fc_selected: evaluation of DG16M's force-closure selected pairs.
        metrics: columns (the thesis: FCE and GSR).
    """
    rows = {
        "Random pairs": random,
        "Farthest pairs": farthest,
        "Force-closure selected (DG16M)": fc_selected,
    }
    return method_table(
        rows,
        metrics,
        title="Table 4.3",
        caption="Dual-arm grasp pairs formed from the same single-arm grasps by random pairing, "
        "farthest-apart pairing and force-closure selection (DG16M).",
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
        caption="Ablation study: DAGDiff without the force-closure head, without the collision "
        "head, and with a force-closure head trained post hoc.",
        row_header="Variant",
        label="tab:ablation",
    )


def table_3_1(
    rows_unconstrained: Mapping[str, EvaluationInput],
    rows_constrained: Mapping[str, EvaluationInput],
) -> Table:
    """Thesis Table 3.1: FC, GSR and TG of each method, unconstrained and constrained.

    Rows are grouped by metric (FC, GSR, TG), one per method within each group (methods in the
    order first given); the columns are the two settings. A method without an evaluation in a
    setting shows "-" there; a metric row with no value in either setting (TG of a method
    evaluated without target regions) is left out, as in the thesis, and named in the notes.

    Args:
        rows_unconstrained: method -> evaluation of its unconstrained samples.
        rows_constrained: method -> evaluation of its samples constrained to target regions.
    """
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
    for metric, heading in (("fce", "FC (%)"), ("gsr", "GSR (%)"), ("tg", "TG (%)")):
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
    return Table.build(
        "Table 3.1",
        "FC, GSR and TG of each method in the unconstrained and the constrained (target "
        "region) setting.",
        ("Metric", "Method"),
        columns,
        built,
        notes=notes + dropped,
        label="tab:cgdf",
    )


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
    "LOWER_IS_BETTER",
    "METRIC_NAMES",
    "Cell",
    "Column",
    "Row",
    "Table",
    "escape_latex",
    "load_evaluation",
    "method_table",
    "per_object_table",
    "rate_cell",
    "table_3_1",
    "table_4_2",
    "table_4_3",
    "table_5_1",
    "table_5_2",
    "write_table",
]
