"""Ferrari-Canny epsilon (thesis eq. 2.3) and the robust margin, against their definitions."""

from __future__ import annotations

from itertools import combinations
from types import SimpleNamespace

import numpy as np
import pytest

from drake_grasp.stability import (
    ferrari_canny,
    force_closure,
    grasp_matrix,
    grasp_quality_volume,
    robust_margin,
)
from drake_grasp.stability.metrics import _epsilon_qhull, primitive_wrenches
from drake_grasp.testing import library_like_objects, sample_antipodal_pairs

MU = 0.4


def symmetric_pair():
    p = np.array([[0.05, 0.2, 0], [-0.05, 0.2, 0], [0.05, -0.2, 0], [-0.05, -0.2, 0]], float)
    n = np.array([[-1.0, 0, 0], [1.0, 0, 0], [-1.0, 0, 0], [1.0, 0, 0]])
    return p, n


def support_of_wrench_space(wrenches: np.ndarray, u: np.ndarray) -> np.ndarray:
    """max over f in F of u . G f: the best primitive wrench, or 0 (f = 0 is allowed)."""
    return np.maximum(0.0, np.einsum("ki,mi->mk", wrenches, u).max(axis=1))


def test_primitive_wrenches_are_unit_normal_forces_in_the_cone():
    p, n = symmetric_pair()
    w = primitive_wrenches(p[None], n[None], np.zeros(3), mu=MU, num_cone_edges=8)[0]
    assert w.shape == (32, 6)
    forces = w[:, :3].reshape(4, 8, 3)
    normal = np.einsum("kei,ki->ke", forces, n)
    np.testing.assert_allclose(normal, 1.0, atol=1e-12)
    tangential = np.linalg.norm(forces - normal[..., None] * n[:, None], axis=-1)
    np.testing.assert_allclose(tangential, MU, atol=1e-12)
    np.testing.assert_allclose(w[:, 3:], np.cross(p.repeat(8, 0), w[:, :3]), atol=1e-12)


def test_epsilon_is_the_minimum_of_the_support_function():
    p, n = symmetric_pair()
    epsilon = ferrari_canny(p, n, np.zeros(3), mu=MU)
    assert epsilon > 0.0
    w = primitive_wrenches(p[None], n[None], np.zeros(3), mu=MU)[0]
    rng = np.random.default_rng(0)
    u = rng.normal(size=(20000, 6))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    h = support_of_wrench_space(w, u)
    # epsilon = min over unit u of h(u): never above any sampled value, attained at a facet.
    assert epsilon <= h.min() + 1e-12
    from scipy.spatial import ConvexHull

    normals = ConvexHull(w).equations[:, :6]
    assert support_of_wrench_space(w, normals).min() == pytest.approx(epsilon, rel=1e-9)


def test_epsilon_is_zero_without_force_closure_and_grows_with_finer_cones():
    p, n = symmetric_pair()
    down = np.tile([0.0, 0.0, -1.0], (4, 1))
    assert ferrari_canny(p, down, np.zeros(3), mu=MU) == 0.0  # all push down
    line = np.array([[0.1, 0, 0], [0.2, 0, 0], [-0.1, 0, 0], [-0.3, 0, 0]])
    assert ferrari_canny(line, n, np.zeros(3), mu=MU) == 0.0  # rank-deficient
    coarse = ferrari_canny(p, n, np.zeros(3), mu=MU, num_cone_edges=4)
    fine = ferrari_canny(p, n, np.zeros(3), mu=MU, num_cone_edges=8)  # contains the 4-edge cone
    assert 0.0 < coarse <= fine
    # Halving the length scale doubles the moments: moment-limited epsilon cannot shrink.
    assert ferrari_canny(p, n, np.zeros(3), mu=MU, length_scale=0.5) >= fine - 1e-12


def test_epsilon_batches_and_ranks_stable_pairs_above_unstable_ones():
    obj = library_like_objects()[0]
    p, n = sample_antipodal_pairs(obj, 120, seed=3)
    epsilon = ferrari_canny(p, n, obj.com, mu=MU)
    assert epsilon.shape == (120,) and (epsilon >= 0).all()
    fc = force_closure(p, n, obj, preset="dg16m")
    q = grasp_quality_volume(grasp_matrix(p, n, obj.com))
    assert (q > 0).all()
    if fc.stable.any() and (~fc.stable).any():
        assert np.median(epsilon[fc.stable]) >= np.median(epsilon[~fc.stable])


