"""DAGDiff at ``tiny`` size: pair coordinates, heterogeneous query points, guidance, stages, CLI.

One small data set (the library bar, dimension seeds 0 and 1, as in test_learning_training.py)
serves the training tests; the sampler tests use untrained float64 models (the guidance
properties hold for any weights).
"""

from __future__ import annotations

import copy
import dataclasses
import json
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

import drake_grasp as dg
import learning
from drake_grasp.cli import main
from drake_grasp.evaluation.statistics import roc_auc
from drake_grasp.scene import GraspScene
from learning.cgdf.model import gripper_query_points
from learning.dagdiff.config import load_config, preset_config
from learning.dagdiff.model import (
    FC_MAX_T,
    PAIR_FEATURES,
    ForceClosureHead,
    RunningStandardiser,
    build_dagdiff,
    pair_features,
)
from learning.dagdiff.sampler import guidance_schedule, guided_gradient
from learning.dagdiff.spec import (
    draw_step,
    load_collision_samples,
    make_dataset,
    perturbed_grasps,
    step_losses,
)
from learning.diffusion.langevin import energy_gradient, run_langevin
from learning.diffusion.se3 import coordinates_to_pairs, pairs_to_coordinates, poses_to_coordinates
from learning.training.checkpoints import read_checkpoint
from learning.training.loop import load_checkpoint

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def data(bar_learning_data):
    return bar_learning_data


def random_pairs(n: int, seed: int, spread: float = 0.05) -> np.ndarray:
    rng = np.random.default_rng(seed)
    X = np.zeros((n, 2, 4, 4))
    X[..., :3, :3] = Rotation.random(2 * n, random_state=seed).as_matrix().reshape(n, 2, 3, 3)
    X[..., :3, 3] = rng.normal(0, spread, (n, 2, 3))
    X[..., 3, 3] = 1
    return X


@pytest.fixture(scope="module")
def model_and_context():
    """An untrained tiny DAGDiff (float64) for a heterogeneous pair, and a cloud's context."""
    torch.manual_seed(0)
    config = preset_config("tiny")
    grippers = (dg.load_gripper("panda_hand"), dg.load_gripper("robotiq_2f85"))
    model = build_dagdiff(config, grippers).double().eval()
    cloud = np.random.default_rng(1).uniform(-0.05, 0.05, (config.data.num_points, 3))
    with torch.no_grad():
        context = model.encode(torch.as_tensor(cloud)[None])
    return model, context, config, grippers


def test_pair_coordinates_round_trip_in_the_12d_order_t1_w1_t2_w2():
    X = random_pairs(16, 0, spread=0.3)
    x = pairs_to_coordinates(torch.as_tensor(X))
    assert x.shape == (16, 12)
    rotvec = Rotation.from_matrix(X[..., :3, :3].reshape(-1, 3, 3)).as_rotvec().reshape(16, 2, 3)
    np.testing.assert_allclose(x[:, 0:3], X[:, 0, :3, 3], atol=1e-12)
    np.testing.assert_allclose(x[:, 3:6], rotvec[:, 0], atol=1e-9)
    np.testing.assert_allclose(x[:, 6:9], X[:, 1, :3, 3], atol=1e-12)
    np.testing.assert_allclose(x[:, 9:12], rotvec[:, 1], atol=1e-9)
    np.testing.assert_allclose(coordinates_to_pairs(x).numpy(), X, atol=1e-9)
    # The sampler's scaled coordinates [k p, w] per arm (k = 8 / m).
    scaled = poses_to_coordinates(torch.as_tensor(X), 8.0)
    np.testing.assert_allclose(scaled[:, 1, :3], 8 * X[:, 1, :3, 3], atol=1e-12)


def test_heterogeneous_grippers_give_each_arm_its_own_query_points(model_and_context):
    model, context, config, (panda, robotiq) = model_and_context
    q_panda = gripper_query_points(panda, config.model.query_points)
    q_robotiq = gripper_query_points(robotiq, config.model.query_points)
    assert not np.allclose(q_panda, q_robotiq)  # different boxes, different points
    np.testing.assert_allclose(model.query_points_arms[0].numpy(), q_panda, atol=1e-7)
    np.testing.assert_allclose(model.query_points_arms[1].numpy(), q_robotiq, atol=1e-7)
    X = random_pairs(3, 2)
    t = torch.full((1, 3), 0.3, dtype=torch.float64)
    descriptor = model.pair_descriptor(context, torch.as_tensor(X)[None], t)[0]
    width = config.model.query_points * config.model.feature_out
    for arm in (0, 1):
        # Points moved by hand: p_WQ = R_WG p_GQ + p_WG with that arm's gripper's points (as
        # stored, float32: checked equal to the gripper's above).
        q = model.query_points_arms[arm].numpy()
        p = np.einsum("kij,qj->kqi", X[:, arm, :3, :3], q) + X[:, arm, None, :3, 3]
        p = torch.as_tensor(p.reshape(1, -1, 3), dtype=torch.float64)
        expected = model.point_outputs(
            context, p, torch.full(p.shape[:2], 0.3, dtype=torch.float64)
        )
        got = descriptor[:, arm * width : (arm + 1) * width]
        np.testing.assert_allclose(
            got.detach().numpy(), expected.reshape(3, -1).detach(), atol=1e-9
        )


