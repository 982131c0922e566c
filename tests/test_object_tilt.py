"""The `physical` label with the object's tilt on the pressed pads (issue 23).

The certified three-stage label (``force_closure(..., tilt=)``) against an independent
MathematicalProgram formulation of the same model (``evaluation.contact_models``, explicit moment
variables per patch), hand-worked torque maps and tolerated rotations, and the lift's tolerances.
"""

from __future__ import annotations

import numpy as np
import pytest

import drake_grasp as dg
from drake_grasp.evaluation.contact_models import ContactModel, model_stable, pair_patches
from drake_grasp.pipeline.jobs import default_build_scene_config
from drake_grasp.sampling import SamplingConfig, sample_single_grasps
from drake_grasp.scene import GraspScene
from drake_grasp.simulation import LiftConfig
from drake_grasp.stability import force_closure, resolve_physics
from drake_grasp.stability.force_sets import force_set
from drake_grasp.stability.grasp_matrix import contact_frames, grasp_matrix_from_frames
from drake_grasp.stability.object_tilt import (
    ROTATION_TOLERANCE,
    TRANSLATION_TOLERANCE,
    ObjectTilt,
    tolerated_rotation,
)
from drake_grasp.stability.socp_mathematicalprogram import ForceClosureProgram, _admissible_tilt
from drake_grasp.stability.tilt_batched_solver import (
    solve_tilt_batched,
    tilt_residual_lower_bound,
)


@pytest.fixture(scope="module")
def bucket_pairs():
    """Random pairs of bucket singles with both grippers closing on the object, no collision."""
    obj = dg.load_object("bucket", seed=0)
    sampling = GraspScene(obj, ("panda_hand", "panda_hand"), config=default_build_scene_config())
    singles = sample_single_grasps(sampling, arm=0, config=SamplingConfig(num_grasps=60), seed=3)
    scene = GraspScene(obj, ("panda_hand", "panda_hand"))
    rng = np.random.default_rng(0)
    index = rng.integers(0, len(singles), size=(400, 2))
    X_WG = np.stack([singles.X_WG[index[:, 0]], singles.X_WG[index[:, 1]]], axis=1)
    contacts = scene.contacts(X_WG)
    ok = contacts.found.all(1) & ~contacts.object_collision.any(1) & ~contacts.gripper_collision
    X_WG = X_WG[ok][:160]
    return scene, X_WG, scene.contacts(X_WG)


def _independent_labels(scene, X_WG, contacts, physics) -> np.ndarray:
    """The tilt label by the independent MathematicalProgram model (explicit moment variables)."""
    return model_stable(
        contacts.points,
        contacts.normals,
        physics,
        ContactModel(tilt="object"),
        pair_patches(scene, X_WG, scene.tolerated_rotation(X_WG)),
    )


def test_the_lift_tolerances_are_the_labels():
    config = LiftConfig()
    assert config.rotation_tolerance == ROTATION_TOLERANCE
    assert config.translation_tolerance == TRANSLATION_TOLERANCE


def test_the_tolerated_rotation_is_the_translation_tolerance_over_the_com_distance_halved():
    # Grasp centres at x = -+0.1; centres of mass 0.2 m and 0.05 m off that line, and on it.
    p_WT = np.array([[[-0.1, 0.0, 0.0], [0.1, 0.0, 0.0]]] * 3)
    for com, expected in (([0, 0.2, 0], 0.05 / 2), ([0, 0, 0.05], 0.1 / 2), ([0, 0, 0], 0.05)):
        assert tolerated_rotation(p_WT[:1], np.array(com, float))[0] == pytest.approx(expected)
    # Beyond an end of the segment the distance is to that end: 0.1 m from (0.1, 0, 0).
    assert tolerated_rotation(p_WT[:1], np.array([0.2, 0.0, 0.0]))[0] == pytest.approx(0.05)


