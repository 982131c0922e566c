"""`force_closure`: can two parallel-jaw grasps hold the object? (DG16M, thesis section 4.3.1)

For each pair of grasps (four point contacts with friction, ordered [left finger 1, left finger 2,
right finger 1, right finger 2]) the test is

1. the rank filter: rank(G) = 6 (thesis eq. 4.3, :func:`grasp_matrix_rank`), else the pair is
   "rank_deficient" and unstable, without an optimisation (as in the released DG16M code);
2. the SOCP: r* = min ||sum_i G_i f_i + w_ext|| over ||f_i^t|| <= mu f_i^n and the force bound
   (eqs. 4.4-4.7): f_i^n <= f_max_i under the `physical` preset (the jaw's grip force),
   ||f_i|| <= f_max_i under `dg16m` (the released DG16M bound), with w_ext the gravity wrench
   about the centre of mass; the pair is stable when r* <= threshold (eq. 4.8).

The physics comes from a preset resolved against the object and grippers
(:func:`~drake_grasp.stability.presets.resolve_physics`), or from an already resolved
``physics=`` (resolve once per object, pass it to every call). Under `dg16m_released` the given
inward normals are negated and moments are about the mesh centroid, as the released DG16M code
does (see :mod:`presets`).

Two paths solve step 2 and give the same labels:

* ``method="batched"`` (default): the vectorised interior-point solver of :mod:`batched_solver`
  proves each label with a primal or a dual certificate; every pair it cannot prove (its optimum
  is within the certification margin of the threshold, or it is numerically hard) is solved by
  the MathematicalProgram path instead, so its labels are the reference labels on every pair.
* ``method="mathematicalprogram"``: Drake's MathematicalProgram with Clarabel (or SCS), one
  reused program updated per pair (:mod:`socp_mathematicalprogram`): the reference.

Pairs near the threshold. Every residual reported is achieved by the reported, exactly
admissible forces, so it is an upper bound on r*; the label is "stable" when it is <= threshold.
The batched path claims "stable" only for residuals <= threshold / 2 (leaving the reference's
suboptimality 5e-6 N of room at the DG16M threshold, over a thousand times what Clarabel was
measured to need on stable pairs) and "unstable" only with a dual bound r* > threshold (then no
admissible forces, the reference's included, can come under the threshold). A pair whose
optimum lies in between, within the solvers' tolerance of the threshold, is decided by the
reference path, by the same rule. Residuals of unstable pairs are certified to within
1e-7 N + 1e-6 r of the optimum.

Labels only. With ``exact_residuals=False`` the batched path stops an unstable pair as soon as
its dual bound exceeds the threshold, without refining the residual (1.2 instead of 6.9
interior-point iterations per pair on library pairs, the first ones in float32): labels are
certified exactly as above and agree with the reference, but the residual of an unstable pair
is only an upper bound on r* (the residual of the returned admissible forces, proven >
threshold), not the optimum. Stable pairs and pairs answered by the reference path are
unaffected.

Large inputs are processed in chunks (65,536 pairs by default) so that memory stays bounded, and
chunks can be spread over worker processes.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from drake_grasp.protocols import PhysicalObject
from drake_grasp.stability.batched_solver import MAX_ITERATIONS, solve_force_closure_batched
from drake_grasp.stability.grasp_matrix import (
    RANK_RTOL,
    contact_frames,
    grasp_matrix_from_frames,
    grasp_matrix_rank,
    validate_contacts,
)
from drake_grasp.stability.object_tilt import ObjectTilt
from drake_grasp.stability.presets import ContactPhysics, StabilityPreset, resolve_physics
from drake_grasp.stability.socp_mathematicalprogram import SOLVERS, ForceClosureProgram
from drake_grasp.stability.tilt_batched_solver import solve_tilt_batched

__all__ = [
    "METHODS",
    "STATUSES",
    "ForceClosureResult",
    "force_closure",
    "physics_argument",
    "solve_force_closure",
]

METHODS = ("batched", "mathematicalprogram")
# Labels only with the object's tilt, the batched pass gives up on a pair after this many
# iterations (the tilt's own stages take it on): on a chunk of the bucket's labelling, 9,398 of
# the 9,401 pairs that the point optimum's direction proves unstable with the tilt are proven so
# within 8 iterations, 2.5 on average.
TILT_ITERATIONS = 8
# With exact residuals, an unstable pair's residual is certified to this (N) + 1e-6 of itself.
RESIDUAL_ATOL = 1e-7
PARALLEL_MIN_PAIRS = 8192  # below this, starting worker processes costs more than it saves
STATUSES = ("stable", "unstable", "rank_deficient", "solver_failed")


@dataclass
class ForceClosureResult:
    """The force-closure answer for N dual-arm pairs.

    Attributes:
        residual: (N,) optimal residual wrench norm ||sum_i G_i f_i + w_ext|| (N, with moments
            in N*m), achieved by `forces`; NaN where no optimisation ran (rank-deficient) or the
            solver failed. With ``exact_residuals=False``, an unstable pair's residual is that of
            its admissible `forces`: an upper bound on the optimum, above the threshold.
        rank: (N,) numerical rank of the 6 x 12 grasp matrix (relative tolerance RANK_RTOL).
        stable: (N,) True where rank(G) = 6 and residual <= threshold.
        forces: (N, 4, 3) optimal contact forces f_WC in W (N) applied by the fingers on the
            object, each admissible; NaN where residual is NaN. Under ``normals="outward"``
            (`dg16m_released`) they are the released formulation's forces, about the negated
            normals (they may pull).
        status: (N,) one of "stable", "unstable", "rank_deficient", "solver_failed".
        method: (N,) which path answered: "batched" (certified by the batched solver),
            "mathematicalprogram" (the reference path), or "rank_filter" (no optimisation);
            with the object's tilt, "tilt_batched" (unstable by the point contacts' dual bound
            beyond the tilt's torque), "tilt_ipm" (certified by the batched solver of the
            SOCP with the tilt, :mod:`~drake_grasp.stability.tilt_batched_solver`) or
            "tilt_program" (the SOCP with the tilt, MathematicalProgram).
        physics: The resolved physical parameters (mu, f_max and what it bounds, mass, g,
            threshold, moment point, normal convention) the pairs were tested with.
    """

    residual: np.ndarray
    rank: np.ndarray
    stable: np.ndarray
    forces: np.ndarray
    status: np.ndarray
    method: np.ndarray
    physics: ContactPhysics = field(repr=False)

    def __len__(self) -> int:
        return int(self.residual.shape[0])

    def __repr__(self) -> str:
        # Counts, not the per-pair arrays the dataclass default would print.
        statuses = dict(zip(*np.unique(self.status, return_counts=True), strict=True))
        counts = ", ".join(f"{k}: {int(v)}" for k, v in sorted(statuses.items()))
        return f"ForceClosureResult({len(self)} pairs, {int(self.stable.sum())} stable; {counts})"


def _empty(n: int) -> dict[str, np.ndarray]:
    return {
        "residual": np.full(n, np.nan),
        "rank": np.zeros(n, dtype=np.int64),
        "stable": np.zeros(n, dtype=bool),
        "forces": np.full((n, 4, 3), np.nan),
        "status": np.full(n, "rank_deficient", dtype="<U14"),
        "method": np.full(n, "rank_filter", dtype="<U19"),
    }


def _solve_with_program(
    G: np.ndarray,
    physics: ContactPhysics,
    solver: str,
    solver_options: dict | None,
    tilt: ObjectTilt | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Returns (residual, f_C, success, stable) of the MathematicalProgram path (with the
    object's tilt where ``tilt`` is given)."""
    program = ForceClosureProgram(
        mu=physics.mu,
        f_max=physics.f_max,
        w_ext=physics.w_ext,
        solver=solver,
        solver_options=solver_options,
        force_bound=physics.force_bound,
        object_tilt=tilt is not None,
    )
    solution = program.solve_batch(G, tilt)
    stable = solution.success & (solution.residual <= physics.threshold)
    return solution.residual, solution.f_C, solution.success, stable