def epsilon_by_enumeration(w: np.ndarray) -> float:
    """epsilon from every hyperplane through six of the wrenches that has them all on one side
    (each such hyperplane through affinely independent points is a facet's): no Qhull."""
    subsets = np.array(list(combinations(range(len(w)), 6)))
    system = np.concatenate([w[subsets], np.ones(subsets.shape + (1,))], axis=-1)
    _, sigma, vt = np.linalg.svd(system)
    plane = vt[:, -1][sigma[:, -1] > 1e-9 * sigma[:, 0]]
    plane /= np.linalg.norm(plane[:, :6], axis=1, keepdims=True)
    side = w @ plane[:, :6].T + plane[:, 6]
    tol = 1e-12 * np.abs(w).max()
    inner = np.all(side <= tol, axis=0)
    outer = np.all(side >= -tol, axis=0)
    offset = np.concatenate([plane[inner, 6], -plane[outer, 6]])  # n . x + b <= 0 inside
    return max(0.0, float((-offset).min())) if offset.size else 0.0


def test_epsilon_equals_the_facets_found_by_enumeration():
    p, n = symmetric_pair()
    obj = library_like_objects()[1]
    q, m = sample_antipodal_pairs(obj, 12, seed=8)
    down = np.tile([0.0, 0.0, -1.0], (4, 1))  # all push down: the origin is outside
    tilted = n + np.array([0.0, 0.0, -0.8])  # friction can no longer hold: outside too
    points = np.concatenate([p[None], p[None], p[None], q])
    normals = np.concatenate([n[None], down[None], tilted[None], m])
    com = np.concatenate([np.zeros((3, 3)), np.tile(obj.com, (12, 1))])
    epsilon = [
        ferrari_canny(pk, nk, ck, mu=MU, num_cone_edges=4)
        for pk, nk, ck in zip(points, normals, com, strict=True)
    ]
    expected = [
        epsilon_by_enumeration(
            primitive_wrenches(pk[None], nk[None], ck, mu=MU, num_cone_edges=4)[0]
        )
        for pk, nk, ck in zip(points, normals, com, strict=True)
    ]
    assert sum(e > 0 for e in expected) >= 4 and sum(e == 0 for e in expected) >= 2
    np.testing.assert_allclose(epsilon, expected, rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize(("edges", "length_scale"), [(4, 1.0), (6, 1.0), (8, 0.5)])
def test_epsilon_equals_qhull_of_the_wrenches_as_they_are(edges, length_scale):
    for k, obj in enumerate(library_like_objects()[:3]):
        p, n = sample_antipodal_pairs(obj, 60, seed=20 + k)
        for normals in (n, -n):  # inward, and outward as the released DG16M preset uses
            epsilon = ferrari_canny(
                p, normals, obj.com, mu=MU, num_cone_edges=edges, length_scale=length_scale
            )
            w = primitive_wrenches(
                p, normals, obj.com, mu=MU, num_cone_edges=edges, length_scale=length_scale
            )
            expected = np.array([_epsilon_qhull(points) for points in w])
            np.testing.assert_allclose(epsilon, expected, rtol=1e-9, atol=0.0)


def test_robust_margin_is_zero_for_pairs_that_fail_and_positive_for_stable_ones():
    obj = library_like_objects()[2]  # the bar: mostly stable pairs
    p, n = sample_antipodal_pairs(obj, 30, seed=4)
    fc = force_closure(p, n, obj, preset="dg16m")
    margin = robust_margin(p, n, obj, preset="dg16m")
    assert np.isfinite(margin).all() and (margin >= 0).all()
    assert (margin[~fc.stable] == 0.0).all()
    assert (margin[fc.stable] >= 0.0).all()
    # A margin the pair resists in every axis direction is resisted along each one alone.
    k = int(np.argmax(margin))
    single = robust_margin(p[k], n[k], obj, preset="dg16m", directions=[[0, 0, -1, 0, 0, 0]])
    assert single >= margin[k] - 1e-6


def test_robust_margin_rejects_bad_directions():
    p, n = symmetric_pair()
    obj = SimpleNamespace(com=np.zeros(3), mass=6.0, friction=0.4)
    with pytest.raises(ValueError, match="directions must be a finite"):
        robust_margin(p, n, obj, preset="dg16m", directions=np.ones((2, 5)))
    with pytest.raises(ValueError, match="zero rows"):
        robust_margin(p, n, obj, preset="dg16m", directions=np.zeros((1, 6)))
    with pytest.raises(ValueError, match="length_scale"):
        robust_margin(p, n, obj, preset="dg16m", length_scale=0.0)
