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
