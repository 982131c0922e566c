"""learning.networks.encoders and learning.cgdf.model: VN equivariance, the bilinear sampler,
invariances."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

import drake_grasp as dg
from learning.cgdf.config import preset_config
from learning.cgdf.model import CGDF, QUERY_BOX_MARGIN, gripper_query_points
from learning.networks.encoders import (
    VNPointNet,
    bilinear_sample,
    grid_lookup,
    knn_cross_features,
    vn_max_pool_cells,
)

torch.set_num_threads(1)


def _cloud(n=64, seed=0) -> torch.Tensor:
    return torch.tensor(np.random.default_rng(seed).normal(size=(2, n, 3)) * 0.1)


def _rotate(features: torch.Tensor, R: torch.Tensor) -> torch.Tensor:
    return torch.einsum("ij,bcjn->bcin", R, features)


@pytest.mark.parametrize("pool", ["none", "global"])
def test_vn_features_rotate_with_the_cloud(pool):
    torch.manual_seed(0)
    net = VNPointNet(c_dim=4, hidden=8, blocks=3, knn=8, pool=pool).double()
    p = _cloud()
    p = p - p.mean(1, keepdim=True)
    R = torch.tensor(Rotation.from_rotvec([0.7, -1.9, 0.4]).as_matrix())
    rotated = net(p @ R.T)
    assert rotated.shape == (2, 4, 3, 64)
    np.testing.assert_allclose(rotated.detach(), _rotate(net(p), R).detach(), atol=1e-10)


def test_cross_features_and_pooling_are_equivariant():
    p = _cloud()
    R = torch.tensor(Rotation.from_rotvec([-0.3, 0.2, 2.5]).as_matrix())
    f, f_rot = knn_cross_features(p, 6), knn_cross_features(p @ R.T, 6)
    np.testing.assert_allclose(
        f_rot.flatten(3), _rotate(f.flatten(3), R), atol=1e-12
    )  # kNN indices are rotation invariant, so the same neighbours are found
    x = torch.randn(2, 5, 3, 64, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    cells = torch.randint(0, 7, (2, 64), generator=torch.Generator().manual_seed(2))
    pooled = vn_max_pool_cells(x, cells, 7)
    np.testing.assert_allclose(
        vn_max_pool_cells(_rotate(x, R), cells, 7), _rotate(pooled, R), atol=1e-12
    )
    # Every pooled vector is the longest of its cell (checked by brute force).
    for b, c, n in [(0, 0, 0), (1, 4, 17), (0, 2, 63)]:
        members = torch.nonzero(cells[b] == cells[b, n])[:, 0]
        longest = members[x[b, c, :, members].norm(dim=0).argmax()]
        np.testing.assert_array_equal(pooled[b, c, :, n], x[b, c, :, longest])


def _planes_and_points():
    g = torch.Generator().manual_seed(0)
    planes = torch.randn(2, 3, 5, 7, dtype=torch.float64, generator=g)
    # Away from cell borders (the floor's kinks) and including points beyond the edges.
    uv = torch.rand(2, 11, 2, dtype=torch.float64, generator=g) * 1.3 - 0.15
    return planes, uv


def test_bilinear_sampler_agrees_with_grid_sample():
    planes, uv = _planes_and_points()
    ours = bilinear_sample(planes, uv)
    reference = torch.nn.functional.grid_sample(
        planes,
        (2 * uv - 1)[:, :, None],
        mode="bilinear",
        align_corners=True,
        padding_mode="border",
    )[..., 0]
    np.testing.assert_allclose(ours, reference, atol=1e-14)


def test_bilinear_sampler_is_twice_differentiable():
    planes, uv = _planes_and_points()
    uv = uv.clamp(0.01, 0.99)  # gradcheck's steps must not cross the clamped border
    planes.requires_grad_(True)
    uv.requires_grad_(True)
    assert torch.autograd.gradcheck(bilinear_sample, (planes, uv))
    assert torch.autograd.gradgradcheck(bilinear_sample, (planes, uv))


def test_grid_lookup_has_the_bilinear_samplers_values_and_first_derivatives():
    planes, uv = _planes_and_points()
    planes.requires_grad_(True)
    uv.requires_grad_(True)
    weights = torch.randn(2, 3, 11, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    derivatives = []
    for lookup in (bilinear_sample, grid_lookup):
        value = lookup(planes, uv)
        derivatives.append((value, *torch.autograd.grad((weights * value).sum(), (planes, uv))))
    for ours, reference in zip(derivatives[0], derivatives[1], strict=True):
        np.testing.assert_allclose(ours.detach(), reference.detach(), atol=1e-12)
    # Beyond the border both are flat in uv (the clamped coordinate), inside they are not.
    outside = (uv.detach() < 0) | (uv.detach() > 1)
    assert outside.any() and (~outside).any()
    assert torch.all(derivatives[1][2][outside] == 0)
    assert derivatives[1][2][~outside].abs().min() > 0


def test_a_tri_plane_models_energy_gradient_is_the_same_in_eval_and_training_mode(gripper):
    # Eval mode samples the planes with grid_sample (a Langevin step's one derivative); training
    # mode with the twice-differentiable sampler. Dropout 0: the two modes then compute the same.
    config = dataclasses.replace(preset_config("tiny").model, dropout=0.0)
    torch.manual_seed(0)
    model = CGDF(config, gripper_query_points(gripper, config.query_points)).double()
    context = model.encode(_cloud(128))
    X = torch.eye(4, dtype=torch.float64).repeat(2, 5, 1, 1)
    X[..., :3, :3] = torch.tensor(Rotation.random(10, random_state=1).as_matrix()).view(2, 5, 3, 3)
    X[..., :3, 3] = 0.1 * torch.randn(2, 5, 3, dtype=torch.float64)
    t = torch.full((2, 5), 0.3, dtype=torch.float64)
    gradients = []
    for training in (True, False):
        model.train(training)
        pose = X.clone().requires_grad_(True)
        energy = model.energy(context, pose, t)
        gradients.append((energy, *torch.autograd.grad(energy.sum(), pose)))
    for train_value, eval_value in zip(*gradients, strict=True):
        np.testing.assert_allclose(eval_value.detach(), train_value.detach(), atol=1e-10)
    assert gradients[1][1].abs().max() > 1e-6


@pytest.fixture(scope="module")
def gripper():
    return dg.load_gripper("panda_hand")


@pytest.mark.parametrize("encoder", ["local", "global"])
def test_energy_is_invariant_to_a_joint_translation(gripper, encoder):
    config = preset_config("tiny").model
    config = dataclasses.replace(config, encoder=encoder)
    torch.manual_seed(0)
    model = CGDF(config, gripper_query_points(gripper, config.query_points)).double().eval()
    cloud = _cloud(128)
    X = torch.eye(4, dtype=torch.float64).repeat(2, 5, 1, 1)
    X[..., :3, :3] = torch.tensor(Rotation.random(10, random_state=0).as_matrix()).view(2, 5, 3, 3)
    X[..., :3, 3] = 0.1 * torch.randn(2, 5, 3, dtype=torch.float64)
    t = torch.full((2, 5), 0.3, dtype=torch.float64)
    d = torch.tensor([0.7, -1.3, 0.25], dtype=torch.float64)
    moved = X.clone()
    moved[..., :3, 3] += d
    e = model.energy(model.encode(cloud), X, t)
    e_moved = model.energy(model.encode(cloud + d), moved, t)
    np.testing.assert_allclose(e_moved.detach(), e.detach(), atol=1e-10)
    # ... and it does depend on where the grasps are relative to the cloud.
    shifted = X.clone()
    shifted[..., :3, 3] += 0.05
    assert (model.energy(model.encode(cloud), shifted, t) - e).abs().max() > 1e-6


def test_query_points_come_from_each_grippers_geometry(gripper):
    panda = gripper_query_points(gripper, 30)
    robotiq = gripper_query_points(dg.load_gripper("robotiq_2f85"), 30)
    assert panda.shape == robotiq.shape == (30, 3)
    # The Robotiq's fingers reach 0.15 m along +z (its SDF), the Franka hand's 0.1124 m.
    assert 0.10 < panda[:, 2].max() <= 0.1124 and 0.13 < robotiq[:, 2].max() <= 0.15
    assert panda[:, 2].min() >= -QUERY_BOX_MARGIN
    # The Franka's open boxes span x +-0.102 m, wider than the Robotiq's +-0.065 m.
    assert np.abs(panda[:, 0]).max() > 0.09 > np.abs(robotiq[:, 0]).max()


def test_paper_model_has_the_released_size(gripper):
    config = preset_config("paper").model
    model = CGDF(config, gripper_query_points(gripper, config.query_points))
    count = sum(p.numel() for p in model.parameters())
    unet = sum(p.numel() for p in model.encoder.unet.parameters())
    assert 30e6 < count < 38e6  # DESIGN.md: about 34 M, ~94 % of them in the U-Net
    assert 0.9 < unet / count < 0.97
    assert model.features.layers[0].in_features == 3 * 44 + 3 + config.time_dim
    assert model.energy_head[0].in_features == 210


def _concatenated_feature_net(features, static, time):
    """The feature net as its layers are written: the whole input [static, time] concatenated,
    and again before the skip layer (what ``FeatureNet``'s split weights must reproduce)."""
    x = torch.cat([static, time.expand(*static.shape[:-1], -1)], -1)
    h = x
    for i, layer in enumerate(features.layers):
        if i == features.skip and i > 0:
            h = torch.cat([h, x], -1)
        h = torch.relu(layer(h))
    return features.out(h)


@pytest.mark.parametrize("skip", [0, 1, 2])
def test_the_split_feature_net_is_the_concatenated_one(gripper, skip):
    # Its layers read the static part and the time through their own weight columns, the
    # time's once per grasp: the same function as concatenating them, value and gradient.
    config = dataclasses.replace(
        preset_config("tiny").model, dropout=0.0, feature_skip=skip, feature_layers=3
    )
    torch.manual_seed(0)
    model = CGDF(config, gripper_query_points(gripper, config.query_points)).double()
    c_static = model.features.c_static
    static = torch.randn(2, 5, 7, c_static, dtype=torch.float64, requires_grad=True)
    time = torch.randn(2, 5, 1, config.time_dim, dtype=torch.float64, requires_grad=True)
    ours = model.features(static, time)
    reference = _concatenated_feature_net(model.features, static, time)
    torch.testing.assert_close(ours, reference, rtol=0, atol=1e-12)
    weights = torch.randn_like(ours)
    for got, expected in zip(
        torch.autograd.grad((ours * weights).sum(), (static, time)),
        torch.autograd.grad((reference * weights).sum(), (static, time)),
        strict=True,
    ):
        torch.testing.assert_close(got, expected, rtol=0, atol=1e-12)
    # A wrong column split (the time read as the first static columns) is caught.
    wrong = _concatenated_feature_net(model.features, static.flip(-1), time)
    assert (wrong - ours).abs().max() > 1e-6


def test_descriptors_at_several_times_read_the_points_once_and_equal_one_time_each(
    gripper, monkeypatch
):
    config = dataclasses.replace(preset_config("tiny").model, dropout=0.0)
    torch.manual_seed(0)
    model = CGDF(config, gripper_query_points(gripper, config.query_points)).double().eval()
    context = model.encode(_cloud(128))
    X = torch.eye(4, dtype=torch.float64).repeat(2, 5, 1, 1)
    X[..., :3, :3] = torch.tensor(Rotation.random(10, random_state=2).as_matrix()).view(2, 5, 3, 3)
    X[..., :3, 3] = 0.1 * torch.randn(2, 5, 3, dtype=torch.float64)
    times = [torch.full((2, 5), 0.4, dtype=torch.float64), torch.rand(2, 5, dtype=torch.float64)]
    reads = []
    point_static = CGDF.point_static

    def counted(self, context, p):
        reads.append(p.shape)
        return point_static(self, context, p)

    monkeypatch.setattr(CGDF, "point_static", counted)
    p_WQ = (X[..., None, :3, :3] @ model.query_points_G[..., None])[..., 0]
    p_WQ = p_WQ + X[..., None, :3, 3]
    together = model.query_outputs(context, p_WQ, times)
    assert len(reads) == 1
    for t, descriptor in zip(times, together, strict=True):
        # Each grasp's points at its own time, through the concatenated net.
        points = p_WQ.reshape(2, -1, 3)
        t_Q = t[..., None].expand(2, 5, config.query_points).reshape(2, -1)
        expected = _concatenated_feature_net(
            model.features, point_static(model, context, points), model.time_features(t_Q)
        )
        torch.testing.assert_close(descriptor, expected.reshape(2, 5, -1), rtol=0, atol=1e-12)
        torch.testing.assert_close(descriptor, model.descriptor(context, X, t), rtol=0, atol=1e-12)
    # The SDF is channel 0 at time zero.
    points = p_WQ.reshape(2, -1, 3)
    expected = _concatenated_feature_net(
        model.features,
        point_static(model, context, points),
        model.time_features(torch.zeros(points.shape[:2], dtype=torch.float64)),
    )[..., 0]
    torch.testing.assert_close(model.sdf(context, points), expected, rtol=0, atol=1e-12)
