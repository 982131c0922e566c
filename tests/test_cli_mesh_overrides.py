"""--scale, --mass and --friction of a mesh object on ``build --meshes`` and ``evaluate --mesh``.

Before: neither command had them, and the millimetre error told command-line users to "pass
scale=0.001", which no flag accepted.
"""

from __future__ import annotations

import json

import pytest

import drake_grasp as dg
from drake_grasp.cli import main
from drake_grasp.dataset.readers import read_grasp_file


@pytest.fixture(scope="module")
def millimetre_meshes(tmp_path_factory):
    """A folder with the library bucket exported in millimetres."""
    folder = tmp_path_factory.mktemp("meshes")
    mesh = dg.load_object("bucket").mesh.copy()
    mesh.apply_scale(1000.0)
    mesh.export(folder / "bucket_mm.stl")
    return folder


def test_build_without_scale_names_the_flag(millimetre_meshes, tmp_path, capsys):
    argv = ["build", "--meshes", str(millimetre_meshes), "--out", str(tmp_path / "d")]
    assert main([*argv, "--singles", "10", "--workers", "1", "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "--scale 0.001" in err and "scale=0.001" not in err


def test_mesh_overrides_reach_the_file_and_the_evaluator(millimetre_meshes, tmp_path, capsys):
    out = tmp_path / "data"
    argv = ["build", "--meshes", str(millimetre_meshes), "--out", str(out), "--singles", "20"]
    argv += ["--workers", "1", "--no-progress", "--scale", "0.001", "--mass", "2.5"]
    assert main([*argv, "--friction", "0.7", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["done"] == 1
    data = read_grasp_file(out / "bucket_mm.h5")
    assert data.scale == pytest.approx(0.001) and data.mass == pytest.approx(2.5)
    stored = data.config["object"]
    assert {k: stored[k] for k in ("scale", "mass", "friction")} == {
        "scale": 0.001,
        "mass": 2.5,
        "friction": 0.7,
    }
    # The object was built in metres: its surface points span the bucket's extents in m.
    span = data.point_cloud.max(axis=0) - data.point_cloud.min(axis=0)
    assert span == pytest.approx(dg.load_object("bucket").mesh.extents, rel=0.05)
    # The same folder resumes; another scale is another configuration.
    assert main([*argv, "--friction", "0.7", "--resume"]) == 0
    capsys.readouterr()
    assert main([*argv, "--friction", "0.6"]) == 2
    assert "friction" in capsys.readouterr().err

    # The evaluator reloads the mesh at the build's scale, or at the one given with --mesh.
    file = str(out / "bucket_mm.h5")
    assert main(["evaluate", file, "--metrics", "fce,gcr", "--json", "--no-progress"]) == 0
    ours = json.loads(capsys.readouterr().out)
    mesh = str(millimetre_meshes / "bucket_mm.stl")
    given = ["evaluate", file, "--metrics", "fce,gcr", "--json", "--no-progress", "--mesh", mesh]
    assert main([*given, "--scale", "0.001", "--mass", "2.5", "--friction", "0.7"]) == 0
    assert json.loads(capsys.readouterr().out)["fce"] == ours["fce"]
    # --scale without --mesh is refused, naming the flags.
    assert main(["evaluate", file, "--scale", "0.001"]) == 2
    assert "--mesh" in capsys.readouterr().err
