"""The force-closure label under variants of its contact model (issue 23).

The library's `physical` label treats each finger as a point contact with friction at its pressed
patch's centre of pressure, its normal force bounded by the grip force F (``stability``). The
variants here change one part at a time, for comparison with the lift
(``analysis/relabel_lifted_pairs.py``): how each gripper's squeeze is bounded, and what the
pressed patch transmits beyond its point force (:mod:`drake_grasp.scene.patch_moments`: a torque
about the normal, moments about its tangent axes as the object turns on the pads). Each pair is
one MathematicalProgram SOCP solved by Clarabel: a reference for measurements, not the certified
batched solver of the label.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram

from drake_grasp.scene import GraspScene
from drake_grasp.scene.patch_moments import patch_moments
from drake_grasp.stability.grasp_matrix import contact_frames, grasp_matrix_from_frames
from drake_grasp.stability.presets import ContactPhysics

__all__ = [
    "SQUEEZES",
    "ContactModel",
    "PairPatches",
    "gripper_sum_stable",
    "model_capacity",
    "model_stable",
    "pair_patches",
]

SQUEEZES = ("finger", "normal_sum", "axial_sum", "axial_equal")
"""How a model bounds each gripper's squeeze (:class:`ContactModel`)."""


@dataclass(frozen=True)
class ContactModel:
    """A variant of the `physical` label's contact model, for comparison with the lift.

    Attributes:
        squeeze: "finger": f_n <= F at each finger (the library's label); "normal_sum":
            f_n1 + f_n2 <= 2F per gripper; "axial_sum": the two fingers' pushes along the
            gripper's closing axis x_G (normal and friction force together) sum to at most
            2F, the rest of each finger's force carried by the arm through the gripper body
            (a parallel jaw held rigidly: the actuators and their mimic coupling act along
            x_G only); "axial_equal": that sum is exactly 2F (the simulated actuators are
            saturated once the fingers are blocked).
        torsion: each contact also transmits a torque tau_n about its normal within the soft
            finger's elliptic limit ||(f_t, tau_n / e_n)|| <= mu f_n, e_n the patch's torsion
            arm (:mod:`drake_grasp.scene.patch_moments`).
        tilt: each contact also transmits moments about its patch's tangent axes, the centre
            of pressure staying on the patch: None (no tilt moments); "contact": each moment
            at most the pad's tilt stiffness times the tolerated rotation, every contact and
            axis on its own; "object": the moments of all four patches are those of one
            rotation theta of the object relative to the grippers (the mounts hold the two
            grippers rigidly to each other), m_1 = K_2 (u_1 . theta), m_2 = K_1 (u_2 . theta),
            with ||theta|| at most the tolerated rotation.
        centre: where the tilt may move each centre of pressure: "patch" (anywhere on the
            patch) or "kern" (within its kern: no lift-off, the regime of the tilt stiffness).
    """

    squeeze: str = "finger"
    torsion: bool = False
    tilt: str | None = None
    centre: str = "patch"

    @property
    def name(self) -> str:
        parts = [self.squeeze] + ["torsion"] * self.torsion
        if self.tilt is not None:
            parts.append("tilt" if self.tilt == "contact" else "tilt of the object")
            if self.centre == "kern":
                parts[-1] += " in the kern"
        return " + ".join(parts)


@dataclass(frozen=True)
class PairPatches:
    """What a :class:`ContactModel` reads of N pairs' patches beyond their points and normals.

    Attributes:
        x_W: (N, 2, 3) each gripper's closing axis x_G in W (finger 1 at +x_G).
        torsion_arm: (N, 4) each patch's torsion arm e_n, m.
        u_W: (N, 4, 2, 3) each patch's principal tangent axes in W.
        tilt_stiffness: (N, 4, 2) the moment about u_1 and about u_2 per radian of the object's
            rotation about that axis, N m / rad: (E / H) I_2 and (E / H) I_1.
        extent: (N, 4, 2, 2) each patch's reach from its contact point along -u_j, +u_j, m.
        kern: (N, 4, 2, 2) how far each patch's centre of pressure may move along -u_j, +u_j
            before the patch lifts off on the other side, m.
        rotation: (N,) the object's tolerated rotation relative to the grippers, rad.
    """

    x_W: np.ndarray
    torsion_arm: np.ndarray
    u_W: np.ndarray
    tilt_stiffness: np.ndarray
    extent: np.ndarray
    kern: np.ndarray
    rotation: np.ndarray


