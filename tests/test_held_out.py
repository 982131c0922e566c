"""The held-out experiments' package code: cached records, pooling, rows, pages, command lines.

The committed pages under analysis/ were made by the scripts before their code moved into the
package; rebuilding their rows and tables from the committed evaluation records with the moved
code must give the committed files byte for byte.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from drake_grasp.dataset import read_grasp_file
from drake_grasp.dataset.generated import GeneratedGrasps, write_generated_file
from drake_grasp.evaluation import held_out
from drake_grasp.evaluation.cache_keys import changed_parts, file_digest, read_cached
from drake_grasp.evaluation.held_out import (
    SPLITS,
    earlier_record,
    evaluation_key,
    evaluation_record,
    held_out_files,
    pairs_formed,
    pooled,
    pooled_rates,
    write_baselines,
    write_rows,
)
from drake_grasp.evaluation.metrics import Rate
from drake_grasp.reporting.command_lines import analysis_folder, command_line, shown_path
from drake_grasp.reporting.held_out_pages import cgdf_page, dual_arm_page
from drake_grasp.reporting.table_format import rate_text
from drake_grasp.reporting.tables import table_3_1, table_4_2

ROOT = Path(__file__).resolve().parent.parent
CGDF = ROOT / "analysis" / "cgdf_held_out"
DUAL_ARM = ROOT / "analysis" / "dual_arm_held_out"
TABLE_4_2 = ROOT / "analysis" / "table_4_2"


def record(obj: str, counts: dict[str, tuple[int, int] | None], pairs: int = 20) -> dict:
    """A record as ``evaluation_record`` writes it; None: the metric was not computed."""
    rates = {}
    for metric, rate in counts.items():
        r = Rate.missing("not asked") if rate is None else Rate(*rate)
        rates[metric] = r.to_dict() | {"computed": r.computed}
    return {"key": {}, "object": obj, "method": "m", "rates": rates, "failures": {}, "pairs": pairs}


def committed_records(rows: Path, evaluations: list[Path], extra=()) -> dict:
    """(split, method) -> the committed records of the split's objects, in the scripts' order
    (the held-out data set files sorted by name: the stems CGDF-farthest's row lists)."""
    splits = [s for s in SPLITS if (rows / s).is_dir()]
    stems = {
        s: json.loads((CGDF / "rows" / s / "cgdf_farthest.json").read_text())["objects"]
        for s in splits
    }
    records = {}
    for split in splits:
        for method in [p.stem for p in sorted((rows / split).glob("*.json"))] + list(extra):
            folder = next(e / method for e in evaluations if (e / method).is_dir())
            records[split, method] = [
                json.loads((folder / f"{stem}.json").read_text()) for stem in stems[split]
            ]
    return records


def assert_same_files(made: Path, committed: Path, pattern: str) -> int:
    """Every file ``pattern`` finds under ``made`` equals the committed one; returns the count."""
    found = sorted(made.glob(pattern))
    for path in found:
        assert path.read_bytes() == (committed / path.relative_to(made)).read_bytes(), path
    return len(found)


def test_cgdf_rows_and_table_3_1_from_the_committed_records_are_byte_identical(tmp_path):
    records = committed_records(
        CGDF / "rows", [CGDF / "evaluations"], ("cgdf_chamfer", "se3dif_chamfer")
    )
    rows = write_rows(records, tmp_path / "rows")
    page = cgdf_page(records, rows, tmp_path, budget="B", command="C", asked=20, root=ROOT)
    # Issue 25's item 4: the held-out instances of seed 100 (12 objects), one split.
    assert assert_same_files(tmp_path, CGDF, "rows/*/*.json") == 13
    assert assert_same_files(tmp_path, CGDF, "table_3_1_*") == 2
    # The page embeds each table as built, not a second copy of its own.
    assert (tmp_path / "table_3_1_held_out_instances.md").read_text() in page
    # Table 3.2 and the formed pairs, as the script wrote them.
    assert "| w/o PD | SE (%) ↑ | 91.3 (701/768) | 27.6 (212/768) (filter) | 3.3x |" in page
    assert "CGDF 152/240 and 240/240" in page and "antipodal random 240/240;" in page
    assert "CGDF, checked by Drake 204/240" in page
    # SE(3)-DiF and VCGS retrained on 2026-12-25 (issue 25's item 4, the baselines).
    assert "VCGS 196/240 and 240/240; VCGS, checked by Drake 240/240;" in page
    assert "SE(3)-DiF 155/240 and 234/240; SE(3)-DiF, checked by Drake 176/240;" in page
    assert "| w/o Conv | CD (mm) ↓ | 17.2 | 41.2 | 2.4x (mean over the 4 objects" in page


def test_dual_arm_rows_and_tables_5_from_the_committed_records_are_byte_identical(tmp_path):
    records = committed_records(DUAL_ARM / "rows", [DUAL_ARM / "evaluations", CGDF / "evaluations"])
    rows = write_rows(records, tmp_path / "rows")
    page = dual_arm_page(records, rows, tmp_path, budgets=["B"], command="C", asked=20, root=ROOT)
    assert assert_same_files(tmp_path, DUAL_ARM, "rows/*/*.json") == 11
    assert assert_same_files(tmp_path, DUAL_ARM, "table_5_*") == 4
    for path in tmp_path.glob("table_5_*.md"):
        assert path.read_text() in page
    assert "DAGDiff 240/240; DAGDiff, checked by Drake 206/240; CGDF-farthest 152/240" in page
    assert "w/o FC head, checked by Drake 214/240" in page
    assert "VCGS-farthest 196/240; VCGS-farthest, checked by Drake 240/240;" in page


def test_committed_pages_embed_the_committed_tables():
    for folder, pattern in ((CGDF, "table_3_1_*.md"), (DUAL_ARM, "table_5_*.md")):
        page = (folder / "README.md").read_text()
        tables = sorted(folder.glob(pattern))
        assert tables and all(path.read_text() in page for path in tables)
        assert "/work/" not in page


def test_table_4_2_from_the_committed_records_is_the_committed_pages_table():
    page = (TABLE_4_2 / "README.md").read_text()
    names = {"pointnetgpd": "Dual-PointNetGPD", "cgdf-classifier": "CGDF-Classifier"}
    columns = {"ours": "our labels (SOCP)", "da2": "DA2 labels"}
    splits = [s for s in SPLITS if (TABLE_4_2 / "evaluations" / s).is_dir()]
    assert splits
    for split in splits:
        by_model: dict[str, dict] = {}
        for folder in sorted((TABLE_4_2 / "evaluations" / split).iterdir()):
            records = [json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))]
            evaluation = pooled_rates(records, ("fce", "gsr")) | {"objects": len(records)}
            if folder.name == "random":
                fce, gsr = (pooled(records, m) for m in ("fce", "gsr"))
                line = (
                    f"FCE {rate_text(fce.value, fce.count, fce.total)}, "
                    f"GSR {rate_text(gsr.value, gsr.count, gsr.total)}."
                )
                assert line in page
                continue
            learner, labels, _ = folder.name.split("_", 2)
            by_model.setdefault(names[learner], {})[columns[labels]] = evaluation
        ordered = {name: by_model[name] for name in names.values()}
        ordered = {n: {c: ordered[n][c] for c in columns.values()} for n in ordered}
        assert table_4_2(ordered).to_markdown() in page


