"""``drake-grasp evaluate``: FCE, GCR, GSR and TG recomputed on our files and published layouts."""

from __future__ import annotations

import json
import shutil

import h5py
import numpy as np
import pytest

import drake_grasp as dg
from drake_grasp.cli import main
from drake_grasp.dataset import read_grasp_file
from drake_grasp.evaluation import (
    evaluate_file,
    evaluate_path,
    parse_region_points,
    report_to_json,
    select_pairs,
    target_distances,
)
from drake_grasp.objects import export_object
from drake_grasp.poses import grasp_centers
from drake_grasp.simulation import REASONS as LIFT_REASONS
from drake_grasp.stability import force_closure


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A tiny data set of our own: the library bar with two dimension seeds (about 10 s)."""
    out = tmp_path_factory.mktemp("built")
    argv = ["build", "--objects", "bar", "--object-seeds", "0", "1", "--singles", "40"]
    argv += ["--max-passing", "20", "--out", str(out), "--workers", "1", "--no-progress"]
    assert main(argv) == 0
    return out


@pytest.fixture(scope="module")
def published(built, tmp_path_factory):
    """The bar's pairs in DG16M, DA2 and ACRONYM layouts, plus three edge pairs.

    Pairs: four of our file's pairs, one with the left gripper 1 m away (closes on nothing), one
    with the left gripper's frame origin (its palm) at the object's centre of mass (collides),
    one whose right pose is not a rigid transform.
    """
    out = tmp_path_factory.mktemp("published")
    ours = read_grasp_file(built / "bar_s0.h5")
    obj = dg.load_object("bar", seed=0)
    export_object(obj, out / "bar.obj")
    X_WG = ours.X_WG[:4].copy()
    empty = X_WG[0].copy()
    empty[0, :3, 3] += np.array([1.0, 1.0, 1.0])
    colliding = X_WG[0].copy()
    colliding[0, :3, 3] = obj.com
    invalid = X_WG[1].copy()
    invalid[1, :3, :3] *= 1.1  # not a rotation: fails every metric as "invalid_pose"
    X_WG = np.concatenate([X_WG, empty[None], colliding[None], invalid[None]])
    n = len(X_WG)
    with h5py.File(out / "dg16m.h5", "w") as f:
        f["grasps/grasps"] = X_WG
        f["grasps/contact_points"] = np.zeros((n, 4, 3))
        f["grasps/contact_forces"] = np.zeros((n, 4, 3))
        f["grasps/loss_values"] = np.zeros(n)
        f["grasps/fc_passing_indices"] = np.array([0])
        f["grasps/fc_failed_indices"] = np.arange(1, n)
        f["object/file"] = "meshes/not_here/bar.obj"
        f["object/scale"] = 1.0
        f["object/mass"] = 6.0
        f["object/com"] = obj.com
    with h5py.File(out / "da2.h5", "w") as f:
        f["grasps/transforms"] = X_WG
        f["grasps/qualities/Force_closure"] = np.ones((n, 1))
        f["object/file"] = "bar.obj"  # next to the grasp file
        f["object/scale"] = 1.0
    with h5py.File(out / "acronym.h5", "w") as f:
        f["grasps/transforms"] = X_WG[:, 0]
        f["grasps/qualities/flex/object_in_gripper"] = np.ones(n)
        f["object/file"] = "bar.obj"
        f["object/scale"] = 1.0
        f["object/mass"] = 1.0
    return out, obj, X_WG


def test_fce_and_gcr_equal_the_recomputed_contacts_and_the_build_labels(built):
    row = evaluate_file(built / "bar_s0.h5", metrics=("fce", "gcr"))
    data = read_grasp_file(built / "bar_s0.h5")
    assert row.name == "bar_s0" and row.preset == "physical"
    assert row.grippers == ("panda_hand", "panda_hand")
    scene = dg.GraspScene(dg.load_object("bar", seed=0), row.grippers)
    c = scene.contacts(data.X_WG)
    ok = c.graspable
    fc = force_closure(
        c.points[ok], c.normals[ok], scene.obj, preset="physical", grippers=scene.grippers
    )
    assert row.rates["fce"].count == int(fc.stable.sum()) and row.rates["fce"].total == len(data)
    collided = c.object_collision.any(axis=1) | c.gripper_collision
    assert row.rates["gcr"].count == int(collided.sum())
    # The build labelled the same poses with the same rules: the recomputed FCE agrees.
    np.testing.assert_array_equal(row.outcomes.fce, data.labels)
    assert sum(row.failures["fce"].values()) == len(data) - row.rates["fce"].count
    assert row.rates["gsr"].value is None and row.rates["tg"].value is None


def test_cli_json_of_a_folder_has_rows_and_pooled_counts(built, capsys):
    assert main(["evaluate", str(built), "--metrics", "fce,gcr", "--limit", "30", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert {"fce", "gcr", "gsr", "tg", "objects", "errors", "pairs"} <= set(report)
    assert [row["object"] for row in report["objects"]] == ["bar_s0", "bar_s1"]
    for metric in ("fce", "gcr"):
        rows = [row[metric] for row in report["objects"]]
        assert all(r["total"] == 30 for r in rows)
        assert report[metric]["count"] == sum(r["count"] for r in rows)
        assert report[metric]["total"] == 60 == report["pairs"]
        assert report[metric]["value"] == pytest.approx(report[metric]["count"] / 60)
    assert report["gsr"]["value"] is None and "not requested" in report["gsr"]["note"]
    assert main(["evaluate", str(built), "--metrics", "fce,gcr", "--limit", "30"]) == 0
    table = capsys.readouterr().out
    assert "| bar_s0 |" in table and "| bar_s1 |" in table and "**overall**" in table


def test_dg16m_file_with_mesh_gives_reasons_and_gsr(published):
    folder, _, X_WG = published
    report = evaluate_path(
        folder / "dg16m.h5",
        mesh=folder / "bar.obj",
        grippers=("panda_hand", "panda_hand"),
        metrics=("fce", "gcr", "gsr"),
        workers=1,
    )
    row = report.files[0]
    assert row.format == "dg16m" and row.preset == "dg16m"
    assert row.outcomes.fce_reason[4] == "empty_grasp"
    assert row.outcomes.fce_reason[5] == "object_collision"
    assert row.outcomes.collision[5] and not row.outcomes.collision[4]
    assert row.outcomes.gsr_reason[5] == "initial_penetration"
    assert row.outcomes.fce_reason[6] == row.outcomes.gsr_reason[6] == "invalid_pose"
    assert not row.outcomes.gsr[4] and not row.outcomes.gsr[5]
    assert set(row.outcomes.gsr_reason) <= {"pass", "invalid_pose", *LIFT_REASONS}
    assert (
        row.rates["gsr"].total
        == len(X_WG)
        == row.rates["gsr"].count + sum(row.failures["gsr"].values())
    )
    assert report_to_json(report)["gsr"]["count"] == row.rates["gsr"].count
    json.dumps(report_to_json(report, per_pair=True))  # serialisable


def test_missing_mesh_is_named_with_the_fix(published, capsys):
    folder, _, _ = published
    with pytest.raises(FileNotFoundError, match=r"dg16m\.h5.*not_here/bar\.obj.*--mesh"):
        evaluate_file(folder / "dg16m.h5", metrics=("gcr",))
    assert main(["evaluate", str(folder / "dg16m.h5"), "--metrics", "gcr"]) == 2
    assert "--mesh" in capsys.readouterr().err


def test_bad_and_missing_files_give_clear_errors(tmp_path, capsys):
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5")
    assert main(["evaluate", str(junk)]) == 2
    assert "junk.h5" in capsys.readouterr().err
    assert main(["evaluate", str(tmp_path / "missing.h5")]) == 2
    assert "missing.h5" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown metrics"):
        evaluate_file(junk, metrics=("xyz",))


def test_a_bad_file_in_a_folder_is_listed_and_the_rest_evaluated(built, tmp_path, capsys):
    shutil.copy(built / "bar_s0.h5", tmp_path / "a.h5")
    (tmp_path / "b.h5").write_bytes(b"not hdf5")
    code = main(["evaluate", str(tmp_path), "--metrics", "gcr", "--limit", "5", "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 1 and len(report["objects"]) == 1
    assert report["errors"][0]["file"].endswith("b.h5")


def test_da2_defaults_and_acronym_single_arm(published):
    folder, _, X_WG = published
    da2 = evaluate_file(folder / "da2.h5", metrics=("gcr",))  # mesh found next to the file
    assert da2.grippers == ("robotiq_2f85", "robotiq_2f85") and da2.preset == "dg16m"
    assert da2.rates["gcr"].total == len(X_WG)
    acronym = evaluate_file(
        folder / "acronym.h5", target_regions=[np.zeros((1, 3))], metrics=("fce", "gcr", "tg")
    )
    assert acronym.grippers[0] == "panda_hand"
    assert acronym.rates["fce"].value is None and "single-arm" in acronym.rates["fce"].note
    assert acronym.rates["gcr"].total == len(X_WG) and acronym.outcomes.collision[5]
    assert acronym.rates["tg"].total == len(X_WG)


def test_target_grasp_rate_uses_the_fingertip_centres(built, tmp_path, capsys):
    data = read_grasp_file(built / "bar_s0.h5")
    tcp = dg.load_gripper("panda_hand").tcp_offset
    p_WT = grasp_centers(data.X_WG[:10], (tcp, tcp))
    np.testing.assert_allclose(
        p_WT[:, 0], data.X_WG[:10, 0, :3, 3] + tcp * data.X_WG[:10, 0, :3, 2]
    )
    left, right = p_WT[0, 0] + [0.05, 0, 0], p_WT[0, 1]
    right_file = tmp_path / "right.npy"
    np.save(right_file, right[None])
    regions = [
        parse_region_points(",".join(map(str, left))),
        parse_region_points(str(right_file)),
    ]
    row = evaluate_file(built / "bar_s0.h5", metrics=("tg",), target_regions=regions, limit=10)
    assert row.outcomes.tg[0]  # 5 cm and 0 cm from the regions: within 6 cm
    np.testing.assert_allclose(row.outcomes.tg_distance[0], [0.05, 0.0], atol=1e-9)
    swapped = target_distances(p_WT[:1, ::-1], regions)  # arms matched in either order
    np.testing.assert_allclose(np.sort(swapped[0]), [0.0, 0.05], atol=1e-9)
    expected = np.all(target_distances(p_WT, regions) <= 0.06, axis=1)
    assert row.rates["tg"].count == int(expected.sum())
    with pytest.raises(ValueError, match="x,y,z"):
        parse_region_points("1,2")
    argv = ["evaluate", str(built / "bar_s0.h5"), "--metrics", "tg", "--limit", "10", "--json"]
    argv += ["--target-region", ",".join(map(str, left)), "--target-region", str(right_file)]
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["tg"]["count"] == row.rates["tg"].count


def test_limit_selects_the_first_or_a_seeded_subset():
    np.testing.assert_array_equal(select_pairs(10, 3), [0, 1, 2])
    a = select_pairs(100, 5, subset="random", seed=4)
    np.testing.assert_array_equal(a, select_pairs(100, 5, subset="random", seed=4))
    assert len(set(a)) == 5 and np.all(np.diff(a) > 0)
    np.testing.assert_array_equal(select_pairs(4, 10), np.arange(4))


def test_simulate_command_reads_a_grasp_file_and_its_object(built, tmp_path, capsys):
    # The object and grippers come from the file; a heavier object on the same pair drops.
    path = built / "bar_s0.h5"
    html = tmp_path / "pair.html"
    assert main(["simulate", str(path), "--index", "0", "--json", "--html", str(html)]) == 0
    outcome = json.loads(capsys.readouterr().out)
    assert outcome["object"] == "bar" and outcome["grippers"] == ["panda_hand", "panda_hand"]
    assert outcome["success"], outcome
    assert html.stat().st_size > 10_000
    assert main(["simulate", str(path), "--index", "0", "--mass", "60", "--json"]) == 0
    heavy = json.loads(capsys.readouterr().out)
    assert not heavy["success"] and heavy["reason"] in {"dropped", "slipped", "rotated"}
    assert main(["simulate", str(path), "--object", "bar"]) == 2
    assert "names its object" in capsys.readouterr().err
