"""The set of admissible forces at one contact: a friction cone cut off by a force ball.

In contact-frame coordinates f = (f_t1, f_t2, f_n), with the z axis along the inward normal,

    K(mu, r) = {f : ||f||_2 <= r,  ||(f_t1, f_t2)||_2 <= mu f_n}          (thesis eqs. 4.6, 4.7)

is a circular cone of half-angle alpha = atan(mu) about the normal, capped by the sphere of
radius r. Write c = cos(alpha) = 1 / sqrt(1 + mu^2) and s = sin(alpha) = mu c, and for a vector
d write d_n for its normal component and d_t >= 0 for the length of its tangential part.

Support function, h_K(d) = max_{f in K} d . f. The maximiser is

* r d / ||d||, on the spherical cap, when d lies in the cone (d_t <= mu d_n);
* r u, on the rim, with u = c n + s t the cone generator nearest to d (t = d_t / |d_t|), when d
  is outside the cone but makes an angle below 90 degrees with u (c d_n + s d_t > 0);
* the apex 0 otherwise (d in the polar cone);

so h_K(d) = r ||d|| if d_t <= mu d_n, else r max(0, c d_n + s d_t). The function is continuous,
positively homogeneous and convex; the dual lower bound in :mod:`certificates` is built from it.

Projection, P_K(x) = argmin_{f in K} ||f - x||. Because the ball is centred on the cone's apex,
projecting onto the cone and then onto the ball is exact: P_K = P_ball o P_cone. (In the plane
of n and x, K is a circular sector and the cone's projection of any point outside it lands on the
generator u; clipping that point to length r gives the nearest point of the sector.) The reverse
order, P_cone o P_ball, is wrong for points far outside the cone: it returns a point strictly
inside the ball where the nearest point is on the rim. The tests compare both against brute
force.
"""

from __future__ import annotations

import numpy as np

from drake_grasp.stability._friction_cone import (
    components,
    cos_alpha,
    friction_cone_project,
    tangent_direction,
)

__all__ = [
    "bounded_cone_contains",
    "bounded_cone_project",
    "bounded_cone_support",
    "bounded_cone_support_point",
]


def bounded_cone_support(
    d_C: np.ndarray, mu: np.ndarray | float, r: np.ndarray | float, *, axis: int = -1
) -> np.ndarray:
    """Returns h_K(d) = max over f in K(mu, r) of d . f (see the module docstring).

    Args:
        d_C: Directions in contact-frame coordinates (tangent x, tangent y, normal) along `axis`.
        mu: Friction coefficient, broadcastable to the other axes of d_C.
        r: Force bound (N), broadcastable to the other axes of d_C.
        axis: The coordinate axis of d_C.

    Returns:
        Support values (N times the unit of d), d_C's shape without `axis`.
    """
    d_t1, d_t2, d_n = components(d_C, axis)
    mu = np.asarray(mu, dtype=float)
    c = cos_alpha(mu)
    d_t2_sq = d_t1 * d_t1 + d_t2 * d_t2
    d_t = np.sqrt(d_t2_sq)
    cap = np.sqrt(d_t2_sq + d_n * d_n)
    rim = np.maximum(c * (d_n + mu * d_t), 0.0)
    return np.asarray(r) * np.where(d_t <= mu * d_n, cap, rim)


def bounded_cone_support_point(
    d_C: np.ndarray, mu: np.ndarray | float, r: np.ndarray | float, *, axis: int = -1
) -> np.ndarray:
    """Returns a maximiser f in K(mu, r) of d . f (the support point; unique unless d is normal
    to a face of K, where one maximiser is returned).

    Args:
        d_C: Directions in contact-frame coordinates along `axis`.
        mu: Friction coefficient, broadcastable to the other axes of d_C.
        r: Force bound (N), broadcastable to the other axes of d_C.
        axis: The coordinate axis of d_C.

    Returns:
        Points of K in contact-frame coordinates (N), d_C's shape.
    """
    d_t1, d_t2, d_n = components(d_C, axis)
    mu = np.asarray(mu, dtype=float)
    r = np.asarray(r, dtype=float)
    c = cos_alpha(mu)
    d_t, u_t1, u_t2 = tangent_direction(d_t1, d_t2)
    norm = np.hypot(d_t, d_n)
    cap = r / np.where(norm > 0, norm, 1.0)
    inside = d_t <= mu * d_n
    on_rim = c * (d_n + mu * d_t) > 0
    rim_t = r * mu * c
    out = [
        np.where(inside, cap * d_t1, np.where(on_rim, rim_t * u_t1, 0.0)),
        np.where(inside, cap * d_t2, np.where(on_rim, rim_t * u_t2, 0.0)),
        np.where(inside, cap * d_n, np.where(on_rim, r * c, 0.0)),
    ]
    return np.stack(np.broadcast_arrays(*out), axis=axis)


def bounded_cone_project(
    x_C: np.ndarray, mu: np.ndarray | float, r: np.ndarray | float, *, axis: int = -1
) -> np.ndarray:
    """Returns the Euclidean projection of x onto K(mu, r): P_ball(P_cone(x)), exact here.

    Args:
        x_C: Points in contact-frame coordinates (N) along `axis`.
        mu: Friction coefficient, broadcastable to the other axes of x_C.
        r: Force bound (N), broadcastable to the other axes of x_C.
        axis: The coordinate axis of x_C.

    Returns:
        The nearest points of K (N), x_C's shape.
    """
    x_t1, x_t2, x_n = components(x_C, axis)
    r = np.asarray(r, dtype=float)
    y_t1, y_t2, y_n = friction_cone_project(x_t1, x_t2, x_n, mu)
    # Onto the ball centred on the apex.
    norm = np.sqrt(y_t1 * y_t1 + y_t2 * y_t2 + y_n * y_n)
    scale = np.where(norm > r, r / np.where(norm > 0, norm, 1.0), 1.0)
    return np.stack(np.broadcast_arrays(y_t1 * scale, y_t2 * scale, y_n * scale), axis=axis)


def bounded_cone_contains(
    x_C: np.ndarray,
    mu: np.ndarray | float,
    r: np.ndarray | float,
    *,
    slack: float = 0.0,
    axis: int = -1,
) -> np.ndarray:
    """Returns whether points lie in K(mu, r), exactly when ``slack`` is 0.

    Args:
        x_C: Points in contact-frame coordinates (N) along `axis`.
        mu: Friction coefficient, broadcastable to the other axes of x_C.
        r: Force bound (N), broadcastable to the other axes of x_C.
        slack: Absolute tolerance (N) on both inequalities.
        axis: The coordinate axis of x_C.

    Returns:
        Booleans, x_C's shape without `axis`.
    """
    x_t1, x_t2, x_n = components(x_C, axis)
    x_t = np.hypot(x_t1, x_t2)
    return (np.hypot(x_t, x_n) <= np.asarray(r) + slack) & (x_t <= np.asarray(mu) * x_n + slack)
