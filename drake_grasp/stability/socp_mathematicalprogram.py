"""The dual-arm force-closure SOCP through Drake's MathematicalProgram: the reference path.

For a pair with grasp matrix G (6 x 12, :func:`grasp_matrix`) and gravity wrench w_ext, the
program (thesis eqs. 4.4-4.8 with the norm, not its square, as the objective, like the released
DG16M code) is

    minimise    t
    over        f_C = [f_C1; f_C2; f_C3; f_C4] (contact-frame forces, N),  t (N)
    subject to  ||G f_C + w_ext|| <= t                      (residual wrench, Lorentz cone)
                ||(f_Ci,t1, f_Ci,t2)|| <= mu f_Ci,n          (friction cone, Lorentz cone)
                ||f_Ci|| <= f_max_i      (force_bound="norm": Lorentz cone, released DG16M)
             or f_Ci,n <= f_max_i        (force_bound="normal": a linear bound, the grip force)

The friction and force-bound constraints are written in contact-frame coordinates, so their
coefficients are the same for every pair; only the residual cone's A = [1 0; 0 G] and
b = [0; w_ext] change, and they are updated in place with ``UpdateCoefficients`` rather than the
program being rebuilt. The solver is Clarabel by default, SCS as the alternative; Mosek is not
used. When the solver does not report success, the same program is solved again with the
fallback configurations in RETRIES (Clarabel without equilibration, then SCS at tight
tolerances): on the library pairs Clarabel stalls ("InsufficientProgress") on about one pair in
100,000 that these settings solve.

The reported residual is ``||G f_C + w_ext||`` at the returned forces after they are projected
exactly onto their admissible sets (which moves them by at most the solver's feasibility
tolerance), so the forces and the residual always describe a physically admissible force set.
With the object's tilt the rotation is made admissible at those forces too (``_admissible_tilt``:
scaled into its ball and the pressure-centre limits, a barely pressing patch's normal force raised
to what its moments need where that leaves the smaller residual).
A solve the solver does not report as successful gives status "solver_failed" with NaN residual
and forces, never a stability label.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.solvers import (
    ClarabelSolver,
    MathematicalProgram,
    ScsSolver,
    SolverOptions,
)

from drake_grasp.stability.force_sets import force_set

__all__ = ["RETRIES", "SOLVERS", "ForceClosureProgram", "ProgramSolution"]

SOLVERS = ("clarabel", "scs")
_SCS_TIGHT = {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 200000}
RETRIES: dict[str, tuple[tuple[str, dict[str, float | int]], ...]] = {
    "clarabel": (("clarabel", {"equilibrate_enable": False}), ("scs", _SCS_TIGHT)),
    "scs": (("clarabel", {}),),
}
"""Per primary solver, the (solver, options) tried in turn after a failed solve."""


@dataclass
class ProgramSolution:
    """The MathematicalProgram answers for a batch of pairs.

    Attributes:
        residual: (N,) ||G f_C + w_ext|| at the returned forces (N); NaN where the solve failed.
        f_C: (N, 4, 3) contact-frame forces (N), each exactly in its admissible set; NaN where
            the solve failed.
        success: (N,) whether the solver reported success.
        solver_status: (N,) the solver's own status string (e.g. "Solved", "AlmostSolved").
    """

    residual: np.ndarray
    f_C: np.ndarray
    success: np.ndarray
    solver_status: np.ndarray


class ForceClosureProgram:
    """One reusable force-closure SOCP; each pair only updates the residual cone.

    Args:
        mu: Friction coefficient (-).
        f_max: (4,) bound on each contact force (N), on its norm or its normal component.
        w_ext: (6,) external wrench about Cm in W ([N; N*m]).
        solver: "clarabel" (default) or "scs".
        solver_options: Optional extra options, a mapping of option name to value passed to the
            chosen solver (e.g. {"tol_gap_abs": 1e-10} for Clarabel, {"eps_abs": 1e-9} for SCS).
        retry: Whether a failed solve is retried with the RETRIES configurations.
        force_bound: "norm" (||f_i|| <= f_max_i, the default) or "normal" (f_i,n <= f_max_i).
        object_tilt: add the object's rotation theta on the pads and its patch moments
            (:mod:`drake_grasp.stability.object_tilt`; ``force_bound="normal"`` only): the
            wrench becomes G f_C + [0; M theta], ||theta|| <= the pair's rotation, each patch
            moment K_ij (u_ij . theta) within the normal force times the patch's reach.
    """

    def __init__(
        self,
        *,
        mu: float,
        f_max: np.ndarray,
        w_ext: np.ndarray,
        solver: str = "clarabel",
        solver_options: dict[str, float | int] | None = None,
        retry: bool = True,
        force_bound: str = "norm",
        object_tilt: bool = False,
    ) -> None:
        if solver not in SOLVERS:
            raise ValueError(f"solver={solver!r} is not supported; choose one of {SOLVERS}")
        self.mu = float(mu)
        self.f_max = np.broadcast_to(np.asarray(f_max, dtype=float), (4,)).copy()
        self.w_ext = np.asarray(w_ext, dtype=float).reshape(6)
        self._set = force_set(force_bound)
        self.force_bound = self._set.force_bound
        primary = (
            solver,
            {**({} if solver == "clarabel" else _SCS_TIGHT), **(solver_options or {})},
        )
        self._attempts = [_configure(*primary)]
        if retry:
            self._attempts += [_configure(name, options) for name, options in RETRIES[solver]]

        prog = MathematicalProgram()
        self._f = prog.NewContinuousVariables(12, "f_C")
        self._t = prog.NewContinuousVariables(1, "t")
        friction = np.zeros((3, 3))
        friction[0, 2] = self.mu  # mu f_n >= ||(f_t1, f_t2)||
        friction[1, 0] = 1.0
        friction[2, 1] = 1.0
        bound = np.vstack([np.zeros((1, 3)), np.eye(3)])  # f_max >= ||f||
        for i in range(4):
            f_i = self._f[3 * i : 3 * i + 3]
            prog.AddLorentzConeConstraint(friction, np.zeros(3), f_i)
            if self.force_bound == "normal":
                # f_n >= 0 is implied by the friction cone.
                prog.AddBoundingBoxConstraint(-np.inf, self.f_max[i], f_i[2])
            else:
                prog.AddLorentzConeConstraint(bound, np.array([self.f_max[i], 0.0, 0.0, 0.0]), f_i)
        residual_variables = [self._t, self._f]
        if object_tilt:
            if self.force_bound != "normal":
                raise ValueError("object_tilt needs force_bound='normal' (pads pressing with F)")
            # The object's rotation theta on the pads (stability.object_tilt): its ball and the
            # pressure centres' limits +-K u . theta <= reach f_n, updated per pair.
            self._theta = prog.NewContinuousVariables(3, "theta")
            self._ball_A = np.vstack([np.zeros((1, 3)), np.eye(3)])
            self._ball = prog.AddLorentzConeConstraint(
                self._ball_A, np.zeros(4), self._theta
            ).evaluator()
            self._limits_A = np.zeros((16, 15))
            self._limits = prog.AddLinearConstraint(
                self._limits_A,
                np.full(16, -np.inf),
                np.zeros(16),
                np.concatenate([self._f, self._theta]),
            ).evaluator()
            residual_variables.append(self._theta)
        size = 13 + 3 * object_tilt
        self._A = np.zeros((7, size))
        self._A[0, 0] = 1.0
        self._b = np.concatenate([[0.0], self.w_ext])
        self._residual_cone = prog.AddLorentzConeConstraint(
            self._A, self._b, np.concatenate(residual_variables)
        ).evaluator()
        prog.AddLinearCost(np.array([1.0]), 0.0, self._t)
        self._prog = prog
        self.object_tilt = bool(object_tilt)

    def solve(self, G: np.ndarray) -> tuple[np.ndarray, bool, str]:
        """Solves one pair, retrying failed solves with the fallback configurations.

        Args:
            G: (6, 12) grasp matrix (contact-frame forces to wrench about Cm in W).

        Returns:
            (f_C (4, 3) forces as returned by the solver, success, solver status string; after a
            retry the statuses of all attempts joined by " > ").
        """
        self._A[1:, 1:13] = G
        self._residual_cone.UpdateCoefficients(self._A, self._b)
        statuses = []
        for solver, options in self._attempts:
            result = solver.Solve(self._prog, None, options)
            details = result.get_solver_details()
            status = getattr(details, "status", None)
            statuses.append(str(status if status is not None else details.scs_status))
            f_C = result.GetSolution(self._f).reshape(4, 3)
            if self.object_tilt:
                self._last_theta = result.GetSolution(self._theta)
            if result.is_success() and np.all(np.isfinite(f_C)):
                return f_C, True, " > ".join(statuses)
        return f_C, False, " > ".join(statuses)

    def _set_tilt(self, torque_map: np.ndarray, moments: np.ndarray, reach: np.ndarray, rotation):
        """Updates the tilt's coefficients for one pair (see :meth:`solve_batch`)."""
        self._A[4:, 13:] = torque_map
        self._ball.UpdateCoefficients(self._ball_A, np.array([rotation, 0.0, 0.0, 0.0]))
        A = self._limits_A
        A[:] = 0.0
        for i in range(4):
            for j in range(2):
                # +-K_ij u_ij . theta within the reach of a moment of that sign times f_n
                # (ObjectTilt.moment_reach: row 0 positive, row 1 negative).
                for row, sign in ((0, 1.0), (1, -1.0)):
                    r = 4 * i + 2 * j + row
                    A[r, 12:] = sign * moments[i, j]
                    A[r, 3 * i + 2] = -reach[i, j, row]
        self._limits.UpdateCoefficients(A, np.full(16, -np.inf), np.zeros(16))

    def solve_batch(self, G: np.ndarray, tilt=None) -> ProgramSolution:
        """Solves each pair in turn, reusing the program.

        Args:
            G: (N, 6, 12) grasp matrices.
            tilt: the N pairs' ``ObjectTilt``, for a program made with ``object_tilt``.

        Returns:
            The ProgramSolution for the N pairs. With the tilt, the residual is that of the
            projected forces and of theta scaled into its ball and the pressure centres' limits
            at those forces (exactly admissible).
        """
        G = np.asarray(G, dtype=float)
        n = G.shape[0]
        if self.object_tilt != (tilt is not None):
            raise ValueError("pass tilt= exactly when the program was made with object_tilt")
        f_C = np.full((n, 4, 3), np.nan)
        torque = np.zeros((n, 6))
        success = np.zeros(n, dtype=bool)
        solver_status = np.empty(n, dtype=object)
        if tilt is not None:
            maps = tilt.torque_map()
            # Row j of moments[k, i]: K_ij u_ij, the moment about u_ij per rotation.
            moments = tilt.stiffness[..., None] * tilt.u_W
            reach = tilt.moment_reach()
            theta = np.zeros((n, 3))
        for k in range(n):
            if tilt is not None:
                self._set_tilt(maps[k], moments[k], reach[k], float(tilt.rotation[k]))
            f_k, ok, status = self.solve(G[k])
            solver_status[k] = status
            if ok:
                f_C[k] = self._set.project(f_k, self.mu, self.f_max)
                success[k] = True
                if tilt is not None:
                    theta[k] = self._last_theta
        if tilt is not None:
            f_C, torque = _admissible_tilt(G, f_C, theta, tilt, self.w_ext, self.f_max)
        residual = np.linalg.norm(
            np.einsum("nij,nj->ni", G, f_C.reshape(n, 12)) + torque + self.w_ext, axis=-1
        )
        return ProgramSolution(
            residual=residual, f_C=f_C, success=success, solver_status=solver_status.astype(str)
        )