def test_the_guidance_potential_is_the_heads_weighted_sum(model_and_context):
    model, context, _, _ = model_and_context
    X = torch.as_tensor(random_pairs(4, 7))[None]
    t = torch.full((1, 4), 0.5, dtype=torch.float64)
    weights = {"energy_weight": 0.5, "fc_weight": 0.25, "collision_weight": 2.0}
    arms = torch.arange(2).repeat(4)
    collision = model.collision_logit(context, X.reshape(1, 8, 4, 4), t.repeat(1, 2), arms)
    colliding = torch.relu(-collision).reshape(1, 4, 2).sum(-1)
    expected = (
        0.5 * model.energy(context, X, t) - 0.25 * model.fc_logit(context, X, t) + 2.0 * colliding
    )
    torch.testing.assert_close(model.potential(context, X, t, **weights), expected)


def guided_step(model, context, X, step, *, translation_scale):
    """The pairs after the one noise-free update ``step`` of the sampler's loop."""
    return run_langevin(
        X,
        [step],
        lambda X, s: guided_gradient(model, context, X, s, translation_scale),
        translation_scale=translation_scale,
        generator=torch.Generator(),
    )


def test_one_fc_guided_step_raises_the_fc_probability(model_and_context):
    model, context, config, _ = model_and_context
    schedule = guidance_schedule(config.sampler, config.diffusion)
    anneal = [s for s in schedule if s.stage == "anneal"]
    # The last annealing step, with only its FC term (w_FC = phase^2) and no noise.
    step = dataclasses.replace(anneal[-1], energy_weight=0.0, noise=0.0)
    assert step.fc_weight == pytest.approx(step.phase**2)
    X = torch.as_tensor(random_pairs(8, 3))
    t = torch.full((1, 8), step.phase, dtype=torch.float64)
    moved = guided_step(
        model, context, X, step, translation_scale=config.diffusion.translation_scale
    )
    before = torch.sigmoid(model.fc_logit(context, X[None], t))
    after = torch.sigmoid(model.fc_logit(context, moved[None], t))
    assert (after > before).all()


def test_the_bfloat16_sampler_keeps_its_geometry_float32_and_its_gradient_close(
    model_and_context, monkeypatch
):
    model, _, config, _ = model_and_context
    model = copy.deepcopy(model).float()
    cloud = np.random.default_rng(1).uniform(-0.05, 0.05, (config.data.num_points, 3))
    with torch.no_grad():
        context = model.encode(torch.as_tensor(cloud, dtype=torch.float32)[None])
    X = torch.as_tensor(random_pairs(32, 3), dtype=torch.float32)
    schedule = guidance_schedule(config.sampler, config.diffusion)
    # An annealing step above FC_MAX_T: the energy's descriptor and the FC head's both.
    step = next(s for s in schedule if s.stage == "anneal" and s.phase > 10 * FC_MAX_T)
    assert step.fc_weight > 0
    points = {}
    point_static = type(model).point_static

    def recorded(self, context, p):
        points.setdefault(precision, []).append(p.detach().clone())
        return point_static(self, context, p)

    monkeypatch.setattr(type(model), "point_static", recorded)
    k = config.diffusion.translation_scale
    gradients = {}
    for precision in ("float32", "bfloat16"):
        gradients[precision] = guided_gradient(model, context, X, step, k, precision=precision)
    # The energy's and the FC head's descriptors read the query points once between them.
    assert len(points["float32"]) == 1
    # The query points are computed in float32 under the autocast, exactly as without it.
    for ours, reference in zip(points["bfloat16"], points["float32"], strict=True):
        assert ours.dtype == torch.float32
        torch.testing.assert_close(ours, reference, rtol=0, atol=0)
    assert gradients["bfloat16"].dtype == torch.float32
    relative = (gradients["bfloat16"] - gradients["float32"]).norm() / gradients["float32"].norm()
    # bfloat16 keeps 8 bits of mantissa: the networks' products differ, by a few per cent.
    assert 1e-4 < relative < 0.05
    with pytest.raises(ValueError, match="sampler.precision"):
        dataclasses.replace(config.sampler, precision="float16")


