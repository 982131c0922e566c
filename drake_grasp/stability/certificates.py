"""Certified bounds on the optimal residual wrench of the force-closure SOCP.

For a pair with grasp matrix G = [G_1 ... G_4] (6 x 12), external wrench w and admissible sets
K_i = K(mu, f_max_i) (:mod:`force_sets`: the ball-capped cone of :mod:`bounded_cone` under
``force_bound="norm"``, the truncated cone of :mod:`truncated_cone` under "normal"), the optimal
residual is

    r* = min_{f_i in K_i} ||sum_i G_i f_i + w||.

Upper bound. Any admissible f gives r* <= ||G f + w||. :func:`residual_upper_bound` takes a
candidate f (from an approximate solver), projects it exactly onto the K_i, and also tries one
correction toward zero residual, f' = P_K(f - G^+ (G f + w)) with G^+ = G^T (G G^T)^-1 the
minimum-norm right inverse: for an interior point that nearly balances the wrench this lands on
an exactly balancing admissible force set, residual at rounding level. The better of the two
admissible candidates is returned.

Lower bound (weak duality). For any y with ||y|| <= 1 and any f with f_i in K_i,
||G f + w|| >= y . (G f + w) = y . w + sum_i (G_i^T y) . f_i >= y . w - sum_i h_i(-G_i^T y),
where h_i is the support function of K_i. Hence

    r* >= phi(y) = y . w - sum_i h_{K_i}(-G_i^T y),

with equality at the optimal y = (G f* + w) / r* when r* > 0 (strong duality holds: the K_i are
compact). :func:`residual_lower_bound` evaluates phi exactly from the closed-form support function
(r ||d|| or r max(0, c d_n + s d_t) for the ball-capped cone, F max(0, d_n + mu d_t) for the
truncated one).

So a candidate with ||G f + w|| <= threshold proves "stable", and a y with phi(y) > threshold
proves "unstable", whatever solver produced them; only float64 rounding (about 1e-13 N here)
separates the computed bounds from exact ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_grasp.stability._batched_linalg import cholesky_solve
from drake_grasp.stability.force_sets import ForceSet, force_set

__all__ = [
    "UpperBound",
    "admissible_forces",
    "lower_bound_last",
    "residual_lower_bound",
    "residual_upper_bound",
    "right_inverse_gram",
    "upper_bound_last",
]


@dataclass
class UpperBound:
    """An admissible force set and the residual it achieves.

    Attributes:
        residual: (N,) ||G f_C + w|| (N), an upper bound on the optimal residual.
        f_C: (N, 4, 3) contact-frame forces (N), each exactly in its K_i.
        wrench_error: (N, 6) G f_C + w, the unbalanced wrench ([N; N*m]).
    """

    residual: np.ndarray
    f_C: np.ndarray
    wrench_error: np.ndarray


def right_inverse_gram(G: np.ndarray) -> np.ndarray:
    """Returns (G G^T)^-1 for (N, 6, 12) grasp matrices of full row rank, shape (N, 6, 6)."""
    return np.linalg.inv(G @ np.swapaxes(G, -1, -2))


# The bounds are computed with the batch axis last (contiguous per-pair vectors, several times
# faster in numpy); the public functions below take and return the usual batch-first arrays.


def admissible_forces(f: np.ndarray, mu: float, r: np.ndarray, K: ForceSet) -> np.ndarray:
    """Returns f (4, 3, N) with every pair that is not exactly admissible projected onto the K_i
    (an interior-point iterate usually is admissible: checking is cheaper than projecting)."""
    inside = K.contains(f, mu, r, axis=1).all(axis=0)
    if inside.all():
        return f
    out = f.copy()
    out[..., ~inside] = K.project(f[..., ~inside], mu, r, axis=1)
    return out


def _wrench_error(G: np.ndarray, f: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Returns (G f + w (6, N), its norm (N,)) for batch-last G (6, 12, N), f (4, 3, N) and w
    (6,) or (6, N)."""
    e = np.einsum("ajn,jn->an", G, f.reshape(12, f.shape[-1])) + (w[:, None] if w.ndim == 1 else w)
    return e, np.sqrt(np.einsum("an,an->n", e, e))


