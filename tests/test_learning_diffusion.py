"""learning.diffusion.losses and learning.diffusion.langevin on energies whose answers are known in
closed form.

The exact energy of data at x0 perturbed with std(t) is E = |x - x0|^2 / (2 std(t)^2): its
denoising loss must vanish, Langevin dynamics on it must end at x0, and the sign-flipped energy
must do neither (this is the check for a sign error in the target or in the update).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

import drake_grasp as dg
from drake_grasp.pairing import grippers_collide
from drake_grasp.poses import grasp_centers
from learning.cgdf.config import SamplerConfig
from learning.cgdf.sampler import max_energy
from learning.diffusion.langevin import (
    energy_filter,
    energy_gradient,
    frozen_parameters,
    langevin,
)
from learning.diffusion.losses import denoising_loss, sdf_loss
from learning.diffusion.schedule import DiffusionConfig, noise_std
from learning.diffusion.se3 import poses_to_coordinates
from learning.generation.objects import farthest_point_sampling
from learning.generation.pairs import farthest_region_pairs, region_pairs
from learning.generation.regions import TargetRegion, parse_target_region

torch.set_num_threads(1)
SIGMA = 0.5
X0 = torch.tensor([0.3, -0.2, 0.1, 0.2, 0.1, -0.3], dtype=torch.float64)


def quadratic_energy(x0: torch.Tensor, sign: float = 1.0, k: float = 1.0):
    """The exact perturbed log density of a point mass at pose x0 = [p0 (m), w0], in the
    diffusion's coordinates [k p, w]."""
    scale = torch.tensor([k, k, k, 1.0, 1.0, 1.0], dtype=x0.dtype)

    def energy(X, t):
        x = poses_to_coordinates(X, k)
        return sign * ((x - scale * x0) ** 2).sum(-1) / (2 * noise_std(t, SIGMA) ** 2)

    return energy


def _pose(x: torch.Tensor) -> torch.Tensor:
    from learning.diffusion.se3 import coordinates_to_poses

    return coordinates_to_poses(x)


@pytest.mark.parametrize("k", [1.0, 8.0])
def test_denoising_target_vanishes_on_the_exact_energy_and_catches_a_flipped_sign(k):
    g = torch.Generator().manual_seed(0)
    X = _pose(X0.expand(64, 6))
    t = 1e-4 + 0.1 * torch.rand(64, generator=g, dtype=torch.float64)
    z = torch.randn(64, 6, generator=g, dtype=torch.float64)
    kwargs = {"sigma": SIGMA, "t": t, "z": z, "translation_scale": k}
    exact = denoising_loss(quadratic_energy(X0, k=k), X, **kwargs)
    flipped = denoising_loss(quadratic_energy(X0, -1.0, k=k), X, **kwargs)
    # A loss in scaled coordinates whose energy is metric (k ignored) does not vanish.
    if k != 1.0:
        assert float(denoising_loss(quadratic_energy(X0), X, **kwargs).detach()) > 0.1
    assert float(exact.detach()) < 1e-8
    expected = 2 * (z / noise_std(t, SIGMA)[:, None]).abs().mean()  # |-g - g| = 2 |z / std|
    assert float(flipped.detach()) == pytest.approx(float(expected), rel=1e-9)


@pytest.mark.parametrize("k", [1.0, 8.0])
def test_the_noise_parametrisation_vanishes_on_the_exact_energy_times_std(k):
    # "noise": the network outputs E~ = std E, and the loss L1(dE~/dx~, z) vanishes on it.
    g = torch.Generator().manual_seed(1)
    X = _pose(X0.expand(64, 6))
    t = 1e-5 + torch.rand(64, generator=g, dtype=torch.float64)
    z = torch.randn(64, 6, generator=g, dtype=torch.float64)
    exact = quadratic_energy(X0, k=k)

    def network(X, t):
        return exact(X, t) * noise_std(t, SIGMA)

    kwargs = {"sigma": SIGMA, "t": t, "z": z, "translation_scale": k}
    assert float(denoising_loss(network, X, parametrisation="noise", **kwargs).detach()) < 1e-8
    # The released loss on the same network, or the noise loss on the exact energy, does not.
    assert float(denoising_loss(network, X, **kwargs).detach()) > 0.1
    assert float(denoising_loss(exact, X, parametrisation="noise", **kwargs).detach()) > 0.1
    flipped = denoising_loss(lambda X, t: -network(X, t), X, parametrisation="noise", **kwargs)
    assert float(flipped.detach()) == pytest.approx(float(2 * z.abs().mean()), rel=1e-9)


