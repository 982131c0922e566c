"""The thesis' tables from evaluation JSON: every cell is count/total of its row's JSON."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import h5py
import numpy as np
import pytest
import trimesh
from conftest import fingertip_pose
from scipy.stats import binomtest

import drake_grasp as dg
from drake_grasp.evaluation import evaluate_path, report_to_json
from drake_grasp.reporting.table_format import Cell, escape_latex
from drake_grasp.reporting.tables import (
    matched_evaluations,
    method_table,
    per_object_table,
    table_3_1,
    table_4_2,
    table_4_3,
    table_5_1,
    table_5_2,
    write_table,
)

SCRIPT = Path(__file__).resolve().parents[1] / "analysis" / "tables.py"
METRICS = ("fce", "gcr", "gsr", "tg")


def evaluation(objects: dict[str, dict[str, tuple[int, int]]], errors=()) -> dict:
    """A synthetic ``drake-grasp evaluate --json``: object -> metric -> (count, total).

    Metrics an object lacks are "not requested"; the overall rates pool the objects.
    """

    def rate(count_total):
        if count_total is None:
            return {"value": None, "count": 0, "total": 0, "note": "not requested"}
        count, total = count_total
        return {"value": count / total, "count": count, "total": total}

    entries = []
    for name, rates in objects.items():
        entry = {"object": name, "file": f"{name}.h5", "pairs": max(t for _, t in rates.values())}
        entry.update({m: rate(rates.get(m)) for m in METRICS})
        entry["failures"] = {"fce": {"unstable": rates["fce"][1] - rates["fce"][0]}}
        entry["notes"] = []
        entries.append(entry)
    out = {}
    for m in METRICS:
        done = [r[m] for r in objects.values() if m in r]
        out[m] = rate((sum(c for c, _ in done), sum(t for _, t in done)) if done else None)
    out["pairs"] = sum(e["pairs"] for e in entries)
    out["objects"] = entries
    out["errors"] = [{"file": f, "error": e} for f, e in errors]
    return out


def write_json(tmp_path: Path, name: str, data: dict) -> Path:
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(data))
    return path


INTERVAL = re.compile(r" \[(\d+\.\d), (\d+\.\d)\]")


def cell_texts(markdown: str) -> list[list[str]]:
    """The body cells of the Markdown table, bold markers and the intervals removed."""
    rows = [line for line in markdown.splitlines() if line.startswith("| ")][1:]
    return [
        [INTERVAL.sub("", c.strip().strip("*")) for c in row.strip("|").split(" | ")]
        for row in rows
    ]


def plain(text: str) -> str:
    """A table's text without the intervals (the counts are checked here, intervals above)."""
    return INTERVAL.sub("", text)


def wilson_text(count: int, total: int) -> str:
    """The interval as a cell prints it, from scipy's Wilson score interval."""
    ci = binomtest(count, total).proportion_ci(confidence_level=0.95, method="wilson")
    return f"[{100 * ci.low:.1f}, {100 * ci.high:.1f}]"


@pytest.fixture
def methods(tmp_path):
    """Three methods of Table 5.1 as JSON files (CGDF without GSR), counts chosen by hand."""
    rates = {
        "DAGDiff": {"fce": (73, 80), "gsr": (29, 40), "gcr": (12, 80)},
        "CGDF_v2 & co": {"fce": (28, 80), "gcr": (24, 80)},
        "VCGS": {"fce": (13, 80), "gsr": (9, 40), "gcr": (60, 80)},
    }
    return {
        name: write_json(tmp_path, f"m{k}", evaluation({"a": r}))
        for k, (name, r) in enumerate(rates.items())
    }


def test_cells_are_count_over_total_of_each_row_json(methods):
    table = table_5_1(methods)
    assert [c.header for c in table.columns] == ["FCE (%)", "GSR (%)", "GCR (%)"]
    for row, path in zip(table.rows, methods.values(), strict=True):
        data = json.loads(path.read_text())
        for column, cell in zip(table.columns, row.cells, strict=True):
            rate = data[column.metric]
            assert (cell.count, cell.total) == (rate["count"], rate["total"])
            if rate["value"] is None:
                assert cell.value is None
            else:
                assert cell.value == rate["count"] / rate["total"]
    markdown, latex = table.to_markdown(), table.to_latex()
    for text in ("91.2 (73/80)", "72.5 (29/40)", "15.0 (12/80)", "75.0 (60/80)"):
        assert text in markdown and text in latex
    assert cell_texts(markdown)[0] == ["DAGDiff", "91.2 (73/80)", "72.5 (29/40)", "15.0 (12/80)"]