def test_the_torque_map_adds_each_axis_stiffness_along_its_axis():
    u_W = np.zeros((1, 4, 2, 3))
    u_W[0, :, 0] = [1.0, 0.0, 0.0]
    u_W[0, :, 1] = [0.0, 1.0, 0.0]
    stiffness = np.zeros((1, 4, 2))
    stiffness[0, 0] = [2.0, 3.0]  # N m / rad, one patch
    stiffness[0, 2] = [1.0, 0.0]
    tilt = ObjectTilt(u_W, stiffness, np.zeros((1, 4, 2, 2)), np.array([0.1]))
    np.testing.assert_allclose(tilt.torque_map()[0], np.diag([3.0, 3.0, 0.0]))


def test_the_label_with_the_tilt_is_the_independent_programs(bucket_pairs):
    scene, X_WG, contacts = bucket_pairs
    physics = resolve_physics(scene.obj, "physical", grippers=scene.grippers)
    assert physics.object_tilt
    tilt = scene.object_tilt(X_WG)
    point = force_closure(contacts.points, contacts.normals, scene.obj, physics=physics)
    labels = force_closure(
        contacts.points,
        contacts.normals,
        scene.obj,
        physics=physics,
        tilt=tilt,
        exact_residuals=False,
    )
    exact = force_closure(contacts.points, contacts.normals, scene.obj, physics=physics, tilt=tilt)
    reference = _independent_labels(scene, X_WG, contacts, physics)
    np.testing.assert_array_equal(labels.stable, reference)
    np.testing.assert_array_equal(exact.stable, reference)
    # The tilt only adds: every point-stable pair stays stable, and here some more hold.
    assert np.all(labels.stable[point.stable])
    gained = labels.stable & ~point.stable
    assert gained.sum() >= 3, gained.sum()
    # Each stage answered some pairs; exact residuals are optimal, so never above the labels'.
    assert {"batched", "tilt_batched", "tilt_ipm"} <= set(labels.method)
    unstable = ~exact.stable
    assert np.all(exact.residual[unstable] <= labels.residual[unstable] + 1e-6)
    assert np.all(exact.residual[unstable] <= point.residual[unstable] + 1e-6)
    # The stable pairs' forces balance the weight with an admissible rotation; without the
    # rotation (the forces alone) the gained pairs do not.
    assert np.all(exact.residual[exact.stable] <= physics.threshold)


def test_without_the_pads_stiffness_the_tilt_adds_nothing(bucket_pairs):
    scene, X_WG, contacts = bucket_pairs
    physics = resolve_physics(scene.obj, "physical", grippers=scene.grippers)
    tilt = scene.object_tilt(X_WG)
    point = force_closure(contacts.points, contacts.normals, scene.obj, physics=physics)
    stiff = ObjectTilt(tilt.u_W, tilt.stiffness * 0.0, tilt.extent, tilt.rotation)
    none = force_closure(contacts.points, contacts.normals, scene.obj, physics=physics, tilt=stiff)
    np.testing.assert_array_equal(none.stable, point.stable)
    # Ten times stiffer pads (a unit slip in N m / rad would be 1000x) hold more pairs.
    stiffer = ObjectTilt(tilt.u_W, tilt.stiffness * 10.0, tilt.extent, tilt.rotation)
    more = force_closure(
        contacts.points, contacts.normals, scene.obj, physics=physics, tilt=stiffer
    )
    base = force_closure(contacts.points, contacts.normals, scene.obj, physics=physics, tilt=tilt)
    assert np.all(more.stable[base.stable])
    assert more.stable.sum() > base.stable.sum()


def test_the_dg16m_presets_keep_point_contacts(bucket_pairs):
    scene, X_WG, contacts = bucket_pairs
    tilt = scene.object_tilt(X_WG)
    for preset in ("dg16m", "dg16m_released"):
        physics = resolve_physics(scene.obj, preset)
        assert not physics.object_tilt
        with_tilt = force_closure(
            contacts.points, contacts.normals, scene.obj, physics=physics, tilt=tilt
        )
        without = force_closure(contacts.points, contacts.normals, scene.obj, physics=physics)
        np.testing.assert_array_equal(with_tilt.stable, without.stable)