def upper_bound_last(
    G: np.ndarray,
    w: np.ndarray,
    f: np.ndarray,
    mu: float,
    f_max: np.ndarray,
    gram_inverse: np.ndarray | None = None,
    *,
    gram_factor: np.ndarray | None = None,
    force_bound: str = "norm",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Batch-last :func:`residual_upper_bound`.

    Args:
        G: (6, 12, N) grasp matrices.
        w: (6,) external wrench, or (6, N) one per pair.
        f: (4, 3, N) candidate contact-frame forces (N).
        mu: Friction coefficient.
        f_max: (4,) per-contact force bounds (N).
        gram_inverse: Optional (6, 6, N) (G G^T)^-1.
        gram_factor: Optional (6, 6, N) lower Cholesky factor of G G^T, an alternative to
            `gram_inverse` (cheaper to compute; the same correction).
        force_bound: "norm" (||f_i|| <= f_max_i) or "normal" (f_i,n <= f_max_i).

    Returns:
        (residual (N,), admissible forces (4, 3, N), wrench error (6, N)).
    """
    n = f.shape[-1]
    f = np.asarray(f, dtype=float)
    r = np.asarray(f_max, dtype=float)[:, None]
    K = force_set(force_bound)
    f_a = admissible_forces(f, mu, r, K)
    e_a, r_a = _wrench_error(G, f_a, w)
    if gram_factor is not None:
        v = cholesky_solve(gram_factor, e_a)
    elif gram_inverse is not None:
        v = np.einsum("abn,bn->an", gram_inverse, e_a)
    else:
        return r_a, f_a, e_a
    step = np.einsum("ajn,an->jn", G, v)
    f_b = K.project(f_a - step.reshape(4, 3, n), mu, r, axis=1)
    e_b, r_b = _wrench_error(G, f_b, w)
    better = r_b < r_a
    return np.where(better, r_b, r_a), np.where(better, f_b, f_a), np.where(better, e_b, e_a)


def lower_bound_last(
    G: np.ndarray,
    w: np.ndarray,
    y: np.ndarray,
    mu: float,
    f_max: np.ndarray,
    force_bound: str = "norm",
) -> np.ndarray:
    """Batch-last :func:`residual_lower_bound`: G (6, 12, N), w (6,) or (6, N), y (6, N);
    returns (N,)."""
    n = y.shape[-1]
    y = np.asarray(y, dtype=float)  # normalised in float64: ||y|| <= 1 up to its rounding
    norm = np.sqrt(np.einsum("an,an->n", y, y))
    y = y / np.where(norm > 0, norm, np.inf)  # a zero direction gives the bound 0
    d = -np.einsum("ajn,an->jn", G, y).reshape(4, 3, n)  # -G_i^T y for each contact
    support = force_set(force_bound).support(d, mu, np.asarray(f_max, dtype=float)[:, None], axis=1)
    y_w = w @ y if w.ndim == 1 else np.einsum("an,an->n", w, y)
    return y_w - support.sum(axis=0)


def _batch_last(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(np.moveaxis(np.asarray(a, dtype=float), 0, -1))


def _wrench_last(w: np.ndarray) -> np.ndarray:
    """A shared (6,) wrench as it is, a per-pair (N, 6) one batch-last (6, N)."""
    w = np.asarray(w, dtype=float)
    return w if w.ndim == 1 else _batch_last(w)


def residual_upper_bound(
    G: np.ndarray,
    w: np.ndarray,
    f_C: np.ndarray,
    mu: float,
    f_max: np.ndarray,
    *,
    gram_inverse: np.ndarray | None = None,
    force_bound: str = "norm",
) -> UpperBound:
    """Returns an admissible force set near `f_C` and the residual it achieves.

    Args:
        G: (N, 6, 12) grasp matrices.
        w: (6,) external wrench ([N; N*m]), or (N, 6) one per pair.
        f_C: (N, 4, 3) candidate contact-frame forces (N), admissible or not.
        mu: Friction coefficient.
        f_max: (4,) per-contact force bounds (N).
        gram_inverse: Optional (N, 6, 6) (G G^T)^-1 (:func:`right_inverse_gram`); when given,
            the minimum-norm correction toward zero residual is also tried.
        force_bound: "norm" (||f_i|| <= f_max_i) or "normal" (f_i,n <= f_max_i).

    Returns:
        The UpperBound; its residual is >= the optimal residual up to rounding.
    """
    residual, f, e = upper_bound_last(
        _batch_last(G),
        _wrench_last(w),
        _batch_last(f_C),
        mu,
        f_max,
        None if gram_inverse is None else _batch_last(gram_inverse),
        force_bound=force_bound,
    )
    return UpperBound(residual=residual, f_C=np.moveaxis(f, -1, 0), wrench_error=e.T)


def residual_lower_bound(
    G: np.ndarray,
    w: np.ndarray,
    y: np.ndarray,
    mu: float,
    f_max: np.ndarray,
    *,
    force_bound: str = "norm",
) -> np.ndarray:
    """Returns phi(y) = y . w - sum_i h_{K_i}(-G_i^T y), a lower bound on the optimal residual.

    Args:
        G: (N, 6, 12) grasp matrices.
        w: (6,) external wrench ([N; N*m]), or (N, 6) one per pair.
        y: (N, 6) dual directions; rows are normalised here (a zero row gives the bound 0).
        mu: Friction coefficient.
        f_max: (4,) per-contact force bounds (N).
        force_bound: "norm" (||f_i|| <= f_max_i) or "normal" (f_i,n <= f_max_i).

    Returns:
        (N,) lower bounds (N); a bound <= 0 proves nothing.
    """
    return lower_bound_last(
        _batch_last(G),
        _wrench_last(w),
        _batch_last(y),
        mu,
        f_max,
        force_bound,
    )