def test_every_cell_carries_its_wilson_interval(methods):
    table = table_5_1(methods)
    markdown, latex = table.to_markdown(), table.to_latex()
    for count, total in ((73, 80), (29, 40), (12, 80), (28, 80), (24, 80), (13, 80), (9, 40)):
        text = f"({count}/{total}) {wilson_text(count, total)}"
        assert text in markdown and text in latex, text
    assert "95 % Wilson interval" in table.legend()
    # A computed cell's interval holds its value; 0 and all of n stay inside [0, 100] %.
    zero, full = Cell("fce", 0, 7, 0.0), Cell("fce", 7, 7, 1.0)
    assert zero.text() == f"0.0 (0/7) {wilson_text(0, 7)}" and zero.interval[0] == 0.0
    assert full.text() == f"100.0 (7/7) {wilson_text(7, 7)}" and full.interval[1] == 1.0


def test_best_is_bold_only_when_resolved_gcr_lower_is_better_missing_is_a_dash(methods):
    table = table_5_1(methods)
    bold = [[c.bold for c in row.cells] for row in table.rows]
    # DAGDiff's FCE and GSR intervals are clear of the others'; its GCR 12/80 [8.8, 24.4] is
    # lowest but overlaps CGDF's 24/80 [21.1, 40.8]: not resolved, not bold.
    assert bold == [[True, True, False], [False, False, False], [False, False, False]]
    markdown, latex = table.to_markdown(), table.to_latex()
    fce, gsr = f"91.2 (73/80) {wilson_text(73, 80)}", f"72.5 (29/40) {wilson_text(29, 40)}"
    gcr = f"15.0 (12/80) {wilson_text(12, 80)}"
    assert f"| DAGDiff | **{fce}** | **{gsr}** | {gcr} |" in markdown
    assert f"| CGDF_v2 & co | 35.0 (28/80) {wilson_text(28, 80)} | - |" in markdown
    assert "GCR (%) ↓" in markdown and "FCE (%) ↑" in markdown
    assert r"GCR (\%) $\downarrow$" in latex and r"FCE (\%) $\uparrow$" in latex
    assert r"\textbf{91.2 (73/80)" in latex and r"\textbf{15.0" not in latex
    assert "GSR not computed for CGDF_v2 & co: not requested" in markdown
    # The lowest GCR wins even when it is not the first row, when resolved; one row: no bold.
    swapped = table_5_2({"w/o FC head": methods["VCGS"], "full": methods["DAGDiff"]})
    assert [r.cells[2].bold for r in swapped.rows] == [False, True]
    assert [r.name for r in swapped.rows] == ["w/o FC head", "full"]
    single = method_table({"only": methods["VCGS"]}, ("fce", "gcr"))
    assert not any(c.bold for c in single.rows[0].cells)


def test_ties_and_leads_within_the_noise_are_not_bold(tmp_path):
    a = evaluation({"x": {"fce": (1, 2)}})
    b = evaluation({"x": {"fce": (20, 40)}})
    table = method_table({"a": a, "b": b}, ("fce",))
    assert [r.cells[0].bold for r in table.rows] == [False, False]
    assert [INTERVAL.sub("", r.cells[0].text()) for r in table.rows] == [
        "50.0 (1/2)",
        "50.0 (20/40)",
    ]
    # 9 of 10 against 5 of 10: a lead of 40 points whose intervals still overlap.
    close = method_table(
        {"a": evaluation({"x": {"fce": (9, 10)}}), "b": evaluation({"x": {"fce": (5, 10)}})},
        ("fce",),
    )
    assert not any(r.cells[0].bold for r in close.rows)
    far = method_table(
        {"a": evaluation({"x": {"fce": (90, 100)}}), "b": evaluation({"x": {"fce": (50, 100)}})},
        ("fce",),
    )
    assert [r.cells[0].bold for r in far.rows] == [True, False]