def test_collision_term_is_off_before_refinement_and_on_in_it(model_and_context):
    model, context, config, _ = model_and_context
    schedule = guidance_schedule(config.sampler, config.diffusion)
    stages = [s.stage for s in schedule]
    S, scale = config.sampler.refine_steps, config.sampler.refine_scale
    assert (
        stages
        == ["anneal"] * config.sampler.steps + ["fit"] * config.sampler.fit_steps + ["refine"] * S
    )
    refine = schedule[-S:]
    assert all(s.collision_weight == 0 for s in schedule[:-S])
    for s, step in enumerate(refine):
        # w_E = 5e-3 (s/S)^2, w_C = 5e-3 (1 - (s/S)^2), noise-free.
        assert step.energy_weight == pytest.approx(scale * (s / S) ** 2)
        assert step.collision_weight == pytest.approx(scale * (1 - (s / S) ** 2))
        assert step.collision_weight > 0
        assert step.noise == 0 and step.fc_weight == 0
    off = guidance_schedule(config.sampler, config.diffusion, collision_guidance=False)
    assert all(s.collision_weight == 0 for s in off)
    # Behaviour: scaling the collision head changes the refinement gradient only.
    X = torch.as_tensor(random_pairs(4, 4))
    k = config.diffusion.translation_scale
    before = [guided_gradient(model, context, X, s, k) for s in (schedule[0], refine[1])]
    with torch.no_grad():
        model.collision_head[-1].weight.mul_(10.0)
    try:
        after = [guided_gradient(model, context, X, s, k) for s in (schedule[0], refine[1])]
    finally:
        with torch.no_grad():
            model.collision_head[-1].weight.div_(10.0)
    assert torch.equal(before[0], after[0]) and not torch.allclose(before[1], after[1])


def test_one_refinement_step_raises_p_collision_free_of_the_grasps_called_colliding(
    model_and_context,
):
    model, context, config, _ = model_and_context
    first = guidance_schedule(config.sampler, config.diffusion)[-config.sampler.refine_steps]
    assert first.energy_weight == 0 and first.collision_weight > 0
    X = torch.as_tensor(random_pairs(8, 5))
    t = torch.full((1, 16), first.phase, dtype=torch.float64)
    arms = torch.arange(2).repeat(8)

    def p_free(pairs):
        logit = model.collision_logit(context, pairs.reshape(1, 16, 4, 4), t, arms)
        return torch.sigmoid(logit)[0].detach()

    bias = model.collision_head[-1].bias
    saved = bias.detach().clone()
    try:
        with torch.no_grad():
            # Centre the head's logits on these grasps: about half are called colliding.
            bias -= torch.logit(p_free(X)).median() + 1e-6
        before = p_free(X)
        moved = guided_step(model, context, X, first, translation_scale=8.0)
        after = p_free(moved)
        shift = (moved[..., :3, 3] - X[..., :3, 3]).norm(dim=-1).reshape(-1)
    finally:
        with torch.no_grad():
            bias.copy_(saved)
    colliding = before < 0.5
    assert colliding.any() and (~colliding).any()
    assert (after[colliding] > before[colliding]).all()  # each grasp's own p(collision-free)
    # A grasp the head calls clear is not moved (its pair partner may be).
    assert (shift[~colliding] == 0).all()