def pair_patches(scene: GraspScene, X_WG: np.ndarray, theta: np.ndarray | float) -> PairPatches:
    """The patches' moments of N pairs (``GraspScene.contact_patches``) for :func:`model_stable`.

    Args:
        scene: the scene the label's contacts come from.
        X_WG: (N, 2, 4, 4) the pairs' gripper poses.
        theta: (N,) or scalar, the object's tolerated rotation relative to the pads, rad.
    """
    n = len(X_WG)
    theta = np.broadcast_to(np.asarray(theta, float), (n,))
    out = PairPatches(
        x_W=np.asarray(X_WG)[:, :, :3, 0].copy(),
        torsion_arm=np.zeros((n, 4)),
        u_W=np.zeros((n, 4, 2, 3)),
        tilt_stiffness=np.zeros((n, 4, 2)),
        extent=np.zeros((n, 4, 2, 2)),
        kern=np.zeros((n, 4, 2, 2)),
        rotation=theta.copy(),
    )
    stiffness = [press.stiffness for arm in scene.pad_presses for press in arm]
    for i in range(n):
        for k, patch in enumerate(scene.contact_patches(X_WG[i])):
            moments = patch_moments(patch)
            out.torsion_arm[i, k] = moments.torsion_arm
            out.u_W[i, k] = moments.u_W
            out.tilt_stiffness[i, k] = stiffness[k] * moments.second_moment[::-1]
            out.extent[i, k] = moments.extent
            out.kern[i, k] = moments.kern
    return out


def _contact_wrench(
    prog: MathematicalProgram,
    G: np.ndarray,
    R_WC: np.ndarray,
    n_WC: np.ndarray,
    physics: ContactPhysics,
    model: ContactModel,
    patches: PairPatches | None,
    k: int,
) -> np.ndarray:
    """Adds pair k's contact forces and moments, with the model's constraints, to `prog`.

    Returns:
        (6,) the wrench they exert on the object about ``physics.p_WCm`` (expressions).
    """
    f = prog.NewContinuousVariables(12, "f_C")
    wrench = G @ f
    if model.tilt == "object":
        theta = prog.NewContinuousVariables(3, "theta")
        prog.AddLorentzConeConstraint(np.concatenate([[patches.rotation[k]], theta]))
    for i in range(4):
        f_t1, f_t2, f_n = f[3 * i], f[3 * i + 1], f[3 * i + 2]
        if model.torsion:
            tau_n = prog.NewContinuousVariables(1, "tau_n")[0]
            e_n = max(patches.torsion_arm[k, i], 1e-9)
            # ||(f_t, tau_n / e_n)|| <= mu f_n, times e_n to keep the rows in N*m.
            prog.AddLorentzConeConstraint(
                np.array([physics.mu * e_n * f_n, e_n * f_t1, e_n * f_t2, tau_n])
            )
            wrench[3:] = wrench[3:] + tau_n * n_WC[i]
        else:
            prog.AddLorentzConeConstraint(np.array([physics.mu * f_n, f_t1, f_t2]))
        if model.tilt is not None:
            m_1, m_2 = prog.NewContinuousVariables(2, "m_t")
            stiffness = patches.tilt_stiffness[k, i]
            reach = (patches.kern if model.centre == "kern" else patches.extent)[k, i]
            u = patches.u_W[k, i]
            # m_1 = r_2 f_n and m_2 = -r_1 f_n for the pressure centre's offset r = r_j u_j
            # (u_1 x n = -u_2, u_2 x n = u_1).
            prog.AddLinearConstraint(m_1 <= reach[1, 1] * f_n)
            prog.AddLinearConstraint(-m_1 <= reach[1, 0] * f_n)
            prog.AddLinearConstraint(m_2 <= reach[0, 0] * f_n)
            prog.AddLinearConstraint(-m_2 <= reach[0, 1] * f_n)
            if model.tilt == "object":
                prog.AddLinearEqualityConstraint(m_1 == stiffness[0] * (u[0] @ theta))
                prog.AddLinearEqualityConstraint(m_2 == stiffness[1] * (u[1] @ theta))
            else:
                limit = stiffness * patches.rotation[k]
                prog.AddBoundingBoxConstraint(-limit[0], limit[0], m_1)
                prog.AddBoundingBoxConstraint(-limit[1], limit[1], m_2)
            wrench[3:] = wrench[3:] + m_1 * u[0] + m_2 * u[1]
    for arm in range(2):
        one, two = 2 * arm, 2 * arm + 1
        bound = physics.f_max[one] + physics.f_max[two]
        if model.squeeze == "finger":
            for i in (one, two):
                prog.AddLinearConstraint(f[3 * i + 2] <= physics.f_max[i])
        elif model.squeeze == "normal_sum":
            prog.AddLinearConstraint(f[3 * one + 2] + f[3 * two + 2] <= bound)
        else:
            # Finger 1 (at +x_G) pushes along -x_G, finger 2 along +x_G.
            x = patches.x_W[k, arm]
            push = (
                -(x @ R_WC[one]) @ f[3 * one : 3 * one + 3]
                + (x @ R_WC[two]) @ f[3 * two : 3 * two + 3]
            )
            if model.squeeze == "axial_sum":
                prog.AddLinearConstraint(push <= bound)
            else:
                prog.AddLinearEqualityConstraint(push == bound)
    return wrench