def test_a_tilt_of_another_length_is_refused(bucket_pairs):
    scene, X_WG, contacts = bucket_pairs
    tilt = scene.object_tilt(X_WG[:3])
    with pytest.raises(ValueError, match="tilt has 3 pairs"):
        force_closure(
            contacts.points, contacts.normals, scene.obj, tilt=tilt, grippers=scene.grippers
        )


def test_the_admissible_scale_keeps_each_pressure_centre_on_its_side_of_the_patch():
    # One patch with u_1 = x, u_2 = y, K = (2, 4) N m / rad; reaches along -u_1, +u_1 and
    # -u_2, +u_2 of 1, 2 and 3, 5 mm; 10 N pressing. A moment about u_1 moves the centre of
    # pressure along +u_2 when positive (reach 5 mm: 0.05 N m), along -u_2 when negative
    # (3 mm); about u_2 along -u_1 when positive (1 mm), +u_1 when negative (2 mm).
    u_W = np.zeros((4, 4, 2, 3))
    u_W[:, :, 0] = [1.0, 0.0, 0.0]
    u_W[:, :, 1] = [0.0, 1.0, 0.0]
    stiffness = np.zeros((4, 4, 2))
    stiffness[:, 0] = [2.0, 4.0]
    extent = np.ones((4, 4, 2, 2))
    extent[:, 0] = [[0.001, 0.002], [0.003, 0.005]]
    tilt = ObjectTilt(u_W, stiffness, extent, np.full(4, 1.0))
    f_n = np.full((4, 4), 10.0)
    theta = np.array([[0.1, 0, 0], [-0.1, 0, 0], [0, 0.1, 0], [0, -0.1, 0]])
    # Moments 0.2, -0.2, 0.4, -0.4 N m against limits 0.05, 0.03, 0.01, 0.02 N m.
    np.testing.assert_allclose(
        tilt.admissible_scale(theta, f_n), [0.25, 0.15, 0.025, 0.05], rtol=1e-12
    )
    # The ball: at 0.02 rad allowed, a 0.1 rad rotation about z (no moment here) scales to 0.2.
    ball = ObjectTilt(u_W, stiffness, extent, np.full(4, 0.02))
    z = np.tile([0.0, 0.0, 0.1], (4, 1))
    np.testing.assert_allclose(ball.admissible_scale(z, f_n), 0.2, rtol=1e-12)
    # No pressing force, no moment: only theta = 0.
    assert tilt.admissible_scale(theta, np.zeros((4, 4)))[0] == 0.0


@pytest.fixture(scope="module")
def tilt_stage(bucket_pairs):
    """The pairs that point contacts leave unstable (the tilt's own stage), their grasp
    matrices and tilt, and the MathematicalProgram reference's residuals with the tilt."""
    scene, X_WG, contacts = bucket_pairs
    physics = resolve_physics(scene.obj, "physical", grippers=scene.grippers)
    point = force_closure(contacts.points, contacts.normals, scene.obj, physics=physics)
    todo = np.flatnonzero(~point.stable & (point.rank == 6))
    R_WC = contact_frames(contacts.normals[todo])
    G = grasp_matrix_from_frames(contacts.points[todo], R_WC, physics.p_WCm)
    tilted = scene.object_tilt(X_WG).take(todo)
    program = ForceClosureProgram(
        mu=physics.mu,
        f_max=physics.f_max,
        w_ext=physics.w_ext,
        force_bound="normal",
        object_tilt=True,
    )
    reference = program.solve_batch(G, tilted)
    assert reference.success.all()
    independent = _independent_labels(scene, X_WG, contacts, physics)[todo]
    return physics, G, tilted, reference.residual, independent


