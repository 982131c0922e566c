"""Shared fixtures: primitive objects written as mesh files and loaded through load_object, and
the learners' tiny data set."""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh

import drake_grasp as dg


def pose_from_axes(p_WG, approach_W, closing_W) -> np.ndarray:
    """X_WG with origin p_WG, z_G along approach_W and x_G along closing_W (made orthogonal)."""
    z = np.asarray(approach_W, float)
    z = z / np.linalg.norm(z)
    x = np.asarray(closing_W, float)
    x = x - (x @ z) * z
    x = x / np.linalg.norm(x)
    X_WG = np.eye(4)
    X_WG[:3, 0], X_WG[:3, 1], X_WG[:3, 2], X_WG[:3, 3] = x, np.cross(z, x), z, p_WG
    return X_WG


def fingertip_pose(gripper, p_WTcp, approach_W, closing_W) -> np.ndarray:
    """X_WG placing the gripper's fingertip centre at p_WTcp."""
    X_WG = pose_from_axes(np.zeros(3), approach_W, closing_W)
    X_WG[:3, 3] = np.asarray(p_WTcp, float) - gripper.tcp_offset * X_WG[:3, 2]
    return X_WG


@pytest.fixture(scope="session")
def analysis_script():
    """A loader of ``analysis/NAME.py`` as a module (the scripts are run as files, not imported
    as a package): ``analysis_script("tables").main([...])``."""
    root = Path(__file__).resolve().parents[1] / "analysis"

    def load(name: str):
        spec = importlib.util.spec_from_file_location(f"analysis_{name}", root / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module

    return load


@pytest.fixture(scope="session")
def grippers():
    return dg.load_gripper("panda_hand"), dg.load_gripper("robotiq_2f85")


def _write_and_load(mesh: trimesh.Trimesh, directory, name: str, mass: float):
    path = directory / f"{name}.obj"
    mesh.export(path)
    return dg.load_object(path, mass=mass)


@pytest.fixture(scope="session")
def box_object(tmp_path_factory):
    """A 0.30 x 0.20 x 0.06 m box, rotated and moved away from the origin to catch frame errors."""
    mesh = trimesh.creation.box((0.30, 0.20, 0.06))
    T = trimesh.transformations.rotation_matrix(0.4, [0, 0, 1])
    T[:3, 3] = [0.5, -0.2, 0.3]
    mesh.apply_transform(T)
    return _write_and_load(mesh, tmp_path_factory.mktemp("box"), "box", 2.0), T


@pytest.fixture(scope="session")
def cylinder_object(tmp_path_factory):
    """A cylinder of radius 0.03 m and length 0.4 m along world y, centred at (0, 0, 0.2)."""
    mesh = trimesh.creation.cylinder(radius=0.03, height=0.4, sections=96)
    T = trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0])
    T[:3, 3] = [0.0, 0.0, 0.2]
    mesh.apply_transform(T)
    return _write_and_load(mesh, tmp_path_factory.mktemp("cylinder"), "cylinder", 1.0)


@pytest.fixture(scope="session")
def _bar_learning_build(tmp_path_factory):
    from drake_grasp.cli import main

    out = tmp_path_factory.mktemp("bar_learning_build")
    argv = ["build", "--objects", "bar", "--object-seeds", "0", "1", "--singles", "40"]
    argv += ["--max-passing", "20", "--out", str(out), "--workers", "1", "--no-progress"]
    assert main(argv) == 0
    return out


@pytest.fixture(scope="module")
def bar_learning_data(_bar_learning_build, tmp_path_factory):
    """The learners' tiny data set (the library bar, dimension seeds 0 and 1): built once per
    session, copied for each test module so that no module sees another's caches."""
    out = tmp_path_factory.mktemp("bar_learning_data") / "data"
    shutil.copytree(_bar_learning_build, out)
    return out
