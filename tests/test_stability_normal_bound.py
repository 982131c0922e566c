"""The normal force bound (``force_bound="normal"``, the `physical` preset) on every path.

The truncated cone K_n = {||f_t|| <= mu f_n, f_n <= F} against brute force (support function,
support point, projection), the certificates built on it against the MathematicalProgram
reference, and the reference itself against an independent CVXPY formulation.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from drake_grasp.stability import (
    ForceClosureProgram,
    grasp_matrix,
    gravity_wrench,
    residual_lower_bound,
    residual_upper_bound,
    solve_force_closure_batched,
    truncated_cone_contains,
    truncated_cone_project,
    truncated_cone_support,
    truncated_cone_support_point,
)
from drake_grasp.stability.certificates import right_inverse_gram
from drake_grasp.testing import library_like_objects, sample_antipodal_pairs

MU, F = 0.4, 70.0
F_MAX = np.full(4, F)
W_EXT = gravity_wrench(8.0, 9.81)


def sample_set(mu: float, F: float, resolution: int = 120) -> np.ndarray:
    """A dense sample of K_n: its extreme points (apex, rim circle) and points of the cap, the
    side and the inside."""
    azimuth = np.linspace(0.0, 2.0 * np.pi, 4 * resolution, endpoint=False)
    fraction = np.linspace(0.0, 1.0, resolution)
    A, T = np.meshgrid(azimuth, fraction)
    rim = np.stack([mu * F * np.cos(A), mu * F * np.sin(A), np.full_like(A, F)], -1)
    cap = rim * np.stack([T, T, np.ones_like(T)], -1)
    side = rim * T[..., None]
    return np.concatenate([cap.reshape(-1, 3), side.reshape(-1, 3), [[0.0, 0.0, 0.0]]])


@pytest.fixture(scope="module")
def points():
    return sample_set(MU, F)


def test_sample_is_inside_the_set(points):
    assert truncated_cone_contains(points, MU, F, slack=1e-9).all()
    assert not truncated_cone_contains(np.array([0.0, 0.0, F + 1e-6]), MU, F)
    assert not truncated_cone_contains(np.array([MU * 10 + 1e-6, 0.0, 10.0]), MU, F)
    # A force of norm above F with f_n <= F is admissible: the normal bound is not a ball.
    assert truncated_cone_contains(np.array([MU * F, 0.0, F]), MU, F)


def test_support_function_matches_brute_force_and_hand_values(points):
    rng = np.random.default_rng(0)
    d = rng.normal(size=(300, 3))
    d[:20, :2] = 0.0
    h = truncated_cone_support(d, MU, F)
    brute = (d @ points.T).max(axis=1)
    scale = F * np.linalg.norm(d, axis=1)
    assert np.all(brute <= h + 1e-9 * scale)
    assert np.all(brute >= h - 1e-3 * scale)
    cases = {
        (0.0, 0.0, 1.0): F,  # along the normal: the cap
        (0.0, 0.0, -1.0): 0.0,  # against it: the apex
        (1.0, 0.0, 0.0): MU * F,  # tangential: the rim, mu F (not F mu / sqrt(1 + mu^2))
        (-1.0, 0.0, 0.5): 0.9 * F,  # the rim point (-mu F, 0, F): d . f = (0.4 + 0.5) F
        (1.0, 0.0, -1.0): 0.0,  # d_n + mu |d_t| = -0.6 < 0: the apex
    }
    for direction, expected in cases.items():
        value = truncated_cone_support(np.array(direction), MU, F)
        assert value == pytest.approx(expected, abs=1e-12)


def test_support_point_is_admissible_and_attains_the_support():
    rng = np.random.default_rng(1)
    d = rng.normal(size=(500, 3))
    f = truncated_cone_support_point(d, MU, F)
    assert truncated_cone_contains(f, MU, F, slack=1e-9).all()
    np.testing.assert_allclose(np.sum(f * d, axis=1), truncated_cone_support(d, MU, F), atol=1e-9)


def test_projection_is_the_nearest_admissible_point(points):
    rng = np.random.default_rng(2)
    x = rng.normal(scale=90.0, size=(400, 3))
    x[:50, 2] = F + rng.random(50) * 30.0  # above the cap, inside and outside the cone
    p = truncated_cone_project(x, MU, F)
    assert truncated_cone_contains(p, MU, F, slack=1e-9).all()
    inside = truncated_cone_contains(x, MU, F)
    np.testing.assert_array_equal(p[inside], x[inside])
    # No sampled point of K_n is nearer, and the variational inequality (x - p) . (q - p) <= 0
    # holds at the extreme points q (apex and rim), hence for every q in K_n.
    distance = np.linalg.norm(x - p, axis=1)
    brute = np.linalg.norm(x[:, None, :] - points[None, ::7, :], axis=-1).min(axis=1)
    assert np.all(distance <= brute + 1e-6)
    azimuth = np.linspace(0.0, 2.0 * np.pi, 2000, endpoint=False)
    extreme = np.concatenate(
        [
            [[0.0, 0.0, 0.0]],
            np.stack([MU * F * np.cos(azimuth), MU * F * np.sin(azimuth), 0 * azimuth + F], -1),
        ]
    )
    gap = np.einsum("ni,mi->nm", x - p, extreme) - np.sum((x - p) * p, 1)[:, None]
    assert gap.max() <= 1e-6 * np.abs(x).max() ** 2


def test_projection_above_the_cap_is_vertical():
    x = np.array([[10.0, 0.0, 100.0], [100.0, 0.0, 80.0]])
    np.testing.assert_allclose(truncated_cone_project(x, MU, F), [[10.0, 0, F], [MU * F, 0, F]])


@pytest.fixture(scope="module")
def problems():
    """Grasp matrices of sampled pairs and their reference (Clarabel) residuals, normal bound."""
    G = []
    for obj in library_like_objects():
        p, n = sample_antipodal_pairs(obj, 60, seed=7)
        G.append(grasp_matrix(p, n, obj.com))
    G = np.concatenate(G)
    reference = ForceClosureProgram(
        mu=MU, f_max=F_MAX, w_ext=W_EXT, force_bound="normal"
    ).solve_batch(G)
    assert reference.success.all()
    return G, reference


def test_reference_agrees_with_an_independent_cvxpy_formulation(problems):
    G, reference = problems
    f = cp.Variable((4, 3))
    G_par = cp.Parameter((6, 12))
    constraints = [cp.norm(f[i, :2]) <= MU * f[i, 2] for i in range(4)]
    constraints += [f[:, 2] <= F]
    problem = cp.Problem(cp.Minimize(cp.norm(G_par @ cp.vec(f, order="C") + W_EXT)), constraints)
    for k in range(0, len(G), 5):
        G_par.value = G[k]
        problem.solve(solver=cp.CLARABEL)
        assert problem.value == pytest.approx(reference.residual[k], rel=1e-5, abs=1e-6)


def test_certificates_bracket_the_reference(problems):
    G, reference = problems
    rng = np.random.default_rng(3)
    for _ in range(10):
        y = rng.normal(size=(len(G), 6))
        lower = residual_lower_bound(G, W_EXT, y, MU, F_MAX, force_bound="normal")
        assert np.all(lower <= reference.residual + 1e-9)
    candidates = reference.f_C + rng.normal(scale=5.0, size=reference.f_C.shape)
    bound = residual_upper_bound(
        G, W_EXT, candidates, MU, F_MAX, gram_inverse=right_inverse_gram(G), force_bound="normal"
    )
    assert truncated_cone_contains(bound.f_C, MU, F, slack=1e-9).all()
    assert np.all(bound.residual >= reference.residual - 1e-6)


@pytest.mark.parametrize("gap_atol", [1e-7, np.inf])
def test_batched_solver_agrees_with_the_reference(problems, gap_atol):
    G, reference = problems
    batched = solve_force_closure_batched(
        G, W_EXT, mu=MU, f_max=F_MAX, threshold=1e-5, force_bound="normal", gap_atol=gap_atol
    )
    assert batched.certified.all()
    assert np.all(batched.lower_bound <= reference.residual + 1e-9)
    np.testing.assert_array_equal(batched.stable, reference.residual <= 1e-5)
    assert truncated_cone_contains(batched.f_C, MU, F, slack=1e-9).all()
    assert 0.1 < batched.stable.mean() < 0.9  # both labels are represented
    if np.isfinite(gap_atol):
        solved = ~batched.stable
        np.testing.assert_allclose(
            batched.residual[solved], reference.residual[solved], rtol=2e-6, atol=1e-7
        )


def test_the_normal_bound_holds_more_than_the_norm_bound(problems):
    # K_norm(mu, F) is a subset of K_n(mu, F): every residual is at most the norm bound's.
    G, reference = problems
    norm = ForceClosureProgram(mu=MU, f_max=F_MAX, w_ext=W_EXT).solve_batch(G)
    assert np.all(reference.residual <= norm.residual + 1e-6)
    assert (reference.residual < norm.residual - 1e-3).any()


@pytest.mark.parametrize("force_bound", ["norm", "normal"])
def test_newton_blocks_are_e_transpose_w_inverse_squared_e(problems, force_bound):
    # The closed-form 3 x 3 blocks of E^T W^-2 E against W^-2 applied to E e_j column by column.
    from drake_grasp.stability._second_order_cone import nt_scaling
    from drake_grasp.stability.batched_solver import EXACT_START, _Problem

    G, _ = problems
    n = 50
    problem = _Problem(
        G[:n], W_EXT, MU, F_MAX, np.arange(n), EXACT_START, woodbury=False, force_bound=force_bound
    )
    rng = np.random.default_rng(4)
    # Dual points strictly inside their cones, off the axis (the padded coordinates stay zero).
    problem.z[0] += 0.01 * rng.random(problem.z[0].shape)
    problem.z[1:] = 0.001 * rng.normal(size=problem.z[1:].shape)
    problem.z[3, :4] = 0.0
    if force_bound == "normal":
        problem.z[1:, 4:] = 0.0
    W = nt_scaling(problem.slack(), problem.z)
    D = problem.newton_blocks(W)
    assert np.isfinite(D).all()
    for j in range(3):
        e = np.zeros((4, 3, n))
        e[:, j] = 1.0
        column = problem.E_T(W.apply_inverse_squared(problem.E(e)))  # (4, 3, n)
        np.testing.assert_allclose(D[:, j], np.moveaxis(column, 1, 0), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(
    ("weight_over_F", "per_finger", "per_gripper"),
    [(1.5, True, True), (3.0, False, True), (4.2, False, False)],
)
def test_the_per_finger_and_the_per_gripper_sum_bounds_differ_by_the_factor_two(
    weight_over_F, per_finger, per_gripper
):
    """Two grippers pinching a box vertically, 0.2 m apart about its centre of mass: the lower
    fingers carry the weight. Per finger (f_n <= F, the `physical` label) they lift at most 2F;
    with each gripper's two normals summed (f_n1 + f_n2 <= 2F, the simulated coupled squeeze;
    ``contact_models.gripper_sum_stable``) at most 4F, the upper fingers pushing nothing."""
    from types import SimpleNamespace

    from drake_grasp.evaluation.contact_models import gripper_sum_stable
    from drake_grasp.stability import force_closure
    from drake_grasp.stability.presets import resolve_physics

    g = 9.81
    obj = SimpleNamespace(com=np.zeros(3), mass=weight_over_F * F / g, friction=MU)
    # [left upper, left lower, right upper, right lower]: inward normals down and up.
    p_WC = np.array([[[-0.1, 0, 0.02], [-0.1, 0, -0.02], [0.1, 0, 0.02], [0.1, 0, -0.02]]])
    n_WC = np.array([[[0, 0, -1.0], [0, 0, 1.0], [0, 0, -1.0], [0, 0, 1.0]]])
    physics = resolve_physics(obj, "physical", f_max=F)
    assert force_closure(p_WC, n_WC, obj, physics=physics).stable[0] == per_finger
    assert (
        force_closure(p_WC, n_WC, obj, physics=physics, method="mathematicalprogram").stable[0]
        == per_finger
    )
    assert gripper_sum_stable(p_WC, n_WC, physics)[0] == per_gripper
