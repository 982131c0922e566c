"""Physical facts the force-closure test must reproduce exactly, through both paths.

Each case would catch a sign, frame or unit error: a flipped normal, moments about the wrong
point, a wrong gravity wrench, or a force bound on the wrong quantity.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from drake_grasp.stability import DG16M, force_closure, robust_margin
from drake_grasp.stability.presets import replace_preset

METHODS = ("batched", "mathematicalprogram")
MU, F_MAX, G = 0.4, 60.0, 10.0
# A symmetric pair squeezing horizontally holds at most 4 f_max mu / sqrt(1 + mu^2) of weight:
# ||f_i|| <= f_max bounds the whole contact force, so the largest vertical friction per contact
# is f_max sin(atan(mu)).
CAPACITY_KG = 4 * F_MAX * MU / np.sqrt(1 + MU**2) / G


@pytest.fixture
def box():
    """Duck-typed object: centre of mass at the origin, 6 kg, mu 0.4."""
    return SimpleNamespace(com=np.zeros(3), mass=6.0, friction=0.4)


def squeeze(y: float, *, x0: float = 0.0, half_width: float = 0.05):
    """One parallel-jaw grasp closing along x at (x0, y, 0): contacts and inward normals."""
    p = np.array([[x0 + half_width, y, 0.0], [x0 - half_width, y, 0.0]])
    n = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    return p, n


def pair(left, right):
    return np.concatenate([left[0], right[0]])[None], np.concatenate([left[1], right[1]])[None]


def test_capacity_constant_is_8_91_kg():
    assert pytest.approx(8.9134, abs=1e-4) == CAPACITY_KG


@pytest.mark.parametrize("method", METHODS)
def test_symmetric_pair_about_the_centre_of_mass_holds_6_kg(box, method):
    p, n = pair(squeeze(0.2), squeeze(-0.2))
    fc = force_closure(p, n, box, preset="dg16m", method=method)
    assert fc.status[0] == "stable" and fc.stable[0] and fc.rank[0] == 6
    assert fc.residual[0] <= 1e-5
    # The returned forces hold the weight: they sum to +m g z and are admissible.
    np.testing.assert_allclose(fc.forces[0].sum(axis=0), [0.0, 0.0, 60.0], atol=1e-4)
    assert (np.linalg.norm(fc.forces[0], axis=1) <= F_MAX + 1e-6).all()
    assert fc.method[0] == method


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("factor", [1 - 1e-3, 1 + 1e-3])
def test_the_answer_flips_at_the_capacity(box, method, factor):
    preset = replace_preset(DG16M, mass=CAPACITY_KG * factor)
    p, n = pair(squeeze(0.2), squeeze(-0.2))
    fc = force_closure(p, n, box, preset=preset, method=method)
    assert fc.stable[0] == (factor < 1)
    if factor > 1:  # the unbalanced weight, exactly
        assert fc.residual[0] == pytest.approx((factor - 1) * CAPACITY_KG * G, rel=1e-4)


@pytest.mark.parametrize("method", METHODS)
def test_both_grasps_far_out_on_one_side_do_not_hold(box, method):
    p, n = pair(squeeze(0.3), squeeze(0.4))
    fc = force_closure(p, n, box, preset="dg16m", method=method)
    assert fc.status[0] == "unstable" and fc.residual[0] > 1.0


@pytest.mark.parametrize("method", METHODS)
def test_both_grippers_at_the_same_place_are_rank_deficient(box, method):
    p, n = pair(squeeze(0.2), squeeze(0.2))
    fc = force_closure(p, n, box, preset="dg16m", method=method)
    assert fc.rank[0] == 5 and fc.status[0] == "rank_deficient" and not fc.stable[0]
    assert np.isnan(fc.residual[0]) and fc.method[0] == "rank_filter"


@pytest.mark.parametrize("method", METHODS)
def test_a_single_gripper_cannot_hold_6_kg(box, method):
    # The left gripper through the centre of mass, the right one exerting no force (1 uN): two
    # contacts lift at most 2 f_max sin(atan(mu)) = 44.57 N of the 60 N weight.
    p, n = pair(squeeze(0.0), squeeze(0.2))
    fc = force_closure(p, n, box, preset="dg16m", f_max=(F_MAX, 1e-6), method=method)
    assert fc.status[0] == "unstable"
    assert fc.residual[0] == pytest.approx(60.0 - 2 * F_MAX * MU / np.sqrt(1 + MU**2), abs=1e-4)


@pytest.mark.parametrize("method", METHODS)
def test_collinear_contacts_are_rank_deficient(box, method):
    p = np.array([[[0.1, 0, 0], [0.2, 0, 0], [-0.1, 0, 0], [-0.3, 0, 0]]])
    n = np.array([[[0, 1.0, 0], [0, -1.0, 0], [0, 0, 1.0], [0, 1.0, 1.0]]])
    fc = force_closure(p, n, box, preset="dg16m", method=method)
    assert fc.rank[0] == 5 and fc.status[0] == "rank_deficient"


@pytest.mark.parametrize("method", METHODS)
def test_contacts_on_the_top_face_pushing_down_cannot_hold(box, method):
    a = 0.1
    p = np.array([[[a, a, 0.05], [-a, a, 0.05], [a, -a, 0.05], [-a, -a, 0.05]]])
    down = np.tile([0.0, 0.0, -1.0], (1, 4, 1))  # inward normals of the top face
    fc = force_closure(p, down, box, preset="dg16m", method=method)
    assert fc.status[0] == "unstable"
    # Pushing down can only add to the weight: the best is no force, residual m g = 60 N.
    assert fc.residual[0] == pytest.approx(60.0, rel=1e-5)
    # With the normals flipped (a sign error, or outward face normals as in the released code)
    # the same contacts would pull the object up and "hold" it.
    assert force_closure(p, -down, box, preset="dg16m", method=method).stable[0]


@pytest.mark.parametrize("mass, holds", [(3.2, True), (3.3, False)])
def test_physical_preset_uses_the_object_and_each_grippers_force(mass, holds):
    # Grasps symmetric about the centre of mass must lift equal shares (moment balance), so the
    # weaker arm limits. `physical` bounds the normal force by the grip force, so each contact
    # lifts up to mu * 20 N: 4 * 0.4 * 20 N = 32 N, 3.26 kg at g = 9.81, between 3.2 and 3.3 kg
    # (a norm bound would give 4 * 20 N * sin(atan 0.4) = 29.7 N, 3.03 kg: both would fail).
    obj = SimpleNamespace(com=np.zeros(3), mass=mass, friction=0.4)
    p, n = pair(squeeze(0.2), squeeze(-0.2))
    grippers = (SimpleNamespace(grip_force=70.0), SimpleNamespace(grip_force=20.0))
    fc = force_closure(p, n, obj, grippers=grippers)  # the default preset: physical
    assert fc.physics.preset == "physical" and fc.physics.gravity == 9.81
    np.testing.assert_array_equal(fc.physics.f_max, [70.0, 70.0, 20.0, 20.0])
    assert fc.stable[0] == holds


def test_robust_margin_of_the_symmetric_pair(box):
    p, n = pair(squeeze(0.2), squeeze(-0.2))
    # An extra downward force is resisted up to the capacity minus the weight.
    down = robust_margin(p, n, box, preset="dg16m", directions=[[0, 0, -1, 0, 0, 0]])
    assert down[0] == pytest.approx(CAPACITY_KG * G - 60.0, abs=1e-3)
    # An upward push is resisted up to the capacity plus the weight (friction acts both ways).
    up = robust_margin(p, n, box, preset="dg16m", directions=[[0, 0, 1, 0, 0, 0]])
    assert up[0] == pytest.approx(CAPACITY_KG * G + 60.0, abs=1e-3)
    every = robust_margin(p, n, box, preset="dg16m")
    assert 0.0 < every[0] <= down[0] + 1e-6
    unstable = robust_margin(*pair(squeeze(0.3), squeeze(0.4)), box, preset="dg16m")
    assert unstable[0] == 0.0


@pytest.mark.parametrize("excess, stable", [(7.5e-6, True), (2e-5, False)])
def test_pairs_within_tolerance_of_the_threshold_get_the_reference_label(box, excess, stable):
    # Just above the capacity the optimal residual is the unbalanced weight, here a few 1e-6 N
    # around the 1e-5 N threshold. Between threshold / 2 and the threshold the batched solver
    # cannot certify "stable" (its margin) nor "unstable" (the optimum is below the threshold),
    # so the pair goes to the MathematicalProgram path, which labels it by the same rule.
    preset = replace_preset(DG16M, mass=CAPACITY_KG + excess / G)
    p, n = pair(squeeze(0.2), squeeze(-0.2))
    batched = force_closure(p, n, box, preset=preset)
    reference = force_closure(p, n, box, preset=preset, method="mathematicalprogram")
    assert batched.stable[0] == reference.stable[0] == stable
    assert batched.residual[0] == pytest.approx(excess, rel=1e-2)
    if stable:
        assert batched.method[0] == "mathematicalprogram"
