"""Labelling: streamed chunks, the kept subset (up to max_passing, failures for negatives),
labels-only then exact residuals of the kept pairs, the grippers' capacity."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import drake_grasp as dg
from drake_grasp.pairing import candidate_pairs
from drake_grasp.pipeline import LabelConfig, label_pairs
from drake_grasp.pipeline.build_object import mass_warning
from drake_grasp.pipeline.labelling import grip_capacity
from drake_grasp.sampling import SamplingConfig, sample_single_grasps
from drake_grasp.scene import SceneConfig
from drake_grasp.stability import force_closure, resolve_physics


@pytest.fixture(scope="module")
def setup():
    obj = dg.load_object("bar", seed=0)
    g = dg.load_gripper("panda_hand")
    scene = dg.GraspScene(obj, (g, g), config=SceneConfig(approach_sweep=0.05))
    singles = sample_single_grasps(scene, config=SamplingConfig(num_grasps=30), seed=0)
    pairs = candidate_pairs(singles.X_WG, singles.X_WG, (g, g), same_set=True)
    return obj, (g, g), singles, pairs.index


def test_kept_pairs_do_not_depend_on_the_chunk_size(setup):
    obj, grippers, singles, index = setup
    config = LabelConfig(max_passing=20, min_failed=5, metrics=("q_volume",))
    small = label_pairs(
        singles,
        singles,
        index,
        obj,
        grippers,
        seed=1,
        config=LabelConfig(**{**config.__dict__, "chunk_size": 37}),
    )
    large = label_pairs(singles, singles, index, obj, grippers, seed=1, config=config)
    np.testing.assert_array_equal(small.index, large.index)
    np.testing.assert_array_equal(small.stable, large.stable)
    assert small.num_passing == large.num_passing and small.num_labelled == len(index)


def test_selection_counts_and_labels(setup):
    obj, grippers, singles, index = setup
    result = label_pairs(
        singles,
        singles,
        index,
        obj,
        grippers,
        seed=0,
        config=LabelConfig(max_passing=20, min_failed=5),
    )
    reference = force_closure(*_contacts(singles, index), obj, grippers=grippers)
    assert result.num_passing == int(reference.stable.sum()) > 20
    assert len(result.passing_indices) == 20
    assert len(result.failed_indices) == min(20, int((~reference.stable).sum()))
    # Each kept pair carries the label the reference gives it.
    row = {tuple(p): k for k, p in enumerate(index)}
    kept = np.array([row[tuple(p)] for p in result.index])
    np.testing.assert_array_equal(result.stable, reference.stable[kept])
    np.testing.assert_array_equal(result.X_WG[:, 0], singles.X_WG[result.index[:, 0]])
    assert np.all(np.diff(result.index[:, 0]) >= 0)
    assert set(result.qualities) >= {
        "q_volume",
        "min_singular",
        "ferrari_canny",
        "robust_margin",
        "rank",
        "collision",
    }
    assert np.all(result.qualities["robust_margin"][result.stable] >= 0)


def _contacts(singles, index):
    p_WC = np.concatenate([singles.p_WC[index[:, 0]], singles.p_WC[index[:, 1]]], axis=1)
    n_WC = np.concatenate([singles.n_WC[index[:, 0]], singles.n_WC[index[:, 1]]], axis=1)
    return p_WC, n_WC


def _kept_rows(result, index):
    row = {tuple(p): k for k, p in enumerate(index)}
    return np.array([row[tuple(p)] for p in result.index])


def test_labels_only_then_exact_gives_the_pairs_and_optima_of_exact_labelling(setup):
    obj, grippers, singles, index = setup
    results = {
        mode: label_pairs(
            singles,
            singles,
            index,
            obj,
            grippers,
            seed=2,
            config=LabelConfig(residuals=mode, max_passing=40, min_failed=40, metrics=[]),
        )
        for mode in ("kept", "all")
    }
    kept, every = results["kept"], results["all"]
    np.testing.assert_array_equal(kept.index, every.index)
    np.testing.assert_array_equal(kept.stable, every.stable)
    np.testing.assert_array_equal(kept.rank, every.rank)
    assert kept.num_passing == every.num_passing and sum(kept.method_counts.values()) == len(index)
    # The same optimum, to rounding (the solver's last bit depends on a pair's batch).
    np.testing.assert_allclose(kept.residual, every.residual, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(kept.forces, every.forces, rtol=0, atol=1e-9)
    # An independent reference: Drake's MathematicalProgram (Clarabel) on the kept pairs.
    # Unstable residuals are optima (certified to 1e-7 N + 1e-6 r), not labels-only upper bounds.
    reference = force_closure(
        kept.p_WC, kept.n_WC, obj, grippers=grippers, method="mathematicalprogram"
    )
    np.testing.assert_array_equal(reference.stable, kept.stable)
    unstable = ~kept.stable & (kept.rank == 6)
    assert unstable.sum() >= 20
    np.testing.assert_allclose(
        kept.residual[unstable], reference.residual[unstable], rtol=1e-5, atol=1e-6
    )
    labels_only = force_closure(kept.p_WC, kept.n_WC, obj, grippers=grippers, exact_residuals=False)
    assert np.any(labels_only.residual[unstable] > kept.residual[unstable] + 1e-3)


def test_physics_of_another_preset_is_refused(setup):
    obj, grippers, singles, index = setup
    physics = resolve_physics(obj, "dg16m", grippers=grippers)
    with pytest.raises(ValueError, match="dg16m"):
        label_pairs(singles, singles, index[:10], obj, grippers, physics=physics)


def test_label_config_rejects_unknown_choices():
    with pytest.raises(ValueError, match="residuals"):
        LabelConfig(residuals="some")
    with pytest.raises(ValueError, match="metrics"):
        LabelConfig(metrics=["q_volume", "epsilon"])
    with pytest.raises(ValueError, match="max_passing"):
        LabelConfig(max_passing=0)


def test_grip_capacity_is_four_mu_f_for_a_horizontal_squeeze():
    franka = dg.load_gripper("panda_hand")
    box = SimpleNamespace(com=np.zeros(3), mass=1.0, friction=0.4)
    physical = resolve_physics(box, "physical", grippers=(franka, franka))
    # Normal bound f_n <= F: each of the 4 contacts carries mu F of friction.
    assert grip_capacity(physical) == pytest.approx(4 * 0.4 * franka.grip_force)
    # Norm bound ||f|| <= 60 N (dg16m): friction at most 60 mu / sqrt(1 + mu^2) per contact.
    dg16m = resolve_physics(box, "dg16m", grippers=(franka, franka))
    assert grip_capacity(dg16m) == pytest.approx(4 * 60.0 * 0.4 / np.sqrt(1.16))
    assert mass_warning("box", dg16m) is None  # 6 kg x 10 = 60 N < 89.1 N
    # Two Franka hands at mu 0.4 hold 4 mu F / g = 11.42 kg so (issue #10's hand value).
    heavy = SimpleNamespace(com=np.zeros(3), mass=11.5, friction=0.4)
    message = mass_warning("heavy", resolve_physics(heavy, grippers=(franka, franka)))
    assert message is not None and "112.0 N" in message and "heavy" in message
    light = SimpleNamespace(com=np.zeros(3), mass=11.4, friction=0.4)
    assert mass_warning("light", resolve_physics(light, grippers=(franka, franka))) is None
