"""learning.diffusion.se3: SO(3) exp/log against scipy (near 0 and pi too), pairs, Haar
rotations."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy import stats
from scipy.spatial.transform import Rotation

from learning.diffusion.schedule import noise_std
from learning.diffusion.se3 import (
    coordinates_to_pairs,
    coordinates_to_poses,
    nearest_rotation,
    pairs_to_coordinates,
    poses_to_coordinates,
    random_rotations,
    so3_exp,
    so3_log,
)

torch.set_num_threads(1)


def _rotvecs_with_angles(angles: np.ndarray, seed: int) -> np.ndarray:
    axes = np.random.default_rng(seed).normal(size=(len(angles), 3))
    return axes / np.linalg.norm(axes, axis=1, keepdims=True) * angles[:, None]


# Random angles plus the two ends where the closed forms divide by a vanishing sine.
ANGLES = np.concatenate(
    [
        np.random.default_rng(0).uniform(0, math.pi, 200),
        [0.0, 1e-12, 1e-9, 1e-7, 1e-6, 1e-4, 9.99e-4, 1.001e-3],
        math.pi - np.array([1e-6, 3e-7, 1e-7, 1e-8, 1e-3, 9.9e-3, 1.01e-2]),
    ]
)


def test_exp_matches_scipy():
    w = _rotvecs_with_angles(ANGLES, 1)
    R = so3_exp(torch.tensor(w)).numpy()
    np.testing.assert_allclose(R, Rotation.from_rotvec(w).as_matrix(), atol=1e-14)


def test_log_matches_scipy_and_exp_log_is_identity():
    w = _rotvecs_with_angles(ANGLES, 2)
    R = Rotation.from_rotvec(w).as_matrix()
    log = so3_log(torch.tensor(R)).numpy()
    # Below pi the rotation vector is unique: compare it directly.
    np.testing.assert_allclose(log, Rotation.from_matrix(R).as_rotvec(), atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(log, axis=1), ANGLES, atol=1e-9)
    np.testing.assert_allclose(so3_exp(torch.tensor(log)).numpy(), R, atol=1e-12)


def test_log_at_exactly_pi_gives_a_valid_axis():
    # At pi both signs are correct; exp(log R) must still be R.
    for axis in ([1.0, 0, 0], [0, 0, 1.0], [1.0, 2.0, -2.0]):
        u = np.array(axis) / np.linalg.norm(axis)
        R = Rotation.from_rotvec(math.pi * u).as_matrix()
        w = so3_log(torch.tensor(R)).numpy()
        assert abs(np.linalg.norm(w) - math.pi) < 1e-12
        assert abs(abs(w @ u) - math.pi) < 1e-9
        np.testing.assert_allclose(so3_exp(torch.tensor(w)).numpy(), R, atol=1e-12)


@pytest.mark.parametrize("scale", [0.0, 1e-5, 5e-4, 0.3, 2.0])
def test_exp_is_twice_differentiable_on_both_branches(scale):
    w = torch.tensor([[0.3, -0.5, 0.8]], dtype=torch.float64) * scale
    w = (w + (1e-7 if scale == 0 else 0)).requires_grad_(True)
    assert torch.autograd.gradcheck(so3_exp, (w,))
    assert torch.autograd.gradgradcheck(so3_exp, (w,))


def test_log_gradient_matches_finite_differences_away_from_pi():
    R = torch.tensor(Rotation.from_rotvec([0.4, -1.1, 2.0]).as_matrix()).requires_grad_(True)
    assert torch.autograd.gradcheck(so3_log, (R,))


def test_pose_and_pair_coordinates_round_trip():
    rng = np.random.default_rng(3)
    X = np.tile(np.eye(4), (5, 2, 1, 1))
    X[..., :3, :3] = Rotation.random(10, random_state=4).as_matrix().reshape(5, 2, 3, 3)
    X[..., :3, 3] = rng.normal(size=(5, 2, 3))
    x = pairs_to_coordinates(torch.tensor(X))
    assert x.shape == (5, 12)
    # The order is [p_left, w_left, p_right, w_right].
    np.testing.assert_allclose(x[:, :3].numpy(), X[:, 0, :3, 3])
    w_right = Rotation.from_matrix(X[:, 1, :3, :3]).as_rotvec()
    np.testing.assert_allclose(x[:, 9:].numpy(), w_right, atol=1e-12)
    np.testing.assert_allclose(coordinates_to_pairs(x).numpy(), X, atol=1e-12)
    single = poses_to_coordinates(torch.tensor(X[:, 0]))
    np.testing.assert_allclose(coordinates_to_poses(single).numpy(), X[:, 0], atol=1e-12)


def test_random_rotations_are_haar_distributed():
    R = random_rotations(20000, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    np.testing.assert_allclose(
        R.transpose(1, 2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    np.testing.assert_allclose(torch.det(R).numpy(), 1.0, atol=1e-12)
    # Haar measure: E[R] = 0 and P(angle <= a) = (a - sin a) / pi.
    assert np.abs(R.mean(0).numpy()).max() < 0.02
    angles = np.linalg.norm(Rotation.from_matrix(R.numpy()).as_rotvec(), axis=1)
    result = stats.kstest(angles, lambda a: (a - np.sin(a)) / np.pi)
    assert result.pvalue > 0.01


def test_noise_std_against_its_limits():
    # (s^(2t) - 1) / (2 ln s) ~ t for small t; at t = 1 with s = 0.5: sqrt(0.75 / (2 ln 2)).
    t = torch.tensor([1e-6, 1.0], dtype=torch.float64)
    std = noise_std(t, 0.5).numpy()
    assert abs(std[0] - 1e-3) < 1e-6
    assert abs(std[1] - math.sqrt(0.75 / (2 * math.log(2)))) < 1e-12


def test_nearest_rotation_removes_drift():
    R = torch.tensor(Rotation.from_rotvec([0.3, 0.2, -0.1]).as_matrix())
    drifted = R + 1e-6 * torch.randn(3, 3, generator=torch.Generator().manual_seed(0)).double()
    fixed = nearest_rotation(drifted)
    np.testing.assert_allclose(fixed.T @ fixed, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(fixed.numpy(), R.numpy(), atol=1e-5)
