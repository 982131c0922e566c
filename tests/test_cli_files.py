"""File-system problems, busy folders, invalid poses and strict JSON on the command line.

Each problem must be one line on stderr with exit status 2, found before the work starts (the
commands that would do the work are replaced by ones that fail the test if called).
"""

from __future__ import annotations

import functools
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drake_grasp.cli import main
from drake_grasp.files import FolderInUseError, folder_lock, writable_file, writable_folder


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture
def no_work(monkeypatch):
    """Replaces the work of build, simulate and report: the tests pass only if it never runs."""

    def forbidden(*args, **kwargs):
        raise AssertionError("the work started before the input was checked")

    import drake_grasp.demo
    import drake_grasp.pipeline
    import drake_grasp.reporting
    import drake_grasp.simulation

    monkeypatch.setattr(drake_grasp.pipeline, "run_jobs", forbidden)
    monkeypatch.setattr(drake_grasp.simulation, "simulate_pair", forbidden)
    monkeypatch.setattr(drake_grasp.reporting, "write_report", forbidden)
    # Same signature: the demo's flags take their defaults from it.
    monkeypatch.setattr(
        drake_grasp.demo, "run_demo", functools.wraps(drake_grasp.demo.run_demo)(forbidden)
    )


def _unwritable(tmp_path: Path) -> Path:
    """A folder this process cannot create (as root, chmod does not stop writes)."""
    if os.geteuid() != 0:
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        return locked / "out"
    candidate = Path("/sys/drake_grasp_test_out")
    try:
        candidate.mkdir()
    except OSError:
        return candidate
    candidate.rmdir()
    pytest.skip("no unwritable location for root on this machine")


