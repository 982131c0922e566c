"""The object's tilt on the pressed pads: the moments the `physical` label adds to its point forces.

A finger's contact is the resultant of the pressure its compliant pad presses over a patch
(:mod:`drake_grasp.scene.contacts`). When the object turns on the pads by a small rotation
theta (a 3-vector in W, rad) relative to the two grippers, which the dual-arm mounts hold
rigidly to each other, each patch's pressure centre moves and the patch transmits moments about
its principal tangent axes u_1, u_2 (:mod:`drake_grasp.scene.patch_moments`):

    m_j = K_j (u_j . theta),   K_j = (E / H) I_j' (the pad's tilt stiffness, N m / rad),

each bounded by the normal force times the patch's reach from the contact point along -+u_j
(the centre of pressure stays on the patch). All four patches turn with the same theta, so the
moments add the torque M theta to the point forces' wrench, M = sum_ij K_ij u_ij u_ij^T, with
||theta|| at most the rotation the lift tolerates (:func:`tolerated_rotation`).

The label with the tilt is certified in three stages (``force_closure(..., tilt=)``):

1. a pair stable with point contacts is stable with the tilt (theta = 0 is admissible);
2. a pair whose point-contact residual is proven larger than the threshold plus the torque the
   tilt can add along the residual's direction is unstable with the tilt too: for any unit
   direction y, phi(y) (``certificates.residual_lower_bound``) bounds the point residual from
   below, and the tilt lowers y . wrench by at most theta_max ||M y_tau||. Labels only, stages
   1 and 2 are one pass of the batched solver, whose lower bounds subtract that torque
   (``torque_reach``) at every iteration, so a pair stops as soon as either is proven (2.5
   iterations on average for the pairs proven unstable on the bucket's labelling, against 8.9
   for the point optimum's direction); with exact residuals every pair that point contacts
   leave unstable goes on to stage 3, which gives its optimum;
3. the pairs in between: the batched interior-point solver of the SOCP with the tilt
   (:mod:`tilt_batched_solver`) certifies their labels (and, with exact residuals, their
   optimal residuals) by bounds from both sides; the MathematicalProgram reference
   (``ForceClosureProgram(object_tilt=True)``, Clarabel) solves the few it leaves (1 of the
   27,908 pairs of this stage in the labelling of tray, bucket and crate).

``drake_grasp.evaluation.contact_models`` writes the same model independently (explicit moment
variables per patch), the reference of the tests.

Measured against the Drake lift (benchmarks/RESULTS.md, 2026-12-24): on the 20-object
experiment rebuilt with this label, it agrees with the default lift on 83.2 % of 660 lifted kept
pairs against 81.1 % for point contacts at the same patches, and 86.9 % of its stable pairs hold
(90.5 %). Its cost against point contacts' is in benchmarks/RESULTS.md
(``benchmarks/bench_tilt_label.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "ROTATION_TOLERANCE",
    "STEP_PEAK",
    "TRANSLATION_TOLERANCE",
    "FingerTilt",
    "ObjectTilt",
    "tolerated_rotation",
]

ROTATION_TOLERANCE = 0.1
"""The lift's rotation tolerance, rad (``LiftConfig.rotation_tolerance``; a test checks)."""
TRANSLATION_TOLERANCE = 0.01
"""The lift's translation tolerance, m (``LiftConfig.translation_tolerance``)."""
STEP_PEAK = 2.0
"""The peak over the static deflection of a lightly damped elastic support under a step load: the
lift removes its weight-cancelling force at once, and the pads' Hunt-Crossley dissipation damps
the tilt by about 1 % of critical (benchmarks/RESULTS.md, 2026-12-23)."""


@dataclass(frozen=True)
class FingerTilt:
    """The two fingers' patches of M single-gripper poses, as the tilt reads them.

    Attributes:
        u_W: (M, 2, 2, 3) each finger's principal tangent axes u_1, u_2 in W (finger 1, 2).
        stiffness: (M, 2, 2) the moment about u_j per radian of rotation about u_j, N m / rad.
        extent: (M, 2, 2, 2) each patch's reach from its contact point along -u_j, +u_j, m.
    """

    u_W: np.ndarray
    stiffness: np.ndarray
    extent: np.ndarray

    def __len__(self) -> int:
        return len(self.u_W)


