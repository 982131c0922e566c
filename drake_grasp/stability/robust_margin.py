"""Robust margin: the largest disturbance a pair resists in every direction, on top of gravity.

The DG16M test only asks whether the contacts can balance gravity. Force closure in the sense of
thesis section 2.3.1 ("resists arbitrary external disturbances") needs more, and this metric
grades it. For a set of unit disturbance directions d_1, ..., d_K in wrench space (default: the
twelve +-x, +-y, +-z forces and +-x, +-y, +-z moments), the robust margin of a pair is

    rho* = max rho  such that for every k there are admissible forces f^k (||f^k_i,t|| <=
           mu f^k_i,n and the preset's force bound, f^k_i,n <= f_max_i or ||f^k_i|| <= f_max_i)
           with  ||G f^k + w_ext + rho D d_k|| <= threshold,

where D = diag(1, 1, 1, l, l, l) turns a unit direction into a wrench: rho N of force, or
rho * l N*m of moment with the length scale l (1 m by default, so rho is read in N and N*m
alike). Each direction has its own forces (the disturbance is not known in advance, the grippers
react to it), and the residual tolerance is the preset's threshold, so a pair that passes the
force-closure test has rho* >= 0. The margin is 0 for a pair that cannot hold against gravity
alone (the program is then infeasible) and NaN where the solver fails. The physics (force bound,
normal convention, moment point) is the force-closure test's own, from the same preset or
ContactPhysics.

It is one SOCP per pair through Drake's MathematicalProgram (reused, coefficients updated per
pair): K copies of the contact force variables and 9 K Lorentz cones, a few milliseconds each.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram, ScsSolver, SolutionResult

from drake_grasp.protocols import PhysicalObject
from drake_grasp.stability.force_closure import physics_argument
from drake_grasp.stability.grasp_matrix import grasp_matrix, grasp_matrix_rank, validate_contacts
from drake_grasp.stability.presets import ContactPhysics, StabilityPreset

__all__ = ["AXIS_DISTURBANCES", "robust_margin"]

AXIS_DISTURBANCES = np.concatenate([np.eye(6), -np.eye(6)])
"""(12, 6) the default disturbance directions: +-x, +-y, +-z forces then moments."""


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
    length_scale: float = 1.0,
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
        length_scale: l in m: a unit moment direction is a moment of l N*m per unit of rho.
        solver: "clarabel" or "scs".

    Returns:
        (N,) margins rho* (N; moments in N*m per length_scale): 0 for pairs that do not hold
        against gravity or are rank-deficient, NaN where the solver failed.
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
    if not np.isfinite(length_scale) or length_scale <= 0:
        raise ValueError(f"length_scale must be a positive length in m, got {length_scale}")
    d = d / norm
    d[:, 3:] *= length_scale
    program = _MarginProgram(
        mu=physics.mu,
        f_max=physics.f_max,
        w_ext=physics.w_ext,
        threshold=physics.threshold,
        disturbances=d,
        solver=solver,
        force_bound=physics.force_bound,
    )
    G = grasp_matrix(p_WC, physics.solver_normals(n_WC), physics.p_WCm)
    rank = grasp_matrix_rank(G)
    margin = np.array(
        [program.solve(G_k) if r == 6 else 0.0 for G_k, r in zip(G, rank, strict=True)]
    )
    return margin[0] if single else margin
