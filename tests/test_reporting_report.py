"""drake-grasp report: one folder of plots, tables, pictures and recordings from a data set."""

from __future__ import annotations

import json
import re
from pathlib import Path

import h5py
import numpy as np
import pytest
from matplotlib.image import imread

from drake_grasp.cli import main
from drake_grasp.dataset import read_grasp_file
from drake_grasp.demo import run_demo
from drake_grasp.evaluation.measurements import ObjectMeasurements
from drake_grasp.evaluation.pairings import PAIRING_TITLES, PAIRINGS
from drake_grasp.pipeline import BuildConfig, LabelConfig, library_jobs, run_jobs
from drake_grasp.reporting import ReportConfig, write_report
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
    assert [r.split("|")[1].strip() for r in rows] == [PAIRING_TITLES[p] for p in PAIRINGS]
    for row, method in zip(rows, PAIRINGS, strict=True):
        for k, metric in enumerate(("fce", "gsr", "gcr")):
            count = sum(a.pairings[method].rates[metric].count for a in report.objects)
            total = sum(a.pairings[method].rates[metric].total for a in report.objects)
            expected = f"{100 * count / total:.1f} ({count}/{total}) ["
            assert expected in row.split("|")[2 + k], (method, metric, row)
            assert expected in latex
    for a in report.objects:
        rates = {m: a.pairings[m].rates for m in PAIRINGS}
        # table_pairs pairs per pairing, but farthest pairs never reuse a single: each of its
        # pairs brings two singles of its own, so there are at most as many as the smaller arm.
        for m in ("random", "fc_selected", "margin_selected"):
            assert rates[m]["fce"].total == SMALL.table_pairs
        farthest = rates["farthest"]["fce"].total
        assert 0 < farthest <= SMALL.table_pairs
        assert a.pairings["farthest"].distinct_singles == 2 * farthest
        assert {rates[m]["gsr"].total for m in PAIRINGS} == {SMALL.table_sim_pairs}
        # Selected pairs pass the evaluator's force-closure test by construction.
        for m in ("fc_selected", "margin_selected"):
            assert rates[m]["fce"].count == SMALL.table_pairs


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
    captured = capsys.readouterr()
    printed = captured.out + captured.err  # progress goes to stderr
    assert status == 1  # broken.h5 is still there
    assert printed.count(": cached,") == 2 and "report:" in captured.out
    assert {p.name: p.read_text() for p in (out / "objects").glob("*.json")} == before
    analysis = ObjectMeasurements.from_json(json.loads(before["crate_s0.json"]))
    assert analysis.to_json() == json.loads(before["crate_s0.json"])


def test_other_settings_are_measured_again(report, dataset, tmp_path):
    cache = tmp_path / "objects"
    cache.mkdir()
    for p in (report.out_dir / "objects").glob("*.json"):
        (cache / p.name).write_text(p.read_text())
    changed = ReportConfig(sim_pairs=3, table_pairs=10, table_sim_pairs=1, html_pairs=0, workers=1)
    again = write_report(dataset / "bar_s0.h5", tmp_path, changed, progress=None)
    (analysis,) = again.objects
    assert len(analysis.sim_index) == 3 and analysis.pairings["random"].rates["fce"].total == 10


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
    assert "Force-closure selected (DG16M): FCE" in printed and "ROC AUC of q_volume" in printed
    data = read_grasp_file(result.dataset_dir / "crate_s0.h5")
    assert data.counts["pairs_labelled"] == result.builds[0].num_pairs > 0


def test_build_failures_come_from_the_last_log_entry_of_each_object(tmp_path):
    from drake_grasp.reporting.report_content import build_failures

    lines = [
        {"name": "tyre_s0", "status": "failed", "reason": "too wide"},
        {"name": "bar_s0", "status": "failed", "reason": "interrupted"},
        {"name": "bar_s0", "status": "done", "reason": ""},
    ]
    text = "\n".join(json.dumps(line) for line in lines) + '\n{"name": "cut'
    (tmp_path / "build_log.jsonl").write_text(text)
    assert build_failures(tmp_path) == [("tyre_s0", "too wide")]
    assert build_failures(tmp_path / "no_log_here") == []


def _strict_json(text: str):
    """JSON that a strict parser reads: NaN or Infinity in it fails the test."""

    def refuse(constant):
        raise AssertionError(f"non-JSON constant {constant} in the output")

    return json.loads(text, parse_constant=refuse)


def test_headline_and_evaluations_carry_wilson_intervals(report):
    from scipy.stats import binomtest

    summary = _strict_json(report.summary.read_text())
    for rates in summary["headline"]["table_4_3"].values():
        for metric, rate in rates.items():
            ci = binomtest(rate["count"], rate["total"]).proportion_ci(method="wilson")
            assert rate["interval"] == pytest.approx([ci.low, ci.high], abs=1e-12), metric
    auc = summary["headline"]["auc"]["q_volume"]
    assert auc["n_positive"] + auc["n_negative"] <= 2 * SMALL.sim_pairs
    assert "Hanley-McNeil" in auc["method"]
    agreement = summary["headline"]["confusion"]["agreement"]
    assert agreement["total"] == summary["headline"]["confusion"]["n"]
    page = report.index_md.read_text()
    assert "[95 % Wilson interval]" in page and "ROC AUC of q_volume" in page
    random = _strict_json((report.out_dir / "evaluation" / "random.json").read_text())
    assert len(random["fce"]["interval"]) == 2


def test_nan_poses_are_invalid_pose_and_the_file_is_still_reported(dataset, tmp_path):
    data_dir = tmp_path / "data"
    data_dir.mkdir()
    path = data_dir / "crate_s0.h5"
    path.write_bytes((dataset / "crate_s0.h5").read_bytes())
    with h5py.File(path, "r+") as f:
        X_WG = f["grasps/grasps"][()]
        X_WG[::2] = np.nan  # every other kept pair: some are lifted, some are selected
        f["grasps/grasps"][...] = X_WG
    config = ReportConfig(sim_pairs=6, table_pairs=10, table_sim_pairs=1, html_pairs=0, workers=1)
    report = write_report(data_dir, tmp_path / "report", config, progress=None)
    assert report.errors == []
    (measured,) = report.objects
    invalid = measured.sim_index % 2 == 0
    assert invalid.any() and (~invalid).any()
    np.testing.assert_array_equal(measured.sim_reason[invalid], "invalid_pose")
    assert not measured.sim_gsr[invalid].any() and not measured.sim_fce[invalid].any()
    assert measured.sim_collision[invalid].all()  # not collision-free
    lifted = _strict_json((report.out_dir / "evaluation" / "lifted.json").read_text())
    (row,) = lifted["objects"]
    assert row["failures"]["gsr"]["invalid_pose"] == int(invalid.sum())
    assert lifted["gcr"]["count"] >= int(invalid.sum())
    _strict_json(report.summary.read_text())
    # The agreement leaves the invalid pairs out; the plots treat them as never simulated.
    confusion = report.headline["confusion"]
    assert confusion["invalid"] == int(invalid.sum())
    assert confusion["n"] == len(invalid) - int(invalid.sum())
