"""drake-grasp report on generated-grasps files: scored as `drake-grasp evaluate` scores them."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from drake_grasp.cli import main
from drake_grasp.dataset import read_grasp_file
from drake_grasp.dataset.generated import GeneratedGrasps, write_generated_file
from drake_grasp.objects import load_object
from drake_grasp.pipeline import BuildConfig, LabelConfig, library_jobs, run_jobs
from drake_grasp.reporting import ReportConfig, write_report
from drake_grasp.sampling import SamplingConfig

SEED = 3
# Every generated pair is scored and lifted (6 pairs <= sim_pairs <= table_pairs), so the
# report's numbers are plain `drake-grasp evaluate FILE --seed SEED`'s.
FLAGS = ["--sim-pairs", "6", "--table-pairs", "10", "--table-sim-pairs", "1"]
FLAGS += ["--html-pairs", "0", "--seed", str(SEED), "--workers", "1"]
CONFIG = ReportConfig(
    sim_pairs=6, table_pairs=10, table_sim_pairs=1, html_pairs=0, seed=SEED, workers=1
)
PASSING = 3  # labelled-passing pairs among the generated ones


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    """A small data set file of the bar, and generated files made from its grasps."""
    data_dir = tmp_path_factory.mktemp("data")
    config = BuildConfig(
        grippers=("panda_hand", "panda_hand"),
        sampling=SamplingConfig(num_grasps=30),
        labels=LabelConfig(max_passing=100),
    )
    (result,) = run_jobs(library_jobs(["bar"], [0], data_dir), config)
    assert result.status == "done"
    data = read_grasp_file(data_dir / "bar_s0.h5")
    passing, failing = np.flatnonzero(data.labels), np.flatnonzero(~data.labels)
    far = data.X_WG[failing[:1]].copy()
    far[:, :, 2, 3] += 2.0  # both grippers 2 m above the bar: they close on nothing
    invalid = np.full((1, 2, 4, 4), np.nan)
    pairs = np.concatenate([data.X_WG[passing[:PASSING]], data.X_WG[failing[:1]], far, invalid])
    centroid = load_object("bar", seed=0).mesh.centroid
    inside = data.singles[:2].copy()
    inside[:, :3, 3] = centroid  # the gripper's frame inside the solid bar: in collision
    singles = np.concatenate([data.singles[:6], inside])
    gen_dir = tmp_path_factory.mktemp("generated")
    common = {
        "object_file": "bar",
        "object_seed": 0,
        "category": "bar",
        "gripper_names": ("panda_hand", "panda_hand"),
        "config": {"generator": "test", "seed": 0},
    }
    write_generated_file(
        gen_dir / "gen_pairs.h5",
        GeneratedGrasps(pairs=pairs, pairs_energy=np.arange(len(pairs), dtype=float), **common),
    )
    write_generated_file(gen_dir / "gen_singles.h5", GeneratedGrasps(singles=singles, **common))
    return {
        "dataset": data_dir / "bar_s0.h5",
        "pairs": gen_dir / "gen_pairs.h5",
        "singles": gen_dir / "gen_singles.h5",
        "generated_dir": gen_dir,
    }


@pytest.fixture(scope="module")
def evaluated(files) -> dict[str, dict]:
    """`drake-grasp evaluate GENERATED_DIR --json` with the report's seed (the independent
    path): file name -> its row, and "overall"."""
    argv = ["evaluate", str(files["generated_dir"]), "--json", "--seed", str(SEED)]
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        assert main(argv + ["--workers", "1", "--no-progress"]) == 0
    report = json.loads(stdout.getvalue())
    return {Path(e["file"]).name: e for e in report["objects"]} | {"overall": report}


def _report_json(path: Path, out: Path, capsys) -> dict:
    assert main(["report", str(path), "--out", str(out), *FLAGS, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def _counts(rate: dict) -> tuple:
    return rate["count"], rate["total"]


def test_report_of_a_generated_pairs_file_equals_evaluate(files, evaluated, tmp_path, capsys):
    headline = _report_json(files["pairs"], tmp_path / "report", capsys)
    generated = headline["generated"]
    assert generated["files"] == generated["pair_files"] == 1
    row = evaluated["gen_pairs.h5"]
    for metric in ("fce", "gcr", "gsr"):
        assert _counts(generated["pairs"][metric]) == _counts(row[metric]), metric
    # Hand-derived: the evaluator's FCE agrees with the build's labels on the kept pairs; the
    # far pair closes on nothing and the NaN pair is an invalid pose (counted in GCR).
    assert _counts(row["fce"]) == (PASSING, 6)
    assert row["failures"]["fce"]["empty_grasp"] == 1
    assert row["failures"]["fce"]["invalid_pose"] == 1
    assert row["failures"]["gcr"]["invalid_pose"] == 1
    assert row["failures"]["gsr"]["invalid_pose"] == 1  # never simulated
    assert row["gsr"]["total"] == 6 == generated["pairs_lifted"]
    # The written evaluation JSON is evaluate's row (same schema, same per-metric counts).
    written = json.loads((tmp_path / "report" / "evaluation" / "generated.json").read_text())
    (entry,) = written["objects"]
    for metric in ("fce", "gcr", "gsr"):
        assert _counts(entry[metric]) == _counts(row[metric]), metric
        assert entry["failures"][metric] == row["failures"][metric], metric
    # No label-dependent section, and the page says why.
    page = (tmp_path / "report" / "index.md").read_text()
    assert "Absent: Table 4.3" in page and "no file of this report has labels" in page
    assert "## Generated grasps" in page and "| bar (gen_pairs.h5) | 6 |" in page
    assert not (tmp_path / "report" / "tables" / "table_4_3.md").exists()
    assert not (tmp_path / "report" / "plots").exists()
    assert headline["objects"] == 0 and headline["confusion"]["n"] == 0
    assert (tmp_path / "report" / "pictures" / "generated_gen_pairs.png").is_file()


def test_report_of_a_singles_only_file_gives_evaluates_single_arm_metrics(
    files, evaluated, tmp_path, capsys
):
    headline = _report_json(files["singles"], tmp_path / "report", capsys)
    generated = headline["generated"]
    assert generated["single_arm_files"] == 1 and "pairs" not in generated
    # Hand-derived: the two singles moved into the solid bar collide, the build's do not.
    row = evaluated["gen_singles.h5"]
    assert _counts(generated["singles"]["gcr"]) == _counts(row["gcr"]) == (2, 8)
    assert generated["pairs_lifted"] == 0
    written = json.loads(
        (tmp_path / "report" / "evaluation" / "generated_singles.json").read_text()
    )
    (entry,) = written["objects"]
    for metric in ("fce", "gsr"):  # not applicable, with evaluate's reason
        assert entry[metric]["value"] is None and "single-arm" in entry[metric]["note"]
    page = (tmp_path / "report" / "index.md").read_text()
    assert "Generated single-arm grasps" in page and "Absent: Table 4.3" in page


def test_mixed_folder_keeps_label_sections_for_the_data_set_files(files, evaluated, tmp_path):
    folder = tmp_path / "mixed"
    folder.mkdir()
    for key in ("dataset", "pairs", "singles"):
        shutil.copy(files[key], folder / files[key].name)
    report = write_report(folder, tmp_path / "report", CONFIG, progress=None)
    assert report.errors == []
    assert [m.name for m in report.objects] == ["bar_s0"]
    assert sorted(Path(m.file).name for m in report.generated) == [
        "gen_pairs.h5",
        "gen_singles.h5",
    ]
    # The label sections are made from the data set file alone: its lifted kept pairs.
    summary = json.loads(report.summary.read_text())
    assert summary["plots"]["confusion"]["n"] == CONFIG.sim_pairs
    assert (report.out_dir / "tables" / "table_4_3.md").is_file()
    page = report.index_md.read_text()
    assert "cover the 1 data set files only, not the 2 generated-grasps files" in page
    # The generated files' numbers are evaluate's on the folder of generated files.
    for kind in ("generated", "generated_singles"):
        for entry in summary["generated"][kind]["objects"]:
            expected = evaluated[Path(entry["file"]).name]
            for metric in ("fce", "gcr", "gsr"):
                assert entry[metric]["count"] == expected[metric]["count"], (kind, metric)
                assert entry[metric]["total"] == expected[metric]["total"], (kind, metric)
    # A rerun reads every file's measurements back.
    again = write_report(folder, tmp_path / "report", CONFIG, progress=None)
    log = [json.loads(x) for x in (report.out_dir / "report_log.jsonl").read_text().splitlines()]
    assert [e["status"] for e in log[3:]] == ["cached"] * 3
    assert again.headline["generated"] == report.headline["generated"]


def test_subsets_are_the_ones_evaluate_limit_scores(files, tmp_path, capsys):
    """With fewer pairs scored and lifted than the file holds, each number is the one of
    `drake-grasp evaluate FILE --limit K --subset random --seed SEED` for its metrics."""
    argv = ["report", str(files["pairs"]), "--out", str(tmp_path / "r"), "--json"]
    argv += ["--sim-pairs", "3", "--table-pairs", "5", "--seed", str(SEED), "--workers", "1"]
    assert main(argv + ["--html-pairs", "0"]) == 0
    generated = json.loads(capsys.readouterr().out)["generated"]["pairs"]
    expected = {}
    for metrics, limit in (("fce,gcr", 5), ("gsr", 3)):
        argv = ["evaluate", str(files["pairs"]), "--json", "--metrics", metrics, "--limit"]
        argv += [str(limit), "--subset", "random", "--seed", str(SEED), "--workers", "1"]
        assert main(argv + ["--no-progress"]) == 0
        evaluated = json.loads(capsys.readouterr().out)
        expected |= {m: _counts(evaluated[m]) for m in metrics.split(",")}
    assert {m: _counts(generated[m]) for m in expected} == expected
    assert expected["fce"][1] == 5 and expected["gsr"][1] == 3


def test_a_generated_file_that_cannot_be_scored_is_listed(files, tmp_path, capsys):
    folder = tmp_path / "data"
    folder.mkdir()
    shutil.copy(files["singles"], folder / "gen_singles.h5")
    write_generated_file(
        folder / "lost.h5",
        GeneratedGrasps(
            object_file=str(tmp_path / "missing.obj"),
            category="mesh",
            gripper_names=("panda_hand", "panda_hand"),
            singles=np.eye(4)[None],
        ),
    )
    out = tmp_path / "report"
    assert main(["report", str(folder), "--out", str(out), *FLAGS, "--quiet"]) == 1
    summary = json.loads((out / "summary.json").read_text())
    assert [Path(e["file"]).name for e in summary["errors"]] == ["lost.h5"]
    assert "missing.obj" in summary["errors"][0]["error"]
    assert len(summary["generated"]["generated_singles"]["objects"]) == 1
    assert "lost.h5" in (out / "index.md").read_text()
