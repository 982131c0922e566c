"""Antipodal sampling: friction cone, widths, exact collision checks along the approach, pruning."""

from __future__ import annotations

import numpy as np
import pytest

import drake_grasp as dg
from drake_grasp.sampling import (
    SamplingConfig,
    antipodal_candidates,
    grasp_centers,
    grasp_distance,
    prune_near_duplicates,
    sample_single_grasps,
)
from drake_grasp.sampling.prefilter import SurfaceCollisionPrefilter
from drake_grasp.scene import SceneConfig

SWEEP = 0.05


@pytest.fixture(scope="module")
def chair():
    return dg.load_object("chair", seed=0)


@pytest.fixture(scope="module")
def panda():
    return dg.load_gripper("panda_hand")


@pytest.fixture(scope="module")
def swept_scene(chair, panda):
    return dg.GraspScene(chair, (panda, panda), config=SceneConfig(approach_sweep=SWEEP))


@pytest.fixture(scope="module")
def singles(swept_scene):
    return sample_single_grasps(swept_scene, config=SamplingConfig(num_grasps=40), seed=3)


def test_candidate_axes_lie_in_both_friction_cones(chair, panda):
    mu = 0.4
    c = antipodal_candidates(chair.mesh, panda, num_surface_points=800, mu=mu, seed=0)
    assert len(c) > 0 and len(c) % 4 == 0
    x_G = c.X_WG[:, :3, 0]
    # Finger 1 at p pushes along -x_G: within alpha/2 of n_p (sampled); finger 2 at q pushes
    # along +x_G: within alpha of n_q (checked).
    alpha = np.arctan(mu)
    assert np.all(np.einsum("ij,ij->i", -x_G, c.n_WC[:, 0]) >= np.cos(0.5 * alpha) - 1e-9)
    assert np.all(np.einsum("ij,ij->i", x_G, c.n_WC[:, 1]) >= np.cos(alpha) - 1e-9)
    assert np.all(c.widths < panda.max_width)
    R = c.X_WG[:, :3, :3]
    np.testing.assert_allclose(
        np.einsum("nji,njk->nik", R, R), np.tile(np.eye(3), (len(R), 1, 1)), atol=1e-9
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)
    # The fingertip centre is the contacts' midpoint.
    np.testing.assert_allclose(
        grasp_centers(c.X_WG, panda.tcp_offset), c.p_WC.mean(axis=1), atol=1e-9
    )


def test_sampled_grasps_close_on_the_object_without_collision_along_the_approach(
    chair, panda, singles
):
    assert len(singles) == 40
    plain = dg.GraspScene(chair, (panda, panda))
    # DG16M's check: back off 0..0.05 m along -z_G in 5 mm steps; none may collide.
    for step in np.arange(0.0, SWEEP + 1e-9, 0.005):
        X_WG = singles.X_WG.copy()
        X_WG[:, :3, 3] -= step * X_WG[:, :3, 2]
        c = plain.single_contacts(X_WG)
        assert not c.object_collision[:, 0].any()
        if step == 0.0:
            assert c.found[:, 0].all()
            np.testing.assert_allclose(c.points[:, :2], singles.p_WC, atol=1e-9)
    assert np.all(singles.widths <= panda.max_width)


def test_swept_scene_agrees_with_stepwise_backoff_check(chair, panda, swept_scene):
    c = antipodal_candidates(chair.mesh, panda, num_surface_points=150, seed=5)
    X_WG = c.X_WG[np.random.default_rng(0).permutation(len(c))[:150]]
    swept_contacts = swept_scene.single_contacts(X_WG)
    swept = swept_contacts.object_collision[:, 0]
    plain = dg.GraspScene(chair, (panda, panda))
    # The sweep changes the collision boxes only: the contacts are those of the plain scene.
    plain_contacts = plain.single_contacts(X_WG)
    np.testing.assert_array_equal(swept_contacts.found, plain_contacts.found)
    np.testing.assert_array_equal(swept_contacts.points, plain_contacts.points)
    stepwise = np.zeros(len(X_WG), bool)
    for step in np.arange(0.0, SWEEP + 1e-9, 0.005):
        Y = X_WG.copy()
        Y[:, :3, 3] -= step * Y[:, :3, 2]
        stepwise |= plain.single_contacts(Y).object_collision[:, 0]
    # The sweep covers the continuum of back-offs, a superset of the 11 steps.
    assert np.all(swept[stepwise])
    assert (swept & ~stepwise).mean() < 0.05


def test_prefilter_only_rejects_true_collisions(chair, panda, swept_scene):
    c = antipodal_candidates(chair.mesh, panda, num_surface_points=150, seed=7)
    prefilter = SurfaceCollisionPrefilter(chair.mesh, panda, sweep=SWEEP, seed=0)
    rejected = prefilter.certainly_collides(c.X_WG)
    assert rejected.any()
    exact = swept_scene.single_contacts(c.X_WG[rejected]).object_collision[:, 0]
    assert exact.all()


def test_pruning_keeps_grasps_farther_than_the_threshold(panda):
    rng = np.random.default_rng(0)
    X_WG = np.tile(np.eye(4), (300, 1, 1))
    X_WG[:, :3, 3] = rng.uniform(0, 0.02, (300, 3))
    keep = prune_near_duplicates(X_WG, panda.tcp_offset, threshold=0.0025)
    assert 0 < len(keep) < 300 and keep[0] == 0
    c = grasp_centers(X_WG[keep], panda.tcp_offset)
    z = X_WG[keep, :3, 2]
    d = grasp_distance(c[:, None], z[:, None], c[None], z[None])
    assert np.all(d[~np.eye(len(keep), dtype=bool)] > 0.0025)
    # A right angle between the approach axes adds 0.005 m, a half-turn 0.01 m.
    z = np.array([0, 0, 1.0])
    assert grasp_distance(np.zeros(3), z, np.zeros(3), np.array([1.0, 0, 0])) == pytest.approx(
        0.005
    )
    assert grasp_distance(np.zeros(3), z, np.zeros(3), -z) == pytest.approx(0.01)


def test_sampling_is_deterministic(swept_scene, singles):
    again = sample_single_grasps(swept_scene, config=SamplingConfig(num_grasps=40), seed=3)
    np.testing.assert_array_equal(again.X_WG, singles.X_WG)
    np.testing.assert_array_equal(again.p_WC, singles.p_WC)


def test_sampler_rejects_a_scene_without_the_approach_sweep(chair, panda):
    with pytest.raises(ValueError, match="approach_sweep"):
        sample_single_grasps(dg.GraspScene(chair, (panda, panda)))
