"""The certified bounds lb <= r* <= ub that the batched solver's labels rest on."""

from __future__ import annotations

import numpy as np
import pytest

from drake_grasp.stability import (
    ForceClosureProgram,
    grasp_matrix,
    gravity_wrench,
    residual_lower_bound,
    residual_upper_bound,
    solve_force_closure_batched,
)
from drake_grasp.stability.bounded_cone import bounded_cone_contains
from drake_grasp.stability.certificates import right_inverse_gram
from drake_grasp.testing import library_like_objects, sample_antipodal_pairs

MU = 0.4
F_MAX = np.full(4, 60.0)
W_EXT = gravity_wrench(6.0, 10.0)


@pytest.fixture(scope="module")
def problems():
    """Grasp matrices of sampled pairs and their reference (Clarabel) residuals."""
    G = []
    for obj in library_like_objects():
        p, n = sample_antipodal_pairs(obj, 60, seed=7)
        G.append(grasp_matrix(p, n, obj.com))
    G = np.concatenate(G)
    reference = ForceClosureProgram(mu=MU, f_max=F_MAX, w_ext=W_EXT).solve_batch(G)
    assert reference.success.all()
    return G, reference


def test_any_dual_direction_bounds_the_residual_from_below(problems):
    G, reference = problems
    rng = np.random.default_rng(0)
    for _ in range(20):
        y = rng.normal(size=(len(G), 6))
        lower = residual_lower_bound(G, W_EXT, y, MU, F_MAX)
        assert np.all(lower <= reference.residual + 1e-9)
    # A zero direction proves nothing.
    assert np.all(residual_lower_bound(G, W_EXT, np.zeros((len(G), 6)), MU, F_MAX) == 0.0)