def solve_force_closure(
    p_WC: np.ndarray,
    n_WC: np.ndarray,
    physics: ContactPhysics,
    *,
    method: str = "batched",
    solver: str = "clarabel",
    solver_options: dict | None = None,
    rank_rtol: float = RANK_RTOL,
    exact_residuals: bool = True,
    tilt: ObjectTilt | None = None,
) -> dict[str, np.ndarray]:
    """Runs the force-closure test on one chunk of validated pairs.

    Args:
        p_WC: (N, 4, 3) contact points in W (m), validated (:func:`validate_contacts`).
        n_WC: (N, 4, 3) unit inward normals in W, validated (negated here under the
            released DG16M convention, ``physics.normals == "outward"``).
        physics: The resolved physics.
        method: "batched" or "mathematicalprogram".
        solver: The MathematicalProgram solver, "clarabel" or "scs".
        solver_options: Extra options for that solver.
        rank_rtol: Relative tolerance of the rank filter.
        exact_residuals: False to certify labels only (see the module docstring).
        tilt: The N pairs' object tilt, to label them with it (under a preset with
            ``object_tilt``; see :mod:`~drake_grasp.stability.object_tilt`); None: point
            contacts.

    Returns:
        The ForceClosureResult fields (without physics) as a dict of arrays.
    """
    n = p_WC.shape[0]
    out = _empty(n)
    R_WC = contact_frames(physics.solver_normals(n_WC))
    G = grasp_matrix_from_frames(p_WC, R_WC, physics.p_WCm)
    out["rank"] = grasp_matrix_rank(G, rtol=rank_rtol)
    full = np.flatnonzero(out["rank"] == 6)
    f_C = np.full((n, 4, 3), np.nan)
    failed = np.zeros(n, dtype=bool)
    # Labels only, the batched solver proves the tilt's "unstable" in the same pass as the
    # point contacts' "stable" (object_tilt, stages 1 and 2); the pairs it leaves go to the
    # tilt's own stages. Otherwise the point contacts are solved first.
    one_pass = tilt is not None and method == "batched" and not exact_residuals
    if method == "batched":
        reach = None
        if one_pass:
            tilted = tilt.take(full)
            reach = tilted.rotation[:, None, None] * tilted.torque_map()
        batched = solve_force_closure_batched(
            G[full],
            physics.w_ext,
            mu=physics.mu,
            f_max=physics.f_max,
            threshold=physics.threshold,
            force_bound=physics.force_bound,
            # An infinite gap tolerance certifies an unstable pair by its dual bound alone.
            gap_atol=RESIDUAL_ATOL if exact_residuals else np.inf,
            torque_reach=reach,
            max_iterations=TILT_ITERATIONS if one_pass else MAX_ITERATIONS,
        )
        done = full[batched.certified]
        out["residual"][done] = batched.residual[batched.certified]
        out["stable"][done] = batched.stable[batched.certified]
        out["method"][done] = "batched"
        f_C[done] = batched.f_C[batched.certified]
        reference = full[~batched.certified]
        if one_pass:
            out["method"][done[~out["stable"][done]]] = "tilt_batched"
    else:
        reference = full
    if reference.size and not one_pass:
        residual, f_ref, success, stable = _solve_with_program(
            G[reference], physics, solver, solver_options
        )
        out["residual"][reference] = residual
        out["stable"][reference] = stable
        out["method"][reference] = "mathematicalprogram"
        f_C[reference] = f_ref
        failed[reference[~success]] = True
    if tilt is not None:
        todo = reference if one_pass else full[~out["stable"][full]]
        failed[todo] = ~_solve_with_tilt(
            out,
            f_C,
            G,
            todo,
            physics,
            tilt,
            batched=method == "batched",
            exact_residuals=exact_residuals,
            solver=solver,
            solver_options=solver_options,
        )
    out["status"][full[failed[full]]] = "solver_failed"
    solved = full[~failed[full]]
    out["status"][solved] = np.where(out["stable"][solved], "stable", "unstable")
    # Contact-frame forces to W: f_WC = R_WC f_C.
    out["forces"] = np.einsum("nkij,nkj->nki", R_WC, f_C)
    return out


