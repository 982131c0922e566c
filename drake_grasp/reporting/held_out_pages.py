"""The held-out pages: the learners' tables per split, built by ``reporting.tables`` and
embedded in the page from there.

``analysis/cgdf_held_out.py`` (Tables 3.1 and 3.2) and ``analysis/dual_arm_held_out.py``
(Tables 5.1 and 5.2) evaluate every method on every held-out object
(``drake_grasp.evaluation.held_out``) and pool each method's records over a split into a row
file (``OUT/rows/SPLIT/METHOD.json``). From those rows each table is built once, by
``drake_grasp.reporting.tables``, written as ``OUT/STEM.md`` and ``.tex``, and the same text is
the page's section: there is no second, hand-made copy of a table. Beside the tables the page
gives what they do not hold: the pairs each method formed of those asked, and the command that
remakes each table file from the rows.
"""

from __future__ import annotations

import os
import shlex
from collections.abc import Mapping, Sequence
from pathlib import Path

from drake_grasp.evaluation.held_out import SPLITS, pairs_formed, pooled
from drake_grasp.reporting.command_lines import shown_path
from drake_grasp.reporting.tables import (
    table_3_1,
    table_3_2_markdown,
    table_5_1,
    table_5_2,
    write_table,
)

__all__ = [
    "TABLE_3_1",
    "TABLE_5_1",
    "TABLE_5_2",
    "cgdf_page",
    "dual_arm_page",
]

# Table 3.1's rows: label, unconstrained method, constrained method (None: no such setting).
# Each learner twice (issue 25): its raw samples, and ``generate``'s output checked by Drake.
TABLE_3_1 = (
    ("antipodal random", "antipodal_random", None),
    ("antipodal farthest", "antipodal_farthest", None),
    ("VCGS", "vcgs_farthest", "vcgs_regions"),
    ("VCGS, checked by Drake", "vcgs_farthest_checked", "vcgs_regions_checked"),
    ("SE(3)-DiF", "se3dif_farthest", "se3dif_regions"),
    ("SE(3)-DiF, checked by Drake", "se3dif_farthest_checked", "se3dif_regions_checked"),
    ("CGDF", "cgdf_farthest", "cgdf_regions"),
    ("CGDF, checked by Drake", "cgdf_farthest_checked", "cgdf_regions_checked"),
)
# Tables 5.1 and 5.2: label, method.
TABLE_5_1 = (
    ("DAGDiff", "dagdiff"),
    ("DAGDiff, checked by Drake", "dagdiff_checked"),
    ("CGDF-farthest", "cgdf_farthest"),
    ("CGDF-farthest, checked by Drake", "cgdf_farthest_checked"),
    ("VCGS-farthest", "vcgs_farthest"),
    ("VCGS-farthest, checked by Drake", "vcgs_farthest_checked"),
    ("antipodal random", "antipodal_random"),
    ("antipodal farthest", "antipodal_farthest"),
    ("force-closure selected (oracle)", "fc_selected"),
)
# The recipe trains the FC head after the backbone, on it frozen, and no collision head
# (docs/design.md, "The DAGDiff recipe"): "w/o FC head" is that backbone, sampled without FC
# guidance; checked by Drake, the FC head is also what ranks the kept pairs.
TABLE_5_2 = (
    ("DAGDiff (full)", "dagdiff"),
    ("w/o FC head", "dagdiff_no_fc"),
    ("DAGDiff (full), checked by Drake", "dagdiff_checked"),
    ("w/o FC head, checked by Drake", "dagdiff_no_fc_checked"),
)

Records = Mapping[tuple[str, str], Sequence[Mapping]]
RowFiles = Mapping[tuple[str, str], Path]


def _remake_line(
    stem: str, number: str, rows: Sequence[str], out: Path, root: str | os.PathLike
) -> str:
    """The command that remakes ``out/stem.md`` and ``.tex`` from the row files."""
    command = shlex.join(
        ["python", "analysis/tables.py", "--table", number, "--out", shown_path(out, root)]
        + ["--stem", stem]
        + [f"--row={row}" for row in rows]
    )
    return f"`{stem}.md` / `.tex`: `{command}`"


def _split_title(split: str) -> str:
    return split.replace("_", " ")


def _header(title: str, intro: Sequence[str], budgets: Sequence[str], command: str) -> list[str]:
    return [f"# {title}", "", *intro, "", *budgets, "", command, ""]


