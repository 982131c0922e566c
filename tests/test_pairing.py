"""Pairing: DG16M's distance threshold, exact gripper-gripper collision, Table 4.3 baselines."""

from __future__ import annotations

import numpy as np
import pytest

import drake_grasp as dg
from drake_grasp.pairing import (
    PairingConfig,
    all_combinations,
    candidate_pairs,
    farthest_pairs,
    grippers_collide,
    obb_overlap,
    pair_distances,
    random_pairs,
)
from drake_grasp.sampling import SamplingConfig, grasp_centers, sample_single_grasps
from drake_grasp.scene import SceneConfig


@pytest.fixture(scope="module")
def setup():
    obj = dg.load_object("chair", seed=0)
    grippers = (dg.load_gripper("panda_hand"), dg.load_gripper("robotiq_2f85"))
    scene = dg.GraspScene(obj, grippers, config=SceneConfig(approach_sweep=0.05))
    cfg = SamplingConfig(num_grasps=60)
    left = sample_single_grasps(scene, arm=0, config=cfg, seed=0)
    right = sample_single_grasps(scene, arm=1, config=cfg, seed=1)
    return obj, grippers, left, right


def test_obb_overlap_simple_cases():
    I = np.eye(3)
    h = np.array([0.5, 0.5, 0.5])
    assert obb_overlap(np.zeros(3), I, h, np.array([0.99, 0, 0]), I, h)
    assert not obb_overlap(np.zeros(3), I, h, np.array([1.01, 0, 0]), I, h)
    # Rotated 45 deg about z: the corner reaches 0.5 + 0.707.
    c, s = np.cos(np.pi / 4), np.sin(np.pi / 4)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    assert obb_overlap(np.zeros(3), I, h, np.array([1.15, 0, 0]), R, h)
    assert not obb_overlap(np.zeros(3), I, h, np.array([1.25, 0, 0]), R, h)
    # Separated only along an edge-edge cross axis.
    R2 = np.array([[1, 0, 0], [0, c, -s], [0, s, c]]) @ np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    p = np.array([0.85, 0.85, 0.0])
    assert obb_overlap(np.zeros(3), I, h, p, R2, h) == obb_overlap(p, R2, h, np.zeros(3), I, h)


def test_gripper_collision_matches_the_drake_scene(setup):
    obj, grippers, left, right = setup
    combos = all_combinations(len(left), len(right), same_set=False)
    c_l = grasp_centers(left.X_WG, grippers[0].tcp_offset)
    c_r = grasp_centers(right.X_WG, grippers[1].tcp_offset)
    d = np.linalg.norm(c_l[combos[:, 0]] - c_r[combos[:, 1]], axis=1)
    rng = np.random.default_rng(0)
    near = np.flatnonzero(d < 0.2)
    pick = np.concatenate(
        [
            rng.choice(near, min(250, len(near)), replace=False),
            rng.choice(len(combos), 50, replace=False),
        ]
    )
    X_WG = np.stack([left.X_WG[combos[pick, 0]], right.X_WG[combos[pick, 1]]], axis=1)
    reference = dg.GraspScene(obj, grippers).contacts(X_WG).gripper_collision
    mine = grippers_collide(X_WG[:, 0], X_WG[:, 1], grippers)
    assert reference.sum() > 10
    np.testing.assert_array_equal(mine, reference)


def test_candidate_pairs_heterogeneous(setup):
    _, grippers, left, right = setup
    pairs = candidate_pairs(left.X_WG, right.X_WG, grippers, same_set=False)
    assert pairs.num_combinations == len(left) * len(right)
    assert pairs.num_combinations == len(pairs) + pairs.num_too_close + pairs.num_gripper_collision
    assert np.all(pair_distances(left.X_WG, right.X_WG, pairs.index, grippers) > 0.1)
    X_l, X_r = left.X_WG[pairs.index[:, 0]], right.X_WG[pairs.index[:, 1]]
    assert not grippers_collide(X_l, X_r, grippers).any()


def test_candidate_pairs_homogeneous_is_n_choose_2(setup):
    _, grippers, left, _ = setup
    g = (grippers[0], grippers[0])
    pairs = candidate_pairs(
        left.X_WG, left.X_WG, g, same_set=True, config=PairingConfig(min_distance=0.0)
    )
    assert pairs.num_combinations == len(left) * (len(left) - 1) // 2
    assert np.all(pairs.index[:, 0] < pairs.index[:, 1])


def test_baselines(setup):
    _, grippers, left, right = setup
    r = random_pairs(len(left), len(left), 500, same_set=True, seed=0)
    assert r.shape == (500, 2) and np.all(r[:, 0] != r[:, 1]) and r.max() < len(left)
    np.testing.assert_array_equal(r, random_pairs(len(left), len(left), 500, same_set=True, seed=0))
    f = farthest_pairs(left.X_WG, right.X_WG, grippers, 20, same_set=False)
    c_l = grasp_centers(left.X_WG, grippers[0].tcp_offset)
    c_r = grasp_centers(right.X_WG, grippers[1].tcp_offset)
    d_f = np.linalg.norm(c_l[f[:, 0]] - c_r[f[:, 1]], axis=1)
    combos = all_combinations(len(left), len(right), same_set=False)
    d_all = np.linalg.norm(c_l[combos[:, 0]] - c_r[combos[:, 1]], axis=1)
    assert d_f.min() >= np.sort(d_all)[-20] - 1e-12
