"""The result table model and its rendering: cells, columns, rows, Markdown, LaTeX, JSON.

A ``Table`` holds label columns, rate columns and rows of ``Cell`` rates (a count of a total
with its 95 % Wilson interval, or "-" with the reason when not computed). ``Table.build`` marks
the best value of each column bold (GCR lower-is-better, arrow down; the others
higher-is-better, arrow up) only when that best is resolved: its interval lies clear of every
other compared row's interval; and it lists every missing cell in the notes. ``to_markdown``,
``to_latex`` (booktabs, every text escaped) and ``to_dict`` render it. Loading evaluation JSON
and the thesis' tables are in ``drake_grasp.reporting.tables``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace

from drake_grasp.evaluation.statistics import wilson_interval

METRIC_NAMES = {"fce": "FCE", "gcr": "GCR", "gsr": "GSR", "tg": "TG"}
LOWER_IS_BETTER = frozenset({"gcr"})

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
_LEGEND = (
    "Cells: percentage of pairs (count/total) [95 % Wilson interval]; ↑ higher is better, "
    "↓ lower is better"
)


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

    @property
    def interval(self) -> tuple[float, float] | None:
        """The 95 % Wilson interval of the rate, in [0, 1]; None when not computed."""
        return None if self.value is None else wilson_interval(self.count, self.total)

    def text(self, decimals: int = 1) -> str:
        """The percentage, its counts and its interval, "91.2 (73/80) [83.0, 95.7]"; "-" when
        not computed."""
        if self.value is None:
            return "-"
        low, high = self.interval
        return (
            f"{100 * self.value:.{decimals}f} ({self.count}/{self.total}) "
            f"[{100 * low:.{decimals}f}, {100 * high:.{decimals}f}]"
        )


def rate_text(value: float | None, count: int, total: int) -> str:
    """A rate in running text, without its interval: "61.2 (245/400)"; "-" when not computed
    (``value`` None)."""
    if value is None:
        return "-"
    return f"{100 * value:.1f} ({count}/{total})"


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
        resolved = "; bold: best per column, its interval clear of every other row's"
        return _LEGEND + (resolved + "." if bold else ".")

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
    """Rows with the best cell of each column bold, per row group and metric, when the best is
    resolved: its 95 % interval does not overlap any other compared cell's (so a tie, or a
    lead within the noise of a handful of pairs, is not marked)."""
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
            lower = metric in LOWER_IS_BETTER
            best = min(values) if lower else max(values)
            leaders = [i for i, v in zip(members, values, strict=True) if _same(v, best)]
            if len(leaders) != 1:
                continue
            (leader,) = leaders
            low, high = rows[leader].cells[j].interval
            others = [rows[i].cells[j].interval for i in members if i != leader]
            clear = all((high < o_low) if lower else (low > o_high) for o_low, o_high in others)
            if clear:
                bold.add((leader, j))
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


__all__ = [
    "LOWER_IS_BETTER",
    "METRIC_NAMES",
    "Cell",
    "Column",
    "Row",
    "Table",
    "arrow",
    "escape_latex",
]