def test_latex_escapes_specials_and_uses_booktabs(methods):
    assert escape_latex(r"50% a_b & {c} #1 $x$ ~^\ ") == (
        r"50\% a\_b \& \{c\} \#1 \$x\$ \textasciitilde{}\textasciicircum{}\textbackslash{} "
    )
    latex = table_5_1(methods).to_latex()
    assert r"CGDF\_v2 \& co & 35.0 (28/80) & -- & 30.0 (24/80) \\" in plain(latex)
    for command in (r"\toprule", r"\midrule", r"\bottomrule", r"\begin{tabular}{lrrr}"):
        assert command in latex
    # No unescaped % outside comments, no bare _ or & in text.
    for line in latex.splitlines():
        body = line.split("% ", 1)[0] if line.lstrip().startswith("%") else line
        assert not re.search(r"(?<!\\)%", body), line
        assert not re.search(r"(?<!\\)_", body), line


def test_table_4_3_rows_and_columns_as_the_thesis(tmp_path):
    files = {
        key: write_json(tmp_path, key, evaluation({"o": {"fce": f, "gsr": g}}))
        for key, f, g in (
            ("random", (16, 98), (7, 30)),
            ("farthest", (26, 99), (12, 31)),
            ("fc_selected", (100, 100), (23, 30)),
        )
    }
    table = table_4_3(**files)
    assert table.title == "Table 4.3"
    assert [r.labels[0] for r in table.rows] == [
        "Random pairs",
        "Farthest pairs",
        "Force-closure selected (DG16M)",
    ]
    assert [c.metric for c in table.columns] == ["fce", "gsr"]
    rows = cell_texts(table.to_markdown())
    assert rows[2] == ["Force-closure selected (DG16M)", "100.0 (100/100)", "76.7 (23/30)"]
    assert rows[0][1:] == ["16.3 (16/98)", "23.3 (7/30)"]


def test_table_4_3_pools_every_row_over_the_objects_where_every_row_has_lifts(tmp_path):
    # The shelf has no passing pair: no selected pairs, no lifts there. Its farthest lifts
    # mostly fail; pooled with them farthest would read 13/40, over the same object 12/30.
    both = {"o": {"fce": (26, 99), "gsr": (12, 30)}, "shelf": {"fce": (5, 50), "gsr": (1, 10)}}
    files = {
        "random": write_json(tmp_path, "r", evaluation({"o": {"fce": (16, 98), "gsr": (7, 30)}})),
        "farthest": write_json(tmp_path, "f", evaluation(both)),
        "fc_selected": write_json(
            tmp_path, "s", evaluation({"o": {"fce": (100, 100), "gsr": (23, 30)}})
        ),
    }
    table = table_4_3(**files)
    rows = cell_texts(table.to_markdown())
    assert rows[1] == ["Farthest pairs", "26.3 (26/99)", "40.0 (12/30)"]
    assert rows[0][1:] == ["16.3 (16/98)", "23.3 (7/30)"]
    assert "pooled over the 1 object where every row has lifts" in table.caption
    assert "excluded: shelf (no lifted pairs in Random pairs, Force-closure selected" in (
        table.caption
    )
    # When every row has every object, nothing is excluded and the pools are the files'.
    pooled, matched, excluded = matched_evaluations({"a": files["random"], "b": files["random"]})
    assert matched == ["o"] and excluded == {}


