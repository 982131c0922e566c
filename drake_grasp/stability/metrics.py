"""Classic grasp quality metrics of a contact set, each with its own definition.

All take the grasp matrix G of :func:`grasp_matrix` (force rows per N of contact force, moment
rows in N*m per N, i.e. metres) or the contacts themselves, and are independent of the choice of
tangent axes in the contact frames (they depend on G G^T, or on the friction cones, only).

* :func:`grasp_quality_volume`: Q(G) = sqrt(det(G G^T)) (thesis Fig. 4.4 and [92]), the volume
  of the image of the unit ball of contact forces, in m^3 for the 6 x 12 dual-arm G (three
  moment rows); 0 for a rank-deficient G.
* :func:`min_singular_value`: sigma_min(G), the smallest gain from contact forces to a wrench;
  its singular vector is a mix of force (-) and moment (m) directions.
* :func:`ferrari_canny`: the epsilon metric (thesis eq. 2.3) with polyhedral friction cones.
  It is normalised by the total normal force (the wrench resisted per N of squeeze), so it has
  no force bound to choose: the same under `physical` (f_n <= F) and `dg16m` (||f|| <= F).
  Its contacts and moment point are the caller's; pass ``physics.p_WCm`` and
  ``physics.solver_normals(n_WC)`` to grade under a preset's convention (`dg16m_released`).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from drake_grasp.stability.grasp_matrix import contact_frames, validate_contacts

__all__ = ["ferrari_canny", "grasp_quality_volume", "min_singular_value", "primitive_wrenches"]


def grasp_quality_volume(G: np.ndarray) -> np.ndarray:
    """Returns Q(G) = sqrt(det(G G^T)) for (..., 6, m) grasp matrices, shape (...)."""
    G = np.asarray(G, dtype=float)
    sign, logdet = np.linalg.slogdet(G @ np.swapaxes(G, -1, -2))
    return np.where(sign > 0, np.exp(0.5 * logdet), 0.0)


def min_singular_value(G: np.ndarray) -> np.ndarray:
    """Returns the smallest singular value of (..., 6, m) grasp matrices, shape (...)."""
    return np.linalg.svd(np.asarray(G, dtype=float), compute_uv=False)[..., -1]


def primitive_wrenches(
    p_WC: np.ndarray,
    n_WC: np.ndarray,
    p_WCm: np.ndarray,
    *,
    mu: float,
    num_cone_edges: int = 8,
    length_scale: float = 1.0,
) -> np.ndarray:
    """Returns the wrenches of unit-normal forces along the edges of polyhedral friction cones.

    The friction cone of each contact is approximated by the inscribed pyramid with
    `num_cone_edges` edges f_ij = n_i + mu (cos(theta_j) t1_i + sin(theta_j) t2_i),
    theta_j = 2 pi j / num_cone_edges, each of normal component 1 N.

    Args:
        p_WC: (N, k, 3) contact points in W (m).
        n_WC: (N, k, 3) inward normals in W.
        p_WCm: (3,) centre of mass in W (m); moments are about it.
        mu: Friction coefficient.
        num_cone_edges: Edges of each pyramid (>= 3).
        length_scale: Moments are divided by this length (m), making the wrench space
            dimensionally homogeneous (1 m: moments in N*m as they are).

    Returns:
        (N, k * num_cone_edges, 6) wrenches [force (N); moment / length_scale (N)].
    """
    if int(num_cone_edges) < 3:
        raise ValueError(f"num_cone_edges must be at least 3, got {num_cone_edges}")
    p_WC, n_WC = validate_contacts(p_WC, n_WC)
    R_WC = contact_frames(n_WC)  # (N, k, 3, 3)
    theta = 2.0 * np.pi * np.arange(num_cone_edges) / num_cone_edges
    edges_C = np.stack(
        [mu * np.cos(theta), mu * np.sin(theta), np.ones_like(theta)], axis=-1
    )  # (E, 3)
    f_W = np.einsum("nkij,ej->nkei", R_WC, edges_C)  # (N, k, E, 3)
    p_CmC = (p_WC - np.asarray(p_WCm, dtype=float))[:, :, None, :]
    moment = np.cross(p_CmC, f_W) / length_scale
    wrenches = np.concatenate([f_W, moment], axis=-1)
    return wrenches.reshape(p_WC.shape[0], -1, 6)


def ferrari_canny(
    p_WC: np.ndarray,
    n_WC: np.ndarray,
    p_WCm: np.ndarray,
    *,
    mu: float,
    num_cone_edges: int = 8,
    length_scale: float = 1.0,
) -> np.ndarray:
    """Returns the Ferrari-Canny epsilon metric of each contact set (thesis eq. 2.3).

    Definition: with F the contact forces whose normal components sum to at most 1 N and that
    lie in polyhedral friction cones (:func:`primitive_wrenches`), W = {G f : f in F} is the
    convex hull of the origin and the primitive wrenches, and

        epsilon = min_{||u|| = 1} max_{f in F} u . G f,

    the radius of the largest origin-centred ball inside W (in N per N of total normal force,
    moments divided by `length_scale`). It is 0 when the origin is not interior to W (no force
    closure), which includes every rank-deficient contact set. Qhull computes W, one pair at a
    time: joggled, with the facets near the origin re-derived from the exact wrenches, which is
    about twice as fast as the hull of the exact (degenerate) wrenches and agrees with it to
    ~1e-10 relative (:func:`_epsilon_joggled`; about 0.5 ms per pair with 4-edge cones).

    Args:
        p_WC: (N, k, 3) or (k, 3) contact points in W (m).
        n_WC: Inward normals in W, the shape of p_WC.
        p_WCm: (3,) centre of mass in W (m).
        mu: Friction coefficient.
        num_cone_edges: Edges of each polyhedral friction cone.
        length_scale: Characteristic length (m) dividing the moments.

    Returns:
        (N,) epsilon values (a scalar array for a single contact set).
    """
    p_WC = np.asarray(p_WC, dtype=float)
    single = p_WC.ndim == 2
    if single:
        p_WC, n_WC = p_WC[None], np.asarray(n_WC, dtype=float)[None]
    wrenches = primitive_wrenches(
        p_WC, n_WC, p_WCm, mu=mu, num_cone_edges=num_cone_edges, length_scale=length_scale
    )
    epsilon = _epsilon_joggled(wrenches)
    return epsilon[0] if single else epsilon


def _epsilon_qhull(points: np.ndarray) -> float:
    """epsilon of one set of (m, 6) primitive wrenches from Qhull's hull of them as they are
    (the definition as it stands; the reference of :func:`_epsilon_joggled`)."""
    try:
        hull = ConvexHull(points)
    except QhullError:  # the wrenches span fewer than 6 dimensions
        return 0.0
    # Facets satisfy normal . x + offset <= 0 inside, with unit normals; the origin's distance
    # to facet j is -offset_j, positive for every facet iff it is interior.
    return max(0.0, float((-hull.equations[:, -1]).min()))


_CANDIDATE_RTOL = 1e-7
"""Facets of a joggled hull within this distance (relative to the wrenches' size) of the
nearest one are re-derived from the wrenches as they are."""


def _epsilon_joggled(wrenches: np.ndarray) -> np.ndarray:
    """epsilon of (N, m, 6) sets of primitive wrenches, from joggled hulls made exact.

    The pyramid edges of a contact are coplanar, so the hull of the wrenches as they are is
    highly degenerate and Qhull spends most of its time merging coplanar facets. Joggled
    ('QJ': the points moved by ~1e-11 relative) the hull is simplicial and Qhull about twice
    as fast. Each facet of it near the nearest one is then re-derived from its six vertices as
    they are: if they are affinely independent and every wrench lies on its inner side, it is
    a facet hyperplane of the exact hull, and epsilon (0 when the origin is outside one of
    them) is taken over those. A set with a facet that does not check out, or whose joggled
    hull fails, gets :func:`_epsilon_qhull`. Both agree to ~1e-10 relative on the library.
    """
    n = wrenches.shape[0]
    epsilon = np.zeros(n)
    exact = np.zeros(n, dtype=bool)
    owner, simplices = [], []
    for k, points in enumerate(wrenches):
        try:
            hull = ConvexHull(points, qhull_options="QJ")
        except QhullError:
            exact[k] = True
            continue
        joggled = -hull.equations[:, -1]
        scale = np.abs(points).max()
        near = hull.simplices[joggled <= joggled.min() + _CANDIDATE_RTOL * scale]
        simplices.append(near)
        owner.append(np.full(len(near), k))
    if simplices:
        owner = np.concatenate(owner)
        simplices = np.concatenate(simplices)
        points = wrenches[owner]  # (F, m, 6)
        vertices = np.take_along_axis(points, simplices[:, :, None], axis=1)  # (F, 6, 6)
        # The hyperplane n . x + b = 0 through six points: the null vector of [x_i, 1].
        system = np.concatenate([vertices, np.ones(vertices.shape[:2] + (1,))], axis=-1)
        _, sigma, vt = np.linalg.svd(system)
        plane = vt[:, -1, :]
        plane /= np.linalg.norm(plane[:, :6], axis=1, keepdims=True)
        side = np.einsum("fmi,fi->fm", points, plane[:, :6]) + plane[:, 6:]
        sign = np.where(side.mean(axis=1) > 0.0, -1.0, 1.0)  # inside: n . x + b <= 0
        plane *= sign[:, None]
        side *= sign[:, None]
        scale = np.abs(points).max(axis=(1, 2))
        bad = (sigma[:, -1] <= 1e-9 * sigma[:, 0]) | (side.max(axis=1) > 1e-12 * scale)
        exact[owner[bad]] = True
        distance = np.full(n, np.inf)
        np.minimum.at(distance, owner, -plane[:, 6])
        epsilon = np.maximum(0.0, np.where(np.isfinite(distance), distance, 0.0))
    for k in np.flatnonzero(exact):
        epsilon[k] = _epsilon_qhull(wrenches[k])
    return epsilon
