"""Contact frames, the grasp matrix of point contacts with friction, and its numerical rank.

For contact i at p_WCi with inward unit normal n_WCi, the contact frame Ci has its z axis along
n_WCi (into the object) and its x, y axes tangent; ``R_WCi`` maps contact-frame coordinates to W.
A contact force with contact-frame coordinates ``f_Ci = (f_t1, f_t2, f_n)`` exerts on the object
the wrench about the centre of mass Cm, expressed in W,

    [f_W; p_CmCi_W x f_W],   f_W = R_WCi f_Ci,   p_CmCi_W = p_WCi - p_WCm,

so the per-contact grasp matrix of the point contact with friction (PCWF) model is

    G_i = [R_WCi, 0; [p_CmCi_W]x R_WCi, R_WCi] B = [R_WCi; [p_CmCi_W]x R_WCi],

with B = [I3; 0] selecting the three force components (thesis eq. 4.2), and G = [G_1 ... G_k]
is 6 x 3k. Force rows are in N per N, moment rows in N*m per N (that is, metres).

The rank test (thesis eq. 4.3) is numerical: rank(G) is the number of singular values above
``rtol * sigma_max(G)``. The default ``RANK_RTOL = 1e-9`` sits six orders of magnitude above the
rounding error of G in float64 (about 1e-15 relative), so exactly collinear or coincident contacts
are always found rank-deficient, and far below the conditioning of any grasp whose contacts can
be told apart (contacts 1 um off a line on a 0.1 m object give about 1e-5).
"""

from __future__ import annotations

import numpy as np

from drake_grasp.stability._batched_linalg import cholesky

__all__ = [
    "RANK_RTOL",
    "contact_frames",
    "grasp_matrix",
    "grasp_matrix_from_frames",
    "grasp_matrix_rank",
    "validate_contacts",
]

RANK_RTOL = 1e-9


