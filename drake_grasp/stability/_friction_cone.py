"""Helpers shared by the admissible contact-force sets of :mod:`bounded_cone` and
:mod:`truncated_cone`: contact-frame components and the uncapped friction cone.

In contact-frame coordinates f = (f_t1, f_t2, f_n), the z axis along the inward normal, the
friction cone is ||(f_t1, f_t2)||_2 <= mu f_n, of half-angle alpha = atan(mu) about the normal.
"""

from __future__ import annotations

import numpy as np

__all__ = ["components", "cos_alpha", "friction_cone_project", "tangent_direction"]


def components(x: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Returns (f_t1, f_t2, f_n) of points whose coordinates lie along `axis`."""
    x = np.moveaxis(np.asarray(x, dtype=float), axis, 0)
    if x.shape[0] != 3:
        raise ValueError(
            f"contact-frame vectors need 3 coordinates along axis {axis}, got {x.shape[0]}"
        )
    return x[0], x[1], x[2]


def cos_alpha(mu: np.ndarray | float) -> np.ndarray:
    """Returns cos(atan(mu)) = 1 / sqrt(1 + mu^2), the cosine of the cone's half-angle."""
    mu = np.asarray(mu, dtype=float)
    return 1.0 / np.sqrt(1.0 + mu * mu)


def tangent_direction(
    d_t1: np.ndarray, d_t2: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Returns (d_t, u_t1, u_t2): the tangential length of d and its unit tangent direction
    (x_C where d has no tangential part)."""
    d_t = np.hypot(d_t1, d_t2)
    safe_t = np.where(d_t > 0, d_t, 1.0)
    u_t1 = np.where(d_t > 0, d_t1 / safe_t, 1.0)
    u_t2 = np.where(d_t > 0, d_t2 / safe_t, 0.0)
    return d_t, u_t1, u_t2


def friction_cone_project(
    x_t1: np.ndarray, x_t2: np.ndarray, x_n: np.ndarray, mu: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Returns the components (y_t1, y_t2, y_n) of the projection of x onto the friction cone
    ||y_t|| <= mu y_n (uncapped): x itself inside it, else the nearest point of the generator in
    the plane of n and x (the apex when x is in the polar cone)."""
    mu = np.asarray(mu, dtype=float)
    c = cos_alpha(mu)
    x_t = np.hypot(x_t1, x_t2)
    inside = x_t <= mu * x_n
    along = np.maximum(c * (x_n + mu * x_t), 0.0)
    to_t = np.where(x_t > 0, along * mu * c / np.where(x_t > 0, x_t, 1.0), 0.0)
    y_t1 = np.where(inside, x_t1, to_t * x_t1)
    y_t2 = np.where(inside, x_t2, to_t * x_t2)
    y_n = np.where(inside, x_n, along * c)
    return y_t1, y_t2, y_n
