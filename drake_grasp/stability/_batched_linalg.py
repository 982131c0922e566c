"""Small dense linear algebra vectorised over a trailing batch axis.

Arrays hold one matrix per batch entry with the batch axis last, e.g. (12, 12, N), so that every
matrix entry is a contiguous length-N vector and each step below is a handful of numpy
operations over all N entries at once. For the 12 x 12 systems of the force-closure solver this
is faster than numpy's stacked LAPACK calls (which pay a per-matrix overhead), and it reports a
failed factorisation per entry instead of raising.
"""

from __future__ import annotations

import numpy as np

__all__ = ["BlockCholesky", "GramPlusBlocks", "cholesky", "cholesky_solve"]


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


class BlockCholesky:
    """Solves (P + blockdiag(D_1, ..., D_k)) x = b by the Cholesky factorisation of the sum.

    Args:
        P: (3k, 3k, N) symmetric matrices (G^T G); only the lower triangle is read.
        D: (3, 3, k, N) symmetric diagonal blocks; only their lower triangles are read.

    Attributes:
        ok: (N,) False where a pivot was not positive and finite.
    """

    def __init__(self, P: np.ndarray, D: np.ndarray) -> None:
        self._L, self.ok = cholesky(P, np.moveaxis(D, 2, 0))

    def solve(self, b: np.ndarray) -> np.ndarray:
        """Returns x, (k, 3, N), for right-hand sides b (k, 3, N)."""
        k, _, n = b.shape
        return cholesky_solve(self._L, b.reshape(3 * k, n)).reshape(k, 3, n)


class GramPlusBlocks:
    """Solves (G^T G + blockdiag(D_1, ..., D_k)) x = b, D_i symmetric positive definite 3 x 3.

    With D_i = C_i C_i^T (Cholesky) and A = G C^-T (r x 3k, blockwise A_i = G_i C_i^-T), the
    matrix is C (I + A^T A) C^T, and the Woodbury identity (I + A^T A)^-1 = I - A^T M^-1 A with
    M = I + A A^T (r x r) gives

        x = C^-T (t - A^T M^-1 A t),   t = C^-1 b.

    For the force-closure Newton system (r = 6 rows of a wrench, k = 4 contacts) this replaces
    a 12 x 12 factorisation by four 3 x 3 ones and one 6 x 6, and needs no G^T G. M's
    eigenvalues are at least 1, so its factorisation is well conditioned whatever D is.

    Args:
        G: (r, k, 3, N) the matrices G (row, block, column within the block, batch).
        D: (3, 3, k, N) the diagonal blocks; only their lower triangles are read.

    Attributes:
        ok: (N,) False where a pivot was not positive and finite (the solution of such an entry
            is garbage and must not be used).
    """

    def __init__(self, G: np.ndarray, D: np.ndarray) -> None:
        r, k, _, n = G.shape
        c00 = np.sqrt(D[0, 0])
        self._i00 = 1.0 / c00
        self._c10 = D[1, 0] * self._i00
        self._c20 = D[2, 0] * self._i00
        p11 = D[1, 1] - self._c10 * self._c10
        self._i11 = 1.0 / np.sqrt(p11)
        self._c21 = (D[2, 1] - self._c20 * self._c10) * self._i11
        p22 = D[2, 2] - self._c20 * self._c20 - self._c21 * self._c21
        self._i22 = 1.0 / np.sqrt(p22)
        pivots_ok = ((D[0, 0] > 0.0) & (p11 > 0.0) & (p22 > 0.0)).all(axis=0)
        # A_i^T = C_i^-1 G_i^T: forward substitution on the three columns of every G_i.
        A = self._lower_solve(G)
        self._A = A.reshape(r, 3 * k, n)
        M = np.einsum("akn,bkn->abn", self._A, self._A)
        M[np.arange(r), np.arange(r)] += 1.0
        self._L, ok = cholesky(M)
        self.ok = ok & pivots_ok & np.isfinite(self._i22).all(axis=0)

    def _lower_solve(self, b: np.ndarray) -> np.ndarray:
        """Returns C^-1 b for b (..., k, 3, N)."""
        t = np.empty_like(b)
        np.multiply(b[..., 0, :], self._i00, out=t[..., 0, :])
        t1 = t[..., 1, :]
        np.multiply(self._c10, t[..., 0, :], out=t1)
        np.subtract(b[..., 1, :], t1, out=t1)
        t1 *= self._i11
        t2 = t[..., 2, :]
        np.multiply(self._c20, t[..., 0, :], out=t2)
        t2 += self._c21 * t1
        np.subtract(b[..., 2, :], t2, out=t2)
        t2 *= self._i22
        return t

    def solve(self, b: np.ndarray) -> np.ndarray:
        """Returns x, (k, 3, N), for right-hand sides b (k, 3, N)."""
        k, _, n = b.shape
        t = self._lower_solve(b).reshape(3 * k, n)
        v = cholesky_solve(self._L, np.einsum("akn,kn->an", self._A, t))
        t -= np.einsum("akn,an->kn", self._A, v)
        t = t.reshape(k, 3, n)
        x = np.empty_like(t)  # C^-T t: backward substitution
        np.multiply(t[:, 2], self._i22, out=x[:, 2])
        x1 = x[:, 1]
        np.multiply(self._c21, x[:, 2], out=x1)
        np.subtract(t[:, 1], x1, out=x1)
        x1 *= self._i11
        x0 = x[:, 0]
        np.multiply(self._c10, x1, out=x0)
        x0 += self._c20 * x[:, 2]
        np.subtract(t[:, 0], x0, out=x0)
        x0 *= self._i00
        return x
