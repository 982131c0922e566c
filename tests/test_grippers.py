"""Gripper specifications read from the SDF models."""

import shutil

import numpy as np
import pytest

import drake_grasp as dg
from drake_grasp.grippers import MODEL_PATH_ENVIRONMENT_VARIABLE


@pytest.mark.parametrize(
    ("name", "max_width", "grip_force"),
    [("panda_hand", 0.08, 70.0), ("robotiq_2f85", 0.085, 100.0)],
)
def test_shipped_grippers_match_their_datasheets(name, max_width, grip_force):
    spec = dg.load_gripper(name)
    assert spec.name == name
    assert spec.max_width == pytest.approx(max_width, abs=1e-9)
    assert spec.grip_force == pytest.approx(grip_force)
    assert 0.08 < spec.tcp_offset < 0.2
    pad_1, pad_2 = spec.finger_pads
    # Finger 1 sits at +x, finger 2 at -x, and their inner faces are max_width apart when open.
    assert pad_1.X_GB[0, 3] > 0 > pad_2.X_GB[0, 3]
    inner_gap = pad_1.corners_G()[:, 0].min() - pad_2.corners_G()[:, 0].max()
    assert inner_gap == pytest.approx(max_width, abs=1e-9)
    # The fingertip centre lies within the pads' extent along the approach axis.
    assert pad_1.corners_G()[:, 2].min() < spec.tcp_offset < pad_1.corners_G()[:, 2].max()
    np.testing.assert_allclose(spec.closing_region_size[0], max_width)


def test_unknown_gripper_lists_known_names():
    with pytest.raises(FileNotFoundError, match="panda_hand"):
        dg.load_gripper("no_such_gripper")


def test_missing_gripper_file_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.sdf"):
        dg.load_gripper(tmp_path / "missing.sdf")


def test_user_gripper_from_model_path(tmp_path, monkeypatch):
    text = dg.load_gripper("panda_hand").sdf_path.read_text()
    wide = text.replace('model name="panda_hand"', 'model name="wide_hand"').replace(
        "<upper>0.04</upper>", "<upper>0.05</upper>"
    )
    (tmp_path / "wide_hand.sdf").write_text(wide)
    monkeypatch.setenv(MODEL_PATH_ENVIRONMENT_VARIABLE, str(tmp_path))
    assert "wide_hand" in dg.available_grippers()
    spec = dg.load_gripper("wide_hand")
    assert spec.max_width == pytest.approx(0.10)


def test_malformed_gripper_model_names_file_and_problem(tmp_path):
    source = dg.load_gripper("panda_hand").sdf_path
    broken = tmp_path / "no_tcp.sdf"
    broken.write_text(source.read_text().replace('name="tcp"', 'name="tool"'))
    with pytest.raises(ValueError, match=r"no_tcp\.sdf.*tcp"):
        dg.load_gripper(broken)
    garbage = tmp_path / "garbage.sdf"
    garbage.write_text("<sdf><model")
    with pytest.raises(ValueError, match="garbage.sdf"):
        dg.load_gripper(garbage)
    copied = tmp_path / "copied.sdf"
    shutil.copy(source, copied)
    assert dg.load_gripper(copied).name == "panda_hand"