def _check_admissible(f, theta, tilt, mu, f_max):
    """Forces in their truncated cones, the rotation in its ball, every patch moment within
    the normal force times its reach: checked from scratch, pair by pair (to the projection's
    rounding, 1e-12 N)."""
    assert force_set("normal").contains(f, mu, f_max, slack=1e-12, axis=-1).all()
    assert np.all(np.linalg.norm(theta, axis=1) <= tilt.rotation * (1 + 1e-12))
    for k in range(len(f)):
        for i in range(4):
            for j in range(2):
                m = tilt.stiffness[k, i, j] * tilt.u_W[k, i, j] @ theta[k]
                # +m_1 moves the centre along +u_2, +m_2 along -u_1.
                side = (1, 1) if j == 0 else (0, 0)
                if m < 0:
                    side = (1, 0) if j == 0 else (0, 1)
                assert abs(m) <= tilt.extent[k, i, side[0], side[1]] * f[k, i, 2] * (1 + 1e-9)


def test_the_batched_tilt_solver_proves_the_independent_programs_labels_and_optima(tilt_stage):
    physics, G, tilt, reference, independent = tilt_stage
    kwargs = {"mu": physics.mu, "f_max": physics.f_max, "threshold": physics.threshold}
    exact = solve_tilt_batched(G, physics.w_ext, tilt, gap_atol=1e-7, **kwargs)
    labels = solve_tilt_batched(G, physics.w_ext, tilt, **kwargs)
    assert exact.certified.mean() > 0.95 and labels.certified.mean() > 0.95
    for solution in (exact, labels):
        ok = solution.certified
        np.testing.assert_array_equal(solution.stable[ok], independent[ok])
        _check_admissible(
            solution.f_C[ok], solution.theta[ok], tilt.take(ok), physics.mu, physics.f_max
        )
        wrench = np.einsum("nab,nb->na", G[ok], solution.f_C[ok].reshape(-1, 12))
        wrench += physics.w_ext
        wrench[:, 3:] += np.einsum("nab,nb->na", tilt.take(ok).torque_map(), solution.theta[ok])
        np.testing.assert_allclose(
            np.linalg.norm(wrench, axis=1), solution.residual[ok], rtol=1e-9, atol=1e-12
        )
        assert np.all(solution.lower_bound <= solution.residual + 1e-12)
        # No admissible forces and rotation do better than the proven bound: not the reference's.
        assert np.all(solution.lower_bound[ok] <= reference[ok] + 1e-9)
    assert independent.any() and not independent.all()
    # With exact residuals the optimum is proven to 1e-7 N + 1e-6 of itself, and the reference
    # (Clarabel, its solution made exactly admissible) is never better, nor far worse.
    ok = exact.certified
    gap = exact.residual[ok] - exact.lower_bound[ok]
    assert np.all(gap[~exact.stable[ok]] <= 1e-7 + 1e-6 * exact.residual[ok][~exact.stable[ok]])
    assert np.all(exact.residual[ok] <= reference[ok] + 1e-6)
    assert np.all(reference[ok] <= exact.residual[ok] + 1e-5)
    assert np.all(exact.residual[ok & exact.stable] <= physics.threshold / 2)


def test_the_tilts_dual_bound_holds_for_any_multipliers_and_is_tight_at_the_optimum(tilt_stage):
    physics, G, tilt, reference, _ = tilt_stage
    kwargs = {"mu": physics.mu, "f_max": physics.f_max}
    exact = solve_tilt_batched(
        G, physics.w_ext, tilt, threshold=physics.threshold, gap_atol=1e-7, **kwargs
    )
    ok = exact.certified & ~exact.stable
    best = np.minimum(exact.residual, reference)  # admissible points: r* is at most this
    rng = np.random.default_rng(1)
    for scale in (1.0, 30.0, 1000.0):  # 1 / m: up to moments of many times the normal force
        y = rng.normal(size=(len(G), 6))
        multipliers = scale * rng.uniform(size=(len(G), 4, 2, 2))
        bound = tilt_residual_lower_bound(G, physics.w_ext, tilt, y, multipliers, **kwargs)
        assert np.all(bound <= best + 1e-9)
    with pytest.raises(ValueError, match=">= 0"):
        tilt_residual_lower_bound(G, physics.w_ext, tilt, y, -multipliers, **kwargs)
    assert ok.sum() >= 10
    # Tight: the solver's own bound (its direction and multipliers) meets its admissible optimum.
    np.testing.assert_allclose(exact.lower_bound[ok], exact.residual[ok], rtol=1e-6, atol=1e-7)


