"""Jordan algebra and Nesterov-Todd scaling of second-order cones, vectorised.

A point u = (u0, u1) of the second-order cone Q^k = {u in R^k : u0 >= ||u1||} is stored as an
array whose first axis is the cone coordinate, e.g. (4, 8, N) for eight cones of N pairs (a
3-dimensional cone is stored padded with a coordinate that stays exactly zero). J = diag(1, -1,
..., -1) and e = (1, 0, ..., 0). The formulas follow L. Vandenberghe, "The CVXOPT linear and
quadratic cone program solvers" (2010), section 3: the Jordan product is
u o v = (u . v, u0 v1 + v0 u1), and for s, z in the interior of the cone the Nesterov-Todd
scaling is the symmetric W = beta (2 v v^T - J) with W z = W^{-1} s = lambda, where

    s_bar = s / sqrt(s^T J s),   z_bar = z / sqrt(z^T J z),
    gamma = sqrt((1 + z_bar . s_bar) / 2),   w = (s_bar + J z_bar) / (2 gamma),
    beta = (s^T J s / z^T J z)^(1/4),   v = (w + e) / sqrt(2 (w0 + 1)).

Expanding 2 v v^T = (w + e)(w + e)^T / (w0 + 1) gives the products used here without forming W:

    W u      = beta (w . u,  u1 + w1 (w . u + u0) / (w0 + 1))
    W^-1 u   = (1 / beta) (Jw . u,  u1 - w1 (Jw . u + u0) / (w0 + 1))
    W^-2 u   = (1 / beta^2) (2 Jw (Jw . u) - J u)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "NTScaling",
    "corrector_target",
    "jdot",
    "jordan_inverse_product",
    "jordan_product",
    "max_step",
    "mehrotra_centring",
    "nt_scaling",
]


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("k...,k...->...", u, v)


def jdot(u: np.ndarray, v: np.ndarray | None = None) -> np.ndarray:
    """Returns u^T J v (u^T J u if v is None) over the leading cone axis."""
    v = u if v is None else v
    return u[0] * v[0] - _dot(u[1:], v[1:])


def jordan_product(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Returns u o v = (u . v, u0 v1 + v0 u1)."""
    out = np.empty_like(u)
    out[0] = _dot(u, v)
    np.multiply(u[0], v[1:], out=out[1:])
    out[1:] += v[0] * u[1:]
    return out


def jordan_inverse_product(lam: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Returns the u with lam o u = r, for lam in the interior of the cone."""
    u = np.empty_like(r)
    u[0] = (lam[0] * r[0] - _dot(lam[1:], r[1:])) / jdot(lam)
    np.subtract(r[1:], u[0] * lam[1:], out=u[1:])
    u[1:] /= lam[0]
    return u


def mehrotra_centring(affine_step: np.ndarray) -> np.ndarray:
    """Mehrotra's centring weight sigma = (1 - min(1, alpha_a))^3 of the affine step alpha_a."""
    return (1.0 - np.minimum(1.0, affine_step)) ** 3


def corrector_target(
    lam: np.ndarray, ds_a: np.ndarray, dz_a: np.ndarray, sigma_gap: np.ndarray
) -> np.ndarray:
    """The corrector's right-hand side -lam o lam - ds_a o dz_a + sigma_gap e: what
    lam o (ds~ + dz~) must equal after the affine step (ds_a, dz_a) (Mehrotra)."""
    target = jordan_product(lam, lam)
    target += jordan_product(ds_a, dz_a)
    target *= -1.0
    target[0] += sigma_gap
    return target


@dataclass
class NTScaling:
    """Nesterov-Todd scaling of a batch of second-order cones (see the module docstring).

    Attributes:
        beta: (...) scale factors.
        w: (k, ...) scaling points, w^T J w = 1.
        lam: (k, ...) the scaled point lambda = W z = W^{-1} s.
        s_jdot: (...) s^T J s, kept for step-length computations.
        z_jdot: (...) z^T J z.
    """

    beta: np.ndarray
    w: np.ndarray
    lam: np.ndarray
    s_jdot: np.ndarray | None = None
    z_jdot: np.ndarray | None = None

    def __post_init__(self) -> None:
        self._w1_over = self.w[1:] / (self.w[0] + 1.0)  # w1 / (w0 + 1)
        self._jw = self.w.copy()
        self._jw[1:] *= -1.0

    def apply(self, u: np.ndarray) -> np.ndarray:
        """Returns W u."""
        wu = _dot(self.w, u)
        out = np.empty_like(u)
        out[0] = wu
        np.multiply(self._w1_over, wu + u[0], out=out[1:])
        out[1:] += u[1:]
        out *= self.beta
        return out

    def apply_inverse(self, u: np.ndarray) -> np.ndarray:
        """Returns W^{-1} u."""
        jwu = _dot(self._jw, u)
        out = np.empty_like(u)
        out[0] = jwu
        np.multiply(self._w1_over, -(jwu + u[0]), out=out[1:])
        out[1:] += u[1:]
        out /= self.beta
        return out

    def apply_inverse_squared(self, u: np.ndarray) -> np.ndarray:
        """Returns W^-2 u."""
        out = self._jw * (2.0 * _dot(self._jw, u))
        out[0] -= u[0]
        out[1:] += u[1:]
        out /= self.beta**2
        return out

    def apply_squared(self, u: np.ndarray) -> np.ndarray:
        """Returns W^2 u = beta^2 (2 w w^T - J) u."""
        out = self.w * (2.0 * _dot(self.w, u))
        out[0] -= u[0]
        out[1:] += u[1:]
        out *= self.beta**2
        return out


def nt_scaling(s: np.ndarray, z: np.ndarray) -> NTScaling:
    """Returns the Nesterov-Todd scaling of s, z in the interior of second-order cones."""
    s_jdot = jdot(s)
    z_jdot = jdot(z)
    s_norm = np.sqrt(s_jdot)
    z_norm = np.sqrt(z_jdot)
    s_bar = s / s_norm
    z_bar = z / z_norm
    gamma = np.sqrt(0.5 * (1.0 + _dot(s_bar, z_bar)))
    w = s_bar
    w[0] += z_bar[0]
    w[1:] -= z_bar[1:]
    w /= 2.0 * gamma
    beta = np.sqrt(s_norm / z_norm)
    scaling = NTScaling(beta=beta, w=w, lam=np.empty(0), s_jdot=s_jdot, z_jdot=z_jdot)
    scaling.lam = scaling.apply(z)
    return scaling


def max_step(u: np.ndarray, d: np.ndarray, u_jdot: np.ndarray | None = None) -> np.ndarray:
    """Returns the largest alpha >= 0 with u + alpha d in the cone (inf if unbounded).

    The boundary is crossed at the smallest positive root of the quadratic
    jdot(u + alpha d) = a alpha^2 + 2 b alpha + c, c = jdot(u) > 0, computed without
    cancellation as c / (sqrt(b^2 - a c) - b).

    Args:
        u: (k, ...) points in the interior of the cone.
        d: (k, ...) directions.
        u_jdot: Optional precomputed jdot(u).

    Returns:
        (...) step bounds.
    """
    a = jdot(d)
    b = jdot(u, d)
    c = jdot(u) if u_jdot is None else u_jdot
    disc = b * b - a * c
    root = np.sqrt(np.maximum(disc, 0.0)) - b
    crosses = (disc >= 0.0) & ((a < 0.0) | (b < 0.0)) & (root > 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(crosses, c / np.where(root > 0.0, root, 1.0), np.inf)
