"""The thesis' result tables (3.1, 4.2, 4.3, 5.1, 5.2) from evaluation JSON files.

Each ``--row LABEL=FILE`` is the output of ``drake-grasp evaluate GRASPS --json > FILE`` for one
row. The table is printed as Markdown and written as ``OUT/STEM.md`` and ``OUT/STEM.tex``, every
percentage with its counts. Row labels per table:

* 3.1: ``METHOD:SETTING`` with SETTING ``unconstrained`` or ``constrained``;
* 4.2: ``MODEL:DATASET`` (the data set the model was trained on);
* 4.3: ``random``, ``farthest`` and ``fc_selected`` (and optionally ``margin_selected``);
* 5.1, 5.2, methods: the method (or ablation variant); ``methods`` takes ``--metrics``;
* objects: one row, the evaluation of a folder, broken down per object.

Usage: python analysis/tables.py --table 5.1 --row "DAGDiff=eval_dagdiff.json"
       --row "DA2=eval_da2.json" [--out tables] [--stem table_5_1]
"""

from __future__ import annotations

import argparse
import sys

from drake_grasp.reporting import tables

TABLES = ("3.1", "4.2", "4.3", "5.1", "5.2", "methods", "objects")
SETTINGS = ("unconstrained", "constrained")


def parse_row(text: str) -> tuple[str, str]:
    """(label, file) of a ``--row LABEL=FILE``."""
    label, sep, path = text.partition("=")
    if not sep or not label.strip() or not path.strip():
        raise argparse.ArgumentTypeError(f"--row {text!r}: expected LABEL=FILE")
    return label.strip(), path.strip()


def split_label(label: str, what: str) -> tuple[str, str]:
    """(name, qualifier) of a ``NAME:QUALIFIER`` row label (Tables 3.1 and 4.2)."""
    name, sep, qualifier = label.rpartition(":")
    if not sep or not name or not qualifier:
        raise ValueError(f"--row label {label!r}: expected NAME:{what}")
    return name, qualifier


def build_table(table: str, rows: list[tuple[str, str]], metrics: tuple[str, ...]):
    """The Table of ``--table`` from the ``--row`` (label, file) pairs."""
    if table == "3.1":
        by_setting: dict[str, dict[str, str]] = {s: {} for s in SETTINGS}
        for label, path in rows:
            method, setting = split_label(label, "|".join(SETTINGS))
            if setting not in SETTINGS:
                raise ValueError(f"--row {label!r}: setting must be one of {', '.join(SETTINGS)}")
            by_setting[setting][method] = path
        return tables.table_3_1(by_setting["unconstrained"], by_setting["constrained"])
    if table == "4.2":
        by_model: dict[str, dict[str, str]] = {}
        for label, path in rows:
            model, dataset = split_label(label, "DATASET")
            by_model.setdefault(model, {})[dataset] = path
        return tables.table_4_2(by_model)
    named = dict(rows)
    if len(named) != len(rows):
        raise ValueError("each --row label may be given once")
    if table == "4.3":
        wanted = ("random", "farthest", "fc_selected")
        if not set(wanted) <= set(named) or not set(named) <= {*wanted, "margin_selected"}:
            raise ValueError(
                f"Table 4.3 takes rows {', '.join(wanted)} (and optionally margin_selected); "
                f"got {', '.join(named)}"
            )
        return tables.table_4_3(**named)
    if table == "objects":
        if len(rows) != 1:
            raise ValueError("--table objects takes one --row (an evaluation of a folder)")
        label, path = rows[0]
        return tables.per_object_table(
            path, metrics or None, title=label, caption=f"Evaluation {path}."
        )
    if table == "methods":
        return tables.method_table(named, metrics or ("fce", "gsr", "gcr"), title="Methods")
    return (tables.table_5_1 if table == "5.1" else tables.table_5_2)(named)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--table", required=True, choices=TABLES)
    parser.add_argument("--row", action="append", type=parse_row, required=True, metavar="L=F")
    parser.add_argument(
        "--metrics", default="", help="comma-separated columns for methods/objects (fce,gsr,gcr)"
    )
    parser.add_argument("--out", default="tables", help="folder of the .md and .tex files")
    parser.add_argument("--stem", help="file name without suffix (default: table_5_1, ...)")
    args = parser.parse_args(argv)
    metrics = tuple(m.strip().lower() for m in args.metrics.split(",") if m.strip())
    try:
        table = build_table(args.table, args.row, metrics)
    except (ValueError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    stem = args.stem or f"table_{args.table.replace('.', '_')}"
    print(table.to_markdown())
    md_path, tex_path = tables.write_table(table, args.out, stem)
    print(f"wrote {md_path} and {tex_path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
