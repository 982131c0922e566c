"""One definition of "the contacts of a pose": stored contacts are what a re-query returns.

A data set stores each pair's contacts as the sampler found them for the pair's two single
grasps (``GraspScene.single_contacts`` in a scene with the approach sweep) and labels them;
evaluation re-queries ``GraspScene.contacts`` on the stored pair poses in a plain scene. Both
must give the same contacts bit for bit, or ``evaluate`` on a file's own passing pairs scores
below 100 %. (Before the fix, ``single_contacts`` re-projected each rotation onto SO(3) twice,
``contacts`` once; under the old contact rule, the mean of the surface vertices within 0.01 mm of
the extreme, that last-bit difference moved the contacts of 20 of 800 kept pairs, by up to
0.02 mm, on this rock built with 150 singles.)
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import drake_grasp as dg
from drake_grasp.dataset import read_grasp_file
from drake_grasp.evaluation import evaluate_file
from drake_grasp.pipeline import BuildConfig, LabelConfig
from drake_grasp.pipeline.build_object import build_object
from drake_grasp.pipeline.jobs import mesh_jobs
from drake_grasp.sampling import SamplingConfig


@pytest.fixture(scope="module")
def rock_file(tmp_path_factory):
    """A small data set of an elongated rock: an icosphere with seeded radial noise (not
    convex, irregular facets), 0.45 m long so that pairs 0.1 m apart fit on it."""
    folder = tmp_path_factory.mktemp("rock")
    meshes = folder / "meshes"
    meshes.mkdir()
    rng = np.random.default_rng(3)
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    mesh.vertices *= (1.0 + 0.15 * rng.uniform(-1.0, 1.0, (len(mesh.vertices), 1))) * [
        0.2,
        0.035,
        0.03,
    ]
    assert mesh.is_watertight and not mesh.is_convex
    mesh.export(meshes / "rock.obj")
    config = BuildConfig(
        sampling=SamplingConfig(num_grasps=80), labels=LabelConfig(max_passing=150)
    )
    (job,) = mesh_jobs(meshes, folder)
    result = build_object(job, config)
    assert result.status == "done", result.reason
    return read_grasp_file(job.out_path), meshes / "rock.obj", config


def test_requeried_contacts_and_labels_equal_the_stored_ones(rock_file):
    data, mesh_path, config = rock_file
    assert len(data) >= 100 and 0 < data.labels.sum() < len(data)
    obj = dg.load_object(mesh_path)
    grippers = tuple(dg.load_gripper(name) for name in config.grippers)
    scene = dg.GraspScene(obj, grippers=grippers)
    c = scene.contacts(data.X_WG)
    assert c.graspable.all()
    np.testing.assert_allclose(c.points, data.contact_points, rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(c.normals, data.contact_normals, rtol=0.0, atol=1e-9)
    # The label of record (`physical`) has the object's tilt on the pressed pads.
    fc = dg.force_closure(
        c.points,
        c.normals,
        obj,
        preset=config.labels.preset,
        grippers=grippers,
        tilt=scene.object_tilt(data.X_WG),
    )
    np.testing.assert_array_equal(fc.stable, data.labels)


def test_evaluate_scores_exactly_the_files_own_passing_pairs(rock_file):
    data, mesh_path, _ = rock_file
    fce = evaluate_file(data.path, metrics=("fce",), mesh=mesh_path).rates["fce"]
    assert (fce.count, fce.total) == (int(data.labels.sum()), len(data))
