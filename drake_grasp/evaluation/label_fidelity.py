"""How well the force-closure label's physics matches the lift simulation's (issue 23).

Measurements behind ``analysis/contact_patches_vs_simulation.py`` and
``analysis/relabel_lifted_pairs.py``:

* :func:`patches_against_simulation`: each finger's contact patch (``GraspScene.contact_patches``)
  under a contact model against the simulation's own hydroelastic contact surface once the
  fingers have closed (``LiftSimulator.closed_contacts``): distance from the label's contact
  point to the simulated centre of pressure, between area centroids, and the area ratio;
* :func:`closed_poses`: the grippers' poses relative to the object at the end of the simulated
  closing (the closing pushes the free object), for labels computed where the closing leaves it;
* :func:`gripper_sum_stable`: the `physical` label with the squeeze bounded per gripper,
  f_n1 + f_n2 <= 2F (what the mimic-coupled simulated gripper pushes in total), by a
  MathematicalProgram variant of the reference SOCP, for comparison with the per-finger bound.
"""

from __future__ import annotations

import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram

from drake_grasp.evaluation.sources import EvaluationSource
from drake_grasp.scene import GraspScene, SceneConfig
from drake_grasp.simulation import LiftSimulator
from drake_grasp.stability.grasp_matrix import contact_frames, grasp_matrix_from_frames
from drake_grasp.stability.presets import ContactPhysics

QUANTITIES = ("point_to_pressure", "centroid", "area_ratio", "at_rest")
"""Per pad: label point to the simulated centre of pressure (m) and area centroid to the simulated
centroid (m), both at the closed pose; patch area over the simulated area; and the label point
at the stored (rest) pose to the simulated centre of pressure (m)."""


def model_name(band: float | None) -> str:
    """The contact model's name: "pressed" (the default), or the band in millimetres."""
    return "pressed" if band is None else f"band {band * 1e3:g} mm"


def patches_against_simulation(
    source: EvaluationSource, index: np.ndarray, bands: list[float | None]
) -> tuple[dict[str, dict[str, list[float]]], int]:
    """Per contact model and quantity (:data:`QUANTITIES`), one value per pad that touches.

    Args:
        source: a loaded data set file.
        index: (K,) the kept pairs to close.
        bands: the contact models: None for the pressed patch, a number for a fixed band (m).

    Returns:
        {model name: {quantity: values}}, and how many pairs overlapped the object when open
        (not closed).
    """
    scenes = {
        model_name(b): GraspScene(
            source.obj, source.gripper_names, config=SceneConfig(contact_band=b)
        )
        for b in bands
    }
    simulator = LiftSimulator(source.obj, next(iter(scenes.values())).grippers)
    rows = {name: {q: [] for q in QUANTITIES} for name in scenes}
    skipped = 0
    for i in np.asarray(index, int):
        X_WG = source.data.X_WG[i]
        closed = simulator.closed_contacts(X_WG)
        if closed is None:
            skipped += 1
            continue
        for name, scene in scenes.items():
            at_rest = scene.contact_patches(X_WG)
            for k, patch in enumerate(scene.contact_patches(closed.X_OG)):
                if patch is None or not closed.touching[k] or patch.area <= 0.0:
                    continue
                row = rows[name]
                row["point_to_pressure"].append(float(np.linalg.norm(patch.p_WC - closed.p_OCp[k])))
                row["centroid"].append(float(np.linalg.norm(patch.p_WPcm - closed.p_OSc[k])))
                row["area_ratio"].append(float(patch.area / closed.area[k]))
                if at_rest[k] is not None:
                    row["at_rest"].append(float(np.linalg.norm(at_rest[k].p_WC - closed.p_OCp[k])))
    return rows, skipped


def closed_poses(source: EvaluationSource, X_WG: np.ndarray) -> np.ndarray:
    """(N, 2, 4, 4) X_OG: the grippers in the object's frame at the end of the simulated closing
    of each (2, 4, 4) pair of ``X_WG`` (the pose itself where the open grippers overlap)."""
    scene = GraspScene(source.obj, source.gripper_names)
    simulator = LiftSimulator(source.obj, scene.grippers)
    closed = [simulator.closed_contacts(X) for X in X_WG]
    return np.stack([X if c is None else c.X_OG for X, c in zip(X_WG, closed, strict=True)])


def gripper_sum_stable(p_WC: np.ndarray, n_WC: np.ndarray, physics: ContactPhysics) -> np.ndarray:
    """(N,) stable with friction cones as the reference and f_n1 + f_n2 <= 2F per gripper.

    Args:
        p_WC, n_WC: (N, 4, 3) contact points (m) and unit inward normals in W.
        physics: the resolved `physical` preset (its per-contact f_max summed per gripper).
    """
    G = grasp_matrix_from_frames(p_WC, contact_frames(n_WC), physics.p_WCm)
    prog = MathematicalProgram()
    f = prog.NewContinuousVariables(12, "f_C")
    t = prog.NewContinuousVariables(1, "t")
    friction = np.zeros((3, 3))
    friction[0, 2], friction[1, 0], friction[2, 1] = physics.mu, 1.0, 1.0
    for i in range(4):
        prog.AddLorentzConeConstraint(friction, np.zeros(3), f[3 * i : 3 * i + 3])
    for arm in range(2):
        bound = physics.f_max[2 * arm] + physics.f_max[2 * arm + 1]
        prog.AddLinearConstraint(f[6 * arm + 2] + f[6 * arm + 5] <= bound)
    A = np.zeros((7, 13))
    A[0, 0] = 1.0
    b = np.concatenate([[0.0], physics.w_ext])
    cone = prog.AddLorentzConeConstraint(A, b, np.concatenate([t, f])).evaluator()
    prog.AddLinearCost(np.array([1.0]), 0.0, t)
    solver, stable = ClarabelSolver(), np.zeros(len(G), bool)
    for k in range(len(G)):
        A[1:, 1:] = G[k]
        cone.UpdateCoefficients(A, b)
        result = solver.Solve(prog)
        if result.is_success():
            f_k = result.GetSolution(f)
            stable[k] = np.linalg.norm(G[k] @ f_k + physics.w_ext) <= physics.threshold
    return stable