def test_pooled_counts_the_objects_where_a_metric_was_computed():
    records = [
        record("a", {"fce": (3, 10), "tg": None}, pairs=10),
        record("b", {"fce": (1, 5), "tg": (2, 4)}, pairs=5),
    ]
    assert (pooled(records, "fce").count, pooled(records, "fce").total) == (4, 15)
    assert (pooled(records, "tg").count, pooled(records, "tg").total) == (2, 4)
    assert pooled(records[:1], "tg").value is None
    assert pooled_rates(records, ["fce"])["fce"]["value"] == pytest.approx(4 / 15)
    assert pairs_formed(records, 20) == "15/40"
    assert rate_text(4 / 15, 4, 15) == "26.7 (4/15)" and rate_text(None, 0, 0) == "-"


def test_write_rows_skips_records_without_rates(tmp_path):
    records = {
        ("held_out_instances", "cgdf_farthest"): [
            record("a", {m: (1, 2) for m in ["fce", "gcr", "gsr", "tg"]})
        ],
        ("held_out_instances", "cgdf_chamfer"): [{"object": "a", "chamfer_m": 0.01}],
    }
    rows = write_rows(records, tmp_path)
    assert list(rows) == [("held_out_instances", "cgdf_farthest")]
    row = json.loads(rows["held_out_instances", "cgdf_farthest"].read_text())
    assert row["fce"]["count"] == 1 and row["objects"] == ["a"] and row["method"] == "cgdf_farthest"