def test_table_3_1_groups_metrics_and_settings(tmp_path):
    unconstrained = {
        "VCGS": evaluation({"o": {"fce": (3, 91), "gsr": (41, 100), "tg": (91, 91)}}),
        "SE(3)-DiF": evaluation({"o": {"fce": (14, 98), "gsr": (46, 100)}}),
        "CGDF": evaluation({"o": {"fce": (43, 99), "gsr": (60, 100), "tg": (99, 99)}}),
    }
    constrained = {
        "VCGS": write_json(tmp_path, "vc", evaluation({"o": {"fce": (4, 101), "tg": (76, 100)}})),
        "CGDF": evaluation({"o": {"fce": (45, 100), "gsr": (61, 100), "tg": (92, 100)}}),
    }
    table = table_3_1(unconstrained, constrained)
    assert [c.header for c in table.columns] == ["Unconstrained", "Constrained"]
    assert [r.labels for r in table.rows] == [
        ("FC (%)", "VCGS"),
        ("FC (%)", "SE(3)-DiF"),
        ("FC (%)", "CGDF"),
        ("GSR (%)", "VCGS"),
        ("GSR (%)", "SE(3)-DiF"),
        ("GSR (%)", "CGDF"),
        ("TG (%)", "VCGS"),
        ("TG (%)", "CGDF"),
    ]  # SE(3)-DiF has no TG in either setting: left out, as in the thesis
    sources = {"unconstrained": unconstrained, "constrained": constrained}
    for row in table.rows:
        for setting, cell in zip(("unconstrained", "constrained"), row.cells, strict=True):
            data = sources[setting].get(row.name)
            if data is None:
                assert cell.value is None and "no evaluation" in cell.note
                continue
            if isinstance(data, Path):
                data = json.loads(data.read_text())
            rate = data[row.metric]
            assert (cell.count, cell.total) == (rate["count"], rate["total"])
            assert cell.value == (rate["count"] / rate["total"] if rate["total"] else None)
    # Best per metric group and setting, resolved: CGDF's FC; the unconstrained TGs tie (both
    # 100 %): neither is bold; constrained, CGDF's 92/100 is clear of VCGS's 76/100.
    fc_bold = [[c.bold for c in r.cells] for r in table.rows[:3]]
    assert fc_bold == [[False, False], [False, False], [True, True]]
    assert [c.bold for c in table.rows[6].cells] == [False, False]
    assert [c.bold for c in table.rows[7].cells] == [False, True]
    markdown = plain(table.to_markdown())
    assert "| FC (%) ↑ | VCGS | 3.3 (3/91) | 4.0 (4/101) |" in markdown
    assert "|  | SE(3)-DiF | 14.3 (14/98) | - |" in markdown
    assert "| GSR (%) ↑ | VCGS | 41.0 (41/100) | - |" in markdown  # constrained: no GSR
    assert "TG row of SE(3)-DiF left out" in markdown
    assert markdown.count(r"\midrule") == 0 and table.to_latex().count(r"\midrule") == 3


def test_table_4_2_models_by_training_data_set(tmp_path):
    rows = {
        "Dual-PointNetGPD": {
            "DG16M": evaluation({"o": {"fce": (139, 200), "gsr": (61, 100)}}),
            "DA²": evaluation({"o": {"fce": (124, 200), "gsr": (53, 100)}}),
        },
        "CGDF-Classifier": {
            "DG16M": write_json(tmp_path, "c", evaluation({"o": {"fce": (177, 200)}})),
        },
    }
    table = table_4_2(rows)
    assert [(c.group, c.metric) for c in table.columns] == [
        ("DG16M", "fce"),
        ("DG16M", "gsr"),
        ("DA²", "fce"),
        ("DA²", "gsr"),
    ]
    assert cell_texts(table.to_markdown()) == [
        ["Dual-PointNetGPD", "69.5 (139/200)", "61.0 (61/100)", "62.0 (124/200)", "53.0 (53/100)"],
        ["CGDF-Classifier", "88.5 (177/200)", "-", "-", "-"],
    ]
    assert table.rows[1].cells[0].bold and not table.rows[0].cells[0].bold
    assert not table.rows[0].cells[1].bold  # the only GSR on DG16M: nothing to compare
    latex = table.to_latex()
    assert r"\multicolumn{2}{c}{DG16M} & \multicolumn{2}{c}{DA\textsuperscript{2}}" in latex
    assert r"\cmidrule(lr){2-3} \cmidrule(lr){4-5}" in latex
    assert "not trained on this data set" in table.to_markdown()
    with pytest.raises(ValueError, match="expected \\{data set: evaluation\\}"):
        table_4_2({"CGDF": evaluation({"o": {"fce": (1, 2)}})})