@dataclass(frozen=True)
class ObjectTilt:
    """What the tilt of the object on the pads adds to N pairs' point contacts.

    Attributes:
        u_W: (N, 4, 2, 3) the four patches' principal tangent axes in W, contacts ordered
            [left finger 1, left finger 2, right finger 1, right finger 2].
        stiffness: (N, 4, 2) tilt stiffness about each axis, N m / rad.
        extent: (N, 4, 2, 2) each patch's reach from its contact along -u_j, +u_j, m.
        rotation: (N,) the largest rotation of the object on the pads, rad.
    """

    u_W: np.ndarray
    stiffness: np.ndarray
    extent: np.ndarray
    rotation: np.ndarray

    @staticmethod
    def of_pairs(
        left: FingerTilt, right: FingerTilt, index: np.ndarray, rotation: np.ndarray
    ) -> ObjectTilt:
        """The tilt of pairs [left pose index[:, 0], right pose index[:, 1]]."""
        a, b = np.asarray(index[:, 0], int), np.asarray(index[:, 1], int)
        return ObjectTilt(
            u_W=np.concatenate([left.u_W[a], right.u_W[b]], axis=1),
            stiffness=np.concatenate([left.stiffness[a], right.stiffness[b]], axis=1),
            extent=np.concatenate([left.extent[a], right.extent[b]], axis=1),
            rotation=np.asarray(rotation, float),
        )

    def __len__(self) -> int:
        return len(self.rotation)

    def take(self, index: np.ndarray) -> ObjectTilt:
        """The pairs selected by an index or mask."""
        return ObjectTilt(
            self.u_W[index], self.stiffness[index], self.extent[index], self.rotation[index]
        )

    def torque_map(self) -> np.ndarray:
        """(N, 3, 3) M = sum_ij K_ij u_ij u_ij^T, the torque on the object per rotation, N m/rad."""
        return np.einsum("nkj,nkja,nkjb->nab", self.stiffness, self.u_W, self.u_W)

    def moment_reach(self) -> np.ndarray:
        """(N, 4, 2, 2) the reach (m) of a moment about u_j, [..., j, 0] when positive and
        [..., j, 1] when negative: how far it may move the centre of pressure on the patch.

        The moment about u_1 moves it along +u_2 when positive, about u_2 along -u_1
        (u_1 x n = -u_2, u_2 x n = u_1); ``extent[n, i, j, side]`` is the reach along -u_j
        (side 0) or +u_j (side 1).
        """
        e = self.extent
        positive = np.stack([e[:, :, 1, 1], e[:, :, 0, 0]], axis=-1)
        negative = np.stack([e[:, :, 1, 0], e[:, :, 0, 1]], axis=-1)
        return np.stack([positive, negative], axis=-1)

    def patch_moments(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """((N, 4, 2) the patch moments K_ij u_ij . theta (N m) of rotations theta (N, 3, rad),
        (N, 4, 2) the reach (m) on the side each one's sign moves the centre of pressure)."""
        moments = np.einsum("nkjc,nc->nkj", self.stiffness[..., None] * self.u_W, theta)
        reach = self.moment_reach()
        return moments, np.where(moments > 0.0, reach[..., 0], reach[..., 1])

    def admissible_scale(self, theta: np.ndarray, f_n: np.ndarray) -> np.ndarray:
        """(N,) the largest s in [0, 1] that makes s theta an admissible rotation of each pair.

        Admissible: within the ball ||s theta|| <= rotation, and every patch moment
        K_ij u_ij . (s theta) within the normal force times its reach (``moment_reach``: the
        centre of pressure stays on the patch). theta = 0 is admissible, so every scale below
        s is too.

        Args:
            theta: (N, 3) rotations of the object on the pads in W, rad.
            f_n: (N, 4) the contacts' normal forces, N.
        """
        theta = np.asarray(theta, dtype=float)
        norm = np.linalg.norm(theta, axis=1)
        scale = np.minimum(1.0, self.rotation / np.where(norm > 0.0, norm, np.inf))
        moments, side = self.patch_moments(theta)
        limit = np.maximum(side * f_n[..., None], 0.0)
        need = np.abs(moments)
        with np.errstate(divide="ignore", invalid="ignore"):
            fits = np.where(need > 0.0, limit / need, np.inf)
        return np.minimum(scale, fits.min(axis=(1, 2)))


def tolerated_rotation(p_WT: np.ndarray, p_WCm: np.ndarray) -> np.ndarray:
    """(N,) the object's static rotation on the pads that the lift tolerates, rad.

    min(ROTATION_TOLERANCE, TRANSLATION_TOLERANCE / d) / STEP_PEAK: turning the object by theta
    about the line between the grasp centres moves its centre of mass, d from that line, by
    theta d; the step load's transient peaks at STEP_PEAK times the static rotation.

    Args:
        p_WT: (N, 2, 3) the two grasp centres in W, m.
        p_WCm: (3,) the centre of mass in W, m.
    """
    a, d = p_WT[:, 0], p_WT[:, 1] - p_WT[:, 0]
    s = np.clip(((p_WCm - a) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-12), 0.0, 1.0)
    distance = np.linalg.norm(a + s[:, None] * d - p_WCm, axis=1)
    theta = np.minimum(ROTATION_TOLERANCE, TRANSLATION_TOLERANCE / np.maximum(distance, 1e-9))
    return theta / STEP_PEAK