def _solve_with_tilt(
    out: dict[str, np.ndarray],
    f_C: np.ndarray,
    G: np.ndarray,
    todo: np.ndarray,
    physics: ContactPhysics,
    tilt: ObjectTilt,
    *,
    batched: bool,
    exact_residuals: bool,
    solver: str,
    solver_options: dict | None,
) -> np.ndarray:
    """Labels the pairs `todo` with the object's tilt, in place (`out`, and `f_C` in contact
    frames); returns (len(todo),) whether each was solved. With `batched`, the batched solver
    of the tilt's SOCP (:mod:`~drake_grasp.stability.tilt_batched_solver`) answers the pairs it
    certifies and the MathematicalProgram reference the others."""
    solved = np.ones(todo.size, dtype=bool)
    pending = np.ones(todo.size, dtype=bool)
    if batched and todo.size:
        solution = solve_tilt_batched(
            G[todo],
            physics.w_ext,
            tilt.take(todo),
            mu=physics.mu,
            f_max=physics.f_max,
            threshold=physics.threshold,
            gap_atol=RESIDUAL_ATOL if exact_residuals else np.inf,
        )
        done = todo[solution.certified]
        out["residual"][done] = solution.residual[solution.certified]
        out["stable"][done] = solution.stable[solution.certified]
        out["method"][done] = "tilt_ipm"
        f_C[done] = solution.f_C[solution.certified]
        pending = ~solution.certified
    pairs = todo[pending]
    if pairs.size:
        residual, f_ref, success, stable = _solve_with_program(
            G[pairs], physics, solver, solver_options, tilt.take(pairs)
        )
        out["residual"][pairs] = residual
        out["stable"][pairs] = stable
        out["method"][pairs] = "tilt_program"
        f_C[pairs] = f_ref
        solved[pending] = success
    return solved


