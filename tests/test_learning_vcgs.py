"""VCGS at ``tiny`` size: rotations, losses, the region draw, training, conditioned sampling, CLI.

One small data set (the library bar, dimension seeds 0 and 1, a few seconds to build; the one
of tests/test_learning_training.py) serves every test here; samples are drawn on the held-out
bar (dimension seed 100).
"""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

import drake_grasp as dg
import learning
from drake_grasp.cli import main
from drake_grasp.poses import grasp_centers
from learning.generation.objects import object_cloud
from learning.generation.regions import TargetRegion
from learning.registry import learner_spec
from learning.training.loop import load_checkpoint
from learning.vcgs.config import PRESETS, VCGSConfig, load_config, preset_config
from learning.vcgs.generate import generate
from learning.vcgs.model import (
    VCGS,
    canonical_rotation,
    control_point_l1,
    gripper_control_points,
    kl_divergence,
    rotation_from_6d,
    turned_poses,
)
from learning.vcgs.sampler import Refinement, refined, sample_vcgs
from learning.vcgs.spec import VCGSDataset, draw_step

torch.set_num_threads(1)
# 600 steps left the posterior fit's error at 0.41-0.74x its start over training seeds 0-3, a
# margin that rounding moves; 1,800 at 0.23-0.26x (2026-12-25).
STEPS = 1800
HELD_OUT_SEED = 100


@pytest.fixture(scope="module")
def data(bar_learning_data):
    return bar_learning_data


@pytest.fixture(scope="module")
def trained(data, tmp_path_factory):
    """A tiny VCGS run through the Python API (the generic training loop)."""
    out = tmp_path_factory.mktemp("vcgs_run")
    return learning.train(
        data, out=out, learner="vcgs", config="tiny", steps=STEPS, seed=0, progress=False
    )


@pytest.fixture(scope="module")
def bar_ends():
    """The held-out bar, its seeded tiny cloud, and a region at each end of its long axis."""
    bar = dg.load_object("bar", seed=HELD_OUT_SEED)
    cloud = object_cloud(bar, preset_config("tiny").data.num_points, 0)
    low, high = bar.mesh.bounds
    axis = np.argmax(high - low)
    ends = [np.where(np.arange(3) == axis, v, 0.5 * (low + high)) for v in (low, high)]
    return cloud, [TargetRegion(centre=end) for end in ends]


def test_presets_load_and_yaml_overrides(tmp_path):
    for name in PRESETS:
        config = load_config(name)
        assert isinstance(config, VCGSConfig) and config.preset == name
    assert load_config(None).preset == "small"
    path = tmp_path / "v.yaml"
    path.write_text("preset: tiny\ntrain: {kl_weight: 0.5}\nmodel: {latent_dim: 3}\n")
    config = load_config(path)
    assert config.train.kl_weight == 0.5 and config.model.latent_dim == 3
    assert config.model.point_widths == preset_config("tiny").model.point_widths
    path.write_text("preset: tiny\ntrain: {denoise_weight: 1.0}\n")
    with pytest.raises(ValueError, match="unknown field 'denoise_weight'"):
        load_config(path)
    with pytest.raises(ValueError, match="CGDFConfig is not a VCGSConfig"):
        load_config(learning.preset_config("tiny"))


def test_6d_rotations_are_rotations_and_keep_an_orthonormal_pair():
    r6 = torch.randn(200, 6, dtype=torch.float64)
    R = rotation_from_6d(r6)
    torch.testing.assert_close(R.transpose(-1, -2) @ R, torch.eye(3, dtype=R.dtype).expand_as(R))
    torch.testing.assert_close(torch.linalg.det(R), torch.ones(200, dtype=R.dtype))
    # A rotation's own first two columns give it back.
    Q = torch.as_tensor(Rotation.random(50, random_state=1).as_matrix())
    torch.testing.assert_close(rotation_from_6d(torch.cat([Q[..., 0], Q[..., 1]], -1)), Q)


