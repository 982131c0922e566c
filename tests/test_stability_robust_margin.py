"""The robust margin solved direction by direction equals its definition's one program.

`robust_margin` solves rho* = min_k rho_k with small per-direction programs, skipping the
directions the batched force-closure solver certifies feasible. These tests hold it to the
program of the definition (all K directions at once, `_reference_margins`), to an independent
CVXPY model of that program, and check the skipping certificate against what it claims.
"""

from __future__ import annotations

import numpy as np
import pytest

from drake_grasp.stability import grasp_matrix, resolve_physics, robust_margin
from drake_grasp.stability.grasp_matrix import grasp_matrix_rank
from drake_grasp.stability.robust_margin import (
    AXIS_DISTURBANCES,
    _feasible_at,
    _MarginProgram,
    _reference_margins,
)
from drake_grasp.testing import library_like_objects, sample_antipodal_pairs

# Clarabel solves both programs to ~1e-8 N (the largest difference seen on the library pairs is
# 9e-9 N); the margins themselves are 1e-4 to a few N.
ATOL_N = 1e-6

PRESETS = ("physical", "dg16m")  # the two force bounds: f_n <= f_max and ||f|| <= f_max


def full_rank_pairs(obj, num_pairs, seed, physics):
    p, n = sample_antipodal_pairs(obj, num_pairs, seed=seed)
    G = grasp_matrix(p, physics.solver_normals(n), physics.p_WCm)
    keep = grasp_matrix_rank(G) == 6
    return p[keep], n[keep], G[keep]


@pytest.mark.parametrize("preset", PRESETS)
def test_margins_equal_the_one_program_of_the_definition(preset):
    objects = library_like_objects()
    checked = stable = 0
    for k, obj in enumerate(objects[:3]):
        physics = resolve_physics(obj, preset, f_max=70.0 if preset == "physical" else None)
        p, n, G = full_rank_pairs(obj, 40, 10 + k, physics)
        new = robust_margin(p, n, obj, physics=physics, length_scale=1.0)
        ref = _reference_margins(G, AXIS_DISTURBANCES, physics, solver="clarabel")
        np.testing.assert_allclose(new, ref, rtol=0.0, atol=ATOL_N)
        checked += len(new)
        stable += int(np.sum(ref > 0))
    assert stable >= 20 and checked - stable >= 5  # both kinds of pair were exercised


def test_margins_equal_the_definition_for_other_directions_and_length_scales():
    obj = library_like_objects()[2]  # the bar: mostly stable pairs
    physics = resolve_physics(obj, "dg16m")
    p, n, G = full_rank_pairs(obj, 30, 5, physics)
    rng = np.random.default_rng(0)
    directions = rng.normal(size=(7, 6))
    new = robust_margin(p, n, obj, physics=physics, directions=directions, length_scale=0.3)
    d = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    d[:, 3:] *= 0.3
    ref = _reference_margins(G, d, physics, solver="clarabel")
    assert np.sum(ref > 0) >= 10
    np.testing.assert_allclose(new, ref, rtol=0.0, atol=ATOL_N)


def test_margins_match_an_independent_cvxpy_model():
    cp = pytest.importorskip("cvxpy")
    obj = library_like_objects()[2]
    physics = resolve_physics(obj, "physical", f_max=70.0)
    p, n, G = full_rank_pairs(obj, 12, 7, physics)
    new = robust_margin(p, n, obj, physics=physics, length_scale=1.0)
    assert np.sum(new > 0) >= 4
    for G_k, value in zip(G, new, strict=True):
        rho = cp.Variable(nonneg=True)
        constraints = []
        for d_k in AXIS_DISTURBANCES:
            f = cp.Variable(12)
            for i in range(4):
                t, f_n = f[3 * i : 3 * i + 2], f[3 * i + 2]
                constraints += [cp.norm(t) <= physics.mu * f_n, f_n <= physics.f_max[i]]
            residual = G_k @ f + physics.w_ext + rho * d_k
            constraints.append(cp.norm(residual) <= physics.threshold)
        problem = cp.Problem(cp.Maximize(rho), constraints)
        problem.solve(solver=cp.CLARABEL, tol_gap_abs=1e-9, tol_gap_rel=1e-9, tol_feas=1e-9)
        expected = 0.0 if problem.status == cp.INFEASIBLE else float(rho.value)
        assert value == pytest.approx(expected, abs=ATOL_N)


