"""Invalid poses (NaN, not a rotation) have one answer: "invalid_pose", in strict JSON."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
import trimesh
from conftest import fingertip_pose

import drake_grasp as dg
from drake_grasp.cli import main
from drake_grasp.evaluation import (
    INVALID_POSE,
    evaluate_file,
    json_text,
    report_to_json,
    rigid_pose_mask,
)
from drake_grasp.evaluation.evaluate import EvaluationReport


def strict_json(text: str):
    def refuse(constant):
        raise AssertionError(f"non-JSON constant {constant} in the output")

    return json.loads(text, parse_constant=refuse)


@pytest.fixture(scope="module")
def box_file(tmp_path_factory):
    """A DA2-layout file on a 0.30 x 0.20 x 0.06 m box: pair 0 holds the box across its 6 cm
    thickness at the short ends; pair 1 is pair 0 with a NaN pose; pair 2 has a left rotation
    scaled by 1.1 (not a rotation); pair 3 puts the left palm at the box centre (collides)."""
    out = tmp_path_factory.mktemp("invalid")
    trimesh.creation.box((0.30, 0.20, 0.06)).export(out / "box.obj")
    spec = dg.load_gripper("robotiq_2f85")
    left = fingertip_pose(spec, [0.14, 0.0, 0.0], [-1, 0, 0], [0, 0, 1])
    right = fingertip_pose(spec, [-0.14, 0.0, 0.0], [1, 0, 0], [0, 0, 1])
    good = np.stack([left, right])
    nan, scaled, colliding = good.copy(), good.copy(), good.copy()
    nan[1, 0, 3] = np.nan
    scaled[0, :3, :3] *= 1.1
    colliding[0, :3, 3] = 0.0
    X_WG = np.stack([good, nan, scaled, colliding])
    with h5py.File(out / "box.h5", "w") as f:
        f["grasps/transforms"] = X_WG
        f["grasps/qualities/Force_closure"] = np.ones((len(X_WG), 1))
        f["object/file"] = "box.obj"
        f["object/scale"] = 1.0
    return out / "box.h5"


def test_rigid_pose_mask_finds_nan_scaled_and_improper_poses():
    X = np.tile(np.eye(4), (5, 2, 1, 1))
    X[1, 0, 0, 3] = np.nan
    X[2, 1, :3, :3] *= 1.1
    X[3, 0, :3, :3] = np.diag([1.0, 1.0, -1.0])  # a reflection
    X[4, 1, 3, :] = [0, 0, 1, 1]  # bad bottom row
    np.testing.assert_array_equal(rigid_pose_mask(X), [True, False, False, False, False])
    assert rigid_pose_mask(np.zeros((0, 2, 4, 4))).shape == (0,)


def test_invalid_poses_fail_every_metric_and_are_not_collision_free(box_file):
    row = evaluate_file(box_file, metrics=("fce", "gcr", "gsr"), workers=1)
    o = row.outcomes
    np.testing.assert_array_equal(o.valid, [True, False, False, True])
    for reasons in (o.fce_reason, o.gsr_reason):
        assert list(reasons[1:3]) == [INVALID_POSE, INVALID_POSE]
    assert o.fce_reason[3] == "object_collision" and o.gsr_reason[3] == "initial_penetration"
    assert o.fce[0] and o.gsr[0]  # the valid pair holds the 6 cm box
    # GCR counts the pairs that are not collision-free: the colliding one and both invalid.
    np.testing.assert_array_equal(o.collision, [False, True, True, True])
    assert (row.rates["gcr"].count, row.rates["gcr"].total) == (3, 4)
    assert row.failures["gcr"][INVALID_POSE] == 2 and row.failures["fce"][INVALID_POSE] == 2
    assert row.failures["gsr"][INVALID_POSE] == 2
    assert np.isnan(o.residual[1:3]).all()
    report = EvaluationReport([row], dict(row.rates))
    text = json_text(report_to_json(report, per_pair=True))
    per_pair = strict_json(text)["objects"][0]["per_pair"]
    assert per_pair["residual"][1] is None and per_pair["valid"] == [True, False, False, True]


def test_evaluate_command_prints_strict_json_with_invalid_poses(box_file, capsys):
    argv = ["evaluate", str(box_file), "--metrics", "fce,gcr", "--per-pair", "--json"]
    assert main([*argv, "--no-progress"]) == 0
    report = strict_json(capsys.readouterr().out)
    assert report["fce"]["count"] == 1 and report["gcr"]["count"] == 3
    assert report["objects"][0]["failures"]["fce"][INVALID_POSE] == 2
    assert report["gcr"]["interval"][0] < 0.75 < report["gcr"]["interval"][1]


def test_json_text_writes_nan_as_null_and_refuses_nothing_else():
    assert strict_json(json_text({"a": float("nan"), "b": np.float64(np.inf), "c": [np.int64(3)]}))
    assert json.loads(json_text({"a": float("nan")})) == {"a": None}