class FakeRow:
    """What ``evaluate_file`` returns, as far as a record reads it."""

    def __init__(self, passed: int):
        self.name = "bucket"
        self.rates = {"fce": Rate(passed, 4), "gsr": Rate.missing("no lift")}
        self.failures = {"fce": {"object_collision": 4 - passed}}
        self.pairs_in_file = 4


def test_evaluation_record_is_computed_once_per_key(tmp_path, monkeypatch):
    calls = []

    def evaluate_file(path, **options):
        calls.append(options)
        return FakeRow(passed=len(calls))

    monkeypatch.setattr(held_out, "evaluate_file", evaluate_file)
    cache = tmp_path / "m" / "bucket.json"
    options = {"metrics": ("fce", "gsr"), "seed": 0, "workers": 1}
    first = evaluation_record("m", tmp_path / "g.h5", cache, {"version": 1, "a": "x"}, **options)
    again = evaluation_record("m", tmp_path / "g.h5", cache, {"version": 1, "a": "x"}, **options)
    assert first == again and len(calls) == 1
    assert first["rates"]["fce"]["count"] == 1 and first["rates"]["gsr"]["computed"] is False
    assert first["pairs"] == 4 and first["method"] == "m"
    other = evaluation_record("m", tmp_path / "g.h5", cache, {"version": 1, "a": "y"}, **options)
    assert len(calls) == 2 and other["rates"]["fce"]["count"] == 2
    assert json.loads(cache.read_text())["key"] == {"version": 1, "a": "y"}


def test_table_3_1_of_other_metrics_names_them_in_its_caption(tmp_path):
    rate = {"value": 0.5, "count": 1, "total": 2}
    evaluation = {m: rate for m in ("fce", "gcr", "gsr", "tg")}
    table = table_3_1({"A": evaluation}, {"A": evaluation}, metrics=("gcr",), title="T")
    text = table.to_markdown()
    assert text.startswith("**T.** GCR of each method") and "GCR (%) ↓" in text
    assert "FC (%)" not in text
    assert (
        table_3_1({"A": evaluation}, {})
        .to_markdown()
        .startswith("**Table 3.1.** FC, GSR and TG of each method")
    )


def test_command_line_names_paths_outside_the_repository(tmp_path):
    inside = ROOT / "learning" / "checkpoints" / "cgdf_small.pt"
    argv = ["--data", str(tmp_path), "--ckpt", str(tmp_path / "a.pt"), str(tmp_path / "b.pt")]
    argv += ["--vcgs-ckpt", str(inside), "--out", "name with space", f"--files={tmp_path}"]
    argv += ["--protocol", f"shake={tmp_path / 'p.yaml'}"]
    command = command_line("python x.py", argv, root=ROOT, described={"DATA": "the data"})
    assert command.text == (
        "python x.py --data $DATA --ckpt $CKPT_1 $CKPT_2 --vcgs-ckpt "
        "learning/checkpoints/cgdf_small.pt --out 'name with space' --files=$FILES "
        "--protocol shake=$PROTOCOL"
    )
    assert command.variables["DATA"] == "the data" and list(command.variables)[1:3] == [
        "CKPT_1",
        "CKPT_2",
    ]
    assert command.shown[str(tmp_path / "b.pt")] == "$CKPT_2"
    assert command.variables_line() == (
        "Paths outside the repository: `$DATA`: the data; `$CKPT_1`, `$CKPT_2`, `$FILES`, "
        "`$PROTOCOL`: a path "
        "outside the repository."
    )
    assert command_line("python x.py", ["--k", "3"], root=ROOT).variables_line() == ""
    assert shown_path(inside, ROOT) == "learning/checkpoints/cgdf_small.pt"
    assert analysis_folder("name", ROOT) == ROOT / "analysis" / "name"
    assert analysis_folder(tmp_path, ROOT) == tmp_path