def _solve_chunk(args: tuple) -> dict[str, np.ndarray]:
    p_WC, n_WC, physics, kwargs = args
    return solve_force_closure(p_WC, n_WC, physics, **kwargs)


def physics_argument(
    obj: Any,
    preset: str | StabilityPreset | None,
    *,
    grippers: Sequence[Any] | None,
    f_max: float | Sequence[float] | None,
    physics: ContactPhysics | None,
) -> ContactPhysics:
    """Returns `physics` if given (then preset, grippers and f_max must be None), else the
    preset (default "physical") resolved against the object and grippers."""
    if physics is None:
        return resolve_physics(
            obj, "physical" if preset is None else preset, grippers=grippers, f_max=f_max
        )
    if not isinstance(physics, ContactPhysics):
        raise ValueError(
            f"physics must be a ContactPhysics from resolve_physics, got {type(physics).__name__}"
        )
    arguments = {"preset": preset, "grippers": grippers, "f_max": f_max}
    given = [name for name, value in arguments.items() if value is not None]
    if given:
        raise ValueError(
            f"pass either physics= or {', '.join(given)}=, not both: physics is already resolved "
            "(resolve_physics(obj, preset, grippers=..., f_max=...))"
        )
    return physics


def force_closure(
    p_WC: np.ndarray,
    n_WC: np.ndarray,
    obj: PhysicalObject,
    *,
    preset: str | StabilityPreset | None = None,
    grippers: Sequence[Any] | None = None,
    f_max: float | Sequence[float] | None = None,
    physics: ContactPhysics | None = None,
    method: str = "batched",
    solver: str = "clarabel",
    solver_options: dict | None = None,
    chunk_size: int = 65536,
    workers: int = 1,
    exact_residuals: bool = True,
    tilt: ObjectTilt | None = None,
) -> ForceClosureResult:
    """Tests dual-arm pairs for force closure under gravity (DG16M, thesis section 4.3.1).

    Args:
        p_WC: (N, 4, 3) contact points in W (m), ordered [left f1, left f2, right f1, right f2];
            a single pair may be given as (4, 3).
        n_WC: (N, 4, 3) inward contact normals in W (pointing into the object), any length.
        obj: The object: ``.com`` (3,) m in W, and ``.mass`` (kg) / ``.friction`` when the
            preset takes them from the object (``.mesh.centroid`` for `dg16m_released`);
            unused (may be None) when `physics` is given.
        preset: "physical" (None, the default: the object's mass and friction, f_n bounded by
            each gripper's grip force, g = 9.81), "dg16m" (mu 0.4, ||f|| <= 60 N, 6 kg,
            g = 10), "dg16m_released" (dg16m with the released code's outward normals and
            mesh centroid), or a StabilityPreset.
        grippers: (left, right) grippers with ``.grip_force`` (N), used only by presets that
            leave f_max to the grippers (`physical`); a preset's own f_max wins.
        f_max: Per-contact force bound (N), a float or (left, right); overrides the preset and
            the grippers (what it bounds stays the preset's).
        physics: An already resolved ContactPhysics (:func:`resolve_physics`), instead of
            preset / grippers / f_max.
        method: "batched" (certified vectorised solver, with the reference path for any pair it
            cannot certify) or "mathematicalprogram" (the reference path for every pair).
        solver: MathematicalProgram solver: "clarabel" (default) or "scs".
        solver_options: Extra options for that solver, e.g. {"tol_gap_abs": 1e-10}.
        chunk_size: Pairs per chunk; peak memory grows with it, about 1 kB per pair.
        workers: Worker processes sharing the chunks (1: all in this process); the chunks are
            made small enough to give each worker a share. Inputs below PARALLEL_MIN_PAIRS are
            solved in this process. Use more than 1 only when the caller is not already
            parallel (the data set pipeline runs one process per object).
        exact_residuals: True (default): every residual is the optimum (certified to
            1e-7 N + 1e-6 r for batched unstable pairs). False: labels only, about 4.5x faster
            on the batched path; an unstable pair's residual is then an upper bound above the
            threshold (see the module docstring). Labels are certified either way.
        tilt: (N pairs) the pressed patches' tilt (``GraspScene.object_tilt``): under a preset
            with ``object_tilt`` (`physical`) the contacts also carry the moments of the
            object's tilt on the pads (:mod:`drake_grasp.stability.object_tilt`), the label of
            the build and of ``evaluate``. Without it, or under another preset, the label is
            that of point contacts (a pair stable with point contacts is stable with the tilt).

    Returns:
        The ForceClosureResult of the N pairs.

    Raises:
        ValueError: Naming the argument that is malformed (shapes, NaN points, zero normals, a
            missing or non-finite ``obj.com``, unknown preset or method, `physics` given with
            preset / grippers / f_max, ...).
    """
    if method not in METHODS:
        raise ValueError(f"method={method!r} is not known; choose one of {METHODS}")
    if solver not in SOLVERS:
        raise ValueError(f"solver={solver!r} is not supported; choose one of {SOLVERS}")
    if int(chunk_size) < 1 or int(workers) < 1:
        raise ValueError(f"chunk_size and workers must be positive, got {chunk_size}, {workers}")
    p_WC = np.asarray(p_WC, dtype=float)
    n_WC = np.asarray(n_WC, dtype=float)
    if p_WC.shape == (4, 3):
        p_WC = p_WC[None]
    if n_WC.shape == (4, 3):
        n_WC = n_WC[None]
    p_WC, n_WC = validate_contacts(p_WC, n_WC, num_contacts=4)
    if p_WC.ndim != 3:
        raise ValueError(f"p_WC must have shape (N, 4, 3), got {p_WC.shape}")
    physics = physics_argument(obj, preset, grippers=grippers, f_max=f_max, physics=physics)
    kwargs = {
        "method": method,
        "solver": solver,
        "solver_options": solver_options,
        "exact_residuals": bool(exact_residuals),
    }
    n = p_WC.shape[0]
    if tilt is not None and len(tilt) != n:
        raise ValueError(f"tilt has {len(tilt)} pairs but p_WC has {n}")
    if not physics.object_tilt:
        tilt = None  # another preset's label is that of point contacts
    parallel = workers > 1 and n >= PARALLEL_MIN_PAIRS
    size = min(int(chunk_size), -(-n // workers)) if parallel else int(chunk_size)
    jobs = [
        (
            p_WC[s : s + size],
            n_WC[s : s + size],
            physics,
            kwargs | {"tilt": None if tilt is None else tilt.take(slice(s, s + size))},
        )
        for s in range(0, n, size)
    ]
    if parallel:
        # Forked workers inherit the imported modules; each builds its own Drake program.
        methods = multiprocessing.get_all_start_methods()
        context = multiprocessing.get_context("fork" if "fork" in methods else None)
        with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            parts = list(pool.map(_solve_chunk, jobs))
    else:
        parts = [_solve_chunk(job) for job in jobs]
    if not parts:
        parts = [_empty(0)]
    fields = {name: np.concatenate([part[name] for part in parts]) for name in parts[0]}
    return ForceClosureResult(physics=physics, **fields)