def _about_z(angle: float) -> torch.Tensor:
    c, s = np.cos(angle), np.sin(angle)
    return torch.tensor([[[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]], dtype=torch.float64)


def test_the_canonical_frame_follows_a_turn_about_z_where_the_released_model_does_not():
    generator = torch.Generator().manual_seed(0)
    # A skewed cloud, longest along x: the frame's x axis is +-x, pointing along the skew.
    cloud = torch.randn(1, 300, 3, generator=generator, dtype=torch.float64)
    cloud = cloud * torch.tensor([0.2, 0.05, 0.03], dtype=torch.float64)
    cloud[..., 0] = cloud[..., 0] + 2.5 * cloud[..., 0] ** 2
    cloud = cloud - cloud.mean(1, keepdim=True)
    R_CW = canonical_rotation(cloud)[0]
    torch.testing.assert_close(R_CW @ R_CW.T, torch.eye(3, dtype=torch.float64))
    assert R_CW[2, 2] == 1.0 and abs(float(R_CW[0, 0])) > 0.99
    assert float(((cloud[0] @ R_CW[0]) ** 3).mean()) > 0
    turn = _about_z(1.234)
    turned_cloud = cloud @ turn.transpose(1, 2)
    torch.testing.assert_close(canonical_rotation(turned_cloud)[0], R_CW @ turn[0].T)

    mask = torch.ones(1, 300, dtype=torch.float64)
    X = torch.eye(4, dtype=torch.float64).repeat(1, 5, 1, 1)
    X[0, :, :3, :3] = torch.as_tensor(Rotation.random(5, random_state=1).as_matrix())
    X[0, :, :3, 3] = 0.05 * torch.randn(5, 3, generator=generator, dtype=torch.float64)
    z = torch.randn(1, 5, preset_config("tiny").model.latent_dim, generator=generator).double()
    turned_X = turned_poses(turn, X)

    def model(canonical: bool) -> VCGS:
        config = preset_config("tiny")
        config.model.canonical_frame = canonical
        torch.manual_seed(0)
        control = gripper_control_points(dg.load_gripper("panda_hand"))
        return VCGS(config.model, control).double().eval()

    frame = model(True)
    torch.testing.assert_close(
        frame.score(cloud, mask, X), frame.score(turned_cloud, mask, turned_X)
    )
    torch.testing.assert_close(
        frame.encode(cloud, mask, X)[0], frame.encode(turned_cloud, mask, turned_X)[0]
    )
    decoded = turned_poses(turn, frame.decode(cloud, mask, z))
    torch.testing.assert_close(decoded, frame.decode(turned_cloud, mask, z))
    released = model(False)
    change = released.score(cloud, mask, X) - released.score(turned_cloud, mask, turned_X)
    assert change.abs().max() > 1e-3


def test_the_refinement_climbs_the_evaluator_by_capped_steps():
    # An evaluator whose best grasp is known: logit = -|t - t*|^2 / (1 cm)^2 + tr(R*^T R).
    t_star = torch.tensor([0.02, -0.01, 0.03], dtype=torch.float64)
    R_star = torch.as_tensor(Rotation.from_rotvec([0.0, 0.0, 0.3]).as_matrix())

    class Evaluator:
        def score(self, cloud, mask, X):
            distance = ((X[..., :3, 3] - t_star) ** 2).sum(-1) / 1e-4
            return -distance + (R_star * X[..., :3, :3]).sum((-1, -2))

    X = torch.eye(4, dtype=torch.float64).repeat(1, 2, 1, 1)
    X[0, 1, :3, 3] = t_star + torch.tensor([0.0, 0.0, 0.004], dtype=torch.float64)
    steps = Refinement(steps=4, translation=0.005, rotation=0.05)
    out = refined(Evaluator(), None, None, X, steps)
    # Far away (37 mm, 0.3 rad): the falling caps, 5 + 3.75 + 2.5 + 1.25 mm towards t* and
    # 0.125 rad turned about z towards R*.
    moved = out[0, 0, :3, 3]
    np.testing.assert_allclose(moved.norm(), 0.0125, rtol=1e-9)
    np.testing.assert_allclose(moved / moved.norm(), t_star / t_star.norm(), atol=1e-9)
    angle = Rotation.from_matrix(out[0, 0, :3, :3].numpy()).as_rotvec()
    np.testing.assert_allclose(angle, [0.0, 0.0, 0.125], atol=1e-9)
    # 4 mm above t*, where each gradient step is far longer than its cap: about t* by the
    # falling caps, 1 mm below, then 2.75 above, 0.25 above, 1 below: within the last cap.
    expected = t_star - torch.tensor([0.0, 0.0, 0.001], dtype=torch.float64)
    torch.testing.assert_close(out[0, 1, :3, 3], expected, atol=1e-12, rtol=0)
    untouched = refined(Evaluator(), None, None, X, Refinement(steps=0))
    torch.testing.assert_close(untouched, X)


def test_control_point_l1_and_kl_against_hand_values():
    gripper = dg.load_gripper("panda_hand")
    model = VCGS(preset_config("tiny").model, gripper_control_points(gripper))
    X = torch.eye(4).expand(3, 4, 4).clone()
    moved = X.clone()
    moved[:, :3, 3] += torch.tensor([0.01, -0.02, 0.03])
    # A translation moves every control point by it: L1 over x, y, z = 0.06 m.
    assert control_point_l1(model, moved, X).item() == pytest.approx(0.06, abs=1e-6)
    # A half turn about z moves a corner (x, y, z) to (-x, -y, z): L1 2 |x| + 2 |y|.
    turned = X.clone()
    turned[:, :3, :3] = torch.diag(torch.tensor([-1.0, -1.0, 1.0]))
    corners = gripper_control_points(gripper)
    expected = np.mean(2 * np.abs(corners[:, 0]) + 2 * np.abs(corners[:, 1]))
    assert control_point_l1(model, turned, X).item() == pytest.approx(expected, rel=1e-5)
    mean, log_var = torch.randn(5, 4), torch.randn(5, 4)
    reference = torch.distributions.kl_divergence(
        torch.distributions.Normal(mean, (0.5 * log_var).exp()), torch.distributions.Normal(0, 1)
    )
    torch.testing.assert_close(kl_divergence(mean, log_var), reference.sum(-1).mean())
    assert kl_divergence(torch.zeros(2, 4), torch.zeros(2, 4)).item() == 0.0


def test_the_draw_masks_a_part_and_targets_the_positives_on_it(data):
    config = preset_config("tiny")
    config.train.unconstrained_fraction = 0.0
    dataset = VCGSDataset(data, config, split="all")
    tcp = dg.load_gripper(dataset.gripper).tcp_offset
    for step in range(6):
        batch = draw_step(dataset, config, 0, step, np.arange(2))
        again = draw_step(dataset, config, 0, step, np.arange(2))
        for key in batch:  # a step's draw depends on (seed, step, slot) only
            torch.testing.assert_close(batch[key], again[key])
        assert batch["constrained"].tolist() == [1.0, 1.0]
        for b in range(2):
            cloud, mask = batch["cloud"][b].numpy(), batch["mask"][b].numpy()
            assert mask.sum() == config.sampler.part_points
            part = cloud[mask == 1]
            centres = grasp_centers(batch["grasps"][b].numpy().astype(float), tcp)
            d = np.linalg.norm(centres[:, None] - part[None], axis=-1).min(1)
            assert (d <= 0.06 + 1e-5).all()
            np.testing.assert_allclose(cloud.mean(0), 0, atol=1e-6)
    config.train.unconstrained_fraction = 1.0
    batch = draw_step(dataset, config, 0, 0, np.arange(2))
    assert (batch["mask"] == 1).all() and (batch["constrained"] == 0).all()


def test_training_lowers_the_losses_and_the_checkpoint_names_vcgs(trained):
    assert learner_spec("vcgs").loss_names == ("total", "reconstruction", "KL", "evaluator")
    losses = trained.losses
    assert losses.shape == (STEPS, 4) and np.isfinite(losses).all()
    first, last = losses[:50].mean(0), losses[-50:].mean(0)
    assert last[0] < 0.8 * first[0]  # total
    assert last[1] < 0.8 * first[1]  # control-point reconstruction
    assert last[3] < 0.9 * first[3]  # the evaluator's cross-entropy
    model, config, record = load_checkpoint(trained.checkpoint, learner="vcgs")
    assert isinstance(model, VCGS) and config.preset == "tiny" and record["step"] == STEPS
    assert record["learner"] == "vcgs" and record["gripper"] == "panda_hand"
    with pytest.raises(ValueError, match="is a vcgs checkpoint, not cgdf"):
        load_checkpoint(trained.checkpoint, learner="cgdf")


def test_a_resumed_run_repeats_the_uninterrupted_losses(data, trained, tmp_path):
    run = tmp_path / "resumed"
    learning.train(data, out=run, learner="vcgs", config="tiny", steps=10, progress=False)
    resumed = learning.train(
        data, out=run, learner="vcgs", config="tiny", steps=20, resume=True, progress=False
    )
    np.testing.assert_array_equal(resumed.losses, trained.losses[:20])


def test_samples_are_valid_poses_and_deterministic(trained, bar_ends):
    model, config, _ = load_checkpoint(trained.checkpoint)
    cloud, regions = bar_ends
    part = regions[0].part(cloud, config.sampler.part_points)
    for given in (None, part):
        X, energy, decoded = sample_vcgs(model, cloud, 40, keep_fraction=0.5, seed=3, part=given)
        assert X.shape == (40, 4, 4) and energy.shape == (40,) and decoded == 80
        assert np.isfinite(X).all() and np.isfinite(energy).all()
        R = X[:, :3, :3]
        np.testing.assert_allclose(
            R.transpose(0, 2, 1) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-9
        )
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)
        np.testing.assert_array_equal(X[:, 3], np.broadcast_to([0, 0, 0, 1.0], (40, 4)))
        assert (np.diff(energy) >= 0).all()  # the evaluator's best first
        again, _, _ = sample_vcgs(model, cloud, 40, keep_fraction=0.5, seed=3, part=given)
        np.testing.assert_array_equal(X, again)
        other, _, _ = sample_vcgs(model, cloud, 40, keep_fraction=0.5, seed=4, part=given)
        assert not np.allclose(X, other)


