"""The moments a pressed contact patch can transmit, which its point resultant leaves out.

A finger's contact (:mod:`drake_grasp.scene.contacts`) is the resultant of the pressure its
compliant pad presses over a patch: a force at the centre of pressure. The patch also carries
moments, from the same pressure field:

* **torsion** about the normal: sliding friction over the patch resists a twist with at most
  mu times the integral of p |rho| dA, rho the offset from the centre of pressure in the patch's
  tangent plane (the pressure-weighted mean of |rho| times mu f_n: the *torsion arm*
  e_n = int p |rho| dA / int p dA). With the tangential force, Howe and Cutkosky's elliptic
  limit surface ||(f_t, tau_n / e_n)|| <= mu f_n (a soft finger; exact at both ends);
* **tilt** about a tangent axis u: the pressure centre moves when the object turns on the pad.
  Turning it by theta about u through the patch's area centroid adds (E / H) theta v to the
  penetration at tangent offset v across u (Drake's compliant-box field, p = (E / H) d), so the
  moment grows as (E / H) theta I_v, I_v = int v^2 dA the patch's second moment of area across u
  (the *tilt stiffness*, N m / rad), while the centre of pressure stays on the patch: its moment
  about the contact point is at most f_n times the patch's reach from the contact point across
  u (the *extent*, m, on either side). While the pressure stays positive over the whole patch
  (no lift-off: the linear regime the tilt stiffness describes) the centre of pressure stays
  within the patch's *kern*, I_v / (A c) from the centroid toward a side, c the patch's reach
  on the other side (a third of the half width of a uniformly pressed rectangle).

Both are computed on the patch at the grip force F (the patch the label's contact comes from);
a patch of zero area (a sliver, or a fixed band's first touch) carries no moment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_grasp.scene.contacts import ContactPatch

__all__ = ["PatchMoments", "patch_moments"]

# Dunavant's degree-5 rule on a triangle: barycentric points and weights (summing to 1). The
# torsion arm's integrand |rho| is not polynomial (a kink at the centre of pressure): on a square
# in 128 triangles the rule is within 1e-3 of the exact mean distance, in 2 triangles within 3 %
# (tests/test_patch_moments.py); the patches' triangles are the mesh's own, cut at the depth.
_A1, _B1 = 0.059715871789770, 0.470142064105115
_A2, _B2 = 0.797426985353087, 0.101286507323456
_BARYCENTRIC = np.array(
    [
        [1 / 3, 1 / 3, 1 / 3],
        [_A1, _B1, _B1],
        [_B1, _A1, _B1],
        [_B1, _B1, _A1],
        [_A2, _B2, _B2],
        [_B2, _A2, _B2],
        [_B2, _B2, _A2],
    ]
)
_WEIGHTS = np.array([0.225] + [0.132394152788506] * 3 + [0.125939180544827] * 3)


@dataclass(frozen=True)
class PatchMoments:
    """What one pressed patch transmits beyond its point force (see the module docstring).

    Attributes:
        torsion_arm: e_n, m: the torsion the patch resists is at most mu e_n f_n.
        u_W: (2, 3) the patch's principal tangent axes in W (unit, perpendicular to the
            contact normal n_WC, u_1 x u_2 = n_WC), the first of the larger second moment.
        second_moment: (2,) I_j = int v_j^2 dA, v_j the offset along u_j from the area
            centroid, m^4: turning the object about the axis *across* u_j is resisted by
            (E / H) theta I_j.
        extent: (2, 2) how far the patch reaches from the contact point along -u_j and +u_j
            (rows j, columns [minus, plus]), m.
        kern: (2, 2) how far the centre of pressure may move along -u_j and +u_j before the
            other side lifts off, I_j / (A c_j), c_j the extent on the other side, m.
    """

    torsion_arm: float
    u_W: np.ndarray
    second_moment: np.ndarray
    extent: np.ndarray
    kern: np.ndarray


def _tangent_basis(n: np.ndarray) -> np.ndarray:
    """(2, 3) any orthonormal tangent pair (u_1 x u_2 = n) of unit normal n."""
    a = np.zeros(3)
    a[np.argmin(np.abs(n))] = 1.0
    u1 = np.cross(n, a)
    u1 /= np.linalg.norm(u1)
    return np.stack([u1, np.cross(n, u1)])


def patch_moments(patch: ContactPatch | None) -> PatchMoments:
    """The torsion arm, tilt second moments and extents of one finger's patch.

    Args:
        patch: the finger's patch (``GraspScene.contact_patches``); its pressure weights are
            its vertex penetrations (area weights under a fixed band).

    Returns:
        The patch's moments; all zero where there is no patch or it has no area.
    """
    if patch is None or patch.triangles_W is None or patch.area <= 0.0:
        n = np.array([0.0, 0.0, 1.0]) if patch is None else np.asarray(patch.n_WC, float)
        return PatchMoments(0.0, _tangent_basis(n), np.zeros(2), np.zeros((2, 2)), np.zeros((2, 2)))
    n = np.asarray(patch.n_WC, float)
    triangles = np.asarray(patch.triangles_W, float)
    edges = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    areas = 0.5 * np.linalg.norm(edges, axis=1)
    area = areas.sum()
    # Offsets in the tangent plane: the patch is projected along the normal (a curved patch's
    # moments about the contact are those of its projection).
    basis = _tangent_basis(n)
    centroid = (areas[:, None] * triangles.mean(axis=1)).sum(axis=0) / area
    v = (triangles - centroid) @ basis.T  # (T, 3, 2)
    # int x x^T dA over a triangle = A / 12 (sum_i v_i v_i^T + (sum_i v_i)(sum_i v_i)^T).
    s = v.sum(axis=1)
    inertia = (
        areas[:, None, None]
        * (np.einsum("tia,tib->tab", v, v) + np.einsum("ta,tb->tab", s, s))
        / 12.0
    ).sum(axis=0)
    values, vectors = np.linalg.eigh(inertia)
    vectors = vectors[:, ::-1]  # the larger second moment first
    u_W = vectors.T @ basis
    if np.dot(np.cross(u_W[0], u_W[1]), n) < 0.0:
        u_W[1] = -u_W[1]
    along = (triangles.reshape(-1, 3) - patch.p_WC) @ u_W.T  # (3T, 2)
    extent = np.stack([np.maximum(-along.min(axis=0), 0.0), np.maximum(along.max(axis=0), 0.0)], 1)
    # The torsion arm: the pressure-weighted mean tangent distance from the centre of pressure.
    weights = np.ones((len(triangles), 3)) if patch.penetration is None else patch.penetration
    points = np.einsum("qi,tij->tqj", _BARYCENTRIC, triangles)  # (T, 7, 3)
    pressure = np.einsum("qi,ti->tq", _BARYCENTRIC, weights)
    p_Cp = patch.p_WCp if patch.p_WCp is not None else patch.p_WC
    rho = np.linalg.norm((points - p_Cp) @ basis.T, axis=-1)
    mass = areas[:, None] * _WEIGHTS * pressure
    total = mass.sum()
    torsion_arm = float((mass * rho).sum() / total) if total > 0.0 else 0.0
    second_moment = values[::-1].copy()
    with np.errstate(divide="ignore"):
        kern = np.where(
            extent[:, ::-1] > 0.0, second_moment[:, None] / (area * extent[:, ::-1]), 0.0
        )
    return PatchMoments(torsion_arm, u_W, second_moment, extent, np.minimum(kern, extent))