def _admissible_tilt(G, f_C, theta, tilt, w_ext, f_max) -> tuple[np.ndarray, np.ndarray]:
    """(f_C (N, 4, 3), torque (N, 6)) of the solver's forces (projected) and rotation made
    exactly admissible.

    The solver meets each pressure-centre limit |k . theta| <= reach f_n to its tolerance. Where
    a patch presses with almost nothing, that tolerance is most of its limit, and scaling theta
    into it (``ObjectTilt.admissible_scale``) would lose most of the torque of every patch (the
    reported residual was up to 1.6 N above the optimum on tray pairs). So each patch's normal
    force is also raised to what its moments need, within f_max (the friction cone still holds:
    only f_n grows), theta scaled into what still exceeds, and of the two (raised or not) the
    smaller residual kept.
    """
    n = len(G)
    f_n = np.nan_to_num(f_C[:, :, 2])
    moments, side = tilt.patch_moments(theta)
    with np.errstate(divide="ignore", invalid="ignore"):
        need = np.where(moments != 0.0, np.abs(moments) / side, 0.0).max(axis=-1)
    raised = f_C.copy()
    raised[:, :, 2] = np.minimum(np.maximum(f_n, need), f_max)
    torque_map = tilt.torque_map()
    best, best_torque, best_residual = f_C, np.zeros((n, 6)), np.full(n, np.inf)
    for forces in (f_C, raised):
        scale = tilt.admissible_scale(theta, np.nan_to_num(forces[:, :, 2]))
        torque = np.zeros((n, 6))
        torque[:, 3:] = np.einsum("nab,nb->na", torque_map, scale[:, None] * theta)
        wrench = np.einsum("nij,nj->ni", G, forces.reshape(n, 12)) + torque + w_ext
        residual = np.linalg.norm(wrench, axis=-1)
        better = residual < best_residual
        best = np.where(better[:, None, None], forces, best)
        best_torque = np.where(better[:, None], torque, best_torque)
        best_residual = np.where(better, residual, best_residual)
    return best, best_torque


def _configure(name: str, options: dict[str, float | int]) -> tuple[object, SolverOptions]:
    solver = ClarabelSolver() if name == "clarabel" else ScsSolver()
    solver_options = SolverOptions()
    for option, value in options.items():
        solver_options.SetOption(solver.solver_id(), option, value)
    return solver, solver_options
