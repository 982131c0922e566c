"""Robust margin: the largest disturbance a pair resists in every direction, on top of gravity.

The DG16M test only asks whether the contacts can balance gravity. Force closure in the sense of
thesis section 2.3.1 ("resists arbitrary external disturbances") needs more, and this metric
grades it. For a set of unit disturbance directions d_1, ..., d_K in wrench space (default: the
twelve +-x, +-y, +-z forces and +-x, +-y, +-z moments), the robust margin of a pair is

    rho* = max rho  such that for every k there are admissible forces f^k (||f^k_i,t|| <=
           mu f^k_i,n and the preset's force bound, f^k_i,n <= f_max_i or ||f^k_i|| <= f_max_i)
           with  ||G f^k + w_ext + rho D d_k|| <= threshold,

where D = diag(1, 1, 1, l, l, l) turns a unit direction into a wrench: rho N of force, or
rho * l N*m of moment with the length scale l, m, so rho is in N whatever the direction: a
moment is counted as the force that exerts it at the distance l. By default l is each pair's
finger span (:func:`finger_span`, half the distance between a gripper's two contacts); a fixed
1 m, as before, counted 1 N and 1 N*m alike, and the margin then predicted a held lift less
well (benchmarks/RESULTS.md). Each direction has its own forces (the disturbance is not known
in advance, the grippers react to it), and the residual tolerance is the preset's threshold,
so a pair that passes the force-closure test has rho* >= 0. The margin is 0 for a pair that
cannot hold against gravity alone (the program is then infeasible) and NaN where the solver
fails. The physics (force bound, normal convention, moment point) is the force-closure test's
own, from the same preset or ContactPhysics.

How it is solved. As written, rho* is one SOCP per pair (K copies of the contact force
variables and 9 K Lorentz cones; :func:`_reference_margins`, a few milliseconds a pair through
Drake's MathematicalProgram and Clarabel). The directions share only rho, and the margins that
direction k alone admits form an interval [0, rho_k], so rho* = min_k rho_k: each pair solves
its directions one at a time in programs K times smaller, the likeliest minimum first, and skips
every direction that the batched force-closure solver certifies feasible at the smallest rho_k
found so far (:func:`_margins_by_direction`): about 1.9 small solves per pair of a build's
passing pairs instead of one K-fold program, 2-3.6x faster, the same margins to the solver's
tolerance (<= 2e-7 N apart on chair, tray, bar; tests/test_stability_robust_margin.py,
benchmarks/bench_qualities.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram, ScsSolver, SolutionResult

from drake_grasp.protocols import PhysicalObject
from drake_grasp.stability.batched_solver import solve_force_closure_batched
from drake_grasp.stability.force_closure import physics_argument
from drake_grasp.stability.grasp_matrix import grasp_matrix, grasp_matrix_rank, validate_contacts
from drake_grasp.stability.presets import ContactPhysics, StabilityPreset

__all__ = ["AXIS_DISTURBANCES", "finger_span", "robust_margin"]

AXIS_DISTURBANCES = np.concatenate([np.eye(6), -np.eye(6)])
"""(12, 6) the default disturbance directions: +-x, +-y, +-z forces then moments."""


def finger_span(p_WC: np.ndarray) -> np.ndarray:
    """The robust margin's default length scale, m: half the mean distance between each
    gripper's two contacts, |p_WC1 - p_WC2| and |p_WC3 - p_WC4|, of each pair.

    It is the lever arm of the grasp's own contacts about the line between the two grippers,
    so a unit of margin in a moment direction is the moment a force of that size exerts at the
    contacts. Chosen by measurement (analysis/margin_length_scale.py, benchmarks/RESULTS.md):
    among lengths from the object (bounding or gyration radius about the centre of mass) and the
    grasp (RMS distance of the contacts from the centre of mass, this span) it predicts a held
    lift best on the half of the objects it was chosen on and on the other half.

    Args:
        p_WC: (N, 4, 3) contact points in W, m ([left 1, left 2, right 1, right 2]).

    Returns:
        (N,) lengths, m.
    """
    p_WC = np.asarray(p_WC, dtype=float)
    jaws = np.linalg.norm(p_WC[:, [0, 2]] - p_WC[:, [1, 3]], axis=-1)
    return 0.5 * jaws.mean(axis=1)


class _MarginProgram:
    """One reusable robust-margin SOCP (see the module docstring)."""

    def __init__(
        self,
        *,
        mu: float,
        f_max: np.ndarray,
        w_ext: np.ndarray,
        threshold: float,
        disturbances: np.ndarray,
        solver: str,
        force_bound: str,
    ) -> None:
        self._solver = ClarabelSolver() if solver == "clarabel" else ScsSolver()
        prog = MathematicalProgram()
        self._rho = prog.NewContinuousVariables(1, "rho")
        prog.AddBoundingBoxConstraint(0.0, np.inf, self._rho)
        friction = np.zeros((3, 3))
        friction[0, 2] = mu
        friction[1, 0] = friction[2, 1] = 1.0
        bound = np.vstack([np.zeros((1, 3)), np.eye(3)])
        self._w = np.asarray(w_ext, dtype=float)
        self._threshold = float(threshold)
        self._disturbances = disturbances
        self._cones = []
        for k in range(disturbances.shape[0]):
            f = prog.NewContinuousVariables(12, f"f{k}")
            for i in range(4):
                prog.AddLorentzConeConstraint(friction, np.zeros(3), f[3 * i : 3 * i + 3])
                if force_bound == "normal":
                    prog.AddBoundingBoxConstraint(-np.inf, f_max[i], f[3 * i + 2])
                else:
                    prog.AddLorentzConeConstraint(
                        bound, np.array([f_max[i], 0.0, 0.0, 0.0]), f[3 * i : 3 * i + 3]
                    )
            A = np.zeros((7, 13))
            b = np.concatenate([[self._threshold], self._w])
            binding = prog.AddLorentzConeConstraint(A, b, np.concatenate([self._rho, f]))
            self._cones.append(binding.evaluator())
        prog.AddLinearCost(np.array([-1.0]), 0.0, self._rho)
        self._prog = prog

    def set_directions(self, disturbances: np.ndarray) -> None:
        """Scaled directions (K, 6) of the next solves (a pair's own length scale)."""
        if disturbances.shape != self._disturbances.shape:
            raise ValueError(f"expected {self._disturbances.shape} directions")
        self._disturbances = disturbances

    def solve(self, G: np.ndarray) -> float:
        b = np.concatenate([[self._threshold], self._w])
        for d_k, cone in zip(self._disturbances, self._cones, strict=True):
            A = np.zeros((7, 13))
            A[1:, 0] = d_k
            A[1:, 1:] = G
            cone.UpdateCoefficients(A, b)
        result = self._solver.Solve(self._prog)
        if result.is_success():
            return max(0.0, float(result.GetSolution(self._rho)[0]))
        if result.get_solution_result() == SolutionResult.kInfeasibleConstraints:
            return 0.0
        return float("nan")


def robust_margin(
    p_WC: np.ndarray,
    n_WC: np.ndarray,
    obj: PhysicalObject,
    *,
    preset: str | StabilityPreset | None = None,
    grippers: Sequence[Any] | None = None,
    f_max: float | Sequence[float] | None = None,
    physics: ContactPhysics | None = None,
    directions: np.ndarray | None = None,
    length_scale: float | np.ndarray | None = None,
    solver: str = "clarabel",
) -> np.ndarray:
    """Returns the robust margin of each pair (see the module docstring for the definition).

    Args:
        p_WC: (N, 4, 3) contact points in W (m), or (4, 3) for one pair.
        n_WC: (N, 4, 3) inward normals in W.
        obj: The object (``.com``, and ``.mass`` / ``.friction`` as the preset needs).
        preset: Physics preset, as for :func:`force_closure`.
        grippers: (left, right) grippers with ``.grip_force`` (N), as for force_closure.
        f_max: Per-contact force bound (N), as for force_closure.
        physics: An already resolved ContactPhysics, instead of preset / grippers / f_max.
        directions: (K, 6) disturbance directions [force; moment], normalised here; default
            AXIS_DISTURBANCES.
        length_scale: l in m, a float or (N,) one per pair: a unit moment direction is a
            moment of l N*m per newton of rho. Default: each pair's :func:`finger_span`.
        solver: "clarabel" or "scs".

    Returns:
        (N,) margins rho* in N (a moment direction's margin is its moment divided by l): 0 for
        pairs that do not hold against gravity or are rank-deficient, NaN where the solver
        failed.
    """
    p_WC = np.asarray(p_WC, dtype=float)
    single = p_WC.shape == (4, 3)
    if single:
        p_WC, n_WC = p_WC[None], np.asarray(n_WC, dtype=float)[None]
    p_WC, n_WC = validate_contacts(p_WC, n_WC, num_contacts=4)
    physics = physics_argument(obj, preset, grippers=grippers, f_max=f_max, physics=physics)
    d = AXIS_DISTURBANCES if directions is None else np.asarray(directions, dtype=float)
    if d.ndim != 2 or d.shape[1] != 6 or not np.isfinite(d).all():
        raise ValueError(f"directions must be a finite (K, 6) array, got shape {d.shape}")
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    if (norm <= 0).any():
        raise ValueError("directions must not contain zero rows")
    scale = finger_span(p_WC) if length_scale is None else np.asarray(length_scale, float)
    if scale.ndim > 1 or (scale.ndim == 1 and len(scale) != len(p_WC)):
        raise ValueError(
            f"length_scale must be a length in m or one per pair ({len(p_WC)}), got shape "
            f"{scale.shape}"
        )
    if not np.all(np.isfinite(scale) & (scale > 0)):
        raise ValueError(f"length_scale must be a positive length in m, got {length_scale}")
    # (N, K, 6): each pair's directions, the moments scaled by its length.
    d = np.repeat((d / norm)[None], len(p_WC), axis=0)
    d[:, :, 3:] *= np.broadcast_to(scale, (len(p_WC),))[:, None, None]
    G = grasp_matrix(p_WC, physics.solver_normals(n_WC), physics.p_WCm)
    margin = np.zeros(G.shape[0])
    full = np.flatnonzero(grasp_matrix_rank(G) == 6)
    if full.size and d.shape[1] == 0:  # no direction: the reference's program says what
        margin[full] = _reference_margins(G[full], d[full], physics, solver=solver)
    elif full.size:
        margin[full] = _margins_by_direction(G[full], d[full], physics, solver=solver)
    return margin[0] if single else margin


def _margin_program(physics: ContactPhysics, d: np.ndarray, *, solver: str) -> _MarginProgram:
    """Returns the margin program of `physics` for the (K, 6) scaled directions `d`."""
    return _MarginProgram(
        mu=physics.mu,
        f_max=physics.f_max,
        w_ext=physics.w_ext,
        threshold=physics.threshold,
        disturbances=d,
        solver=solver,
        force_bound=physics.force_bound,
    )


def _reference_margins(G: np.ndarray, d: np.ndarray, physics: ContactPhysics, *, solver: str):
    """rho* of full-rank grasp matrices G (N, 6, 12) from the one program with every direction
    (the definition, solved as it stands); the reference of :func:`_margins_by_direction`.
    ``d``: the scaled directions, (K, 6) for every pair or (N, K, 6) one set per pair."""
    d = np.broadcast_to(d, (G.shape[0],) + d.shape[-2:])
    if G.shape[0] == 0:
        return np.zeros(0)
    program = _margin_program(physics, np.array(d[0]), solver=solver)
    out = []
    for G_k, d_k in zip(G, d, strict=True):
        program.set_directions(np.array(d_k))
        out.append(program.solve(G_k))
    return np.array(out)


def _margins_by_direction(G: np.ndarray, d: np.ndarray, physics: ContactPhysics, *, solver: str):
    """rho* = min_k rho_k of full-rank grasp matrices G (N, 6, 12), solving few directions;
    ``d`` (N, K, 6) the scaled directions of each pair.

    The directions share only rho, and each one's feasible margins are an interval [0, rho_k]
    (a convex set that holds 0 when the pair holds against gravity), so rho* = min_k rho_k,
    rho_k the margin of direction k alone (a program 12 times smaller). Each pair solves its
    directions one at a time, most likely binding first (:func:`_direction_order`); after each
    solve, a direction not yet solved is skipped when it is certified feasible at the smallest
    rho_k so far (a force-closure problem, certified by the batched solver: then its rho_k is
    at least that value), and the least likely of the others is solved next. Pairs where a
    solve fails are solved as one program with every direction (:func:`_reference_margins`).
    """
    n, K = G.shape[0], d.shape[1]
    programs: dict[int, _MarginProgram] = {}
    solved = np.zeros((n, K), dtype=bool)
    certified = np.zeros((n, K), dtype=bool)
    value = np.full(n, np.inf)
    failed = np.zeros(n, dtype=bool)
    order = _direction_order(G, d, physics)
    nxt = order[:, 0]
    pending = np.arange(n)
    while pending.size:
        for i in pending:
            k = int(nxt[i])
            if k not in programs:
                programs[k] = _margin_program(physics, d[i, k : k + 1], solver=solver)
            programs[k].set_directions(d[i, k : k + 1])
            rho_k = programs[k].solve(G[i])
            solved[i, k] = True
            if np.isnan(rho_k):
                failed[i] = True
            value[i] = min(value[i], rho_k)
        # rho = 0 (or infeasible, which every direction shares) needs no other direction.
        pending = pending[~failed[pending] & (value[pending] > 0.0)]
        # A direction certified at some value stays so at any smaller one (its interval holds
        # both): only the others are checked again.
        rows, cols = np.nonzero(~solved[pending] & ~certified[pending])
        rows = pending[rows]
        certified[rows, cols] = _feasible_at(G[rows], d[rows, cols], value[rows], physics)
        open_ = ~solved & ~certified
        pending = pending[open_[pending].any(axis=1)]
        for i in pending:  # the most likely binding of the directions still open
            nxt[i] = next(k for k in order[i] if open_[i, k])
    if failed.any():
        value[failed] = _reference_margins(G[failed], d[failed], physics, solver=solver)
    return value


def _direction_order(G: np.ndarray, d: np.ndarray, physics: ContactPhysics) -> np.ndarray:
    """(N, K) directions of each pair ordered by a cheap estimate of rho_k, smallest first.

    The estimate is a dual bound: for any y with d_k . y = -1, rho_k <= phi(y) =
    h(G^T y) + threshold ||y|| + w_ext . y, h the support function of the forces (here of each
    contact's friction cone cut at f_n = f_max), taken at y = -d_k / ||d_k||^2: what the
    contacts can push against the disturbance, less what gravity takes of it. It only orders
    the solves (it picks the first direction right for about 40 % of the library pairs, and a
    coordinate search over y that gets 54 % costs more than the solves it saves): the margins
    do not depend on it.
    """
    d = np.broadcast_to(d, (G.shape[0],) + d.shape[-2:])
    y = (-d / np.sum(d * d, axis=-1, keepdims=True))[:, :, None, :]
    return np.argsort(_dual_bound(G, y, physics)[:, :, 0], axis=1, kind="stable")


def _dual_bound(G: np.ndarray, y: np.ndarray, physics: ContactPhysics) -> np.ndarray:
    """phi(y) of :func:`_direction_order` for y (N, K, T, 6), shape (N, K, T)."""
    a = np.einsum("nrc,nktr->nktc", G, y).reshape(y.shape[:3] + (4, 3))
    support = np.maximum(0.0, a[..., 2] + physics.mu * np.linalg.norm(a[..., :2], axis=-1))
    return (
        support @ physics.f_max + physics.threshold * np.linalg.norm(y, axis=-1) + y @ physics.w_ext
    )


def _feasible_at(G: np.ndarray, d: np.ndarray, rho: np.ndarray, physics: ContactPhysics):
    """Whether ||G f + w_ext + rho d|| <= threshold is certified feasible, per row.

    A force-closure problem with external wrench v = w_ext + rho d: an orthogonal map Q (a
    reflection) with Q v = c w_ext, c = ||v|| / ||w_ext||, gives ||G f + v|| = c ||G' f +
    w_ext|| with G' = Q G / c, which the batched solver certifies (labels only) for all rows
    at once. Only rows certified stable count as feasible; the rest are solved.
    """
    out = np.zeros(G.shape[0], dtype=bool)
    w = np.asarray(physics.w_ext, dtype=float)
    w_norm = np.linalg.norm(w)
    if G.shape[0] == 0 or w_norm == 0.0:
        return out
    v = w + rho[:, None] * d
    v_norm = np.linalg.norm(v, axis=1)
    u = v / v_norm[:, None] - w / w_norm
    u_norm = np.linalg.norm(u, axis=1, keepdims=True)
    u = np.divide(u, u_norm, out=np.zeros_like(u), where=u_norm > 1e-300)
    QG = G - 2.0 * u[:, :, None] * np.einsum("nr,nrc->nc", u, G)[:, None, :]
    c = v_norm / w_norm
    good = np.isfinite(c) & (c > 0.0)
    if not good.any():
        return out
    solution = solve_force_closure_batched(
        QG[good] / c[good, None, None],
        w,
        mu=physics.mu,
        f_max=physics.f_max,
        threshold=physics.threshold / float(c[good].max()),
        force_bound=physics.force_bound,
        gap_atol=np.inf,
    )
    out[good] = solution.certified & solution.stable
    return out