def test_the_sampler_walks_the_network_energy_divided_by_std_under_the_noise_parametrisation():
    exact = quadratic_energy(X0)

    def network(X, t):
        return exact(X, t) * noise_std(t, SIGMA)

    def run(energy, parametrisation):
        return langevin(
            energy,
            16,
            sampler=_sampler(),
            diffusion=DiffusionConfig(
                sigma=SIGMA, translation_scale=1.0, parametrisation=parametrisation
            ),
            centre=torch.zeros(3, dtype=torch.float64),
            generator=torch.Generator().manual_seed(5),
        )

    X_noise, energy_noise = run(network, "noise")
    X_score, energy_score = run(exact, "score")
    np.testing.assert_allclose(X_noise, X_score, rtol=0, atol=1e-9)
    np.testing.assert_allclose(energy_noise, energy_score, rtol=1e-9)
    # Read as a score, the same network ends elsewhere (its gradient is std times too small).
    X_wrong, _ = run(network, "score")
    assert float((X_wrong - X_score).abs().max()) > 1e-3
    with pytest.raises(ValueError, match="parametrisation"):
        DiffusionConfig(parametrisation="epsilon")


def test_the_log_std_time_input_spreads_the_noise_decades_over_zero_to_one():
    from learning.cgdf.config import ModelConfig
    from learning.cgdf.model import TimeCoordinate

    diffusion = DiffusionConfig(sigma=SIGMA, t_min=1e-5)
    coordinate = TimeCoordinate(ModelConfig(time_input="log_std"), diffusion)
    t = torch.tensor([0.0, 1e-5, 1e-3, 1e-1, 1.0], dtype=torch.float64)
    tau = coordinate(t)
    std = noise_std(t.clamp(min=1e-5), SIGMA)
    expected = torch.log(std / std[1]) / torch.log(std[-1] / std[1])
    np.testing.assert_allclose(tau, expected, atol=1e-12)
    assert tau[1] == 0 and tau[-1] == pytest.approx(1.0)
    # std(1e-3) / std(1e-5) = 10 of the 232x from t_min to 1: tau 0.42.
    assert float(tau[2]) == pytest.approx(np.log(10) / np.log(float(std[-1] / std[1])), rel=1e-3)
    released = TimeCoordinate(ModelConfig(), diffusion)
    assert torch.equal(released(t), t)
    with pytest.raises(ValueError, match="time_input"):
        TimeCoordinate(ModelConfig(time_input="sigma"), diffusion)


def test_query_coordinates_add_sines_and_cosines_of_the_position_at_octave_frequencies():
    from learning.cgdf.config import ModelConfig
    from learning.cgdf.model import QueryCoordinates

    half_extent = 0.8
    q = torch.tensor([[0.0, 0.2, -0.4], [0.1, 0.4, 0.8]])
    assert torch.equal(QueryCoordinates(0, half_extent)(q), q)  # released: q alone
    encoded = QueryCoordinates(2, half_extent)(q)
    assert encoded.shape == (2, 3 + 12)
    torch.testing.assert_close(encoded[:, :3], q)
    # Layout per coordinate: k = 0, 1; q = 0.4 m at k = 0 is pi / 2 (sin 1, cos 0), at k = 1
    # pi (sin 0, cos -1); q = 0.8 m at k = 0 is pi.
    sines, cosines = encoded[:, 3:9].reshape(2, 3, 2), encoded[:, 9:].reshape(2, 3, 2)
    torch.testing.assert_close(sines[1, 1], torch.tensor([1.0, 0.0]), atol=1e-6, rtol=0)
    torch.testing.assert_close(cosines[1, 1], torch.tensor([0.0, -1.0]), atol=1e-6, rtol=0)
    torch.testing.assert_close(cosines[1, 2], torch.tensor([-1.0, 1.0]), atol=1e-6, rtol=0)
    torch.testing.assert_close(sines[0, 0], torch.zeros(2))
    with pytest.raises(ValueError, match="query_frequencies"):
        ModelConfig(query_frequencies=-1)
    # The encoding is not saved: the state dict is the one a model always had, but for the
    # feature net's first layer, which reads the wider input.
    from learning.cgdf.config import preset_config
    from learning.cgdf.spec import build_model

    config = preset_config("tiny")
    released = build_model(config, "panda_hand").state_dict()
    config.model.query_frequencies = 2
    encoded = build_model(config, "panda_hand").state_dict()
    assert encoded.keys() == released.keys()
    widened = [k for k in released if released[k].shape != encoded[k].shape]
    assert widened and all(k.startswith("features.layers.") for k in widened)