def test_the_optimal_dual_direction_closes_the_gap(problems):
    # Strong duality: at y = (G f* + w) / r* the bound equals r*. The direction must be very
    # accurate (the bound is only Lipschitz in y at kinks of the support function), so take it
    # from the batched solver run to a relative gap of 1e-10.
    G, reference = problems
    tight = solve_force_closure_batched(
        G, W_EXT, mu=MU, f_max=F_MAX, threshold=1e-5, gap_atol=0.0, gap_rtol=1e-10
    )
    unstable = tight.certified & (tight.residual > 1e-3)
    assert unstable.sum() > 200
    y = np.einsum("nij,nj->ni", G, tight.f_C.reshape(len(G), 12)) + W_EXT
    lower = residual_lower_bound(G, W_EXT, y, MU, F_MAX)
    np.testing.assert_allclose(lower[unstable], tight.residual[unstable], rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(lower[unstable], reference.residual[unstable], rtol=1e-6)


def test_upper_bound_forces_are_admissible_and_achieve_the_residual(problems):
    G, reference = problems
    rng = np.random.default_rng(1)
    candidates = reference.f_C + rng.normal(scale=5.0, size=reference.f_C.shape)
    bound = residual_upper_bound(
        G, W_EXT, candidates, MU, F_MAX, gram_inverse=right_inverse_gram(G)
    )
    assert bounded_cone_contains(bound.f_C, MU, F_MAX[:, None].T, slack=1e-9).all()
    achieved = np.linalg.norm(
        np.einsum("nij,nj->ni", G, bound.f_C.reshape(len(G), 12)) + W_EXT, axis=1
    )
    np.testing.assert_allclose(bound.residual, achieved, rtol=1e-12, atol=1e-12)
    assert np.all(bound.residual >= reference.residual - 1e-6)


def test_correction_balances_a_nearly_balanced_interior_point(problems):
    # For a stable pair, perturb the reference forces slightly off balance: the minimum-norm
    # correction restores an exactly balanced admissible force set.
    G, reference = problems
    stable = np.flatnonzero(reference.residual < 1e-8)
    assert stable.size > 20
    f = 0.98 * reference.f_C[stable]  # strictly inside the force balls, off balance
    plain = residual_upper_bound(G[stable], W_EXT, f, MU, F_MAX)
    corrected = residual_upper_bound(
        G[stable], W_EXT, f, MU, F_MAX, gram_inverse=right_inverse_gram(G[stable])
    )
    assert np.all(plain.residual > 1e-3)
    assert np.median(corrected.residual) < 1e-10


def test_batched_bounds_bracket_the_reference(problems):
    G, reference = problems
    batched = solve_force_closure_batched(G, W_EXT, mu=MU, f_max=F_MAX, threshold=1e-5)
    assert batched.certified.all()
    assert np.all(batched.lower_bound <= reference.residual + 1e-9)
    assert np.all(batched.residual >= batched.lower_bound - 1e-12)
    np.testing.assert_array_equal(batched.stable, reference.residual <= 1e-5)
    f = batched.f_C
    assert bounded_cone_contains(f, MU, 60.0, slack=1e-9).all()


def test_a_wrench_per_pair_is_each_pairs_own(problems):
    G, _ = problems
    rng = np.random.default_rng(3)
    n = len(G)
    # The same wrench in every row gives the shared wrench's answers bit for bit.
    for gap in (np.inf, 1e-7):
        shared = solve_force_closure_batched(
            G, W_EXT, mu=MU, f_max=F_MAX, threshold=1e-5, gap_atol=gap
        )
        rows = solve_force_closure_batched(
            G, np.tile(W_EXT, (n, 1)), mu=MU, f_max=F_MAX, threshold=1e-5, gap_atol=gap
        )
        np.testing.assert_array_equal(rows.stable, shared.stable)
        np.testing.assert_array_equal(rows.residual, shared.residual)
    # Different wrenches: each pair's residual is its own program's (a wrench mixed up between
    # pairs, or one pair's wrench applied to all, fails this).
    w = W_EXT * rng.uniform(0.3, 2.0, size=(n, 1))
    w[:, 3:] += rng.normal(scale=3.0, size=(n, 3))
    batched = solve_force_closure_batched(G, w, mu=MU, f_max=F_MAX, threshold=1e-5)
    assert batched.certified.all()
    picked = rng.choice(n, size=24, replace=False)
    for k in picked:
        own = ForceClosureProgram(mu=MU, f_max=F_MAX, w_ext=w[k]).solve_batch(G[k : k + 1])
        assert batched.residual[k] == pytest.approx(own.residual[0], rel=1e-5, abs=1e-6)
    # The bounds take the same per-pair wrenches.
    lower = residual_lower_bound(G, w, rng.normal(size=(n, 6)), MU, F_MAX)
    assert np.all(lower <= batched.residual + 1e-9)
    upper = residual_upper_bound(G, w, batched.f_C, MU, F_MAX)
    np.testing.assert_allclose(upper.residual, batched.residual, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="w_ext must have shape"):
        solve_force_closure_batched(G, w[:-1], mu=MU, f_max=F_MAX, threshold=1e-5)


def _relaxed_residuals(G: np.ndarray, R: np.ndarray) -> np.ndarray:
    """min ||G f + w + [0; R u]|| over admissible f and ||u|| <= 1, one MathematicalProgram a
    pair (Clarabel): the independent reference of ``torque_reach``."""
    from pydrake.solvers import ClarabelSolver, MathematicalProgram

    out = np.empty(len(G))
    for k in range(len(G)):
        prog = MathematicalProgram()
        f = prog.NewContinuousVariables(12)
        u = prog.NewContinuousVariables(3)
        t = prog.NewContinuousVariables(1)[0]
        for i in range(4):
            f_i = f[3 * i : 3 * i + 3]
            prog.AddLorentzConeConstraint(np.array([MU * f_i[2], f_i[0], f_i[1]]))
            prog.AddLorentzConeConstraint(np.concatenate([[F_MAX[i]], f_i]))
        prog.AddLorentzConeConstraint(np.concatenate([[1.0], u]))
        with np.errstate(invalid="ignore"):  # a stale flag numpy reports on symbolic products
            wrench = G[k] @ f + W_EXT + np.concatenate([np.zeros(3), R[k] @ u])
        prog.AddLorentzConeConstraint(np.concatenate([[t], wrench]))
        prog.AddLinearCost(t)
        result = ClarabelSolver().Solve(prog)
        assert result.is_success()
        out[k] = result.get_optimal_cost()
    return out


def test_a_torque_reach_certifies_only_pairs_that_no_torque_of_it_holds(problems):
    G, reference = problems
    n = len(G)
    plain = solve_force_closure_batched(
        G, W_EXT, mu=MU, f_max=F_MAX, threshold=1e-5, gap_atol=np.inf
    )
    none = solve_force_closure_batched(
        G,
        W_EXT,
        mu=MU,
        f_max=F_MAX,
        threshold=1e-5,
        gap_atol=np.inf,
        torque_reach=np.zeros((n, 3, 3)),
    )
    np.testing.assert_array_equal(none.stable, plain.stable)
    np.testing.assert_array_equal(none.certified, plain.certified)
    # Anisotropic reaches, of the order of the pairs' point residuals (N m).
    rng = np.random.default_rng(4)
    A = rng.normal(size=(n, 3, 3))
    R = 0.5 * np.median(reference.residual) * A @ np.swapaxes(A, 1, 2) / 3.0
    with_reach = solve_force_closure_batched(
        G, W_EXT, mu=MU, f_max=F_MAX, threshold=1e-5, gap_atol=np.inf, torque_reach=R
    )
    unstable = with_reach.certified & ~with_reach.stable
    assert 20 <= unstable.sum() < (~plain.stable).sum()
    # Stable still means stable with the forces alone.
    np.testing.assert_array_equal(with_reach.stable, with_reach.certified & plain.stable)
    picked = np.flatnonzero(~plain.stable)[::3]
    relaxed = _relaxed_residuals(G[picked], R[picked])
    # Sound: each pair proven unstable is so for every torque of its reach, its bound below
    # the relaxed optimum; a sign error in the reach (a torque that raises the bound) fails.
    proven = unstable[picked]
    assert proven.sum() >= 5
    assert np.all(relaxed[proven] > 1e-5)
    assert np.all(with_reach.lower_bound[picked][proven] <= relaxed[proven] + 1e-7)
    # The torque lowers the residual where the reach is large enough to matter.
    assert np.all(relaxed <= reference.residual[picked] + 1e-7)
    assert np.any(relaxed < reference.residual[picked] - 1e-3)
    with pytest.raises(ValueError, match="labels only"):
        solve_force_closure_batched(G, W_EXT, mu=MU, f_max=F_MAX, threshold=1e-5, torque_reach=R)
