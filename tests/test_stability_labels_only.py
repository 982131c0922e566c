"""Labels only (``exact_residuals=False``): certified labels, residuals of unstable pairs bounded.

An unstable pair is then proven by the dual bound alone (lb > threshold, no accuracy asked of
the residual). The tests would catch a sign error in that certificate: a pair it calls unstable
must be unstable by the MathematicalProgram reference, its proven lower bound must lie below the
reference optimum, and the reported residual (of admissible forces) above it.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from drake_grasp.stability import (
    DG16M,
    ForceClosureProgram,
    force_closure,
    grasp_matrix,
    gravity_wrench,
    residual_upper_bound,
    solve_force_closure_batched,
)
from drake_grasp.stability.batched_solver import FLOAT32_ITERATIONS
from drake_grasp.stability.bounded_cone import bounded_cone_contains
from drake_grasp.stability.presets import replace_preset
from drake_grasp.testing import (
    library_like_objects,
    sample_antipodal_pairs,
    sample_library_pairs,
)

MU = 0.4
F_MAX = np.full(4, 60.0)
W_EXT = gravity_wrench(6.0, 10.0)
THRESHOLD = 1e-5
G = 10.0
CAPACITY_KG = 4 * 60.0 * MU / np.sqrt(1 + MU**2) / G  # as in test_stability_analytic


@pytest.fixture
def box():
    return SimpleNamespace(com=np.zeros(3), mass=6.0, friction=0.4)


def symmetric_pair():
    """Two horizontal squeezes at y = +-0.2 m about the centre of mass (as in the analytic
    tests): holds up to CAPACITY_KG."""
    p = np.array([[0.05, 0.2, 0], [-0.05, 0.2, 0], [0.05, -0.2, 0], [-0.05, -0.2, 0]])
    n = np.array([[-1.0, 0, 0], [1.0, 0, 0], [-1.0, 0, 0], [1.0, 0, 0]])
    return p[None], n[None]


def test_label_certificates_bracket_the_reference():
    G_all = []
    for obj in library_like_objects():
        p, n = sample_antipodal_pairs(obj, 100, seed=13)
        G_all.append(grasp_matrix(p, n, obj.com))
    G_all = np.concatenate(G_all)
    reference = ForceClosureProgram(mu=MU, f_max=F_MAX, w_ext=W_EXT).solve_batch(G_all)
    assert reference.success.all()
    labels = solve_force_closure_batched(
        G_all, W_EXT, mu=MU, f_max=F_MAX, threshold=THRESHOLD, gap_atol=np.inf
    )
    unstable = labels.certified & ~labels.stable
    assert unstable.sum() > 200 and (labels.certified & labels.stable).sum() > 10
    # Some pairs went on from their float32 iterates in float64: they are checked below too.
    assert (labels.certified & (labels.iterations > FLOAT32_ITERATIONS)).sum() > 5
    # The dual certificate: proven above the threshold, never above the reference optimum.
    assert np.all(labels.lower_bound[unstable] > THRESHOLD)
    assert np.all(labels.lower_bound[unstable] <= reference.residual[unstable] + 1e-9)
    assert not np.any(reference.residual[unstable] <= THRESHOLD)
    # The primal side: admissible forces achieving the reported residual, >= the optimum.
    f_C = labels.f_C[labels.certified]
    assert bounded_cone_contains(f_C, MU, F_MAX).all()
    again = residual_upper_bound(G_all[labels.certified], W_EXT, f_C, MU, F_MAX)
    np.testing.assert_allclose(again.residual, labels.residual[labels.certified], atol=1e-9)
    assert np.all(labels.residual[unstable] >= reference.residual[unstable] - 1e-7)
    np.testing.assert_array_equal(
        labels.stable[labels.certified], reference.residual[labels.certified] <= THRESHOLD
    )
    # Far fewer iterations than the exact residuals need.
    exact = solve_force_closure_batched(G_all, W_EXT, mu=MU, f_max=F_MAX, threshold=THRESHOLD)
    assert labels.iterations.mean() < 0.5 * exact.iterations.mean()


def test_labels_only_agree_with_mathematicalprogram_on_library_pairs():
    stable = 0
    for k, (obj, p_WC, n_WC) in enumerate(sample_library_pairs(6000, seed=23)):
        kwargs = {"preset": "dg16m"} if k % 2 == 0 else {"f_max": 70.0}
        labels = force_closure(p_WC, n_WC, obj, exact_residuals=False, **kwargs)
        reference = force_closure(p_WC, n_WC, obj, method="mathematicalprogram", **kwargs)
        np.testing.assert_array_equal(labels.status, reference.status, err_msg=obj.name)
        solved = reference.status != "rank_deficient"
        # Upper bounds on the optimum (Clarabel's own residual is within ~2e-7 r of it).
        assert np.all(labels.residual[solved] >= reference.residual[solved] * (1 - 1e-6) - 1e-7), (
            obj.name
        )
        assert np.all(labels.residual[labels.status == "unstable"] > labels.physics.threshold)
        stable += int(labels.stable.sum())
    assert stable > 100


@pytest.mark.parametrize("factor", [1 - 1e-3, 1 + 1e-3])
def test_labels_only_flip_at_the_capacity(box, factor):
    preset = replace_preset(DG16M, mass=CAPACITY_KG * factor)
    p, n = symmetric_pair()
    fc = force_closure(p, n, box, preset=preset, exact_residuals=False)
    assert fc.stable[0] == (factor < 1)
    if factor > 1:  # at least the unbalanced weight
        assert fc.residual[0] >= (factor - 1) * CAPACITY_KG * G * (1 - 1e-6)


@pytest.mark.parametrize("excess, stable", [(7.5e-6, True), (2e-5, False)])
def test_labels_only_near_the_threshold_get_the_reference_label(box, excess, stable):
    preset = replace_preset(DG16M, mass=CAPACITY_KG + excess / G)
    p, n = symmetric_pair()
    labels = force_closure(p, n, box, preset=preset, exact_residuals=False)
    reference = force_closure(p, n, box, preset=preset, method="mathematicalprogram")
    assert labels.stable[0] == reference.stable[0] == stable