def test_the_chart_update_samples_the_trained_density_where_the_left_composition_does_not():
    # Langevin at one noise level on the exact energy of a point mass, with step c / 2 and
    # noise sqrt(c), samples N(x0, s^2) in the chart the loss perturbs. A rotation of 2.5 rad
    # is where composing on the left (J_l^-1 of the chart) turns and shrinks the steps.
    from learning.diffusion.langevin import langevin_update, run_langevin
    from learning.diffusion.schedule import LangevinStep
    from learning.diffusion.se3 import coordinates_to_poses

    w0 = torch.tensor([2.5, 0.0, 0.0], dtype=torch.float64)
    x0 = torch.cat([torch.tensor([0.1, 0.0, -0.1], dtype=torch.float64), w0])
    s = 0.1
    t = torch.tensor(0.5, dtype=torch.float64)
    scale = float(s / noise_std(t, SIGMA))

    def energy(X, times):
        return quadratic_energy(x0)(X, times) / scale**2

    c = 4e-3 * s**2
    steps = [LangevinStep("anneal", 0.5, c / 2, c**0.5)] * 1500

    def gradient(X, step):
        return energy_gradient(energy, X, torch.full((len(X),), step.phase, dtype=X.dtype))[1]

    start = coordinates_to_poses(x0.expand(200, 6).clone())
    spread = {}
    for rotation in ("chart", "left"):
        X = run_langevin(
            start,
            steps,
            gradient,
            translation_scale=1.0,
            generator=torch.Generator().manual_seed(0),
            rotation_update=rotation,
        )
        w = poses_to_coordinates(X)[:, 3:]
        spread[rotation] = (w - w0).std(0) / s
    # Chart: std s along every axis (measured 0.90-1.09 s, 200 chains); left: the two axes
    # across the rotation's own come out about twice as wide (measured 2.1 s).
    np.testing.assert_allclose(spread["chart"], 1.0, atol=0.12)
    assert (spread["left"][1:] - 1.0).abs().max() > 0.25
    # A small step moves the chart by the step exactly.
    X = coordinates_to_poses(x0[None])
    delta = torch.tensor([[0.0, 0.0, 0.0, 0.01, -0.02, 0.03]], dtype=torch.float64)
    moved = langevin_update(X, delta, 1.0, "chart")
    np.testing.assert_allclose(poses_to_coordinates(moved), x0[None] + delta, atol=1e-12)
    with pytest.raises(ValueError, match="rotation update"):
        langevin_update(X, delta, 1.0, "right")


def test_energy_gradient_points_away_from_the_minimum():
    x = X0 + torch.tensor([0.05, -0.02, 0.01, 0.03, 0.0, -0.01], dtype=torch.float64)
    t = torch.full((1,), 0.2, dtype=torch.float64)
    _, grad = energy_gradient(quadratic_energy(X0), _pose(x[None]), t)
    np.testing.assert_allclose(grad[0], (x - X0) / noise_std(t, SIGMA) ** 2, rtol=1e-9, atol=1e-12)


def _sampler(**changes) -> SamplerConfig:
    values = {"steps": 10, "inner_steps": 2, "fit_steps": 5}
    values.update(changes)
    return SamplerConfig(**values)


def _run(energy, n=64, seed=0, centre=None, k=1.0, **changes):
    centre = torch.zeros(3, dtype=torch.float64) if centre is None else centre
    return langevin(
        energy,
        n,
        sampler=_sampler(**changes),
        diffusion=DiffusionConfig(sigma=SIGMA, translation_scale=k),
        centre=centre,
        generator=torch.Generator().manual_seed(seed),
    )