def validate_contacts(
    p_WC: np.ndarray, n_WC: np.ndarray, *, num_contacts: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Checks contact points and normals and returns them as float arrays, normals normalised.

    Args:
        p_WC: (..., k, 3) contact points in W (m).
        n_WC: (..., k, 3) inward contact normals in W, any positive length.
        num_contacts: If given, the required k (4 for a dual-arm pair).

    Returns:
        (p_WC, n_WC) as float64 arrays of the input shape, n_WC of unit length.

    Raises:
        ValueError: Naming the argument whose shape or values are wrong (NaN or infinite
            entries, zero-length normals, mismatched shapes).
    """
    p_WC = np.asarray(p_WC, dtype=float)
    n_WC = np.asarray(n_WC, dtype=float)
    expected = f"(N, {num_contacts}, 3)" if num_contacts else "(..., k, 3)"
    for name, a in (("p_WC", p_WC), ("n_WC", n_WC)):
        if a.ndim < 2 or a.shape[-1] != 3:
            raise ValueError(f"{name} must have shape {expected}, got {a.shape}")
        if num_contacts is not None and a.shape[-2] != num_contacts:
            raise ValueError(
                f"{name} must have shape {expected} (contacts ordered [left f1, left f2, "
                f"right f1, right f2]), got {a.shape}"
            )
    if p_WC.shape != n_WC.shape:
        raise ValueError(
            f"p_WC and n_WC must have the same shape, got {p_WC.shape} and {n_WC.shape}"
        )
    for name, a in (("p_WC", p_WC), ("n_WC", n_WC)):
        bad = ~np.isfinite(a).all(axis=-1)
        if bad.any():
            index = tuple(int(i) for i in np.argwhere(bad)[0])
            raise ValueError(f"{name} has non-finite entries (first at index {index})")
    norm = np.linalg.norm(n_WC, axis=-1, keepdims=True)
    zero = norm[..., 0] < 1e-12
    if zero.any():
        index = tuple(int(i) for i in np.argwhere(zero)[0])
        raise ValueError(
            f"n_WC has zero-length normals (first at index {index}); normals must "
            "point into the object"
        )
    return p_WC, n_WC / norm


def contact_frames(n_WC: np.ndarray) -> np.ndarray:
    """Returns contact frames whose z axis is the inward normal.

    The x axis is the unit vector along ``n x a``, where a is the world axis least aligned with
    n; y completes a right-handed frame. Any tangent basis gives the same residual, rank and
    quality metrics (they depend on G G^T only); this choice is merely deterministic.

    Args:
        n_WC: (..., 3) unit inward normals in W.

    Returns:
        (..., 3, 3) R_WC with columns [x_C, y_C, z_C = n_WC] expressed in W.
    """
    n = np.asarray(n_WC, dtype=float)
    axis = np.zeros_like(n)
    np.put_along_axis(axis, np.argmin(np.abs(n), axis=-1)[..., None], 1.0, axis=-1)
    x = np.cross(n, axis)
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    y = np.cross(n, x)
    return np.stack([x, y, n], axis=-1)


def grasp_matrix(p_WC: np.ndarray, n_WC: np.ndarray, p_WCm: np.ndarray) -> np.ndarray:
    """Returns the PCWF grasp matrix G = [G_1 ... G_k] (thesis eq. 4.2), moments about Cm.

    Args:
        p_WC: (..., k, 3) contact points in W (m).
        n_WC: (..., k, 3) inward contact normals in W (normalised here).
        p_WCm: (3,) or (..., 3) centre of mass in W (m).

    Returns:
        (..., 6, 3k) G mapping stacked contact-frame forces [f_C1; ...; f_Ck] (N), each ordered
        (tangent x, tangent y, normal), to the wrench on the object about Cm in W,
        [force (N); moment (N*m)].
    """
    p_WC, n_WC = validate_contacts(p_WC, n_WC)
    p_WCm = np.asarray(p_WCm, dtype=float)
    if p_WCm.shape[-1:] != (3,) or not np.all(np.isfinite(p_WCm)):
        raise ValueError(f"p_WCm must be a finite (3,) point in W (m), got {p_WCm!r}")
    return grasp_matrix_from_frames(p_WC, contact_frames(n_WC), p_WCm)


def grasp_matrix_from_frames(p_WC: np.ndarray, R_WC: np.ndarray, p_WCm: np.ndarray) -> np.ndarray:
    """Returns G from validated contact points and contact frames (no checks).

    Args:
        p_WC: (..., k, 3) contact points in W (m).
        R_WC: (..., k, 3, 3) contact frames (:func:`contact_frames`).
        p_WCm: (3,) or (..., 3) centre of mass in W (m).

    Returns:
        (..., 6, 3k) grasp matrices.
    """
    p_CmC_W = p_WC - np.asarray(p_WCm, dtype=float)[..., None, :]
    k = p_WC.shape[-2]
    G = np.empty(p_WC.shape[:-2] + (6, k, 3))
    G[..., :3, :, :] = np.moveaxis(R_WC, -3, -2)  # (..., 3 rows, k, 3 columns)
    # Moment rows: [p]x R, column c being p x (column c of R).
    columns = np.swapaxes(R_WC, -1, -2)  # (..., k, column, 3)
    moment = np.cross(p_CmC_W[..., None, :], columns)  # (..., k, column, 3)
    G[..., 3:, :, :] = np.moveaxis(moment, -1, -3)
    return G.reshape(p_WC.shape[:-2] + (6, 3 * k))


def grasp_matrix_rank(G: np.ndarray, *, rtol: float = RANK_RTOL) -> np.ndarray:
    """Returns the numerical rank of grasp matrices.

    The rank counts singular values above ``rtol * sigma_max``. Matrices that are certainly of
    full row rank are recognised from G G^T without an SVD: with M = G G^T (6 x 6),
    lambda_min(M) >= det(M) / lambda_max(M)^5 and lambda_max(M) <= tr(M), so
    det(M) / tr(M)^6 > 10 rtol^2 proves sigma_min > rtol sigma_max. Only the rest pay for an
    SVD; both routes give the same count.

    Args:
        G: (..., 6, m) grasp matrices.
        rtol: Relative tolerance on the singular values.

    Returns:
        (...,) integer ranks.
    """
    G = np.asarray(G, dtype=float)
    batch = G.shape[:-2]
    G = G.reshape((-1,) + G.shape[-2:])
    r = G.shape[-2]
    rank = np.full(G.shape[0], r, dtype=np.int64)
    M = np.moveaxis(G @ np.swapaxes(G, -1, -2), 0, -1)  # G G^T, batch last
    trace = np.trace(M)
    L, factored = cholesky(M)
    with np.errstate(divide="ignore", invalid="ignore"):
        logdet = 2.0 * np.log(L[np.arange(r), np.arange(r)]).sum(axis=0)
        certain = factored & (logdet - r * np.log(trace) > np.log(10 * rtol**2))
    unsure = ~certain
    if unsure.any():
        sigma = np.linalg.svd(G[unsure], compute_uv=False)
        rank[unsure] = np.sum(sigma > rtol * sigma[:, :1], axis=-1)
    return rank.reshape(batch)