def test_build_out_naming_a_file(tmp_path, capsys, no_work):
    file = tmp_path / "data.txt"
    file.write_text("not a folder")
    assert main(["build", "--objects", "bucket", "--out", str(file)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "--out" in line and "is a file" in line
    assert file.read_text() == "not a folder"


def test_build_out_without_write_permission(tmp_path, capsys, no_work):
    out = _unwritable(tmp_path)
    assert main(["build", "--objects", "bucket", "--out", str(out)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "--out" in line and "cannot be written" in line


def test_report_out_naming_a_file(tmp_path, capsys, no_work):
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "a.h5").write_bytes(b"")
    file = tmp_path / "report.html"
    file.write_text("x")
    assert main(["report", str(tmp_path / "data"), "--out", str(file)]) == 2
    assert "--out" in _one_line(capsys.readouterr().err)


def test_demo_out_without_write_permission(tmp_path, capsys, no_work):
    assert main(["demo", "--out", str(_unwritable(tmp_path))]) == 2
    assert "--out" in _one_line(capsys.readouterr().err)


def _pairs_file(tmp_path: Path, X_WG: np.ndarray) -> Path:
    path = tmp_path / "pairs.npz"
    np.savez(path, X_WG=X_WG)
    return path


def test_simulate_html_folder_is_refused_before_simulating(tmp_path, capsys, no_work):
    # Before: the lift was simulated first and the write then failed with a traceback.
    pairs = _pairs_file(tmp_path, np.tile(np.eye(4), (1, 2, 1, 1)))
    folder = tmp_path / "recordings"
    folder.mkdir()
    argv = ["simulate", str(pairs), "--object", "bucket", "--html", str(folder)]
    assert main(argv) == 2
    line = _one_line(capsys.readouterr().err)
    assert "--html" in line and "is a folder" in line


def test_simulate_invalid_pose_is_invalid_pose_in_strict_json(tmp_path, capsys, no_work):
    # Before: reason "simulation_error", and --json printed a bare NaN (not JSON).
    X_WG = np.tile(np.eye(4), (2, 2, 1, 1))
    X_WG[1, 0, 0, 3] = np.nan
    pairs = _pairs_file(tmp_path, X_WG)
    assert main(["simulate", str(pairs), "--object", "bucket", "--index", "1", "--json"]) == 0

    def refuse(constant):
        raise AssertionError(f"not strict JSON: {constant}")

    outcome = json.loads(capsys.readouterr().out, parse_constant=refuse)
    assert outcome["reason"] == "invalid_pose"
    assert outcome["success"] is False and outcome["displacement_m"] is None


def test_demo_runtime_error_is_one_line(monkeypatch, tmp_path, capsys):
    import drake_grasp.demo

    def no_object_built(*args, **kwargs):
        raise RuntimeError("the demo could not build any object; see the reasons above")

    monkeypatch.setattr(
        drake_grasp.demo, "run_demo", functools.wraps(drake_grasp.demo.run_demo)(no_object_built)
    )
    assert main(["demo", "--out", str(tmp_path / "demo")]) == 1
    assert "could not build any object" in _one_line(capsys.readouterr().err)


def test_millimetre_mesh_error_names_the_flag(tmp_path, capsys):
    import trimesh

    mesh = tmp_path / "meshes"
    mesh.mkdir()
    trimesh.creation.box((300.0, 200.0, 100.0)).export(mesh / "box_mm.stl")
    assert (
        main(
            [
                "simulate",
                str(_pairs_file(tmp_path, np.zeros((1, 2, 4, 4)))),
                "--mesh",
                str(mesh / "box_mm.stl"),
            ]
        )
        == 2
    )
    line = _one_line(capsys.readouterr().err)
    assert "--scale 0.001" in line and "scale=0.001" not in line


def test_output_piped_into_head_is_quiet():
    # The reader is gone before the command prints: BrokenPipeError, without a traceback.
    process = subprocess.Popen(
        [sys.executable, "-m", "drake_grasp.cli", "objects", "list"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    process.stdout.close()
    _, err = process.communicate(timeout=300)
    assert b"Traceback" not in err and b"BrokenPipe" not in err, err.decode()
    assert process.returncode == 141


def test_second_writer_of_a_folder_fails_fast(tmp_path, capsys, no_work):
    out = writable_folder(tmp_path / "data", flag="--out")
    with folder_lock(out, what="drake-grasp build"):
        assert main(["build", "--objects", "bucket", "--out", str(out)]) == 2
        line = _one_line(capsys.readouterr().err)
        assert str(out) in line and f"PID {os.getpid()}" in line
        with pytest.raises(FolderInUseError), folder_lock(out):
            pass
    with folder_lock(out):  # released with its holder
        pass


def test_writable_file_checks(tmp_path):
    with pytest.raises(IsADirectoryError):
        writable_file(tmp_path, flag="--html")
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(NotADirectoryError):
        writable_file(blocker / "sub" / "page.html", flag="--html")
    assert writable_file(tmp_path / "new" / "page.html", flag="--html").parent.is_dir()


def test_short_reprs(grippers):
    import drake_grasp as dg
    from drake_grasp.stability import force_closure

    obj = dg.load_object("bucket")
    scene = dg.GraspScene(obj, grippers)
    X_WG = np.tile(np.eye(4), (3, 2, 1, 1))
    contacts = scene.contacts(X_WG)
    rng = np.random.default_rng(0)
    result = force_closure(rng.random((3, 4, 3)), rng.random((3, 4, 3)), obj, preset="dg16m")
    for value, name in [
        (obj, "bucket"),
        (grippers[0], "panda_hand"),
        (scene, "bucket"),
        (contacts, "3 pairs"),
        (result, "3 pairs"),
    ]:
        text = repr(value)
        assert name in text and len(text) < 200 and "array" not in text, text


def test_report_page_fits_a_phone(tmp_path):
    from drake_grasp.reporting.report_page import Heading, Images, Links, page_html

    blocks = [
        Heading("drake-grasp report", 1),
        Links((("summary.json", tmp_path / "summary.json", ""),)),
        Heading("Grasp pictures"),
        Images((("bucket", tmp_path / "pictures" / "bucket.png"),)),
    ]
    page = page_html(blocks, tmp_path)
    assert '<meta name="viewport" content="width=device-width, initial-scale=1">' in page
    assert "max-width: 100%" in page and 'href="summary.json"' in page
    assert page.index("<h2>Grasp pictures</h2>") < page.index('src="pictures/bucket.png"')
