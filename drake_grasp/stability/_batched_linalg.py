"""Small dense linear algebra vectorised over a trailing batch axis.

Arrays hold one matrix per batch entry with the batch axis last, e.g. (12, 12, N), so that every
matrix entry is a contiguous length-N vector and each step below is a handful of numpy
operations over all N entries at once. For the 12 x 12 systems of the force-closure solver this
is faster than numpy's stacked LAPACK calls (which pay a per-matrix overhead), and it reports a
failed factorisation per entry instead of raising.
"""

from __future__ import annotations

import numpy as np

__all__ = ["cholesky", "cholesky_solve"]


def cholesky(P: np.ndarray, D: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Returns the lower Cholesky factor of H = P + blockdiag(D) for each batch entry.

    Args:
        P: (n, n, N) symmetric matrices; only the lower triangle is read.
        D: Optional (n / b, b, b, N) symmetric diagonal blocks of size b added to P without
            forming the sum (the force-closure Newton matrix is G^T G plus 3 x 3 blocks).

    Returns:
        (L (n, n, N) with H = L L^T in its lower triangle (the strict upper triangle is left
        uninitialised), ok (N,) False where a pivot was not positive and finite; the factor of
        such an entry is garbage and must not be used).
    """
    n = P.shape[0]
    b = 0 if D is None else D.shape[1]
    L = np.empty_like(P)  # only the lower triangle is written and read
    ok = np.ones(P.shape[2:], dtype=bool)
    for j in range(n):
        column = P[j:, j].copy()
        if b:
            block, local = divmod(j, b)
            column[: b - local] += D[block, local:, local]
        if j:
            column -= np.einsum("ikn,kn->in", L[j:, :j], L[j, :j])
        pivot = column[0]
        ok &= pivot > 0.0
        d = np.sqrt(np.where(pivot > 0.0, pivot, 1.0))
        L[j, j] = d
        L[j + 1 :, j] = column[1:] / d
    ok &= np.isfinite(L[np.arange(n), np.arange(n)]).all(axis=0)
    return L, ok


def cholesky_solve(L: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solves L L^T x = b for each batch entry.

    Args:
        L: (n, n, N) lower Cholesky factors.
        b: (n, N) right-hand sides.

    Returns:
        (n, N) solutions x.
    """
    n = L.shape[0]
    y = np.empty_like(b)
    for j in range(n):
        acc = b[j] - np.einsum("kn,kn->n", L[j, :j], y[:j]) if j else b[j]
        y[j] = acc / L[j, j]
    x = np.empty_like(b)
    for j in range(n - 1, -1, -1):
        acc = y[j] - np.einsum("kn,kn->n", L[j + 1 :, j], x[j + 1 :]) if j < n - 1 else y[j]
        x[j] = acc / L[j, j]
    return x