def test_without_stiffness_the_tilt_solver_finds_the_point_contacts_optimum(tilt_stage):
    physics, G, tilt, _, _ = tilt_stage
    stiff = ObjectTilt(tilt.u_W, 0.0 * tilt.stiffness, tilt.extent, tilt.rotation)
    kwargs = {"mu": physics.mu, "f_max": physics.f_max, "threshold": physics.threshold}
    tilted = solve_tilt_batched(G, physics.w_ext, stiff, gap_atol=1e-7, **kwargs)
    point = dg.stability.solve_force_closure_batched(
        G, physics.w_ext, force_bound="normal", **kwargs
    )
    ok = tilted.certified & point.certified
    assert ok.mean() > 0.95
    assert not tilted.stable.any()
    np.testing.assert_allclose(tilted.residual[ok], point.residual[ok], rtol=1e-5, atol=1e-6)


def test_a_limit_of_no_reach_leaves_the_pair_to_the_reference(tilt_stage):
    physics, G, tilt, _, _ = tilt_stage
    extent = tilt.extent.copy()
    extent[0, 1, 0, 0] = 0.0  # no reach along -u_1 on one patch of the first pair
    flat = ObjectTilt(tilt.u_W, tilt.stiffness, extent, tilt.rotation)
    solution = solve_tilt_batched(
        G[:3],
        physics.w_ext,
        flat.take(np.arange(3)),
        mu=physics.mu,
        f_max=physics.f_max,
        threshold=physics.threshold,
    )
    assert not solution.certified[0]
    assert solution.certified[1:].all()


def test_the_reference_raises_a_barely_pressing_patch_rather_than_losing_the_rotation():
    # One pair; patch 0 presses with 1e-9 N but its moment about u_1 = x at theta = 0.01 rad
    # about x is K theta = 2e-2 N m against a reach of 5 mm: the limit wants f_n >= 4 N. Scaling
    # theta into 5e-12 N m would keep a 2.5e-10 share of the torque; raising f_n to 4 N (within
    # f_max = 10 N, the friction cone unchanged) keeps all of it.
    u_W = np.zeros((1, 4, 2, 3))
    u_W[0, :, 0] = [1.0, 0.0, 0.0]
    u_W[0, :, 1] = [0.0, 1.0, 0.0]
    stiffness = np.zeros((1, 4, 2))
    stiffness[0, 0, 0] = 2.0
    tilt = ObjectTilt(u_W, stiffness, np.full((1, 4, 2, 2), 0.005), np.array([0.05]))
    f_C = np.zeros((1, 4, 3))
    f_C[0, :, 2] = [1e-9, 3.0, 3.0, 3.0]
    theta = np.array([[0.01, 0.0, 0.0]])
    # The wrench is a torque the rotation cancels exactly; the forces carry nothing (G = 0).
    G, w_ext = np.zeros((1, 6, 12)), np.array([0.0, 0.0, 0.0, -0.02, 0.0, 0.0])
    forces, torque = _admissible_tilt(G, f_C, theta, tilt, w_ext, np.full(4, 10.0))
    np.testing.assert_allclose(forces[0, :, 2], [4.0, 3.0, 3.0, 3.0], rtol=1e-12)
    np.testing.assert_allclose(torque[0], [0.0, 0.0, 0.0, 0.02, 0.0, 0.0], rtol=1e-12)
    # Where raising costs more residual than the torque is worth, the scaled rotation is kept:
    # the raised normal force pushes 4 N against a wrench that needs none.
    G[0, 2, 2] = 1.0
    forces, torque = _admissible_tilt(G, f_C, theta, tilt, w_ext, np.full(4, 10.0))
    assert forces[0, 0, 2] == 1e-9 and abs(torque[0, 3]) < 1e-9