def _script(name: str):
    """An analysis script as a module (they are run as files, not imported by each other)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, ROOT / "analysis" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def held_out_data(tmp_path_factory) -> Path:
    """One held-out instance and one held-out category, small builds."""
    from drake_grasp.cli import main as cli

    data = tmp_path_factory.mktemp("held_out_data")
    for split, name, seed in (
        ("held_out_instances", "bar", "100"),
        ("held_out_categories", "chair", "0"),
    ):
        argv = ["build", "--objects", name, "--object-seeds", seed, "--singles", "20"]
        argv += [
            "--max-passing",
            "10",
            "--out",
            str(data / split),
            "--workers",
            "1",
            "--no-progress",
        ]
        assert cli(argv) == 0
    return data


def test_held_out_scripts_end_to_end_and_a_rerun_reads_every_record_back(held_out_data, tmp_path):
    pytest.importorskip("torch")
    cgdf, dual = tmp_path / "cgdf", tmp_path / "dual"
    argv = ["--data", str(held_out_data), "--out", str(cgdf), "--pairs", "2", "--workers", "1"]
    argv += ["--methods", "antipodal_random", "antipodal_farthest"]
    assert _script("cgdf_held_out").main(argv) == 0
    page = (cgdf / "README.md").read_text()
    assert all(p.read_text() in page for p in cgdf.glob("table_3_1_*.md"))
    assert "--data $DATA --out $OUT" in page and str(tmp_path) not in page.split("## ")[0]
    records = sorted(cgdf.glob("evaluations/*/*.json"))
    assert [p.relative_to(cgdf).as_posix() for p in records] == [
        f"evaluations/{m}/{o}.json"
        for m in ("antipodal_farthest", "antipodal_random")
        for o in ("bar_s100", "chair_s0")
    ]
    made = {p: p.read_bytes() for p in [*cgdf.glob("rows/*/*.json"), *cgdf.glob("table_*")]}
    stamps = {p: p.stat().st_mtime_ns for p in records}
    assert _script("cgdf_held_out").main(argv) == 0
    assert {p: p.read_bytes() for p in made} == made
    assert {p: p.stat().st_mtime_ns for p in records} == stamps  # read back, not evaluated
    # A run of one method keeps the other's rows on the page: its records are read back.
    assert _script("cgdf_held_out").main(argv[:-1]) == 0
    assert {p: p.read_bytes() for p in made} == made
    assert "antipodal farthest" in (cgdf / "table_3_1_held_out_instances.md").read_text()
    assert (
        "earlier runs (`analysis/README.md` gives their commands): antipodal_farthest."
        in (cgdf / "README.md").read_text()
    )
    # Tables 5.1: the baselines read from cgdf_held_out's cache, the oracle evaluated here.
    argv = ["--data", str(held_out_data), "--out", str(dual), "--cgdf-results", str(cgdf)]
    argv += ["--pairs", "2", "--workers", "1", "--methods", "antipodal_random", "fc_selected"]
    assert _script("dual_arm_held_out").main(argv) == 0
    assert sorted(p.parent.name for p in dual.glob("evaluations/*/*.json")) == ["fc_selected"] * 2
    page = (dual / "README.md").read_text()
    table = (dual / "table_5_1_held_out_instances.md").read_text()
    assert table in page and "| antipodal random |" in table and "(oracle) |" in table
    assert {p: p.stat().st_mtime_ns for p in records} == stamps


def test_earlier_record_reads_a_cached_record_and_refuses_another_methods(tmp_path):
    data_file = tmp_path / "data" / "bar_s100.h5"
    assert earlier_record(tmp_path, "cgdf_farthest", data_file) is None
    folder = tmp_path / "cgdf_farthest"
    folder.mkdir()
    cached = record("bar_s100", {"fce": (3, 19)}) | {"method": "cgdf_farthest"}
    (folder / "bar_s100.json").write_text(json.dumps(cached))
    assert earlier_record(tmp_path, "cgdf_farthest", data_file) == cached
    (folder / "bar_s100.json").write_text(json.dumps(cached | {"method": "vcgs_farthest"}))
    with pytest.raises(ValueError, match="holds a record of 'vcgs_farthest', not of 'cgdf_"):
        earlier_record(tmp_path, "cgdf_farthest", data_file)


def _generated(path: Path, *, seed: int = 100, shift: float = 0.0, **config) -> Path:
    """A generated file of three pairs on the library bar (``shift``: m added to one pose)."""
    X_WG = np.tile(np.eye(4), (3, 2, 1, 1))
    X_WG[:, 1, 0, 3] = 0.3
    X_WG[0, 0, 2, 3] += shift
    grasps = GeneratedGrasps(
        object_file="bar",
        object_seed=seed,
        category="bar",
        gripper_names=("panda_hand", "panda_hand"),
        pairs=X_WG,
        config=config,
    )
    return write_generated_file(path, grasps)


def test_evaluation_key_reads_the_poses_and_the_object_not_the_files_bytes(tmp_path):
    regions = [np.zeros((4, 3))]
    here = _generated(tmp_path / "a.h5", checkpoint="/here/c.pt", checkpoint_sha256="aa")
    there = _generated(tmp_path / "b.h5", checkpoint="/there/c.pt", checkpoint_sha256="bb")
    assert file_digest(here) != file_digest(there)
    key = evaluation_key(here, regions, seed=0)
    assert evaluation_key(there, regions, seed=0) == key
    moved = evaluation_key(_generated(tmp_path / "c.h5", shift=1e-6), regions, seed=0)
    assert changed_parts(key, moved) == ["grasps"]
    other = evaluation_key(_generated(tmp_path / "d.h5", seed=101), regions, seed=0)
    assert changed_parts(key, other) == ["mesh", "mass_properties"]
    assert changed_parts(key, evaluation_key(here, regions, seed=1)) == ["seed"]
    # A record of the former key (the file's sha256) is a miss that says why.
    record = tmp_path / "old.json"
    record.write_text(json.dumps({"key": {"version": 1, "file": file_digest(here)}}))
    assert read_cached(record, key).reason == "cached with key version 1, now 2"


def test_baselines_of_a_data_folder_moved_elsewhere_read_their_records_back(
    held_out_data, tmp_path, monkeypatch
):
    calls = []

    def evaluate_file(path, **options):
        calls.append(path)
        return FakeRow(passed=1)

    monkeypatch.setattr(held_out, "evaluate_file", evaluate_file)
    moved = shutil.copytree(held_out_data, tmp_path / "moved")
    regions, options = [np.zeros((4, 3))], {"metrics": ("fce", "gsr"), "seed": 0, "workers": 1}
    for split, path in held_out_files(held_out_data):
        there = moved / split / path.name
        made = write_baselines(read_grasp_file(path), tmp_path / "here", pairs=3, seed=0)
        again = write_baselines(read_grasp_file(there), tmp_path / "there", pairs=3, seed=0)
        assert sorted(made) == sorted(again) == ["antipodal_farthest", "antipodal_random"]
        for method, file in made.items():
            # The files name their data set file's path; the key does not read it.
            assert file_digest(file) != file_digest(again[method])
            cache = tmp_path / "evaluations" / method / f"{path.stem}.json"
            key = evaluation_key(file, regions, seed=0)
            first = evaluation_record(method, file, cache, key, **options)
            key = evaluation_key(again[method], regions, seed=0)
            assert read_cached(cache, key).hit
            assert evaluation_record(method, again[method], cache, key, **options) == first
    assert len(calls) == 4  # each (object, method) evaluated once, from the first folder


def test_label_disagreement_table_is_the_committed_pages():
    from drake_grasp.evaluation.held_out import label_disagreement
    from drake_grasp.reporting.tables import label_disagreement_markdown

    page = (TABLE_4_2 / "README.md").read_text()
    # The counts on the committed page (the held-out instances of seed 100), as label arrays.
    both_pass, ours_only, da2_only, both_fail = 5866, 72, 5825, 237
    ours = np.repeat([True, True, False, False], [both_pass, ours_only, da2_only, both_fail])
    da2 = np.repeat([True, False, True, False], [both_pass, ours_only, da2_only, both_fail])
    counts = label_disagreement(ours, da2)
    assert counts["n"] == 12000 and counts["ours_fail_da2_pass"] == da2_only
    text = label_disagreement_markdown(counts)
    assert text in page and text.endswith(
        "The labels disagree on 5897 of 12000 candidate pairs (49.1%)."
    )


def test_held_out_files_keep_the_splits_and_names_asked_in_the_splits_order(tmp_path):
    for split in SPLITS:
        (tmp_path / split).mkdir()
        for stem in ("bar_s100", "bar_s101", "chair_s0"):
            (tmp_path / split / f"{stem}.h5").touch()
    every = held_out_files(tmp_path)
    assert [s for s, _ in every] == [SPLITS[0]] * 3 + [SPLITS[1]] * 3
    one = held_out_files(tmp_path, splits=[SPLITS[1], SPLITS[0]], pattern="*_s100.h5")
    assert [(s, p.name) for s, p in one] == [(s, "bar_s100.h5") for s in SPLITS]
    with pytest.raises(ValueError, match="unknown held-out splits"):
        held_out_files(tmp_path, splits=["train"])