def test_per_object_rows_and_the_pooled_overall(tmp_path):
    data = evaluation(
        {"bar_s0": {"fce": (7, 20), "gcr": (2, 20)}, "bar_s1": {"fce": (9, 30), "gcr": (1, 30)}},
        errors=[("broken.h5", "not a grasp file")],
    )
    table = per_object_table(write_json(tmp_path, "folder", data))
    assert [c.metric for c in table.columns] == ["fce", "gcr"]  # the computed ones
    assert cell_texts(table.to_markdown()) == [
        ["bar_s0", "20", "35.0 (7/20)", "10.0 (2/20)"],
        ["bar_s1", "30", "30.0 (9/30)", "3.3 (1/30)"],
        ["Overall (pooled)", "50", "32.0 (16/50)", "6.0 (3/50)"],
    ]
    assert not any(c.bold for row in table.rows for c in row.cells)
    notes = "\n".join(table.notes)
    assert "bar_s0: FCE failures: unstable 13" in notes
    assert "1 file(s) not evaluated" in notes and "broken.h5" in notes
    with_gsr = per_object_table(data, ("fce", "gsr"))
    assert cell_texts(with_gsr.to_markdown())[2] == ["Overall (pooled)", "50", "32.0 (16/50)", "-"]


def test_write_table_writes_both_files_atomically(methods, tmp_path):
    table = table_5_1(methods)
    md_path, tex_path = write_table(table, tmp_path / "out" / "tables", "table_5_1")
    assert md_path.read_text() == table.to_markdown()
    assert tex_path.read_text() == table.to_latex()
    assert sorted(p.name for p in md_path.parent.iterdir()) == ["table_5_1.md", "table_5_1.tex"]
    assert json.loads(json.dumps(table.to_dict()))["rows"][0]["cells"][0]["count"] == 73
    with pytest.raises(ValueError, match="plain file name"):
        write_table(table, tmp_path, "../escape")


def test_bad_inputs_name_the_row_the_file_and_what_is_missing(tmp_path):
    good = evaluation({"o": {"fce": (1, 2)}})
    with pytest.raises(FileNotFoundError, match="row 'A'.*nothere.json.*--json"):
        method_table({"A": tmp_path / "nothere.json"}, ("fce",))
    text = tmp_path / "table.md"
    text.write_text("| object | FCE % |\n")
    with pytest.raises(ValueError, match="row 'B'.*table.md' is not JSON"):
        method_table({"B": text}, ("fce",))
    listed = write_json(tmp_path, "list", [1, 2])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="JSON list, not an object"):
        method_table({"C": listed}, ("fce",))
    with pytest.raises(ValueError, match=r"row 'D' \(<dict>\): no 'gsr' rate.*keys: fce"):
        method_table({"D": {"fce": good["fce"]}}, ("gsr",))
    with pytest.raises(ValueError, match="'fce' rate has no count"):
        method_table({"E": {"fce": {"value": 0.5, "total": 2}}}, ("fce",))
    with pytest.raises(ValueError, match="value 0.9 is not count/total = 1/2"):
        method_table({"F": {"fce": {"value": 0.9, "count": 1, "total": 2}}}, ("fce",))
    with pytest.raises(ValueError, match="unknown metrics"):
        method_table({"G": good}, ("fc",))
    with pytest.raises(ValueError, match="no rows"):
        table_5_1({})
    with pytest.raises(ValueError, match="no 'objects' list"):
        per_object_table({"fce": good["fce"]})