def test_unstable_and_rank_deficient_pairs_have_zero_margin_and_failures_are_nan(monkeypatch):
    obj = library_like_objects()[0]
    physics = resolve_physics(obj, "dg16m")
    p, n = sample_antipodal_pairs(obj, 20, seed=1)
    line = np.array([[0.1, 0, 0], [0.2, 0, 0], [-0.1, 0, 0], [-0.3, 0, 0]]) + obj.com
    p = np.concatenate([p, line[None]])
    n = np.concatenate([n, np.array([[-1.0, 0, 0], [-1, 0, 0], [1, 0, 0], [1, 0, 0]])[None]])
    G = grasp_matrix(p, physics.solver_normals(n), physics.p_WCm)
    full = grasp_matrix_rank(G) == 6
    margin = robust_margin(p, n, obj, physics=physics, length_scale=1.0)
    assert margin[-1] == 0.0 and not full[-1]
    ref = _reference_margins(G[full], AXIS_DISTURBANCES, physics, solver="clarabel")
    np.testing.assert_allclose(margin[full], ref, atol=ATOL_N)
    assert np.any(ref == 0.0) and np.any(ref > 0.0)
    # A solver failure in a small program sends the pair to the full one; if that fails too,
    # the margin is NaN, as before.
    monkeypatch.setattr(_MarginProgram, "solve", lambda self, G: float("nan"))
    failed = robust_margin(p[full][:3], n[full][:3], obj, physics=physics)
    assert np.isnan(failed).all()


def test_a_pair_whose_small_programs_fail_gets_the_full_programs_margin(monkeypatch):
    """One pair of three fails in its one-direction programs: it alone goes to the program with
    every direction, with its own length scale's directions (a drone build once failed here,
    passing every pair's directions for the failed pairs only)."""
    obj = library_like_objects()[0]
    physics = resolve_physics(obj, "dg16m")
    p, n, G = full_rank_pairs(obj, 20, 1, physics)
    p, n, G = p[:3], n[:3], G[:3]
    expected = robust_margin(p, n, obj, physics=physics)
    solve = _MarginProgram.solve

    def fail_small_programs_of_the_second_pair(self, G_k):
        if len(self._disturbances) == 1 and np.array_equal(G_k, G[1]):
            return float("nan")
        return solve(self, G_k)

    monkeypatch.setattr(_MarginProgram, "solve", fail_small_programs_of_the_second_pair)
    margin = robust_margin(p, n, obj, physics=physics)
    np.testing.assert_allclose(margin, expected, atol=ATOL_N)
    assert np.all(np.isfinite(margin))


def test_a_skipped_direction_is_feasible_at_the_margin_it_was_checked_at():
    obj = library_like_objects()[2]
    physics = resolve_physics(obj, "physical", f_max=70.0)
    _, _, G = full_rank_pairs(obj, 25, 3, physics)
    per_direction = np.stack(
        [
            _reference_margins(G, AXIS_DISTURBANCES[k : k + 1], physics, solver="clarabel")
            for k in range(12)
        ],
        axis=1,
    )  # (N, 12) rho_k of each direction alone
    rows, cols = np.nonzero(per_direction > 1e-3)
    d = AXIS_DISTURBANCES[cols]
    below = _feasible_at(G[rows], d, 0.9 * per_direction[rows, cols], physics)
    above = _feasible_at(G[rows], d, per_direction[rows, cols] + 1e-3, physics)
    assert below.mean() > 0.9  # certified where it holds (nearly always, away from rho_k)
    assert not above.any()  # and never beyond rho_k
