"""The robust margin's length scale: moments counted as the force that exerts them at l.

Two Franka-like grippers squeeze a box across y (contacts at y = +-w) on either side of its
centre of mass (x = +-a); gravity along -z. A moment about x (the line between the grippers)
is resisted only by the contacts' vertical friction forces on their lever arms w: pushing the
+y contacts up and the -y contacts down by as much as friction allows while the four still
carry the weight gives

    M_max = w (4 mu F - m g)        (N m)

so the margin of that direction alone is rho = M_max / l, in N: ten times larger at l = 0.1 m
than at 1 m, and M_max / w at the default, the finger span w. A force direction's margin does
not depend on l. A unit error (rho * l instead of rho / l) or a sign error fails these tests.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from drake_grasp.stability import resolve_physics, robust_margin
from drake_grasp.stability.grasp_matrix import grasp_matrix, grasp_matrix_rank
from drake_grasp.stability.robust_margin import (
    AXIS_DISTURBANCES,
    _reference_margins,
    finger_span,
)
from drake_grasp.testing import library_like_objects, sample_antipodal_pairs

MU, F, MASS, G = 0.5, 20.0, 1.0, 9.81
A, W = 0.1, 0.05  # m: the grippers' distance from the centre of mass, the box's half-width
ROLL = [[0.0, 0.0, 0.0, 1.0, 0.0, 0.0]]  # a moment about +x
DOWN = [[0.0, 0.0, -1.0, 0.0, 0.0, 0.0]]


def squeeze_pair():
    """(4, 3) contacts [left +y, left -y, right +y, right -y] and their inward normals."""
    p = np.array([[A, W, 0.0], [A, -W, 0.0], [-A, W, 0.0], [-A, -W, 0.0]])
    n = np.array([[0.0, -1.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 1.0, 0.0]])
    return p, n


@pytest.fixture(scope="module")
def physics():
    box = SimpleNamespace(com=np.zeros(3), mass=MASS, friction=MU)
    return resolve_physics(box, "physical", f_max=F)


def test_a_moment_directions_margin_is_the_moment_over_the_length_scale(physics):
    p, n = squeeze_pair()
    moment = W * (4 * MU * F - MASS * G)  # 1.5095 N m
    at_1 = robust_margin(p, n, None, physics=physics, directions=ROLL, length_scale=1.0)
    at_01 = robust_margin(p, n, None, physics=physics, directions=ROLL, length_scale=0.1)
    assert at_1 == pytest.approx(moment / 1.0, abs=1e-4)
    assert at_01 == pytest.approx(moment / 0.1, abs=1e-3)
    # The default: the finger span, here the half-width W, so the margin is the force that
    # exerts M_max at the contacts' own lever arm: 4 mu F - m g.
    assert finger_span(p[None])[0] == pytest.approx(W)
    default = robust_margin(p, n, None, physics=physics, directions=ROLL)
    assert default == pytest.approx(moment / W, abs=1e-3)
    assert default == pytest.approx(4 * MU * F - MASS * G, abs=1e-3)
    # A force direction does not see the length.
    down = [
        robust_margin(p, n, None, physics=physics, directions=DOWN, length_scale=s)
        for s in (1.0, 0.1, None)
    ]
    np.testing.assert_allclose(down, 4 * MU * F - MASS * G, atol=1e-4)


def test_every_direction_at_once_is_the_smallest_and_per_pair_scales_are_each_pairs(physics):
    p, n = squeeze_pair()
    p2 = p.copy()
    p2[:, 1] *= 2.0  # a box twice as wide: twice the lever arm and twice the finger span
    both_p, both_n = np.stack([p, p2]), np.stack([n, n])
    spans = finger_span(both_p)
    np.testing.assert_allclose(spans, [W, 2 * W])
    per_pair = robust_margin(both_p, both_n, None, physics=physics, directions=ROLL)
    # M_max doubles with the lever arm and so does the span: the same margin in N.
    np.testing.assert_allclose(per_pair, [4 * MU * F - MASS * G] * 2, atol=1e-3)
    fixed = robust_margin(
        both_p, both_n, None, physics=physics, directions=ROLL, length_scale=np.array([1.0, 1.0])
    )
    capacity = 4 * MU * F - MASS * G
    np.testing.assert_allclose(fixed, [W * capacity, 2 * W * capacity], atol=1e-3)
    with pytest.raises(ValueError, match="one per pair"):
        robust_margin(both_p, both_n, None, physics=physics, length_scale=np.ones(3))
    with pytest.raises(ValueError, match="positive length"):
        robust_margin(both_p, both_n, None, physics=physics, length_scale=np.array([1.0, -1.0]))


def test_the_default_margins_equal_the_definition_with_each_pairs_own_scale():
    obj = library_like_objects()[2]  # the bar: mostly stable pairs
    physics = resolve_physics(obj, "physical", f_max=70.0)
    p, n = sample_antipodal_pairs(obj, 30, seed=5)
    G = grasp_matrix(p, physics.solver_normals(n), physics.p_WCm)
    keep = grasp_matrix_rank(G) == 6
    p, n, G = p[keep], n[keep], G[keep]
    new = robust_margin(p, n, obj, physics=physics)
    d = np.repeat(AXIS_DISTURBANCES[None], len(p), axis=0).astype(float)
    d[:, :, 3:] *= finger_span(p)[:, None, None]
    ref = _reference_margins(G, d, physics, solver="clarabel")
    assert np.sum(ref > 0) >= 10
    np.testing.assert_allclose(new, ref, rtol=0.0, atol=1e-6)
    # A moment direction's margin is its moment over l: at the span, shorter than a metre, the
    # margins are never smaller than at 1 m.
    at_1 = robust_margin(p, n, obj, physics=physics, length_scale=1.0)
    assert np.all(finger_span(p) < 1.0) and np.all(new >= at_1 - 1e-6)