def test_a_region_mask_moves_the_samples_to_the_region(trained, bar_ends):
    model, config, record = load_checkpoint(trained.checkpoint)
    tcp = dg.load_gripper(record["gripper"]).tcp_offset
    cloud, regions = bar_ends
    for region in regions:  # both ends of the 1 m bar, each against the unmasked samples
        part = region.part(cloud, config.sampler.part_points)

        def mean_distance(given, part=part):
            X, _, _ = sample_vcgs(model, cloud, 64, keep_fraction=1.0, seed=0, part=given)
            centres = grasp_centers(X, tcp)
            return np.linalg.norm(centres[:, None] - part[None], axis=-1).min(1).mean()

        masked, unmasked = mean_distance(part), mean_distance(None)
        assert masked < 0.5 * unmasked, (masked, unmasked)


def test_command_line_trains_and_generates_region_pairs(data, tmp_path, capsys):
    run = tmp_path / "run"
    argv = ["train", "vcgs", "--data", str(data), "--out", str(run), "--config", "tiny"]
    assert main([*argv, "--steps", "20", "--no-progress", "--threads", "1"]) == 0
    ckpt = run / "checkpoint.pt"
    assert (run / "loss_curve.png").is_file()
    bar = dg.load_object("bar", seed=HELD_OUT_SEED)
    low, high = bar.mesh.bounds
    ends = [np.where(np.arange(3) == np.argmax(high - low), v, 0) for v in (low, high)]
    regions = [",".join(f"{v:.4f}" for v in end) for end in ends]
    out = tmp_path / "two.h5"
    argv = ["generate", "vcgs", "--ckpt", str(ckpt), "--object", "bar", "--seed", "100"]
    argv += ["--n", "8", "--pairs", "--out", str(out), "--threads", "1", "--raw"]
    assert main([*argv, f"--target-region={regions[0]}", f"--target-region={regions[1]}"]) == 0
    with h5py.File(out) as f:
        meta = json.loads(f["meta/config"][()])
        assert meta["generator"] == "vcgs" and meta["pairs"] == "regions"
        assert meta["checkpoint_steps"] == 20 and meta["regions"] == 2
        assert f["singles/transforms"].shape == (16, 4, 4)
        assert f["grasps/grasps"].shape[1:] == (2, 4, 4) and len(f["grasps/grasps"]) > 0
        assert f["object/file"][()].decode() == "bar" and int(f["object/seed"][()]) == 100
    capsys.readouterr()
    assert main([*argv, "--region-mode", "filter"]) != 0
    assert "drop --region-mode" in capsys.readouterr().err
    assert main(["generate", "cgdf", *argv[2:]]) != 0
    assert "is a vcgs checkpoint, not cgdf" in capsys.readouterr().err
    with pytest.raises(ValueError, match="need --pairs"):
        generate(ckpt, object="bar", object_seed=100, n=4, target_region=regions)
    # Unconstrained pairs: 2 n singles paired by the farthest-region rule.
    farthest = generate(
        ckpt, object="bar", object_seed=100, n=6, pairs=True, out=tmp_path / "f.h5", raw=True
    )
    assert farthest.singles.shape == (12, 4, 4) and farthest.part is None
    assert farthest.pairs is not None and len(farthest.pairs) <= 6
    with h5py.File(tmp_path / "f.h5") as f:
        assert json.loads(f["meta/config"][()])["pairs"] == "farthest_regions"


def test_the_posterior_fit_gives_back_training_grasps_better_once_trained(data, trained, tmp_path):
    from learning.fit_gate import gate_objects
    from learning.vcgs.posterior_fit import posterior_fit

    objects = gate_objects(data)
    start = learning.train(
        data, out=tmp_path / "one_step", learner="vcgs", config="tiny", steps=1, progress=False
    )
    before = posterior_fit(start.checkpoint, objects, grasps=16)
    after = posterior_fit(trained.checkpoint, objects, grasps=16)
    latent = preset_config("tiny").model.latent_dim
    for fit in before + after:
        assert fit.grasps == 16 and 0 <= fit.reconstructed_clear <= fit.grasps
        assert len(fit.kl_per_dimension) == latent and min(fit.kl_per_dimension) >= 0
    # STEPS on the bar: the decodes land nearer their own grasps (m) than at the start.
    error = [np.mean([f.median_translation_error for f in fits]) for fits in (before, after)]
    assert error[1] < 0.7 * error[0]
    assert [f.object for f in after] == [o.name for o in objects]