def model_stable(
    p_WC: np.ndarray,
    n_WC: np.ndarray,
    physics: ContactPhysics,
    model: ContactModel,
    patches: PairPatches | None = None,
    *,
    loads: np.ndarray | None = None,
) -> np.ndarray:
    """(N,) the `physical` label under a contact model, by a MathematicalProgram SOCP.

    Minimises the residual ||sum_i (G_i f_i + [0; m_i]) + w_ext|| over contact-frame forces
    f_i in the friction cones (the soft finger's elliptic cone with ``model.torsion``), the
    squeeze bound of ``model.squeeze``, and moments m_i = tau_n n_i + m_1 u_1 + m_2 u_2
    (torsion and tilt, each only when the model has it); stable at a residual within
    ``physics.threshold``.

    Args:
        p_WC, n_WC: (N, 4, 3) contact points (m) and unit inward normals in W.
        physics: the resolved `physical` preset (``f_max`` per contact, N).
        model: the variant.
        patches: the patches' axes and moment limits; needed unless the model is squeeze-only
            and "finger" or "normal_sum".
        loads: (N, L, 6) wrenches on the object about ``physics.p_WCm`` ([force (N); moment
            (N m)] in W), each to be balanced on its own (other forces and tilt for each):
            stable when every one is. None: the weight alone, ``physics.w_ext``.
    """
    R_WC = contact_frames(n_WC)
    G = grasp_matrix_from_frames(p_WC, R_WC, physics.p_WCm)
    if loads is None:
        loads = np.broadcast_to(physics.w_ext, (len(G), 1, 6))
    loads = np.asarray(loads, float)
    if loads.ndim != 3 or loads.shape[0] != len(G) or loads.shape[2] != 6:
        raise ValueError(f"loads must be (N={len(G)}, L, 6) wrenches, got {loads.shape}")
    stable = np.zeros(len(G), bool)
    solver = ClarabelSolver()
    for k in range(len(G)):
        for w_ext in loads[k]:
            prog = MathematicalProgram()
            wrench = _contact_wrench(prog, G[k], R_WC[k], n_WC[k], physics, model, patches, k)
            t = prog.NewContinuousVariables(1, "t")[0]
            prog.AddLorentzConeConstraint(np.concatenate([[t], wrench + w_ext]))
            prog.AddLinearCost(t)
            result = solver.Solve(prog)
            stable[k] = result.is_success() and result.GetSolution(t) <= physics.threshold
            if not stable[k]:
                break
    return stable


def model_capacity(
    p_WC: np.ndarray,
    n_WC: np.ndarray,
    physics: ContactPhysics,
    model: ContactModel,
    patches: PairPatches | None = None,
    *,
    most: float = 100.0,
) -> np.ndarray:
    """(N,) the largest multiple lambda of the weight the contacts balance exactly under a
    contact model (0 where none, at most `most`); a pair is stable at lambda >= 1 up to the
    solver's tolerance. Arguments as :func:`model_stable`."""
    R_WC = contact_frames(n_WC)
    G = grasp_matrix_from_frames(p_WC, R_WC, physics.p_WCm)
    capacity = np.zeros(len(G))
    solver = ClarabelSolver()
    for k in range(len(G)):
        prog = MathematicalProgram()
        wrench = _contact_wrench(prog, G[k], R_WC[k], n_WC[k], physics, model, patches, k)
        load = prog.NewContinuousVariables(1, "lambda")[0]
        prog.AddBoundingBoxConstraint(0.0, most, load)
        for row in range(6):
            prog.AddLinearEqualityConstraint(wrench[row] + load * physics.w_ext[row] == 0.0)
        prog.AddLinearCost(-load)
        result = solver.Solve(prog)
        capacity[k] = result.GetSolution(load) if result.is_success() else 0.0
    return capacity


def gripper_sum_stable(p_WC: np.ndarray, n_WC: np.ndarray, physics: ContactPhysics) -> np.ndarray:
    """(N,) stable with friction cones as the reference and f_n1 + f_n2 <= 2F per gripper
    (:func:`model_stable` with ``ContactModel(squeeze="normal_sum")``).

    Args:
        p_WC, n_WC: (N, 4, 3) contact points (m) and unit inward normals in W.
        physics: the resolved `physical` preset (its per-contact f_max summed per gripper).
    """
    return model_stable(p_WC, n_WC, physics, ContactModel(squeeze="normal_sum"))