def test_collision_negatives_are_small_moves_about_the_closing_centre():
    config = preset_config("tiny").collision
    X = random_pairs(400, 6)[:, 0]
    centre_G = np.array([0.0, 0.0, 0.1])
    out = perturbed_grasps(X, config, np.random.default_rng(0), centre_G)
    R, R2 = X[:, :3, :3], out[:, :3, :3]
    np.testing.assert_allclose(
        np.einsum("nij,nik->njk", R2, R2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    angle = Rotation.from_matrix(np.einsum("nji,njk->nik", R, R2)).magnitude()
    assert angle.max() <= config.max_rotation + 1e-9 and angle.max() > 0.9 * config.max_rotation
    # The closing-region centre moves by the shift alone, d in G within its box: +-x, +-y along
    # the closing axis and sideways, 0..z along the approach (towards the object).
    c, c2 = R @ centre_G + X[:, :3, 3], R2 @ centre_G + out[:, :3, 3]
    d_G = np.einsum("nji,nj->ni", R, c2 - c)
    high = np.array(config.max_shift)
    low = high * [-1, -1, 0]
    assert (d_G >= low - 1e-12).all() and (d_G <= high + 1e-12).all()
    assert (d_G.min(0) < low + 0.1 * high).all() and (d_G.max(0) > 0.9 * high).all()


def test_collision_samples_are_drakes_labels_cached_once(data, monkeypatch):
    config = dataclasses.replace(preset_config("tiny"), stage="collision", backbone="x")
    dataset = make_dataset(data, config, split="all")
    obj, samples = dataset.objects[0], dataset.collision[0]
    assert samples.free.any() and (~samples.free).any() and set(samples.arms) == {0, 1}
    # Every data set grasp is clear; the negatives are all perturbed copies.
    data_grasps = np.concatenate([obj.pairs[:, 0], obj.pairs[:, 1]]).reshape(-1, 16).round(9)
    is_data = (samples.grasps.reshape(-1, 1, 16).round(9) == data_grasps[None]).all(-1).any(1)
    assert is_data.any() and samples.free[is_data].all() and (~is_data).sum() == 2 * 12
    # An independent query of Drake's scene agrees with every stored label.
    scene = GraspScene(dg.load_object("bar", seed=obj.object_seed), grippers=obj.gripper_names)
    for arm in (0, 1):
        mine = samples.arms == arm
        hit = scene.single_contacts(samples.grasps[mine], arm=arm).object_collision[:, arm]
        np.testing.assert_array_equal(hit, ~samples.free[mine])
    # The second read is the cache's: no scene query.
    monkeypatch.setattr(
        "learning.dagdiff.spec.compute_collision_samples",
        lambda *a, **k: pytest.fail("collision samples recomputed"),
    )
    again = load_collision_samples(obj, config.collision)
    np.testing.assert_array_equal(again.grasps, samples.grasps)


def test_presets_and_stage_checks(tmp_path):
    paper = preset_config("paper")
    assert paper.model.head_widths == (512, 256, 128, 64) and paper.train.lr == 1e-4
    assert (paper.sampler.steps, paper.sampler.fit_steps, paper.sampler.refine_steps) == (
        200,
        25,
        100,
    )
    model = build_dagdiff(paper, (dg.load_gripper("panda_hand"),) * 2)
    assert model.energy_head[0].in_features == 420 and model.collision_head[0].in_features == 210
    # The FC head reads the pair descriptor beside the geometric features.
    assert model.fc_head.mlp[0].in_features == 420 + len(PAIR_FEATURES)
    assert model.fc_head.mlp[0].bias is None
    path = tmp_path / "c.yaml"
    path.write_text("preset: tiny\nstage: fc\nbackbone: b.pt\n")
    with pytest.raises(ValueError, match="fc_stage: after"):
        make_dataset(tmp_path, load_config(path))
    with pytest.raises(ValueError, match="--backbone"):
        make_dataset(tmp_path, dataclasses.replace(preset_config("tiny"), stage="collision"))


def test_train_stages_and_generate_through_the_command_line(data, tmp_path, capsys):
    base = ["--data", str(data), "--config", "", "--no-progress", "--threads", "1"]

    def train(config, out, *extra):
        argv = ["train", "dagdiff", *base, "--steps", "2", "--out", str(out), *extra]
        argv[argv.index("--config") + 1] = str(config)
        assert main(argv) == 0
        return out / "checkpoint.pt"

    after = tmp_path / "after.yaml"
    after.write_text("preset: tiny\nfc_stage: after\n")
    backbone = train("tiny", tmp_path / "backbone")
    late = train(after, tmp_path / "fc_after_backbone")
    fc = train(after, tmp_path / "fc", "--stage", "fc", "--backbone", str(late))
    # A YAML file that names the head stage takes its backbone from --backbone: the file and
    # the flags are checked as one config, not the file alone.
    fc_stage = tmp_path / "fc_stage.yaml"
    fc_stage.write_text("preset: tiny\nfc_stage: after\nstage: fc\n")
    assert read_checkpoint(train(fc_stage, tmp_path / "fc2", "--backbone", str(late)))["step"] == 2
    # ... and a flag cannot make a config the learner refuses: the FC stage on a run whose FC
    # head trained jointly.
    capsys.readouterr()
    argv = ["train", "dagdiff", *base, "--steps", "2", "--out", str(tmp_path / "bad")]
    argv[argv.index("--config") + 1] = "tiny"
    assert main(argv + ["--stage", "fc", "--backbone", str(backbone)]) == 2
    assert "fc_stage: after" in capsys.readouterr().err
    collision = train(
        "tiny", tmp_path / "collision", "--stage", "collision", "--backbone", str(backbone)
    )
    # A head stage moves only its head; the record names the stage's config.
    states = {p: read_checkpoint(p) for p in (backbone, late, fc, collision)}
    for head_run, start, head in ((collision, backbone, "collision_head"), (fc, late, "fc_head")):
        changed = {
            key
            for key, value in states[head_run]["model"].items()
            if not torch.equal(value, states[start]["model"][key])
        }
        assert changed and {key.split(".")[0] for key in changed} <= {head, "heads_trained"}
    assert states[backbone]["model"]["heads_trained"].tolist() == [True, False]
    assert states[late]["model"]["heads_trained"].tolist() == [False, False]
    assert states[collision]["model"]["heads_trained"].tolist() == [True, True]
    assert states[backbone]["loss_names"][0] == "total" and states[late]["losses"][0][3] == 0
    model, config, _ = load_checkpoint(collision, learner="dagdiff")
    assert config.stage == "collision" and model.collision_head[0].in_features == 210

    outs = [tmp_path / name for name in ("a.h5", "b.h5", "c.h5")]
    for out, seed in zip(outs, (0, 0, 1), strict=True):
        argv = ["generate", "dagdiff", "--ckpt", str(collision), "--object", "bar", "--n", "5"]
        assert main(argv + ["--sample-seed", str(seed), "--raw", "--out", str(out)]) == 0
    pairs = []
    for out in outs:
        with h5py.File(out) as f:
            pairs.append(f["grasps/grasps"][()])
            assert f["grasps/energy"].shape == (5,) and "singles" not in f
            meta = json.loads(f["meta/config"][()])
            assert meta["generator"] == "dagdiff" and meta["collision_guidance"] is True
    X = pairs[0]
    assert X.shape == (5, 2, 4, 4) and np.isfinite(X).all()
    R = X[..., :3, :3]
    np.testing.assert_allclose(
        R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-9
    )
    np.testing.assert_allclose(np.linalg.det(R), 1, atol=1e-9)
    np.testing.assert_array_equal(pairs[0], pairs[1])  # same seed, same pairs
    assert not np.allclose(pairs[0], pairs[2])
    # Heterogeneous grippers at generation; the ablation flag is recorded.
    out = tmp_path / "h.h5"
    argv = ["generate", "dagdiff", "--ckpt", str(collision), "--object", "bar", "--n", "2"]
    argv += [
        "--gripper",
        "panda_hand",
        "robotiq_2f85",
        "--no-collision-guidance",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    with h5py.File(out) as f:
        assert [n.decode() if isinstance(n, bytes) else n for n in f["gripper/names"][()]] == [
            "panda_hand",
            "robotiq_2f85",
        ]
        assert json.loads(f["meta/config"][()])["collision_guidance"] is False
    capsys.readouterr()
    assert main(["evaluate", str(outs[0]), "--metrics", "gcr", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)
    # Asking for guidance by a head the checkpoint never trained is refused.
    argv = ["generate", "dagdiff", "--ckpt", str(backbone), "--object", "bar", "--n", "2"]
    assert main(argv + ["--out", str(tmp_path / "x.h5")]) == 0  # no collision head: none used
    from learning.dagdiff.generate import generate

    with pytest.raises(ValueError, match="no trained collision head"):
        generate(backbone, object="bar", n=2, collision_guidance=True)


def test_resumed_collision_stage_matches_an_uninterrupted_one(data, tmp_path):
    backbone = learning.train(
        data, out=tmp_path / "b", learner="dagdiff", config="tiny", steps=1, progress=False
    ).checkpoint
    head = {"stage": "collision", "backbone": str(backbone)}

    def run(out, steps, resume=False):
        return learning.train(
            data,
            out=out,
            learner="dagdiff",
            config="tiny",
            overrides=head,
            steps=steps,
            resume=resume,
            progress=False,
        )

    whole = run(tmp_path / "whole", 4)
    run(tmp_path / "half", 2)
    resumed = run(tmp_path / "half", 4, resume=True)
    np.testing.assert_array_equal(resumed.losses, whole.losses)


def rotated_about_z(X: np.ndarray, cloud: np.ndarray, angle: float, shift: np.ndarray):
    """The scene rotated by ``angle`` about z through the cloud mean, then moved by ``shift``."""
    R = Rotation.from_rotvec([0, 0, angle]).as_matrix()
    c = cloud.mean(0)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, c - R @ c + shift
    return T @ X, cloud @ R.T + (c - R @ c + shift)


def test_pair_features_are_the_geometry_and_invariant_to_the_augmentation(model_and_context):
    model, _, config, _ = model_and_context
    rng = np.random.default_rng(3)
    cloud = rng.uniform(-0.1, 0.1, (config.data.num_points, 3)) * [3.0, 1.0, 0.5]
    X = random_pairs(6, 8, spread=0.2)
    features = []
    for angle, shift in ((0.0, np.zeros(3)), (1.1, np.array([0.4, -0.2, 0.3]))):
        X2, cloud2 = rotated_about_z(X, cloud, angle, shift)
        with torch.no_grad():
            context = model.encode(torch.as_tensor(cloud2)[None])
        got = pair_features(context, torch.as_tensor(X2)[None], model.grasp_centre_G.double())
        features.append(got[0].numpy())
    assert features[0].shape == (6, len(PAIR_FEATURES))
    np.testing.assert_allclose(features[1], features[0], atol=1e-9)
    # By hand: the distance between the closing-region centres, the approach axes' cosine and
    # the cloud's largest principal std.
    q = model.grasp_centre_G.double().numpy()
    g = np.einsum("kaij,aj->kai", X[..., :3, :3], q) + X[..., :3, 3]
    np.testing.assert_allclose(features[0][:, 0], np.linalg.norm(g[:, 1] - g[:, 0], axis=1))
    np.testing.assert_allclose(
        features[0][:, 1], np.einsum("ki,ki->k", X[:, 0, :3, 2], X[:, 1, :3, 2]), atol=1e-12
    )
    principal = np.sqrt(np.linalg.eigvalsh(np.cov(cloud.T, bias=True))[::-1])
    np.testing.assert_allclose(features[0][0, -4:-1], principal, rtol=1e-6)
    # The heads read the grasps' own closing-region centres.
    np.testing.assert_allclose(
        model.grasp_centre_G.numpy(),
        [dg.load_gripper(n).closing_region_center_G for n in ("panda_hand", "robotiq_2f85")],
        atol=1e-7,
    )


def test_the_standardiser_keeps_its_statistics_and_applies_them():
    scale = RunningStandardiser(3)
    rng = np.random.default_rng(0)
    x = torch.as_tensor(rng.normal([1.0, -2.0, 0.01], [2.0, 0.5, 0.001], (2, 2000, 3)))
    scale.train()
    for batch in x:
        scale(batch)
    # Two batches, fewer than 1 / momentum: the plain average of their statistics.
    np.testing.assert_allclose(scale.mean.numpy(), x.mean(1).mean(0).numpy(), rtol=1e-6)
    np.testing.assert_allclose(scale.var.numpy(), x.var(1, unbiased=False).mean(0), rtol=1e-6)
    assert int(scale.count) == 2
    scale.eval()
    flat = x.reshape(-1, 3)
    y = scale(flat)
    np.testing.assert_allclose(y.mean(0).numpy(), 0, atol=0.05)
    np.testing.assert_allclose(y.std(0).numpy(), 1, atol=0.05)
    before = scale.mean.clone()
    scale(flat + 100)  # eval mode: applied, not updated
    assert torch.equal(scale.mean, before)
    fresh = RunningStandardiser(3)
    fresh.load_state_dict(scale.state_dict())
    fresh.eval()
    torch.testing.assert_close(fresh(flat), y)


def test_the_fc_head_learns_a_geometric_class_from_clean_pairs(model_and_context):
    """Two classes that differ in the distance between the grasp centres only (a pair 6 cm
    apart fails, 30 cm apart passes): the head separates them on fresh pairs."""
    model, context, config, _ = model_and_context
    head = ForceClosureHead(model.fc_head.mlp[0].in_features - len(PAIR_FEATURES), (32, 16))
    head = head.double()
    torch.manual_seed(0)

    def draw(n, seed):
        rng = np.random.default_rng(seed)
        X = random_pairs(n, seed, spread=0.02)
        label = rng.random(n) < 0.5
        # Both grasps about the cloud mean, the left one moved along a random direction.
        direction = rng.normal(size=(n, 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        X[:, 0, :3, 3] += np.where(label, 0.3, 0.06)[:, None] * direction
        return torch.as_tensor(X)[None], torch.as_tensor(label, dtype=torch.float64)[None]

    t = torch.full((1, 64), 1e-3, dtype=torch.float64)
    optimiser = torch.optim.Adam(head.parameters(), lr=3e-3)
    head.train()
    for step in range(60):
        X, y = draw(64, 100 + step)
        with torch.no_grad():
            inputs = model.fc_inputs(context, X, t)
        loss = torch.nn.functional.binary_cross_entropy_with_logits(head(*inputs)[..., 0], y)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    head.eval()
    X, y = draw(256, 1)
    with torch.no_grad():
        logit = head(*model.fc_inputs(context, X, torch.full((1, 256), 1e-3, dtype=torch.float64)))
    assert roc_auc(logit[0, :, 0].numpy(), y[0].numpy() > 0.5) > 0.95


def test_an_older_checkpoint_loads_with_its_fc_head_marked_untrained(tmp_path):
    # The checkpoint shipped until issue 25's item 4 (the released recipe), kept as a fixture.
    older = Path(__file__).resolve().parent / "fixtures" / "dagdiff_small_2026_12_16.pt"
    model, config, state = load_checkpoint(older)
    assert "fc_head.feature_scale.mean" not in state["model"]  # written before the new head
    assert model.heads_trained.tolist() == [False, True]  # its FC head is dropped, not used
    # Its collision guidance is the released term it was sampled with.
    assert config.sampler.collision_term == "logit"
    assert preset_config("small").sampler.collision_term == "hinge"
    np.testing.assert_allclose(
        model.grasp_centre_G[0].numpy(),
        dg.load_gripper(state["grippers"][0]).closing_region_center_G,
        atol=1e-7,
    )
    for key, value in state["model"].items():
        if not key.startswith(("fc_head.", "heads_trained")):
            assert torch.equal(model.state_dict()[key], value), key
    from learning.dagdiff.generate import generate

    result = generate(older, object="bar", n=2)
    assert result.pairs.shape == (2, 2, 4, 4) and not result.fc_guidance
    assert result.collision_guidance
    with pytest.raises(ValueError, match="no trained force-closure head"):
        generate(older, object="bar", n=2, fc_guidance=True)


def test_the_fc_stage_reads_pairs_at_low_noise(data):
    config = dataclasses.replace(
        preset_config("tiny"), stage="fc", fc_stage="after", backbone="x.pt"
    )
    dataset = make_dataset(data, config)
    batch = draw_step(dataset, config, 0, 0, [0, 1])
    assert (batch["fc_t"] <= FC_MAX_T).all() and (batch["fc_t"] > 0).all()
    assert batch["fc_z"].shape == batch["z"].shape
    # The denoising draw's times span (0, 1] as before.
    assert batch["t"].max() > 0.1


def test_passing_only_denoising_ignores_the_failing_pairs(data):
    config = preset_config("tiny")
    dataset = make_dataset(data, config)
    batch = draw_step(dataset, config, 0, 0, [0, 1])
    passing = batch["fc_labels"] > 0.5
    assert passing.any(1).all() and (~passing).any(1).all()
    # Every denoised pair is one of its object's passing pairs.
    for b in range(2):
        same = (batch["denoise_pairs"][b, :, None] == batch["pairs"][b, None]).flatten(2).all(-1)
        assert same.any(1).all() and not same[:, ~passing[b]].any()
    torch.manual_seed(0)
    model = build_dagdiff(config, [dg.load_gripper(g) for g in dataset.grippers]).eval()

    def denoising(batch, config):
        return step_losses(model, batch, config)[1].item()

    moved = dict(batch)
    moved["pairs"] = batch["pairs"].clone()
    moved["pairs"][~passing] = torch.as_tensor(
        random_pairs(int((~passing).sum()), 9), dtype=torch.float32
    )
    assert denoising(moved, config) == denoising(batch, config)
    # Released (every pair): the failing pairs are part of the loss.
    released = dataclasses.replace(
        config, train=dataclasses.replace(config.train, denoise_passing_only=False)
    )
    all_pairs = draw_step(dataset, released, 0, 0, [0, 1])
    assert torch.equal(all_pairs["denoise_pairs"], all_pairs["pairs"])
    moved = dict(all_pairs)
    moved["denoise_pairs"] = moved["pairs"] = moved["pairs"].clone()
    moved["pairs"][~passing] = torch.as_tensor(
        random_pairs(int((~passing).sum()), 9), dtype=torch.float32
    )
    assert denoising(moved, released) != denoising(all_pairs, released)


def collision_guidance_only(model, context, X, config, potential=None):
    """The pairs after the sampler's refinement steps with w_E = 0; ``potential``: (pairs,
    times, step) -> (M,) replaces the model's (the released logit)."""
    k = config.diffusion.translation_scale
    steps = guidance_schedule(config.sampler, config.diffusion)[-config.sampler.refine_steps :]
    steps = [dataclasses.replace(s, energy_weight=0.0) for s in steps]

    def gradient(X, step):
        if potential is None:
            return guided_gradient(model, context, X, step, k)
        t = torch.full((len(X),), step.phase, dtype=X.dtype)
        return energy_gradient(lambda p, times: potential(p, times, step), X, t, k)[1]

    return run_langevin(X, steps, gradient, translation_scale=k, generator=torch.Generator())


def test_collision_guidance_leaves_a_pair_the_head_calls_clear_in_place(model_and_context):
    """A head that calls both grasps clear (every logit >= +12) with a steep gradient: the
    released logit potential moves the pair by centimetres, the sampler's not at all; a head
    that calls them colliding (every logit <= -12) moves them either way."""
    model, context, config, _ = model_and_context
    X = torch.as_tensor(random_pairs(8, 11))
    last = model.collision_head[-1]
    saved = last.weight.clone(), last.bias.clone()
    with torch.no_grad():
        t = torch.full((1, 8), 1e-3, dtype=X.dtype)
        hidden = model.collision_head[:-1](
            model.pair_descriptor(context, X[None], t).unflatten(-1, (2, -1))
        )

    def released(pairs, times, step):
        logit = model.pair_collision_logit(context, pairs[None], times[None])[0]
        return -step.collision_weight * logit

    def moved_mm(Y):
        return 1000 * (Y[..., :3, 3] - X[..., :3, 3]).norm(dim=-1).max().item()

    moves = {}
    try:
        with torch.no_grad():
            last.weight.mul_(1000.0)
        for sure in ("clear", "colliding"):
            with torch.no_grad():
                slope = hidden @ last.weight.T
                last.bias.copy_(12 - slope.min() if sure == "clear" else -12 - slope.max())
            moves[sure] = [
                moved_mm(collision_guidance_only(model, context, X, config, potential))
                for potential in (None, released)
            ]
    finally:
        with torch.no_grad():
            last.weight.copy_(saved[0])
            last.bias.copy_(saved[1])
    assert moves["clear"][0] == 0 and moves["clear"][1] > 20
    assert moves["colliding"][0] > 20 and moves["colliding"][1] > 20


def test_the_noise_parametrisation_divides_the_guided_energy_weight_by_std():
    # DAGDiff's sampler reads the pair energy through its weight: under "noise" the energy is
    # the network's over std(phase) (learning.diffusion.schedule.scaled_energy), so each step's
    # w_E is the released one over std at that step's phase; the FC and collision weights stay.
    from learning.diffusion.schedule import noise_std

    config = preset_config("tiny")
    released = guidance_schedule(config.sampler, config.diffusion)
    noise = dataclasses.replace(config.diffusion, parametrisation="noise")
    scaled = guidance_schedule(config.sampler, noise)
    assert len(scaled) == len(released)
    for a, b in zip(released, scaled, strict=True):
        std = float(noise_std(torch.tensor(a.phase, dtype=torch.float64), config.diffusion.sigma))
        assert b.energy_weight == pytest.approx(a.energy_weight / std, rel=1e-12)
        assert (b.fc_weight, b.collision_weight, b.step, b.noise) == (
            a.fc_weight,
            a.collision_weight,
            a.step,
            a.noise,
        )
    with pytest.raises(ValueError, match="rotation_update"):
        dataclasses.replace(config.sampler, rotation_update="sideways")
    for name, value in (
        ("energy_quantile", 0.0),
        ("checked_quantile", 1.5),
        ("raw_candidates", 0.5),
        ("checked_chains", -1),
        ("checked_chains", 2.5),
    ):
        with pytest.raises(ValueError, match=name):
            dataclasses.replace(config.sampler, **{name: value})
    # The checked path filters at the raw path's quantile unless it names its own.
    assert dataclasses.replace(config.sampler, energy_quantile=0.2).checked_energy_quantile == 0.2
    own = dataclasses.replace(config.sampler, energy_quantile=0.2, checked_quantile=0.4)
    assert own.checked_energy_quantile == 0.4


def test_other_grippers_at_generation_move_the_query_points_and_the_grasp_centres():
    from learning.dagdiff.model import build_dagdiff

    config = preset_config("tiny")
    robotiq, panda = dg.load_gripper("robotiq_2f85"), dg.load_gripper("panda_hand")
    model = build_dagdiff(config, [robotiq, robotiq])
    model.set_grippers([panda, robotiq])
    np.testing.assert_allclose(model.grasp_centre_G[0], panda.closing_region_center_G, atol=1e-7)
    np.testing.assert_allclose(model.grasp_centre_G[1], robotiq.closing_region_center_G, atol=1e-7)
    panda_points = gripper_query_points(panda, config.model.query_points)
    np.testing.assert_allclose(model.query_points_arms[0], panda_points, atol=1e-7)
    np.testing.assert_allclose(model.query_points_G, panda_points, atol=1e-7)
    assert not np.allclose(panda.closing_region_center_G, robotiq.closing_region_center_G)


def test_the_fc_scale_multiplies_the_annealing_fc_weight_only():
    config = preset_config("tiny")
    released = guidance_schedule(config.sampler, config.diffusion)
    halved = guidance_schedule(dataclasses.replace(config.sampler, fc_scale=0.5), config.diffusion)
    for a, b in zip(released, halved, strict=True):
        assert b.fc_weight == pytest.approx(0.5 * a.fc_weight, rel=1e-12)
        assert (b.energy_weight, b.collision_weight, b.step) == (
            a.energy_weight,
            a.collision_weight,
            a.step,
        )
    assert any(s.fc_weight > 0 for s in released)
    off = guidance_schedule(dataclasses.replace(config.sampler, fc_scale=0.0), config.diffusion)
    assert all(s.fc_weight == 0 for s in off)


def test_the_summed_pair_energy_adds_each_grasps_own_term(model_and_context):
    _, context, config, grippers = model_and_context
    torch.manual_seed(0)
    model_config = dataclasses.replace(config.model, pair_energy="sum")
    model = build_dagdiff(dataclasses.replace(config, model=model_config), grippers)
    model = model.double().eval()
    X = torch.as_tensor(random_pairs(5, 7))[None]
    t = torch.full((1, 5), 0.01, dtype=torch.float64)
    descriptor = model.pair_descriptor(context, X, t)
    left, right = descriptor.unflatten(-1, (2, -1)).unbind(-2)
    expected = (
        model.energy_head(descriptor)[..., 0]
        + model.single_energy_head(left)[..., 0]
        + model.single_energy_head(right)[..., 0]
    )
    torch.testing.assert_close(model.energy(context, X, t), expected)
    # Swapping the pair's grasps changes only the joint term: the single terms are symmetric.
    swapped = (
        model.pair_energy(torch.cat([right, left], -1))
        - model.energy_head(torch.cat([right, left], -1))[..., 0]
    )
    torch.testing.assert_close(swapped, expected - model.energy_head(descriptor)[..., 0])
    # The single head is part of the backbone a head stage freezes.
    frozen = {id(p) for p in model.backbone_parameters()}
    assert all(id(p) in frozen for p in model.single_energy_head.parameters())
    # The released model has no single term; an unknown choice is refused.
    assert build_dagdiff(config, grippers).single_energy_head is None
    with pytest.raises(ValueError, match="pair_energy"):
        dataclasses.replace(config.model, pair_energy="product")


def test_denoising_pairs_of_their_own_draw_are_passing_pairs_in_the_draws_frame(data):
    base = preset_config("tiny")
    config = dataclasses.replace(
        base, train=dataclasses.replace(base.train, denoise_pairs_per_object=24)
    )
    dataset = make_dataset(data, config)
    batch = draw_step(dataset, config, 0, 0, [0, 1])
    K = config.train.pairs_per_object
    assert batch["pairs"].shape[1] == K and batch["denoise_pairs"].shape[1] == 24
    assert batch["t"].shape == (2, 24) and batch["z"].shape == (2, 24, 2, 6)

    def relative(X):  # X_L^-1 X_R: the same in every frame of the draw's augmentation
        X = torch.as_tensor(X, dtype=torch.float64)
        return torch.linalg.inv(X[..., 0, :, :]) @ X[..., 1, :, :]

    for b in range(2):
        # Slot j of step 0 draws its object first (learning.data.transforms.slot_batch).
        index = np.random.default_rng([0, 0, b]).integers(len(dataset.pairs))
        obj = dataset.pairs.objects[index]
        passing = relative(obj.pairs[obj.labels.astype(bool)])
        drawn = relative(batch["denoise_pairs"][b])
        distance = (drawn[:, None] - passing[None]).abs().flatten(2).amax(-1)
        # Every denoised pair is one of the object's passing pairs (float32 frame round trip).
        assert (distance.amin(1) < 1e-4).all()
        # More distinct pairs than the resampled passing half of the K-pair FC draw can hold.
        distinct = torch.unique(distance.argmin(1)).numel()
        assert distinct > int((batch["fc_labels"][b] > 0.5).sum())
    assert np.isfinite(
        step_losses(
            build_dagdiff(config, [dg.load_gripper(g) for g in dataset.grippers]), batch, config
        )[1].item()
    )