def _load_script():
    spec = importlib.util.spec_from_file_location("analysis_tables", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_script_builds_each_table_from_row_arguments(tmp_path, capsys):
    script = _load_script()
    one = write_json(tmp_path, "one", evaluation({"o": {"fce": (3, 4), "gsr": (1, 4)}}))
    two = write_json(tmp_path, "two", evaluation({"o": {"fce": (1, 4), "gsr": (2, 4)}}))
    out = tmp_path / "tables"
    argv = ["--table", "5.1", "--row", f"DAGDiff={one}", "--row", f"DA2={two}", "--out", str(out)]
    assert script.main(argv) == 0
    printed = capsys.readouterr().out
    assert "| DAGDiff | 75.0 (3/4) | 25.0 (1/4) | - |" in plain(printed)  # 4 lifts: no best
    assert (out / "table_5_1.md").read_text() == printed.rstrip("\n") + "\n"
    assert (out / "table_5_1.tex").is_file()
    rows = ["--row", f"CGDF:unconstrained={one}", "--row", f"CGDF:constrained={two}"]
    assert script.main(["--table", "3.1", *rows, "--out", str(out)]) == 0
    assert "| FC (%) ↑ | CGDF | 75.0 (3/4) | 25.0 (1/4) |" in plain(capsys.readouterr().out)
    rows = ["--row", f"CGDF-Classifier:DG16M={one}", "--row", f"CGDF-Classifier:DA2={two}"]
    assert script.main(["--table", "4.2", *rows, "--out", str(out), "--stem", "t42"]) == 0
    assert (out / "t42.tex").is_file()
    rows = ["--row", f"random={two}", "--row", f"farthest={two}", "--row", f"fc_selected={one}"]
    assert script.main(["--table", "4.3", *rows, "--out", str(out)]) == 0
    assert script.main(["--table", "4.3", "--row", f"random={one}", "--out", str(out)]) == 2
    assert "Table 4.3 takes rows" in capsys.readouterr().err
    assert script.main(["--table", "3.1", "--row", f"CGDF:sideways={one}"]) == 2
    assert script.main(["--table", "5.2", "--row", f"full={tmp_path / 'none.json'}"]) == 2
    assert "does not exist" in capsys.readouterr().err


@pytest.fixture(scope="module")
def da2_box_file(tmp_path_factory):
    """A DA2-layout file of six pairs on a 0.30 x 0.20 x 0.06 m box: some hold, some collide.

    Pairs 0-2 grasp the box's two short ends across its 6 cm thickness; pair 3 grasps one end
    twice (the grippers overlap); pair 4 has its left gripper 1 m away (closes on nothing); pair 5
    puts the left gripper's palm at the box's centre (collides).
    """
    out = tmp_path_factory.mktemp("da2_box")
    trimesh.creation.box((0.30, 0.20, 0.06)).export(out / "box.obj")
    spec = dg.load_gripper("robotiq_2f85")

    def pair(y_left, y_right):
        left = fingertip_pose(spec, [0.14, y_left, 0.0], [-1, 0, 0], [0, 0, 1])
        right = fingertip_pose(spec, [-0.14, y_right, 0.0], [1, 0, 0], [0, 0, 1])
        return np.stack([left, right])

    X_WG = np.stack([pair(0.0, 0.0), pair(0.05, -0.05), pair(-0.06, 0.06), pair(0.0, 0.0)])
    X_WG[3, 1] = X_WG[3, 0]
    far, centre = X_WG[0].copy(), X_WG[0].copy()
    far[0, :3, 3] += 1.0
    centre[0, :3, 3] = 0.0
    X_WG = np.concatenate([X_WG, far[None], centre[None]])
    with h5py.File(out / "box_grasps.h5", "w") as f:
        f["grasps/transforms"] = X_WG
        f["grasps/qualities/Force_closure"] = np.ones((len(X_WG), 1))
        f["object/file"] = "box.obj"
        f["object/scale"] = 1.0
    return out / "box_grasps.h5"


def test_real_evaluator_json_gives_the_reports_counts(da2_box_file, tmp_path):
    report = report_to_json(evaluate_path(da2_box_file, metrics=("fce", "gcr")))
    path = write_json(tmp_path, "box_eval", report)
    table = method_table({"box pairs": path}, ("fce", "gcr", "gsr"), title="Box")
    cells = table.rows[0].cells
    for cell, metric in zip(cells[:2], ("fce", "gcr"), strict=True):
        assert (cell.count, cell.total) == (report[metric]["count"], report[metric]["total"])
        assert cell.value == pytest.approx(report[metric]["value"])
    assert cells[0].total == 6 and 0 < cells[0].count < 6 and 0 < cells[1].count < 6
    assert cells[2].value is None and "not requested" in cells[2].note
    per_object = per_object_table(report)
    assert [c.metric for c in per_object.columns] == ["fce", "gcr"]
    assert per_object.rows[0].cells == per_object.rows[1].cells  # one object: overall = it
