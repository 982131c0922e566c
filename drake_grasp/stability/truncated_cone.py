"""The admissible forces at one contact when the normal component is bounded: a truncated cone.

In contact-frame coordinates f = (f_t1, f_t2, f_n), with the z axis along the inward normal,

    K_n(mu, F) = {f : ||(f_t1, f_t2)||_2 <= mu f_n,  f_n <= F}

is the friction cone cut by the plane f_n = F: a parallel jaw squeezing with its grip force F
along the normal, friction adding up to mu F (the `physical` preset, ``force_bound="normal"``;
:mod:`bounded_cone` is the ball-capped set of ``force_bound="norm"``). It is the convex hull of
the apex and the rim circle {(mu F u, F) : ||u|| = 1}. For a vector d write d_n for its normal
component and d_t >= 0 for the length of its tangential part.

Support function. A linear function is maximised over K_n at the apex or on the rim, so

    h(d) = F max(0, d_n + mu d_t),

attained at (mu F t, F) with t = d_t / |d_t| when d_n + mu d_t > 0, else at the apex.

Projection. Let y = P_cone(x) be the projection onto the uncapped friction cone. If y_n <= F it
is the answer (it lies in K_n, a subset of the cone). Otherwise the cap constraint is active at
the nearest point (were it inactive, the nearest point would be y), which then lies in the disk
{f_n = F, ||f_t|| <= mu F}: the nearest point of that disk, (x_t clipped to radius mu F, F).
The tests compare both against brute force.
"""

from __future__ import annotations

import numpy as np

from drake_grasp.stability._friction_cone import (
    components,
    friction_cone_project,
    tangent_direction,
)

__all__ = [
    "truncated_cone_contains",
    "truncated_cone_project",
    "truncated_cone_support",
    "truncated_cone_support_point",
]


def truncated_cone_support(
    d_C: np.ndarray, mu: np.ndarray | float, F: np.ndarray | float, *, axis: int = -1
) -> np.ndarray:
    """Returns h(d) = max over f in K_n(mu, F) of d . f = F max(0, d_n + mu ||d_t||).

    Args:
        d_C: Directions in contact-frame coordinates (tangent x, tangent y, normal) along `axis`.
        mu: Friction coefficient, broadcastable to the other axes of d_C.
        F: Bound on the normal component (N), broadcastable to the other axes of d_C.
        axis: The coordinate axis of d_C.

    Returns:
        Support values (N times the unit of d), d_C's shape without `axis`.
    """
    d_t1, d_t2, d_n = components(d_C, axis)
    rim = d_n + np.asarray(mu, dtype=float) * np.hypot(d_t1, d_t2)
    return np.asarray(F, dtype=float) * np.maximum(rim, 0.0)


def truncated_cone_support_point(
    d_C: np.ndarray, mu: np.ndarray | float, F: np.ndarray | float, *, axis: int = -1
) -> np.ndarray:
    """Returns a maximiser f in K_n(mu, F) of d . f: on the rim, or the apex.

    Args:
        d_C: Directions in contact-frame coordinates along `axis`.
        mu: Friction coefficient, broadcastable to the other axes of d_C.
        F: Bound on the normal component (N), broadcastable to the other axes of d_C.
        axis: The coordinate axis of d_C.

    Returns:
        Points of K_n in contact-frame coordinates (N), d_C's shape.
    """
    d_t1, d_t2, d_n = components(d_C, axis)
    mu = np.asarray(mu, dtype=float)
    F = np.asarray(F, dtype=float)
    d_t, u_t1, u_t2 = tangent_direction(d_t1, d_t2)
    on_rim = d_n + mu * d_t > 0
    out = [
        np.where(on_rim, mu * F * u_t1, 0.0),
        np.where(on_rim, mu * F * u_t2, 0.0),
        np.where(on_rim, F, 0.0),
    ]
    return np.stack(np.broadcast_arrays(*out), axis=axis)


def truncated_cone_project(
    x_C: np.ndarray, mu: np.ndarray | float, F: np.ndarray | float, *, axis: int = -1
) -> np.ndarray:
    """Returns the Euclidean projection of x onto K_n(mu, F) (see the module docstring).

    Args:
        x_C: Points in contact-frame coordinates (N) along `axis`.
        mu: Friction coefficient, broadcastable to the other axes of x_C.
        F: Bound on the normal component (N), broadcastable to the other axes of x_C.
        axis: The coordinate axis of x_C.

    Returns:
        The nearest points of K_n (N), x_C's shape.
    """
    x_t1, x_t2, x_n = components(x_C, axis)
    mu = np.asarray(mu, dtype=float)
    F = np.asarray(F, dtype=float)
    y_t1, y_t2, y_n = friction_cone_project(x_t1, x_t2, x_n, mu)
    capped = y_n > F
    x_t = np.hypot(x_t1, x_t2)
    radius = mu * F
    clip = np.where(x_t > radius, radius / np.where(x_t > 0, x_t, 1.0), 1.0)
    out = [
        np.where(capped, clip * x_t1, y_t1),
        np.where(capped, clip * x_t2, y_t2),
        np.where(capped, F, y_n),
    ]
    return np.stack(np.broadcast_arrays(*out), axis=axis)


def truncated_cone_contains(
    x_C: np.ndarray,
    mu: np.ndarray | float,
    F: np.ndarray | float,
    *,
    slack: float = 0.0,
    axis: int = -1,
) -> np.ndarray:
    """Returns whether points lie in K_n(mu, F), exactly when ``slack`` is 0.

    Args:
        x_C: Points in contact-frame coordinates (N) along `axis`.
        mu: Friction coefficient, broadcastable to the other axes of x_C.
        F: Bound on the normal component (N), broadcastable to the other axes of x_C.
        slack: Absolute tolerance (N) on both inequalities.
        axis: The coordinate axis of x_C.

    Returns:
        Booleans, x_C's shape without `axis`.
    """
    x_t1, x_t2, x_n = components(x_C, axis)
    x_t = np.hypot(x_t1, x_t2)
    return (x_n <= np.asarray(F) + slack) & (x_t <= np.asarray(mu) * x_n + slack)
