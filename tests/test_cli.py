"""The drake-grasp command line (the demo: tests/test_reporting_report.py)."""

import json

import pytest

from drake_grasp.cli import main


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