def cgdf_page(
    records: Records,
    rows: RowFiles,
    out: str | os.PathLike,
    *,
    budget: str,
    command: str,
    asked: int,
    root: str | os.PathLike,
) -> str:
    """The page of Tables 3.1 and 3.2 per split; writes ``out/table_3_1_SPLIT.md`` and .tex.

    Args:
        records: (split, method) -> the method's records of the split's objects
            (``evaluation_record``; the ``*_chamfer`` methods' hold ``chamfer_m``).
        rows: (split, method) -> its row file (``write_rows``).
        out: the page's folder.
        budget: the training budgets of the checkpoints, one line.
        command: the command line and its time, one paragraph.
        asked: pairs asked per object and method.
        root: the repository's root (the remake commands' paths are relative to it).

    Returns:
        The page, Markdown.
    """
    out = Path(out)
    lines = _header(
        "CGDF, SE(3)-DiF and VCGS on held-out objects (thesis Tables 3.1 and 3.2)",
        [
            "Written by `analysis/cgdf_held_out.py`; every object here is one training never saw.",
            "FCE and GSR are out of the pairs formed (a learner's pairing may form fewer than",
            "asked: the 'pairs formed' lines), GCR the share of pairs in collision (lower is",
            "better), TG the share of grasps within 6 cm of their target region. Unconstrained",
            "learner pairs: the farthest-region heuristic; constrained: one target region per arm",
            "(the object's two extremes), part-guided (CGDF, SE(3)-DiF) or conditioned on the",
            "region's mask (VCGS). The baselines pair the data set pipeline's antipodal singles of",
            "the same object (random; farthest, no single reused); they have no constrained form",
            "here, and their TG is against the same regions, unguided.",
        ],
        [f"Training budget: {budget}."],
        command,
    )
    remake = ["## Remaking the tables from the rows", ""]
    for split in SPLITS:
        found = {m: records.get((split, m), []) for _, *methods in TABLE_3_1 for m in methods if m}
        free = {label: rows[split, m] for label, m, _ in TABLE_3_1 if (split, m) in rows}
        bound = {label: rows[split, m] for label, _, m in TABLE_3_1 if m and (split, m) in rows}
        if not free and not bound:
            continue
        objects = max(len(v) for v in found.values())
        stem = f"table_3_1_{split}"
        table = table_3_1(free, bound)
        write_table(table, out, stem)
        collisions = table_3_1(free, bound, metrics=("gcr",), title="Table 3.1, collisions")
        formed = [
            f"{label} {pairs_formed(found[a], asked)}"
            + (f" and {pairs_formed(found[b], asked)}" if b and found[b] else "")
            for label, a, b in TABLE_3_1
            if found[a]
        ]
        guided = pooled(records.get((split, "cgdf_guided"), []), "tg")
        unguided = pooled(records.get((split, "cgdf_unguided"), []), "tg")
        lines += [
            f"## {_split_title(split)} ({objects} objects)",
            "",
            f"`{stem}.md`:",
            "",
            table.to_markdown(),
            collisions.to_markdown(),
            "Pairs formed / asked (unconstrained and constrained): " + "; ".join(formed) + ".",
            "",
            table_3_2_markdown(
                records.get((split, "cgdf_chamfer"), []),
                records.get((split, "se3dif_chamfer"), []),
                guided,
                unguided,
            ),
        ]
        arguments = [f"{label}:unconstrained={shown_path(p, root)}" for label, p in free.items()]
        arguments += [f"{label}:constrained={shown_path(p, root)}" for label, p in bound.items()]
        remake += [_remake_line(stem, "3.1", arguments, out, root), ""]
    return "\n".join(lines + remake) + "\n"


def dual_arm_page(
    records: Records,
    rows: RowFiles,
    out: str | os.PathLike,
    *,
    budgets: Sequence[str],
    command: str,
    asked: int,
    root: str | os.PathLike,
) -> str:
    """The page of Tables 5.1 and 5.2 per split; writes ``out/table_5_*_SPLIT.md`` and .tex.

    Args: as ``cgdf_page``; ``budgets``: one line per checkpoint.
    """
    out = Path(out)
    lines = _header(
        "Dual-arm pair generators on held-out objects (thesis Tables 5.1 and 5.2)",
        [
            "Written by `analysis/dual_arm_held_out.py`; every object here is one training never",
            "saw. FCE and GSR are out of the pairs formed, GCR the share of pairs in collision",
            "(lower is better). The force-closure selected row is an oracle: the pipeline's own",
            "passing pairs of the object (FCE recomputes the criterion that selected them).",
        ],
        ["Training budgets:", "", *[f"- {line}" for line in budgets]],
        command,
    )
    remake = ["## Remaking the tables from the rows", ""]
    for split in SPLITS:
        for number, make, layout in (("5.1", table_5_1, TABLE_5_1), ("5.2", table_5_2, TABLE_5_2)):
            found = {label: rows[split, m] for label, m in layout if (split, m) in rows}
            if not found:
                continue
            used = {label: records[split, m] for label, m in layout if (split, m) in rows}
            stem = f"table_{number.replace('.', '_')}_{split}"
            table = make(found)
            write_table(table, out, stem)
            objects = max(len(r) for r in used.values())
            formed = [f"{label} {pairs_formed(r, asked)}" for label, r in used.items()]
            lines += [
                f"## Table {number}, {_split_title(split)} ({objects} objects)",
                "",
                f"`{stem}.md`:",
                "",
                table.to_markdown(),
                "Pairs formed / asked: " + "; ".join(formed) + ".",
                "",
            ]
            arguments = [f"{label}={shown_path(p, root)}" for label, p in found.items()]
            remake += [_remake_line(stem, number, arguments, out, root), ""]
    return "\n".join(lines + remake) + "\n"
