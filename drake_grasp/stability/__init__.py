"""Stability analysis of dual-arm grasps: force closure (DG16M) and grasp quality metrics.

    fc = force_closure(p_WC, n_WC, obj, preset="dg16m")     # p_WC, n_WC: (N, 4, 3)
    fc.residual, fc.rank, fc.stable, fc.forces, fc.status, fc.method

Modules, one job each:

* :mod:`presets`: the `physical`, `dg16m` and `dg16m_released` presets and their resolution
  against an object (resolve once, pass ``physics=`` down);
* :mod:`grasp_matrix`: contact frames, the PCWF grasp matrix, its numerical rank;
* :mod:`bounded_cone` and :mod:`truncated_cone`: the admissible contact forces, the friction
  cone capped by a force ball (``force_bound="norm"``) or cut at f_n = f_max ("normal"):
  support function, projection, membership; :mod:`force_sets` picks one by the force bound;
* :mod:`socp_mathematicalprogram`: the SOCP through Drake's MathematicalProgram (reference);
* :mod:`batched_solver` and :mod:`certificates`: the vectorised, certified solver;
* :mod:`object_tilt` and :mod:`tilt_batched_solver`: the object's tilt on the pressed pads
  (the `physical` label's patch moments) and the vectorised, certified solver of its SOCP;
* :mod:`force_closure`: the public test, choosing the path and falling back;
* :mod:`metrics`: Q(G), the smallest singular value, the Ferrari-Canny epsilon;
* :mod:`robust_margin`: the largest disturbance resisted in every direction;
* :mod:`da2`: DA2's released dual-arm force-closure test (unit normals, no wrench), for
  comparing label sources.
"""

from drake_grasp.stability.batched_solver import BatchedSolution, solve_force_closure_batched
from drake_grasp.stability.bounded_cone import (
    bounded_cone_contains,
    bounded_cone_project,
    bounded_cone_support,
    bounded_cone_support_point,
)
from drake_grasp.stability.certificates import residual_lower_bound, residual_upper_bound
from drake_grasp.stability.da2 import (
    DA2_QUALITY,
    DA2_RULES,
    DA2Result,
    da2_force_closure,
    da2_grasp_matrix,
    label_disagreement,
)
from drake_grasp.stability.force_closure import (
    METHODS,
    STATUSES,
    ForceClosureResult,
    force_closure,
    solve_force_closure,
)
from drake_grasp.stability.grasp_matrix import (
    RANK_RTOL,
    contact_frames,
    grasp_matrix,
    grasp_matrix_rank,
)
from drake_grasp.stability.metrics import ferrari_canny, grasp_quality_volume, min_singular_value
from drake_grasp.stability.presets import (
    DG16M,
    DG16M_RELEASED,
    FORCE_BOUNDS,
    PHYSICAL,
    PRESETS,
    ContactPhysics,
    StabilityPreset,
    get_preset,
    gravity_wrench,
    replace_preset,
    resolve_physics,
)
from drake_grasp.stability.robust_margin import AXIS_DISTURBANCES, robust_margin
from drake_grasp.stability.socp_mathematicalprogram import ForceClosureProgram
from drake_grasp.stability.truncated_cone import (
    truncated_cone_contains,
    truncated_cone_project,
    truncated_cone_support,
    truncated_cone_support_point,
)

__all__ = [
    "AXIS_DISTURBANCES",
    "DA2_QUALITY",
    "DA2_RULES",
    "DG16M",
    "DG16M_RELEASED",
    "FORCE_BOUNDS",
    "METHODS",
    "PHYSICAL",
    "PRESETS",
    "RANK_RTOL",
    "STATUSES",
    "BatchedSolution",
    "ContactPhysics",
    "DA2Result",
    "ForceClosureProgram",
    "ForceClosureResult",
    "StabilityPreset",
    "bounded_cone_contains",
    "bounded_cone_project",
    "bounded_cone_support",
    "bounded_cone_support_point",
    "contact_frames",
    "da2_force_closure",
    "da2_grasp_matrix",
    "ferrari_canny",
    "force_closure",
    "get_preset",
    "grasp_matrix",
    "grasp_matrix_rank",
    "grasp_quality_volume",
    "gravity_wrench",
    "label_disagreement",
    "min_singular_value",
    "replace_preset",
    "residual_lower_bound",
    "residual_upper_bound",
    "resolve_physics",
    "robust_margin",
    "solve_force_closure",
    "solve_force_closure_batched",
    "truncated_cone_contains",
    "truncated_cone_project",
    "truncated_cone_support",
    "truncated_cone_support_point",
]
