"""The arms' separation in DAGDiff's sampler: the boxes' overlap against Drake's query and by
hand, and the update it makes (``learning.dagdiff.arm_separation``); the pairs the model itself
calls colliding, ranked last by the energy filter (``learning.dagdiff.predicted_collisions``)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

import drake_grasp as dg
from learning.dagdiff.arm_separation import SEPARATION_MARGIN, ArmSeparation, box_overlap
from learning.dagdiff.config import preset_config
from learning.dagdiff.generate import generate as generate_pairs
from learning.dagdiff.model import build_dagdiff
from learning.dagdiff.predicted_collisions import (
    COARSE_STRIDE,
    box_surface_points,
    predicted_clearance,
    predicted_colliding,
)
from learning.dagdiff.sampler import guidance_schedule, guided_gradient, sample_pairs
from learning.diffusion.langevin import energy_filter, run_langevin
from learning.generation.objects import shipped_checkpoint
from learning.training.checkpoints import read_checkpoint, save_checkpoint
from learning.training.loop import load_checkpoint


def pose(R: np.ndarray, p) -> torch.Tensor:
    X = torch.eye(4, dtype=torch.float64)
    X[:3, :3] = torch.as_tensor(R)
    X[:3, 3] = torch.as_tensor(p, dtype=torch.float64)
    return X


def test_the_overlap_of_two_boxes_is_worked_out_by_hand():
    # Unit-half-size cubes 1.5 apart along x overlap by 0.5; 2.5 apart, -0.5. Turned 45 degrees
    # about z, the second reaches sqrt(2) along x: 1 + sqrt(2) - 1.5.
    half = torch.ones(3, dtype=torch.float64)
    I = np.eye(3)
    assert box_overlap(pose(I, [0, 0, 0]), half, pose(I, [1.5, 0, 0]), half) == pytest.approx(0.5)
    assert box_overlap(pose(I, [0, 0, 0]), half, pose(I, [2.5, 0, 0]), half) == pytest.approx(-0.5)
    turned = Rotation.from_euler("z", 45, degrees=True).as_matrix()
    assert box_overlap(pose(I, [0, 0, 0]), half, pose(turned, [1.5, 0, 0]), half) == pytest.approx(
        1 + np.sqrt(2) - 1.5
    )
    # Two long bars crossed edge over edge: only an edge-edge axis (z) separates them.
    bar = torch.tensor([2.0, 0.1, 0.1], dtype=torch.float64)
    across = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    assert box_overlap(pose(I, [0, 0, 0]), bar, pose(across, [0, 0, 0.25]), bar) == pytest.approx(
        -0.05
    )


@pytest.mark.parametrize("names", [("panda_hand", "panda_hand"), ("panda_hand", "robotiq_2f85")])
def test_the_overlap_finds_exactly_the_pairs_drakes_query_calls_gripper_collisions(names):
    grippers = tuple(dg.load_gripper(n) for n in names)
    scene = dg.GraspScene(dg.load_object("bucket", seed=0), grippers=grippers)
    n = 300
    rng = np.random.default_rng(3)
    X = np.tile(np.eye(4), (n, 2, 1, 1))
    X[..., :3, :3] = Rotation.random(2 * n, random_state=4).as_matrix().reshape(n, 2, 3, 3)
    # Far above the bucket, close enough to each other that about a third collide.
    X[..., :3, 3] = rng.normal(0, 0.08, (n, 2, 3)) + [0, 0, 1.0]
    drake = scene.contacts(X).gripper_collision
    ours = ArmSeparation(grippers).colliding(torch.as_tensor(X)).numpy()
    assert 0.15 * n < drake.sum() < 0.6 * n
    np.testing.assert_array_equal(ours, drake)


@pytest.fixture(scope="module")
def tiny():
    torch.manual_seed(0)
    config = preset_config("tiny")
    grippers = (dg.load_gripper("panda_hand"), dg.load_gripper("panda_hand"))
    model = build_dagdiff(config, grippers).double().eval()
    cloud = np.random.default_rng(1).uniform(-0.05, 0.05, (config.data.num_points, 3))
    with torch.no_grad():
        context = model.encode(torch.as_tensor(cloud)[None])
    return model, context, config, grippers, cloud


def separation_only(model, context, config, grippers, X, stage: str):
    """The pairs after the first update of ``stage`` with every other weight 0."""
    config = dataclasses.replace(
        config, sampler=dataclasses.replace(config.sampler, separation_step=0.001)
    )
    k = config.diffusion.translation_scale
    step = next(s for s in guidance_schedule(config.sampler, config.diffusion) if s.stage == stage)
    step = dataclasses.replace(step, energy_weight=0.0, fc_weight=0.0, collision_weight=0.0)
    step = dataclasses.replace(step, noise=0.0)
    separation = ArmSeparation(grippers)
    return run_langevin(
        X,
        [step],
        lambda X, s: guided_gradient(model, context, X, s, k, "hinge", separation),
        translation_scale=k,
        generator=torch.Generator(),
    )


@pytest.mark.parametrize("stage", ["anneal", "refine"])
def test_each_update_moves_overlapping_palms_apart_by_the_separation_step(tiny, stage):
    # Two parallel grippers side by side, palms 20 mm into each other along x: the shortest way
    # out is x, and each arm's origin moves by separation_step along it, whatever the stage's
    # own step size (a step in k p that is not divided by k^2 moves 64 times as far).
    model, context, config, grippers, _ = tiny
    palm_x = grippers[0].boxes_open[0].size[0]
    X = torch.stack([pose(np.eye(3), [0, 0, 0]), pose(np.eye(3), [palm_x - 0.02, 0, 0])])[None]
    Y = separation_only(model, context, config, grippers, X, stage)
    moved = (Y[0, :, :3, 3] - X[0, :, :3, 3]).numpy()
    np.testing.assert_allclose(moved, [[-0.001, 0, 0], [0.001, 0, 0]], atol=1e-9)


def test_arms_apart_by_more_than_the_margin_do_not_move(tiny):
    model, context, config, grippers, _ = tiny
    palm_x = grippers[0].boxes_open[0].size[0]
    gap = 2 * SEPARATION_MARGIN
    X = torch.stack([pose(np.eye(3), [0, 0, 0]), pose(np.eye(3), [palm_x + gap, 0, 0])])[None]
    Y = separation_only(model, context, config, grippers, X, "refine")
    assert torch.equal(Y, X)


def test_a_sampler_with_a_separation_step_needs_the_grippers_and_ends_apart(tiny):
    model, _, config, grippers, cloud = tiny
    # Chains started within 3 cm of the cloud's centre: without the step some pairs collide
    # (7 of 32 at this seed), with 20 mm a step (9 updates) none do.
    sampler = dataclasses.replace(config.sampler, separation_step=0.02, translation_std=0.03)
    config = dataclasses.replace(config, sampler=sampler)
    with pytest.raises(ValueError, match="GripperSpec"):
        sample_pairs(model, cloud, 4, config=config, seed=0)
    X, _ = sample_pairs(model, cloud, 32, config=config, seed=0, grippers=grippers)
    off = dataclasses.replace(config, sampler=dataclasses.replace(sampler, separation_step=0))
    X_off, _ = sample_pairs(model, cloud, 32, config=off, seed=0)
    separation = ArmSeparation(grippers)
    assert separation.colliding(torch.as_tensor(X_off)).sum() >= 4
    assert separation.colliding(torch.as_tensor(X)).sum() == 0


def test_the_energy_filter_ranks_the_demoted_after_the_others_and_keeps_as_many():
    energy = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0])
    demoted = np.array([True, False, True, False, False, False, False, False])
    plain = energy_filter(energy, 0.25)
    ranked = energy_filter(energy, 0.25, demoted)
    np.testing.assert_array_equal(np.flatnonzero(plain), [0, 1])
    np.testing.assert_array_equal(np.flatnonzero(ranked), [1, 3])
    # Too few others: the demoted fill the share, lowest energy first.
    assert np.flatnonzero(energy_filter(energy, 0.25, ~np.eye(8, dtype=bool)[5])).tolist() == [
        0,
        5,
    ]


def test_the_energy_filter_asks_a_demotion_function_only_until_enough_are_clear():
    rng = np.random.default_rng(0)
    energy = np.round(rng.normal(size=200), 1)  # ties broken by index, as with the array
    asked = []
    for rate in (0.1, 0.6, 1.0):
        demoted = rng.random(200) < rate

        def demotion(index, demoted=demoted):
            asked.extend(index.tolist())
            return demoted[index]

        for quantile in (0.1, 0.25, 0.5):
            asked.clear()
            lazy = energy_filter(energy, quantile, demotion, block=16)
            np.testing.assert_array_equal(lazy, energy_filter(energy, quantile, demoted))
            assert len(set(asked)) == len(asked)
            if rate == 0.1 and quantile == 0.1:
                assert len(asked) <= 48  # the lowest energies, not all 200


def test_the_models_sdf_calls_a_gripper_in_the_object_or_too_near_it_colliding(tiny, monkeypatch):
    # The model's SDF replaced by a 5 cm ball's at the origin: a gripper whose palm sits on the
    # ball's centre is in it, one 0.5 m away is not; two grippers in each other are, whatever
    # the SDF says. A palm face 3 mm from the ball is clear, and too near for 5 mm of clearance.
    model, _, _, grippers, cloud = tiny
    monkeypatch.setattr(model, "sdf", lambda context, p: p.norm(dim=-1) - 0.05)
    palm = grippers[0].boxes_open[0]
    p_GP = palm.X_GB[:3, 3]
    far = pose(np.eye(3), [0.5, 0, 0])
    away = pose(np.eye(3), [0, 0.5, 0])
    # The palm's -y face 3 mm beyond the ball's surface along +y.
    near = pose(np.eye(3), -p_GP + [0, 0.05 + 0.003 + palm.size[1] / 2, 0])
    pairs = torch.stack(
        [
            torch.stack([pose(np.eye(3), -p_GP), away]),
            torch.stack([far, away]),
            torch.stack([far, pose(np.eye(3), [0.5, 0.01, 0])]),
            torch.stack([near, away]),
        ]
    ).numpy()
    np.testing.assert_array_equal(
        predicted_colliding(model, cloud, pairs, grippers), [True, False, True, False]
    )
    np.testing.assert_array_equal(
        predicted_colliding(model, cloud, pairs, grippers, clearance=0.005),
        [True, False, True, True],
    )


def test_the_demotion_reads_the_whole_grid_where_its_coarse_pass_finds_no_contact(
    tiny, monkeypatch
):
    # A 1 mm ball at one surface point that the coarse pass skips: only the whole grid finds it.
    model, _, _, grippers, cloud = tiny
    points = box_surface_points(grippers[0])
    skipped = points[COARSE_STRIDE // 2]
    monkeypatch.setattr(
        model, "sdf", lambda context, p: (p - torch.as_tensor(skipped)).norm(dim=-1) - 0.001
    )
    away = pose(np.eye(3), [0, 0.5, 0])
    pairs = torch.stack([torch.stack([pose(np.eye(3), [0, 0, 0]), away])]).numpy()
    assert predicted_clearance(model, cloud, pairs, grippers, stride=COARSE_STRIDE)[0, 0] > 0.001
    assert predicted_colliding(model, cloud, pairs, grippers).tolist() == [True]


def test_the_demotion_is_the_whole_grids_answer_on_the_models_own_sdf(tiny):
    # Random pairs about the cloud, the clearance at the median of their least SDF: half near.
    model, _, _, grippers, cloud = tiny
    rng = np.random.default_rng(3)
    pairs = np.tile(np.eye(4), (40, 2, 1, 1))
    pairs[..., :3, :3] = Rotation.random(80, random_state=rng).as_matrix().reshape(40, 2, 3, 3)
    pairs[..., :3, 3] = rng.normal(0, 0.05, (40, 2, 3))
    least = predicted_clearance(model, cloud, pairs, grippers).min(1)
    clearance = float(np.median(least))
    overlap = ArmSeparation(grippers).colliding(torch.as_tensor(pairs)).numpy()
    np.testing.assert_array_equal(
        predicted_colliding(model, cloud, pairs, grippers, clearance), (least < clearance) | overlap
    )


def test_the_box_surface_grid_is_no_coarser_than_its_spacing():
    gripper = dg.load_gripper("panda_hand")
    points = box_surface_points(gripper, spacing=0.008)
    expected = 0
    for box in gripper.boxes_open:
        n = np.ceil(np.asarray(box.size) / 0.008).astype(int) + 1
        expected += n.prod() - (n - 2).prod()
    assert len(points) == expected
    # Every point on some box's surface; neighbours along the palm's long edge <= 8 mm apart.
    palm = gripper.boxes_open[0]
    p_B = (points - palm.X_GB[:3, 3]) @ palm.X_GB[:3, :3]
    on_palm = (np.abs(p_B) <= np.asarray(palm.size) / 2 + 1e-12).all(1)
    edge = np.sort(p_B[on_palm & np.isclose(np.abs(p_B[:, 1:]), palm.size[1:] / 2).all(1), 0])
    assert np.diff(np.unique(edge.round(9))).max() <= 0.008


def test_generate_writes_the_pairs_its_model_calls_clear_when_enough_are(tmp_path):
    # The shipped checkpoint's sampler with four times the chains wanted: with the selection
    # the energy filter keeps only pairs the model calls clear; without, some it calls colliding.
    state = read_checkpoint(shipped_checkpoint("dagdiff"))
    model = load_checkpoint(shipped_checkpoint("dagdiff"), learner="dagdiff")[0]
    flagged = {}
    for clearance in (None, 0.0):
        state["config"]["sampler"] |= {"energy_quantile": 0.25, "select_clearance": clearance}
        ckpt = save_checkpoint(tmp_path / f"{clearance}.pt", state)
        result = generate_pairs(ckpt, object="bar", n=8, seed=0, raw=True, progress=False)
        grippers = [dg.load_gripper(g) for g in result.grippers]
        assert len(result.pairs) == 8
        flagged[clearance] = predicted_colliding(model, result.cloud, result.pairs, grippers).sum()
    assert flagged[None] >= 1 and flagged[0.0] == 0
