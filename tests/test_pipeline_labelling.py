"""Labelling: streamed chunks, the kept subset (up to max_passing, failures for negatives)."""

from __future__ import annotations

import numpy as np
import pytest

import drake_grasp as dg
from drake_grasp.pairing import candidate_pairs
from drake_grasp.pipeline import LabelConfig, label_pairs
from drake_grasp.sampling import SamplingConfig, sample_single_grasps
from drake_grasp.scene import SceneConfig
from drake_grasp.stability import force_closure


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
