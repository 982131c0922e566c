"""drake-grasp report: one folder of plots, tables, pictures and recordings from a data set."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from drake_grasp.cli import main
from drake_grasp.dataset import read_grasp_file
from drake_grasp.demo import run_demo
from drake_grasp.pipeline import BuildConfig, LabelConfig, library_jobs, run_jobs
from drake_grasp.reporting import METHODS, ObjectAnalysis, ReportConfig, write_report
from drake_grasp.sampling import SamplingConfig

SMALL = ReportConfig(sim_pairs=6, table_pairs=40, table_sim_pairs=2, html_pairs=1, workers=1)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    """Two small library objects with heterogeneous grippers, and a broken file beside them."""
    out = tmp_path_factory.mktemp("dataset")
    config = BuildConfig(
        grippers=("panda_hand", "robotiq_2f85"),
        sampling=SamplingConfig(num_grasps=30),
        labels=LabelConfig(max_passing=100),
    )
    results = run_jobs(library_jobs(["crate", "bar"], [0], out), config)
    assert all(r.status == "done" for r in results)
    (out / "broken.h5").write_bytes(b"not an HDF5 file")
    return out


@pytest.fixture(scope="module")
def report(dataset, tmp_path_factory):
    return write_report(dataset, tmp_path_factory.mktemp("report"), SMALL, progress=None)


def _links(page: str, pattern: str) -> list[str]:
    return re.findall(pattern, page)


def _assert_picture(path: Path) -> None:
    image = imread(path)
    assert image.shape[0] > 200 and image.shape[1] > 300, path
    # Not blank: axes, bars, meshes and text put many non-white pixels on the page.
    assert (image[..., :3].mean(axis=2) < 0.9).mean() > 0.01, path


def test_report_links_every_file_it_writes_and_each_opens(report):
    out = report.out_dir
    markdown = report.index_md.read_text()
    page = report.index_html.read_text()
    md_links = set(_links(markdown, r"\]\(([^)]+)\)"))
    html_links = set(_links(page, r'(?:href|src)="([^"]+)"'))
    written = {
        p.relative_to(out).as_posix()
        for folder in ("plots", "pictures", "tables", "html")
        for p in (out / folder).iterdir()
    }
    assert written <= md_links and written <= html_links
    for link in md_links | html_links:
        assert (out / link).is_file(), link
    for png in [*out.glob("plots/*.png"), *out.glob("pictures/*.png")]:
        _assert_picture(png)
    # One picture per analysed object, and the gallery.
    assert {p.stem for p in out.glob("pictures/*.png")} == {"crate_s0", "bar_s0", "gallery"}
    (recording,) = report.summary.parent.glob("html/*.html")
    assert "meshcat" in recording.read_text()[:200_000].lower()


def test_broken_file_is_listed_and_the_others_are_analysed(report):
    assert [Path(f).name for f, _ in report.errors] == ["broken.h5"]
    assert "not a readable HDF5 file" in report.errors[0][1]
    assert sorted(a.name for a in report.objects) == ["bar_s0", "crate_s0"]
    assert "broken.h5" in report.index_md.read_text()
    log = [
        json.loads(line) for line in (report.out_dir / "report_log.jsonl").read_text().splitlines()
    ]
    status = {Path(e["file"]).name: e["status"] for e in log}
    assert status == {"bar_s0.h5": "done", "broken.h5": "failed", "crate_s0.h5": "done"}


def test_table_4_3_cells_equal_the_counts_recomputed_from_the_measurements(report):
    markdown = (report.out_dir / "tables" / "table_4_3.md").read_text()
    latex = (report.out_dir / "tables" / "table_4_3.tex").read_text()
    rows = [line for line in markdown.splitlines() if line.startswith("| ")][1:]
    assert [r.split("|")[1].strip() for r in rows] == [
        "Random pairs",
        "Farthest pairs",
        "Force-closure selected (DG16M)",
    ]
    for row, method in zip(rows, METHODS, strict=True):
        for k, metric in enumerate(("fce", "gsr", "gcr")):
            count = sum(a.methods[method][metric].count for a in report.objects)
            total = sum(a.methods[method][metric].total for a in report.objects)
            expected = f"{100 * count / total:.1f} ({count}/{total})"
            assert expected in row.split("|")[2 + k], (method, metric, row)
            assert expected in latex
    # Each object scored table_pairs pairs per pairing and lifted table_sim_pairs of them.
    for a in report.objects:
        assert {a.methods[m]["fce"].total for m in METHODS} == {SMALL.table_pairs}
        assert {a.methods[m]["gsr"].total for m in METHODS} == {SMALL.table_sim_pairs}
    # Force-closure-selected pairs pass the evaluator's force-closure test by construction.
    assert all(a.methods["fc_selected"]["fce"].count == SMALL.table_pairs for a in report.objects)


def test_lifted_pairs_join_the_files_labels_and_the_summary(report):
    summary = json.loads(report.summary.read_text())
    confusion = summary["plots"]["confusion"]
    held = np.concatenate([a.sim_gsr for a in report.objects])
    stable = np.concatenate([read_grasp_file(a.file).labels[a.sim_index] for a in report.objects])
    assert confusion["tp"] == int((stable & held).sum())
    assert confusion["fn"] == int((~stable & held).sum())
    assert confusion["n"] == len(held) == 2 * SMALL.sim_pairs
    lifted = json.loads((report.out_dir / "evaluation" / "lifted.json").read_text())
    assert lifted["gsr"]["count"] == int(held.sum())
    # Category counts are the build's full counts (meta/counts), not the kept pairs.
    category = summary["plots"]["category_fraction"]
    for a in report.objects:
        counts = read_grasp_file(a.file).counts
        assert category[a.category] == pytest.approx(
            counts["pairs_passing"] / counts["pairs_labelled"]
        )
    # The recording re-ran its pair's episode and got the measured outcome.
    assert "other outcome" not in report.index_md.read_text()


def test_rerun_reads_the_measurements_back_without_simulating(report, dataset, capsys):
    out = report.out_dir
    before = {p.name: p.read_text() for p in (out / "objects").glob("*.json")}
    status = main(
        ["report", str(dataset), "--out", str(out), "--sim-pairs", "6", "--table-pairs", "40",
         "--table-sim-pairs", "2", "--html-pairs", "0", "--workers", "1"]
    )  # fmt: skip
    printed = capsys.readouterr().out
    assert status == 1  # broken.h5 is still there
    assert printed.count(": cached,") == 2 and "report:" in printed
    assert {p.name: p.read_text() for p in (out / "objects").glob("*.json")} == before
    analysis = ObjectAnalysis.from_json(json.loads(before["crate_s0.json"]))
    assert analysis.to_json() == json.loads(before["crate_s0.json"])


def test_other_settings_are_measured_again(report, dataset, tmp_path):
    cache = tmp_path / "objects"
    cache.mkdir()
    for p in (report.out_dir / "objects").glob("*.json"):
        (cache / p.name).write_text(p.read_text())
    changed = ReportConfig(sim_pairs=3, table_pairs=10, table_sim_pairs=1, html_pairs=0, workers=1)
    again = write_report(dataset / "bar_s0.h5", tmp_path, changed, progress=None)
    (analysis,) = again.objects
    assert len(analysis.sim_index) == 3 and analysis.methods["random"]["fce"].total == 10


def test_bad_report_input_names_it(tmp_path):
    with pytest.raises(FileNotFoundError, match="no data set folder"):
        write_report(tmp_path / "missing", tmp_path / "out")
    with pytest.raises(FileNotFoundError, match="holds no data set files"):
        write_report(tmp_path, tmp_path / "out")
    with pytest.raises(ValueError, match="sim_pairs"):
        ReportConfig(sim_pairs=-1)
    assert main(["report", str(tmp_path / "missing"), "--out", str(tmp_path / "o")]) == 2


def test_demo_builds_labels_lifts_and_reports(tmp_path, capsys):
    config = ReportConfig(sim_pairs=4, table_pairs=20, table_sim_pairs=1, html_pairs=0, workers=1)
    result = run_demo(tmp_path, objects=("crate",), singles=25, report_config=config, workers=1)
    printed = capsys.readouterr().out
    assert [r.status for r in result.builds] == ["done"]
    assert result.report.index_html.is_file()
    assert f"report: {result.report.index_html}" in printed
    assert "force-closure selected (DG16M): FCE" in printed and "ROC AUC of q_volume" in printed
    data = read_grasp_file(result.dataset_dir / "crate_s0.h5")
    assert data.counts["pairs_labelled"] == result.builds[0].num_pairs > 0


def test_build_failures_come_from_the_last_log_entry_of_each_object(tmp_path):
    from drake_grasp.reporting.report import build_failures

    lines = [
        {"name": "tyre_s0", "status": "failed", "reason": "too wide"},
        {"name": "bar_s0", "status": "failed", "reason": "interrupted"},
        {"name": "bar_s0", "status": "done", "reason": ""},
    ]
    text = "\n".join(json.dumps(line) for line in lines) + '\n{"name": "cut'
    (tmp_path / "build_log.jsonl").write_text(text)
    assert build_failures(tmp_path) == [("tyre_s0", "too wide")]
    assert build_failures(tmp_path / "no_log_here") == []