@pytest.mark.parametrize("k", [1.0, 8.0])
def test_langevin_moves_samples_to_the_minimum(k):
    # The last annealing step leaves a spread of ~std(1/T); the noise-free steps halve it.
    X, energy = _run(quadratic_energy(X0, k=k), fit_steps=20, k=k)
    p = X[:, :3, 3].numpy()
    # Started with translations N(0, 0.25^2) and uniform rotations; end at x0.
    np.testing.assert_allclose(p, np.broadcast_to(X0[:3].numpy(), p.shape), atol=1e-4)
    w = Rotation.from_matrix(X[:, :3, :3].numpy()).as_rotvec()
    np.testing.assert_allclose(w, np.broadcast_to(X0[3:].numpy(), w.shape), atol=1e-3)
    R = X[:, :3, :3]
    np.testing.assert_allclose(
        R.transpose(1, 2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-9
    )
    assert energy.shape == (64,)
    # The flipped energy pushes them away instead.
    X_flipped, _ = _run(quadratic_energy(X0, -1.0, k=k), steps=3, fit_steps=0, k=k)
    assert np.linalg.norm(X_flipped[:, :3, 3] - X0[:3], axis=1).min() > 0.5 / k


def test_langevin_is_deterministic_for_a_seed():
    a, _ = _run(quadratic_energy(X0), n=8, seed=3)
    b, _ = _run(quadratic_energy(X0), n=8, seed=3)
    c, _ = _run(quadratic_energy(X0), n=8, seed=4, fit_steps=0)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_frozen_parameters_give_the_same_pose_gradient_and_restore_every_flag():
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(16, 8), torch.nn.Tanh(), torch.nn.Linear(8, 1))
    net[2].bias.requires_grad_(False)  # a flag the caller set stays as it was

    def energy(X, t):
        return net(X.reshape(len(X), 16))[:, 0] * (1 + t)

    X, t = _pose(torch.randn(5, 6) * 0.3), torch.full((5,), 0.1)
    _, expected = energy_gradient(energy, X, t, 8.0)
    flags = [p.requires_grad for p in net.parameters()]
    with frozen_parameters(net):
        assert not any(p.requires_grad for p in net.parameters())
        _, grad = energy_gradient(energy, X, t, 8.0)
    torch.testing.assert_close(grad, expected, rtol=0, atol=0)
    assert all(p.grad is None for p in net.parameters())
    assert [p.requires_grad for p in net.parameters()] == flags
    with pytest.raises(RuntimeError, match="inside"), frozen_parameters(net):
        raise RuntimeError("inside")
    assert [p.requires_grad for p in net.parameters()] == flags


def test_part_guidance_follows_the_larger_energy_and_reaches_the_part():
    # The whole object has two good places, a and b; the part holds only a.
    a = torch.tensor([0.3, 0.0, 0.0, 0.0, 0.0, 0.0], dtype=torch.float64)
    b = torch.tensor([-0.3, 0.0, 0.0, 0.0, 0.0, 0.0], dtype=torch.float64)

    def whole(X, t):
        return torch.minimum(quadratic_energy(a)(X, t), quadratic_energy(b)(X, t))

    part = quadratic_energy(a)
    guided = max_energy(whole, part)
    # Near b the part's energy is the larger one: the guided gradient is the part's.
    X = _pose((b + 0.01)[None])
    t = torch.full((1,), 0.1, dtype=torch.float64)
    e_whole, _ = energy_gradient(whole, X, t)
    e_part, g_part = energy_gradient(part, X, t)
    e_guided, g_guided = energy_gradient(guided, X, t)
    assert float(e_part) > float(e_whole)
    assert float(e_guided) == float(e_part)
    np.testing.assert_array_equal(g_guided, g_part)
    # Unguided samples split between a and b; guided ones all end at a.
    free, _ = _run(whole, n=64, seed=1)
    on_b = (free[:, 0, 3] < 0).float().mean()
    assert 0.2 < on_b < 0.8
    X_guided, _ = _run(guided, n=64, seed=1, fit_steps=20)
    np.testing.assert_allclose(X_guided[:, 0, 3], 0.3, atol=1e-3)


def test_energy_filter_keeps_the_lowest_quantile():
    energy = np.array([5.0, 1.0, 3.0, 2.0, 4.0])
    # The 0.4 quantile of 1..5 is 2.6 (linear interpolation): 1 and 2 stay.
    np.testing.assert_array_equal(energy_filter(energy, 0.4), [False, True, False, True, False])
    assert energy_filter(energy, 1.0).all()


def test_sdf_loss_clips_both_sides():
    predicted = torch.tensor([0.5, -0.01, -3.0])
    target = torch.tensor([0.1, 0.01, -2.0])
    # Above 0.075 and below -1.25 both are clipped to the same value.
    assert float(sdf_loss(predicted, target, (-1.25, 0.075))) == pytest.approx(0.02 / 3)


