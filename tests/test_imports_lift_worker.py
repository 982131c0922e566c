"""A lift worker starts lean: it imports Drake and the simulation, not trimesh and scipy.

A spawned worker re-imports the caller's script (``import drake_grasp as dg`` at its top) and
unpickles ``LiftTask``s; both stay free of the mesh libraries (0.6 s of a 1 s import), because
the package exports load on first use and a task carries its object as an ``ObjectBody``.
"""

from __future__ import annotations

import importlib
import pickle
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import trimesh
from test_simulation_physics import box, symmetric_pair

import drake_grasp as dg
from drake_grasp.scene.scene_builder import ObjectBody
from drake_grasp.simulation import LiftConfig, LiftTask, run_lift_task

pytest_plugins = ["test_simulation_physics"]

HEAVY = ("trimesh", "scipy", "h5py", "torch")

# What a spawned worker does: import the caller's script's top (drake_grasp), then unpickle and
# run a task; it reports the heavy modules it ended up with, and the task's outcome.
WORKER = textwrap.dedent(
    """
    import pickle, sys
    import drake_grasp as dg
    after_package = [m for m in {heavy} if m in sys.modules]
    with open(sys.argv[1], "rb") as f:
        task = pickle.load(f)
    from drake_grasp.simulation.simulate_lift import run_lift_task
    result = run_lift_task(task)
    after_task = [m for m in {heavy} if m in sys.modules]
    print(after_package, after_task, result.reason.tolist())
    """
)


def test_a_worker_runs_a_lift_task_without_trimesh_or_scipy(tmp_path, box_path, panda):
    obj = box(box_path, 1.0)
    X_WG = symmetric_pair(obj, panda)[None]
    task = LiftTask(
        obj=ObjectBody.of(obj),
        grippers=(panda, panda),
        config=LiftConfig(),
        X_WG=X_WG,
        indices=np.array([0]),
        seed=0,
        record_forces=False,
    )
    path = tmp_path / "task.pkl"
    path.write_bytes(pickle.dumps(task))
    result = subprocess.run(
        [sys.executable, "-c", WORKER.format(heavy=HEAVY), str(path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.split("\n")[0] == f"[] [] {run_lift_task(task).reason.tolist()}"


def test_the_object_body_is_the_mesh_as_trimesh_exports_it(box_path):
    obj = box(box_path, 1.0)
    body = ObjectBody.of(obj)
    reference = trimesh.exchange.obj.export_obj(
        obj.mesh, include_normals=False, include_color=False, include_texture=False
    )
    assert body.mesh_obj == reference
    reloaded = trimesh.load(trimesh.util.wrap_as_stream(body.mesh_obj), file_type="obj")
    np.testing.assert_allclose(reloaded.vertices, obj.mesh.vertices, atol=1e-8)
    assert (body.mesh_hash, body.mass, body.friction) == (obj.mesh_hash, obj.mass, obj.friction)
    np.testing.assert_array_equal(body.inertia, obj.inertia)
    np.testing.assert_array_equal(body.com, obj.com)
    assert ObjectBody.of(body) is body


@pytest.mark.parametrize("package", ["drake_grasp", "drake_grasp.scene", "drake_grasp.simulation"])
def test_every_lazy_export_is_the_defining_modules_object(package):
    module = importlib.import_module(package)
    for name in module.__all__:
        value = getattr(module, name)
        defining = importlib.import_module(getattr(value, "__module__", package) or package)
        assert getattr(defining, name, value) is value, name
        assert name in dir(module)
    with pytest.raises(AttributeError, match="no attribute 'not_an_export'"):
        module.not_an_export  # noqa: B018
    assert dg.simulate_lift.__module__ == "drake_grasp.simulation.simulate_lift"
    assert callable(dg.simulate_lift)


def test_importing_the_package_loads_no_mesh_library():
    script = f"import sys, drake_grasp; print([m for m in {HEAVY} if m in sys.modules])"
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"
