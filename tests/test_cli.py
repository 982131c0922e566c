"""The drake-grasp command line and the demo."""

import json

import numpy as np
import pytest
from matplotlib.image import imread

from drake_grasp.cli import main
from drake_grasp.demo import run_demo


def test_objects_list_json(capsys):
    assert main(["objects", "list", "--json"]) == 0
    entries = json.loads(capsys.readouterr().out)
    names = {e["name"] for e in entries}
    assert {"tray", "bucket", "chair", "tyre", "shelf", "guitar"} <= names
    assert len(names) >= 16


def test_objects_export_writes_a_loadable_mesh(tmp_path, capsys):
    out = tmp_path / "tyre.stl"
    assert main(["objects", "export", "tyre", "--out", str(out), "--seed", "3"]) == 0
    assert out.stat().st_size > 0
    import drake_grasp as dg

    assert dg.load_object(out).mesh.is_watertight


def test_cli_reports_bad_input_without_traceback(tmp_path, capsys):
    assert main(["objects", "export", "no_such_object", "--out", str(tmp_path / "x.obj")]) == 2
    assert "no_such_object" in capsys.readouterr().err


def test_grippers_list(capsys):
    assert main(["grippers", "list", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)}
    assert rows["panda_hand"]["max_width_m"] == pytest.approx(0.08)
    assert rows["robotiq_2f85"]["grip_force_N"] == pytest.approx(100.0)


def test_demo_finds_a_collision_free_heterogeneous_pair_and_draws_it(tmp_path):
    result = run_demo(tmp_path)
    c = result.contacts
    assert c.graspable.all()
    assert np.isfinite(c.points).all()
    assert (c.widths <= [[0.08, 0.085]]).all()
    summary = json.loads(result.summary.read_text())
    assert summary["grippers"] == ["panda_hand", "robotiq_2f85"]
    image = imread(result.picture)
    assert image.shape[0] > 300 and image.shape[1] > 600
    # Not blank: the mesh and outlines put many non-white pixels on the page.
    assert (image[..., :3].mean(axis=2) < 0.9).mean() > 0.02