def test_target_regions():
    cloud = np.stack([np.linspace(-0.5, 0.5, 101), np.zeros(101), np.zeros(101)], 1)
    nearest = parse_target_region("0.2,0,0").part(cloud, 11)
    np.testing.assert_allclose(np.sort(nearest[:, 0]), np.linspace(0.15, 0.25, 11), atol=1e-12)
    ball = parse_target_region("0.2,0,0,0.031").part(cloud, 100)
    np.testing.assert_allclose(np.sort(ball[:, 0]), [0.17, 0.18, 0.19, 0.2, 0.21, 0.22, 0.23])
    box = parse_target_region("box:0.4,-1,-1,1,1,1").part(cloud, 100)
    assert len(box) == 11 and box[:, 0].min() == pytest.approx(0.4)
    assert TargetRegion(points=cloud[:3]).part(cloud, 100).shape == (3, 3)
    with pytest.raises(ValueError, match="holds no point"):
        parse_target_region("5,5,5,0.1").part(cloud, 100)
    with pytest.raises(ValueError, match="expected"):
        parse_target_region("1,2")


def test_farthest_point_sampling_on_a_line():
    points = np.stack([np.linspace(0.0, 1.0, 11), np.zeros(11), np.zeros(11)], 1)
    points[:, 0] **= 2  # the mean sits at 0.35: the farthest point from it is x = 1
    chosen = farthest_point_sampling(points, 3)
    np.testing.assert_array_equal(chosen[:2], [10, 0])


def test_farthest_region_pairs_pair_the_ends_without_collisions():
    gripper = dg.load_gripper("panda_hand")
    cloud = np.stack([np.linspace(-0.6, 0.6, 121), np.zeros(121), np.zeros(121)], 1)

    def grasp_at(x):  # approach -z from above, fingertip centre at (x, 0, 0)
        X = np.eye(4)
        X[:3, :3] = np.diag([1.0, -1.0, -1.0])
        X[:3, 3] = [x, 0.0, gripper.tcp_offset]
        return X

    xs = [-0.58, -0.57, 0.0, 0.01, 0.57, 0.58]
    X = np.array([grasp_at(x) for x in xs])
    energy = np.array([0.0, 1.0, -5.0, -5.0, 2.0, 0.5])
    pairs, pair_energy = farthest_region_pairs(X, energy, cloud, (gripper, gripper), 2, regions=3)
    assert pairs.shape == (2, 2, 4, 4)
    centres = grasp_centers(pairs, gripper.tcp_offset)
    # Both pairs join the two ends (the middle's low energies do not matter), best first.
    assert (np.abs(centres[..., 0]) > 0.5).all()
    assert (np.sign(centres[:, 0, 0]) != np.sign(centres[:, 1, 0])).all()
    np.testing.assert_allclose(pair_energy, [0.5, 3.0])
    assert not grippers_collide(pairs[:, 0], pairs[:, 1], (gripper, gripper)).any()


def test_region_pairs_join_one_grasp_of_each_region_by_energy():
    gripper = dg.load_gripper("panda_hand")

    def grasp_at(x):  # approach -z from above, fingertip centre at (x, 0, 0)
        X = np.eye(4)
        X[:3, :3] = np.diag([1.0, -1.0, -1.0])
        X[:3, 3] = [x, 0.0, gripper.tcp_offset]
        return X

    xs = [-0.5, -0.4, -0.3, 0.3, 0.4, 0.5]
    X = np.array([grasp_at(x) for x in xs])
    energy = np.array([3.0, 1.0, 2.0, 0.0, 5.0, 1.0])
    in_left = np.array([True, True, True, False, False, False])
    pairs, pair_energy = region_pairs(X, energy, in_left, (gripper, gripper), 5)
    # Three disjoint pairs at most; by summed energy: (1 + 0), (2 + 1), (3 + 5).
    np.testing.assert_allclose(pair_energy, [1.0, 3.0, 8.0])
    centres = grasp_centers(pairs, gripper.tcp_offset)
    assert (centres[:, 0, 0] < 0).all() and (centres[:, 1, 0] > 0).all()
    np.testing.assert_allclose(centres[:, :, 0], [[-0.4, 0.3], [-0.3, 0.5], [-0.5, 0.4]])
